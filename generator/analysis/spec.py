"""The benchmark-grade specification of the adaptive-regulation benchmark (Landau et al.,
EJC 2013), on the GIPSA plant: the limits, one simulated run of a tone
sequence on a possibly perturbed true plant, and the verdicts. Shared by
benchmarks/bench_gipsa_spec.py and tests/test_spec.py (docs/report.md)."""
import copy

import numpy as np

from . import simulate as S
from ..design import youla

SUPPRESSION_DB = 40.0
AMPLIFICATION_LIMIT_DB = {1: 6.0, 2: 7.0, 3: 9.0}
RESPONSE_S = 2.0
# The PSD figures are read on the steady part of each segment, from SETTLE_S after a change
# to the segment's end. Welch's estimate is itself random: two runs with the same spectrum
# differ somewhere by a median 6.4 dB over 3 s of white noise at 800 Hz (1.56 Hz bins), 4.4 dB
# over 6 s, 3.5 dB over 9 s (measured, docs/report.md), so a 6 dB limit needs long windows.
SEGMENT_S = 12.0
SETTLE_S = 3.0
# Stability on a perturbed plant: judged on the last STABLE_WINDOW_S of the run.
STABLE_WINDOW_S = 2.0
FROZEN_EVERY_S = 0.25


def run(design, segments, segment_s=SEGMENT_S, precision=None, frequency_scale=1.0, damping_scale=1.0,
        make_regulator=None):
    """Simulate the tone sequence (one list of tones per segment) with the regulator on and
    off, the true plant's modal frequencies and dampings scaled. Returns (per-segment
    metrics, stability), stability a dict:

    - simulated: over the last STABLE_WINDOW_S the regulator still attenuates (residual
      below the regulator-off run's) and never clips its command at the actuator's limit;
    - frozen_radius: the largest |pole| of the loop on the true plant with theta frozen at
      the regulator's theta, taken every FROZEN_EVERY_S over that window
      (youla.frozen_loop_radius): what a firmware that stops adapting there would run;
    - stable: both, the radius below 1.
    ``make_regulator()``: a fresh regulator to run (default: the reference; the compiled C of
    ``verify.compiled`` gives the same bits, faster)."""
    sc = copy.copy(S.scenario(design, "case1"))
    sc.name, sc.segments, sc.segment_s = "spec", [list(map(float, t)) for t in segments], float(segment_s)
    sc.settle_s = min(SETTLE_S, segment_s / 2)
    sc.plant_frequency_scale = float(frequency_scale)
    sc.plant_damping_scale = float(damping_scale)
    fs = design.plant.fs
    total = int(round(sc.segment_s * fs)) * len(sc.segments)
    n = int(round(min(STABLE_WINDOW_S, segment_s / 2) * fs))
    reg = make_regulator() if make_regulator else S.new_regulator(design, precision or design.precision)
    # the regulator's own count of clipped commands, read where the window starts: the
    # command the plant gets has been through the DAC, which may clip lower
    mark = {}

    def at_window(k, y, rg):
        if k == total - n - 1:
            mark["saturated"] = rg.n_saturated

    r = S.run(design, sc, precision, regulator=reg, on_sample=at_window)
    simulated = bool(np.all(np.isfinite(r.e[-n:]))
                     and np.std(r.e[-n:]) < np.std(r.e_off[-n:])
                     and reg.n_saturated == mark["saturated"])
    G = S.true_secondary(design, sc)
    every = max(1, int(round(FROZEN_EVERY_S * r.fs)))
    radius = max(youla.frozen_loop_radius(G, design.central, design.basis, design.Fz,
                                          np.asarray(r.theta[k], float))
                 for k in range(len(r.e) - n, len(r.e), every))
    return r.metrics["segments"], {"simulated": simulated, "frozen_radius": float(radius),
                                   "stable": simulated and radius < 1.0}


def verdict(m):
    """The failed limits of one segment's metrics, as short phrases (empty: meets all)."""
    k = len(m["tones_hz"])
    out = []
    if m["min_tone_suppression_db"] < SUPPRESSION_DB:
        out.append(f"suppression {m['min_tone_suppression_db']:.1f} < {SUPPRESSION_DB:g} dB")
    lim = AMPLIFICATION_LIMIT_DB.get(k, max(AMPLIFICATION_LIMIT_DB.values()))
    if m["max_amplification_db"] > lim:
        out.append(f"amplification {m['max_amplification_db']:.1f} > {lim:g} dB")
    if m["response_time_s"] > RESPONSE_S:
        out.append(f"response {m['response_time_s']:.3f} > {RESPONSE_S:g} s")
    return out
