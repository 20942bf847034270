"""The model's stated uncertainty ([uncertainty] in the design file) and whether the design
holds it (docs/robustness.md, "Stated uncertainty").

For each bound alone (the lowest and the highest modal frequency scale, damping scale and gain
scale, the extra delay), the true plant is the model perturbed as ``ykgen simulate`` perturbs
it (plant.perturbed, simulate.true_secondary). On it the check takes

- the central loop alone (theta = 0), and
- the loop with theta frozen at the converged theta* of each tone set the supervisor's bound
  covers (the design tones together, and single tones across their range),

and requires every one stable. It reports the largest |pole| and the modulus margin (the
smallest distance of the loop's Nyquist curve to the critical point, 1 / max |S|) of the
worst of them. ``ykgen robustness`` maps the same mismatches with the theta values the
adaptation really reaches on the design's scenarios, and the closed loop with the supervisor.
"""
import copy

import numpy as np

from ..analysis import simulate as S
from . import youla
from ..analysis.mismatch import mismatched
from ..errors import YkgenError
from .plant import LIGHT_DAMPING
from .. import libm

#: the frequencies the modulus margin is taken over, as fractions of the sample rate
MARGIN_POINTS = 3000


def stated(cfg):
    """The bounds the design file states: [(kind, value, scenario field or mismatch key)]."""
    u = cfg["uncertainty"]
    out = []
    for kind, key in (("frequency", "frequency_scale"), ("damping", "damping_scale"), ("gain", "gain_scale")):
        if u[key] is not None:
            out += [(kind, v) for v in u[key] if v != 1.0]
    if u["extra_delay"]:
        out.append(("delay", int(u["extra_delay"])))
    return out


def validate(cfg, plant, basis, file=None):
    """The stated bounds against the plant and the basis: a one-line error for a range that
    moves a mode beyond Nyquist, or a delay longer than a delay basis's memory."""
    u = cfg["uncertainty"]
    if u["frequency_scale"] is not None:
        # the modes plant.perturbed moves: complex pairs damped below LIGHT_DAMPING (a real
        # pole, negative ones included, is not a mode and does not move)
        lam = np.linalg.eigvals(plant.secondary.A)
        lam = lam[(lam.imag > 1e-12 * np.maximum(1.0, np.abs(lam))) & (np.abs(lam) > 0)]
        s = np.log(lam.astype(complex)) * plant.fs
        light = s[-s.real < LIGHT_DAMPING * np.abs(s)]
        if light.size:
            top = float(np.max(np.abs(light))) / (2 * np.pi)
            hi = u["frequency_scale"][1]
            if hi * top >= 0.5 * plant.fs:
                raise YkgenError(f"x{hi:g} moves the mode at {top:.4g} Hz beyond the Nyquist frequency "
                                 f"{0.5 * plant.fs:g} Hz", file, "uncertainty.frequency_scale")
    d = int(u["extra_delay"])
    if d and basis.kind in ("delay", "spaced_delay"):
        memory = (basis.n_q - 1) * (basis.spacing if basis.kind == "spaced_delay" else 1)
        if d > memory:
            raise YkgenError(f"{d} samples is longer than the {basis.kind} basis's memory ({memory} samples)",
                             file, "uncertainty.extra_delay")


def check(design):
    """{'rows': [{kind, value, central_radius, frozen_radius, margin}], 'met', 'nominal_margin'};
    None when the design file states no uncertainty."""
    bounds = stated(design.config)
    if not bounds:
        return None
    from .assembly import tone_set_thetas
    thetas = [np.zeros(design.basis.n_q)] + tone_set_thetas(design.G, design.central, design.basis, design.Fz,
                                                            design.tones_hz)
    f = libm.geomspace(1e-3 * design.plant.fs, 0.499 * design.plant.fs, MARGIN_POINTS)

    beta = design.basis.freqresp(np.exp(2j * np.pi * f * design.plant.dt))
    Fz = design.Fz.freqresp(f)

    def judge(G):
        radii = [youla.frozen_loop_radius(G, design.central, design.basis, design.Fz, th) for th in thetas]
        if max(radii) >= 1.0:
            return radii[0], max(radii[1:]), None
        # the T blocks of the true plant's interconnection once, then each theta's loop as
        # their LFT with Q: S = T11 + T12 Q T21 / (1 - T22 Q) (youla.modulus_margin gives the
        # same from the loop's state space, a dense solve per point and theta)
        T11, T12, T21, T22 = youla.t_blocks(G, design.central, f)
        worst = 0.0
        for th in thetas:
            Q = (beta @ th) * Fz
            worst = max(worst, float(np.max(np.abs(T11 + T12 * Q * T21 / (1.0 - T22 * Q)))))
        return radii[0], max(radii[1:]), 1.0 / worst

    _, _, nominal = judge(design.G)
    # the model itself, whatever mismatches the design file's [simulation] gives its scenarios
    model = copy.copy(S.scenario(design, "case1"))
    model.mismatch, model.plant_frequency_scale, model.plant_damping_scale = {}, 1.0, 1.0
    rows = []
    for kind, value in bounds:
        c, fr, m = judge(S.true_secondary(design, mismatched(model, kind, value)))
        rows.append({"kind": kind, "value": value, "central_radius": c, "frozen_radius": fr, "margin": m})
    return {"rows": rows, "met": all(r["margin"] is not None for r in rows), "nominal_margin": nominal,
            "theta_sets": len(thetas) - 1}


def _label(r):
    return f"{r['value']} sample{'s' if r['value'] > 1 else ''} of delay" if r["kind"] == "delay" \
        else f"{r['kind']} x{r['value']:g}"


def summary(design, res):
    """The lines ``ykgen design`` prints."""
    lines = [f"stated uncertainty: the central loop and theta* of {res['theta_sets']} tone sets frozen, on the "
             f"model perturbed by each bound alone (nominal modulus margin {res['nominal_margin']:.3f})"]
    for r in res["rows"]:
        m = "UNSTABLE" if r["margin"] is None else f"modulus margin {r['margin']:.3f}"
        lines.append(f"  {_label(r)}: max |pole| central {r['central_radius']:.6f}, frozen {r['frozen_radius']:.6f}, {m}")
    lines.append("stated uncertainty: met" if res["met"] else "stated uncertainty: NOT met: " + failure(res))
    return "\n".join(lines)


def failure(res):
    bad = [r for r in res["rows"] if r["margin"] is None]
    which = ", ".join(f"{_label(r)} ({'central loop' if r['central_radius'] >= 1 else 'theta* frozen'} unstable)"
                      for r in bad)
    return (f"the loop is unstable at {which}; a larger central.control_weight gives a gentler central loop, or "
            "narrow [uncertainty] to what the model's validation supports")
