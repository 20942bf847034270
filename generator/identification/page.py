"""The validation page of ``ykgen identify --report DIR``: per path, the singular values and
the order, the held-out fit, the residual tests and the frequency response against the
non-parametric estimate, as plots with the numbers beside them."""
import html
import json

import numpy as np

from . import identify as I
from ..analysis.report import _save


def _fig_order(r, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    m = r.model
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.4))
    sv = m.singular_values / m.singular_values[0]
    a1.semilogy(np.arange(1, sv.size + 1), sv, "o-", ms=3)
    a1.axvline(m.order, color="C3", ls="--", label=f"order {m.order}")
    a1.set(xlabel="index", ylabel="singular value (relative)", title="N4SID singular values")
    a1.legend()
    if m.aic:
        ks = sorted(m.aic)
        a2.plot(ks, [m.aic[k] for k in ks], "o-", ms=3)
        a2.axvline(m.order, color="C3", ls="--")
    a2.set(xlabel="order", ylabel="AIC", title="Akaike's criterion (estimation part)")
    _save(fig, path)


def _fig_fit(r, path):
    import matplotlib.pyplot as plt
    rec = r.record
    y = rec.y[r.split:]
    t = (r.split + np.arange(y.size)) / rec.fs
    n = min(y.size, int(2 * rec.fs))   # the first 2 s of the held-out part
    fig, ax = plt.subplots(figsize=(10, 3.2))
    ax.plot(t[:n], y[:n], lw=0.8, label="measured")
    ax.plot(t[:n], r.ysim[:n], lw=0.8, label=f"model, simulated (fit {r.fit_percent:.1f} %)")
    ax.set(xlabel="time (s)", ylabel=f"output '{rec.output_name}'", title="held-out data")
    ax.legend(loc="upper right")
    _save(fig, path)


def _fig_residuals(r, path):
    import matplotlib.pyplot as plt
    t = r.tests
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.2))
    k = np.arange(1, t["lags"] + 1)
    a1.stem(k, t["autocorrelation"])
    kk = np.arange(-t["lags"], t["lags"] + 1)
    a2.stem(kk, t["cross_correlation"])
    for a, title, xl in ((a1, "residual autocorrelation", "lag"), (a2, "residual-input cross-correlation", "lag")):
        a.axhspan(-t["band"], t["band"], color="C2", alpha=0.2, label=f"{100 * t['confidence']:g} % band")
        a.set(title=title, xlabel=xl)
        a.legend(loc="upper right")
    _save(fig, path)


def _fig_freq(r, path):
    import matplotlib.pyplot as plt
    f = r.frequency
    fr, good = f["f_hz"], f["good"]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(10, 5.2), sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    pos = fr > 0
    a1.semilogx(fr[pos], 20 * np.log10(np.abs(f["H1"][pos]) + 1e-300), lw=0.8, color="0.6", label="H1 estimate")
    a1.semilogx(fr[pos & good], 20 * np.log10(np.abs(f["H1"][pos & good])), ".", ms=3, color="C0",
                label=f"H1 where coherence >= {f['coherence_min']:g}")
    a1.semilogx(fr[pos], 20 * np.log10(np.abs(f["model"][pos]) + 1e-300), color="C3", lw=1.0, label="model")
    a1.set(ylabel="gain (dB)", title="frequency response")
    a1.legend(loc="lower left")
    a2.semilogx(fr[pos], f["coherence"][pos], lw=0.8)
    a2.axhline(f["coherence_min"], color="C2", ls="--")
    a2.set(xlabel="frequency (Hz)", ylabel="coherence", ylim=(0, 1.05))
    _save(fig, path)


def write_page(out, results):
    from pathlib import Path
    from ..outputs import staged_dir
    with staged_dir(Path(out), "identify", "the validation page") as tmp:
        body = ["<h1>Identification</h1>"]
        doc = {"paths": []}
        for r in results:
            p = r.path
            figs = [(f"{p}_order.png", _fig_order), (f"{p}_fit.png", _fig_fit),
                    (f"{p}_residuals.png", _fig_residuals), (f"{p}_frequency.png", _fig_freq)]
            for name, fn in figs:
                fn(r, tmp / name)
            body.append(f"<h2>{html.escape(p)} path</h2><pre>" + html.escape("\n".join(I.summary(r))) + "</pre>")
            body += [f'<img src="{n}" alt="{html.escape(n)}">' for n, _ in figs]
            t = dict(r.tests)
            f = {k: v for k, v in r.frequency.items() if k not in ("f_hz", "H1", "coherence", "model", "good")}
            doc["paths"].append({"path": p, "record": r.record.source, "order": r.model.order,
                                 "fit_percent": r.fit_percent, "fit_estimation_percent": r.fit_estimation_percent,
                                 "tests": t, "frequency": f, "notes": r.record.notes + r.notes,
                                 "reduction": r.reduction, "unrefined": r.unrefined})
        (tmp / "identify.html").write_text("<!doctype html><meta charset=utf-8><title>ykgen identify</title>"
                                           "<body style='font-family:sans-serif;max-width:1000px'>"
                                           + "\n".join(body) + "</body>")
        (tmp / "identify.json").write_text(json.dumps(doc, indent=2) + "\n")
