"""The platform's report: the coupled check, and case one and case two on the coupled platform
per strut and per payload degree of freedom (report.md, report.html, report.json and PNGs)."""
import html
import json
from pathlib import Path

import numpy as np

from ..config import DOF_NAMES
from ..outputs import staged_dir
from . import run as prun
from .multi import N_CHANNELS, check


def _rms(x, fs, win_s=0.05):
    w = max(1, int(round(win_s * fs)))
    return np.sqrt(np.convolve(x ** 2, np.ones(w) / w, mode="same"))


def _grid(plt, t, on, off, fs, titles, color, ylabels, path):
    """Six panels, one signal each, its 50 ms RMS with the regulators on and off."""
    fig, axes = plt.subplots(2, 3, figsize=(11, 5.5), sharex=True)
    for i, ax in enumerate(axes.ravel()):
        ax.semilogy(t, _rms(off[i], fs), color="0.6", lw=0.8, label="regulators off")
        ax.semilogy(t, _rms(on[i], fs), color=color, lw=0.8, label="on")
        ax.set_title(titles[i], fontsize=9)
        ax.grid(True, which="both", lw=0.3)
    axes[0, 0].legend(fontsize=8)
    for ax in axes[1]:
        ax.set_xlabel("time (s)")
    for ax, label in zip(axes[:, 0], ylabels):
        ax.set_ylabel(label)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _figures(pd, runs, out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    figs = []
    for name, r in runs.items():
        t = np.arange(r.e.shape[1]) / r.fs
        f = f"{name}_struts.png"
        _grid(plt, t, r.e, r.e_off, r.fs, [f"strut {i + 1}" for i in range(N_CHANNELS)], "C0",
              ["residual, 50 ms RMS (V)"] * 2, out / f)
        figs.append((f, f"{name}: each strut's residual (50 ms RMS), the regulators on and off"))
        f = f"{name}_payload.png"
        _grid(plt, t, r.a, r.a_off, r.fs, [f"payload {x}" for x in DOF_NAMES], "C1",
              ["m/s^2 (50 ms RMS)", "rad/s^2 (50 ms RMS)"], out / f)
        figs.append((f, f"{name}: the payload's acceleration in each degree of freedom, the regulators on and off"))
    return figs


def build(pd, outdir, make=None, segment_s=None):
    """Write the report into ``outdir`` (new, empty or an earlier report); ``segment_s``
    shortens each scenario's segments to that many seconds."""
    rows, ok = check(pd)
    runs = {}
    for name in ("case1", "case2"):
        sc = prun.scenario(pd, name)
        if segment_s:
            import copy
            sc = copy.copy(sc)
            sc.segment_s = min(sc.segment_s, segment_s)
            sc.settle_s = min(sc.settle_s, 0.5 * sc.segment_s)
        runs[name] = prun.run(pd, sc, regulator=make() if make else None)
    with staged_dir(Path(outdir), "report", "the report", {"design": pd.name}) as tmp:
        figs = _figures(pd, runs, tmp)
        md = [f"# ykgen platform report: {pd.name}", "",
              f"The cubic hexapod, {N_CHANNELS} struts at {pd.fs:g} Hz, {pd.precision}; design_on = "
              f"`{pd.config['hexapod']['design_on']}`; coupling index {pd.platform.coupling():.4f}.", "",
              "## The coupled loop with theta frozen", "", "| theta | largest pole | |", "|---|---|---|"]
        md += [f"| {n} | {r:.6f} | {'stable' if r < 1 else 'UNSTABLE'} |" for n, r in rows]
        for name, r in runs.items():
            m = r.metrics
            md += ["", f"## {name}", "", "| strut | " + " | ".join(f"segment {k + 1}: min tone suppression, response"
                                                                  for k in range(len(m['struts'][0]['segments']))) + " |",
                   "|---|" + "---|" * len(m["struts"][0]["segments"])]
            for i, s in enumerate(m["struts"]):
                md.append(f"| {i + 1} | " + " | ".join(f"{g['min_tone_suppression_db']:.1f} dB, {g['response_time_s']:.3f} s"
                                                     for g in s["segments"]) + " |")
            md += ["", "| payload DOF | min tone suppression |", "|---|---|"]
            md += [f"| {d['dof']} | {d['min_tone_suppression_db']:.1f} dB |" for d in m["dofs"]]
        md += [""] + [f"![{c}]({f})\n\n{c}\n" for f, c in figs]
        text = "\n".join(md) + "\n"
        (tmp / "report.md").write_text(text)
        body = "".join(f'<figure><img src="{html.escape(f)}" alt="{html.escape(c)}"><figcaption>{html.escape(c)}'
                       f"</figcaption></figure>" for f, c in figs)
        table = "<pre>" + html.escape("\n".join(md[:-len(figs) - 1] if figs else md)) + "</pre>"
        (tmp / "report.html").write_text(
            f"<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>ykgen report: {html.escape(pd.name)}</title>"
            f"</head><body>{table}{body}</body></html>\n")
        doc = {"design": pd.name, "coupled_check": [{"theta": n, "radius": r} for n, r in rows], "stable": ok,
               "scenarios": {k: v.metrics for k, v in runs.items()}, "figures": [f for f, _ in figs]}
        (tmp / "report.json").write_text(json.dumps(doc, indent=1) + "\n")
    return doc
