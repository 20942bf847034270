"""The random-plant family (ykgen.design.plant.random_family, docs/plant.md): for each plant, given
as a transfer function and as a badly scaled state space, design (its tones as the design
tones), generate, verify bit for bit (two random sequences), and simulate its tones with
sensor noise in closed loop. Prints one line a plant and form, then the totals; asserts
nothing (tests/test_random_plants.py asserts on a subset).

    python benchmarks/bench_random_plants.py [N] [--first SEED] [--processes P]
        [--precision float32|float64|q31] [--set KEY=VALUE ...]

``--set`` gives every design a design-file key (a TOML value): for example
``--set youla.kautz_frequency_hz='"tones"'``, the Kautz basis with a pole pair at each tone.
"""
import argparse
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import ykgen  # noqa: F401  (first: it chooses NumPy's kernels, as the ykgen command does)
import numpy as np

#: The scenario of a trial: each tone of at most TONE_AMPLITUDE at the sensor (the ADC's full
#: scale is 10), and needing at most MAX_COMMAND_PER_TONE of command to cancel (the actuator's
#: limit is 10); white sensor noise of 2.5 % of a tone.
TONE_AMPLITUDE = 0.5
MAX_COMMAND_PER_TONE = 2.0
NOISE_FRACTION = 0.025
SECONDS = 2.0
SETTLE_S = 2.0
SETTLE_PERIODS = 50
ATTENUATION_DB = 20.0


def trial(seed, form, precision="float32", extra=None, check=True):
    """One plant in one form: a dict with the stage reached ('design', 'generate', 'verify',
    'simulate' or 'ok'), the refusal's message if any, and the figures. The simulation runs the
    compiled C (bit-exact with the reference, which verify checks); q31 counts its clips.
    ``check=False`` skips the verification (where another test proves the bits)."""
    from ykgen.design import assembly as D
    from ykgen.codegen import emit, verify as V
    from ykgen.analysis import simulate as S
    from ykgen.errors import YkgenError
    from ykgen.design.plant import random_family
    tf, ss, tones, fs = random_family(seed)
    model = tf if form == "tf" else ss
    n = ss.n
    out = {"seed": seed, "form": form, "order": n, "fs": fs, "tones": tones, "stage": "design", "reason": ""}
    if not tones:
        out.update(stage="skip", reason="no tone fits the band")
        return out
    g = np.abs(ss.freqresp(tones))
    amp = float(min(TONE_AMPLITUDE, MAX_COMMAND_PER_TONE * np.min(g)))
    ov = {"youla.tones_hz": tones, "simulation.noise_std": NOISE_FRACTION * amp,
          "simulation.tone_amplitude": amp, "name": f"rp{seed}", "precision": precision}
    ov.update(extra or {})
    t0 = time.perf_counter()
    try:
        d = D.from_model(model, overrides=ov, name=f"random {seed}")
        out["design_s"] = time.perf_counter() - t0
        out["stage"] = "generate"
        with tempfile.TemporaryDirectory() as tmp:
            emit.generate(d, Path(tmp) / "g")
            out["stage"] = "verify"
            rep = V.verify_dir(d, Path(tmp) / "g", d.precision, scenarios=(), random_runs=2, random_samples=400) \
                if check else None
            if rep is not None and not rep.ok:
                out["reason"] = f"MISMATCH {rep.mismatch}"
                return out
        out["stage"] = "simulate"
        settle = max(SETTLE_S, SETTLE_PERIODS / min(tones))
        sc = S.Scenario("tones", [tones], settle + SECONDS, amp, noise_std=NOISE_FRACTION * amp, settle_s=settle,
                        seed=seed)
        # the generated C compiled on this host: the reference's bits (verify), and fast
        reg = V.compiled(d, precision)()
        m = S.run(d, sc, regulator=reg).metrics["segments"][0]
        if precision == "q31":
            out["clipped_words"] = int(reg.s.n_qsat)
        out["attenuation_db"] = m["attenuation_db"]
        out["min_tone_suppression_db"] = m["min_tone_suppression_db"]
        if m["min_tone_suppression_db"] < ATTENUATION_DB:
            out["reason"] = f"a tone suppressed by only {m['min_tone_suppression_db']:.1f} dB"
            return out
        out["stage"] = "ok"
    except YkgenError as e:
        out["reason"] = str(e)
    return out


def _job(args):
    return trial(*args)



def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("n", nargs="?", type=int, default=200, help="plants (default: 200)")
    ap.add_argument("--first", type=int, default=0, help="first seed (default: 0)")
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--precision", choices=("float32", "float64", "q31"), default="float32")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    a = ap.parse_args(argv)
    import tomllib
    extra = {}
    for kv in a.set:
        key, _, value = kv.partition("=")
        extra[key.strip()] = tomllib.loads(f"v = {value}")["v"]
    jobs = [(s, f, a.precision, extra) for s in range(a.first, a.first + a.n) for f in ("tf", "ss")]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(a.processes) as pool:
        res = list(pool.map(_job, jobs))
    for r in res:
        figs = (f"{r['min_tone_suppression_db']:.1f} dB" if "min_tone_suppression_db" in r else "")
        clip = f" clipped words {r['clipped_words']}" if "clipped_words" in r else ""
        print(f"seed {r['seed']:4d} {r['form']:2s} n={r['order']:2d} fs={r['fs']:6.0f} tones={r['tones']}: "
              f"{r['stage']} {figs}{clip} {r['reason'][:150]}")
    counted = [r for r in res if r["stage"] != "skip"]
    ok = sum(r["stage"] == "ok" for r in counted)
    print(f"{ok} of {len(counted)} plant-forms design, generate, verify bit for bit and suppress every tone by "
          f">= {ATTENUATION_DB:g} dB ({100 * ok / max(1, len(counted)):.1f} %); {len(res) - len(counted)} skipped; "
          f"{time.perf_counter() - t0:.0f} s")
    return res


if __name__ == "__main__":
    main(sys.argv[1:])
