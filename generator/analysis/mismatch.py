"""Where the loop holds when the true plant is not the design model: ``ykgen robustness``.

For each mismatch of the true secondary path (its modal frequencies or dampings scaled, its
gain scaled, whole samples of extra delay, an unmodelled mode; the scenario keys of
docs/design-file.md), the largest |pole| of

- the central loop alone (theta = 0), and
- the loop with theta frozen at each value the adaptation reaches on the design's own
  scenarios (case one and case two on the design model, every 0.25 s after the first second);

the loop holds where both are below 1. Without a supervisor in the generated C, a mismatch
where the frozen loop does not hold is one where the adaptation can carry the loop unstable.
"""
import copy

import numpy as np

from . import simulate as S
from ..design import youla

FREQUENCY = (0.8, 0.9, 0.95, 0.98, 1.02, 1.05, 1.1, 1.2)
DAMPING = (0.3, 0.5, 2.0, 3.0)
GAIN = (0.5, 0.7, 1.5, 2.0)
DELAY = (1, 2, 3)
MODE_GAIN = 0.3
EVERY_S = 0.25


def mismatches(design):
    """(kind, value, a function that sets it on a Scenario), the grid ``robustness`` maps."""
    out = [("frequency", v, lambda sc, v=v: setattr(sc, "plant_frequency_scale", v)) for v in FREQUENCY]
    out += [("damping", v, lambda sc, v=v: setattr(sc, "plant_damping_scale", v)) for v in DAMPING]
    out += [("gain", v, lambda sc, v=v: sc.mismatch.update(gain_scale=v)) for v in GAIN]
    out += [("delay", v, lambda sc, v=v: sc.mismatch.update(extra_delay=v)) for v in DELAY]
    top = max(design.tones_hz)
    for f in (0.5 * top, 2.0 * top, 4.0 * top):
        if f < 0.45 * design.plant.fs:
            out.append((f"mode ({MODE_GAIN:g} x peak)", round(f, 1),
                        lambda sc, f=f: sc.mismatch.update(extra_mode_hz=f, extra_mode_gain=MODE_GAIN)))
    return out


def mismatched(sc, kind, value):
    """A copy of the scenario ``sc`` on the true plant with one mismatch: kind 'frequency' or
    'damping' (the lightly damped modes' scale), 'gain' (the secondary path's), 'delay' (whole
    samples at the actuator)."""
    sc = copy.copy(sc)
    sc.mismatch = dict(sc.mismatch or {})
    if kind == "frequency":
        sc.plant_frequency_scale = value
    elif kind == "damping":
        sc.plant_damping_scale = value
    elif kind == "gain":
        sc.mismatch["gain_scale"] = value
    elif kind == "delay":
        sc.mismatch["extra_delay"] = value
    return sc


def reached_thetas(design, make_regulator=None):
    """theta every EVERY_S after the first second of case one and case two on the design model."""
    out = []
    for name in ("case1", "case2"):
        sc = S.scenario(design, name)
        r = S.run(design, sc, regulator=make_regulator() if make_regulator else None)
        every = max(1, int(round(EVERY_S * r.fs)))
        out += [np.asarray(r.theta[k], float) for k in range(int(r.fs), len(r.e), every)]
    return out


def robustness_map(design, make_regulator=None):
    """One row a mismatch: kind, value, the central loop's and the worst frozen loop's largest
    |pole|, and whether the loop holds."""
    thetas = reached_thetas(design, make_regulator)
    base = S.scenario(design, "case1")
    rows = []
    for kind, value, apply in mismatches(design):
        sc = copy.copy(base)
        sc.mismatch = dict(base.mismatch)
        apply(sc)
        G = S.true_secondary(design, sc)
        central = youla.frozen_loop_radius(G, design.central, design.basis, design.Fz, np.zeros(design.basis.n_q))
        frozen = max(youla.frozen_loop_radius(G, design.central, design.basis, design.Fz, th) for th in thetas)
        rows.append({"mismatch": kind, "value": value, "central_radius": central, "frozen_radius": frozen,
                     "holds": bool(central < 1.0 and frozen < 1.0)})
    return rows, len(thetas)


#: the closed-loop check: a 1 s window is "over" the central loop alone when its residual's RMS
#: is more than this above the same window's with theta = 0 and no adaptation
OVER_DB = 3.0


def worst_window_db(e, e_central, fs):
    """The largest RMS ratio (dB) of the 1 s windows, every 0.1 s after the first second."""
    n, step = int(round(fs)), max(1, int(round(fs / 10)))
    worst = -np.inf
    for k in range(n, len(e) - n + 1, step):
        a, b = np.sqrt(np.mean(e[k:k + n] ** 2)), np.sqrt(np.mean(e_central[k:k + n] ** 2))
        worst = max(worst, 20 * np.log10(a / b))
    return float(worst)


def closed_loop(design, rows, make_supervised, make_unsupervised, scenario="case2"):
    """Adds to each row the closed-loop run of ``scenario`` on that true plant, with and
    without the supervisor: the worst 1 s window over the central loop alone's (dB)."""
    base = S.scenario(design, scenario)
    for r, (_, _, apply) in zip(rows, mismatches(design)):
        sc = copy.copy(base)
        sc.mismatch = dict(base.mismatch)
        apply(sc)
        central = make_unsupervised()
        central.set_adaptation(False)
        e_c = S.run(design, sc, regulator=central).e
        for key, make in (("with_supervisor_db", make_supervised), ("without_supervisor_db", make_unsupervised)):
            r[key] = worst_window_db(S.run(design, sc, regulator=make()).e, e_c, design.plant.fs)
    return rows


def markdown(rows):
    closed = "with_supervisor_db" in rows[0]
    head = "| mismatch | value | central loop max abs(pole) | frozen loops, worst | holds |"
    if closed:
        head += " worst 1 s over the central loop, without / with the supervisor |"
    lines = [head, "|---|---|---|---|---|" + ("---|" if closed else "")]
    for r in rows:
        line = (f"| {r['mismatch']} | {r['value']:g} | {r['central_radius']:.6f} | {r['frozen_radius']:.6f} | "
                f"{'yes' if r['holds'] else 'NO'} |")
        if closed:
            line += f" {r['without_supervisor_db']:+.1f} / {r['with_supervisor_db']:+.1f} dB |"
        lines.append(line)
    return "\n".join(lines)


def plot(rows, path):
    """The map, one panel a kind of mismatch: the largest |pole| of the central and the worst
    frozen loop; with the closed-loop runs, a second row of panels with their worst 1 s window
    over the central loop alone, with and without the supervisor."""
    from .report import _plt, _save
    plt = _plt()
    kinds = list(dict.fromkeys(r["mismatch"] for r in rows))
    closed = "with_supervisor_db" in rows[0]
    n_rows = 2 if closed else 1
    fig, axes = plt.subplots(n_rows, len(kinds), figsize=(3.2 * len(kinds), 3.2 * n_rows), sharey="row",
                             squeeze=False)
    for j, k in enumerate(kinds):
        rs = [r for r in rows if r["mismatch"] == k]
        x = [r["value"] for r in rs]
        ax = axes[0, j]
        ax.plot(x, [r["central_radius"] for r in rs], "o-", label="central loop")
        ax.plot(x, [r["frozen_radius"] for r in rs], "s-", label="frozen, worst theta")
        ax.axhline(1.0, color="C3", ls="--", lw=0.8)
        ax.set(title=k, xlabel="value")
        if closed:
            b = axes[1, j]
            b.plot(x, [r["without_supervisor_db"] for r in rs], "o-", label="without supervisor")
            b.plot(x, [r["with_supervisor_db"] for r in rs], "s-", label="with supervisor")
            b.axhline(OVER_DB, color="C3", ls="--", lw=0.8)
            b.set(xlabel="value")
    axes[0, 0].set_ylabel("largest |pole|")
    axes[0, 0].legend(loc="lower left", fontsize=8)
    if closed:
        axes[1, 0].set_ylabel("worst 1 s over central (dB)")
        axes[1, 0].legend(loc="upper left", fontsize=8)
    _save(fig, path)
