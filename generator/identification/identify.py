"""One path identified from one record: estimation on the first part, validation on the
held-out rest, optional reduction; the result carries everything the user is shown."""
from dataclasses import dataclass, field

import numpy as np

from ..errors import YkgenError
from . import estimate, validate

#: the fraction of the record held out for validation (its second part)
HOLDOUT = 0.5
#: a held-out fit at least this good is a good model; below it the summary warns
GOOD_FIT_PERCENT = 90.0
#: below this the model is refused: it explains almost nothing the record holds
USELESS_FIT_PERCENT = 20.0


@dataclass
class Result:
    path: str                 # "secondary" or "primary"
    record: object            # records.Record
    model: object             # estimate.Model (after any reduction)
    fit_percent: float        # held-out simulated-output fit
    fit_estimation_percent: float
    tests: dict               # validate.residual_tests of the held-out simulation errors
    frequency: dict           # validate.frequency_check on the whole record
    split: int                # first held-out sample
    reduction: dict = None    # {"from": n, "bound": b, "hsv": [...]}
    ysim: np.ndarray = None   # the held-out simulated output
    notes: list = field(default_factory=list)
    unrefined: dict = None    # N4SID's poles alone, before the refinement: held-out fit and tests


def identify(rec, path="secondary", order=None, max_order=40, reduce_to=None, feedthrough=False,
             holdout=HOLDOUT, block_rows=None, refine=True):
    if not 0.0 < holdout < 1.0:
        raise YkgenError(f"--holdout must be between 0 and 1, got {holdout:g}")
    if order is not None and order < 1:
        raise YkgenError(f"--order must be at least 1, got {order}")
    if max_order < 1:
        raise YkgenError(f"--max-order must be at least 1, got {max_order}")
    split = int(round(rec.n * (1.0 - holdout)))
    if split < 2 or rec.n - split < 2:
        raise YkgenError(f"'{rec.source}': {rec.n} samples cannot be split into estimation and validation parts")
    u_e, y_e = rec.u[:split], rec.y[:split]
    u_v, y_v = rec.u[split:], rec.y[split:]
    raw = rec.u_raw if rec.u_raw is not None else rec.u
    for part, what in ((raw[:split], "estimation"), (raw[split:], "validation")):
        if np.ptp(part) == 0:
            raise YkgenError(f"'{rec.source}': the input is constant over the {what} part: nothing is excited there")
    if rec.n - split < 4 * validate.LAGS:
        raise YkgenError(f"'{rec.source}': the held-out part has {rec.n - split} samples; the residual tests need "
                         f"at least {4 * validate.LAGS}: a larger --holdout or a longer record")
    m = estimate.n4sid(u_e, y_e, rec.fs, order, max_order, block_rows, feedthrough)
    unrefined = None
    if refine:
        fit0, ysim0 = validate.fit_percent(m, u_v, y_v)
        t0 = validate.residual_tests(y_v - ysim0, u_v)
        m, _, _ = estimate.refine(m, u_e, y_e, feedthrough)
        if m.refined:
            unrefined = {"fit_percent": fit0, "white": t0["white"], "whiteness_p": t0["whiteness_p"],
                         "independent": t0["independent"], "independence_p": t0["independence_p"]}
    reduction = None
    if reduce_to is not None:
        full = m.order
        m, bound, hsv = estimate.reduce(m, reduce_to)   # not refit: the bound is the truncation's
        reduction = {"from": full, "bound": bound, "hsv": hsv.tolist()}
    fit_v, ysim = validate.fit_percent(m, u_v, y_v)
    if fit_v < USELESS_FIT_PERCENT:
        raise YkgenError(f"'{rec.source}': the identified model explains almost none of the held-out data "
                         f"(fit {fit_v:.1f} %): the record does not excite the path, or --order / --max-order "
                         "does not suit it; nothing written")
    fit_e, _ = validate.fit_percent(m, u_e, y_e)
    tests = validate.residual_tests(y_v - ysim, u_v)
    freq = validate.frequency_check(m, rec.u, rec.y, rec.fs)
    return Result(path, rec, m, fit_v, fit_e, tests, freq, split, reduction, ysim, list(m.notes), unrefined)


def summary(r):
    """The lines the user is shown: what was removed, the order and why, the validation."""
    m, t, f = r.model, r.tests, r.frequency
    rec = r.record
    lines = [f"{r.path} path from {rec.source}: input '{rec.input_name}', output '{rec.output_name}', "
             f"{rec.n} samples at {rec.fs:g} Hz"]
    lines += [f"  {n}" for n in rec.notes]
    sv = m.singular_values[:min(len(m.singular_values), max(m.order + 4, 12))]
    lines.append("  N4SID (nfoursid), " + f"{m.block_rows} block rows; singular values (relative): "
                 + " ".join(f"{v / sv[0]:.2g}" for v in sv))
    if m.chosen_by == "aic":
        best = sorted(m.aic.items(), key=lambda kv: kv[1])[:3]
        lines.append(f"  order {m.order}, chosen by Akaike's criterion over {len(m.aic)} orders up to {max(m.aic)} (best: "
                     + ", ".join(f"{n}: {a:.1f}" for n, a in best) + ")")
    else:
        lines.append(f"  order {m.order}, as given")
    if r.reduction:
        lines.append(f"  reduced from order {r.reduction['from']} to {m.order} by balanced truncation: "
                     f"gain error at most {r.reduction['bound']:.3g}")
    lines += [f"  {n}" for n in r.notes if "reduced from" not in n]
    lines.append(f"  fit (normalized RMS, simulated output): {r.fit_percent:.1f} % on the held-out "
                 f"{100 * (rec.n - r.split) / rec.n:.0f} % of the record, {r.fit_estimation_percent:.1f} % on the rest")
    lines.append(f"  residuals (held-out simulation errors, std {np.std(rec.y[r.split:] - r.ysim):.3g}), "
                 f"{100 * t['confidence']:g} % level: "
                 f"white {'yes' if t['white'] else 'no'} (p = {t['whiteness_p']:.2g}, "
                 f"{t['auto_outside_band']} of {t['lags']} lags outside the band), "
                 f"independent of the input {'yes' if t['independent'] else 'no'} (p = {t['independence_p']:.2g}, "
                 f"{t['cross_outside_band']} of {2 * t['lags'] + 1} lags outside)")
    if r.unrefined:
        u0 = r.unrefined
        lines.append(f"  with N4SID's poles alone: fit {u0['fit_percent']:.1f} %, residuals white "
                     f"{'yes' if u0['white'] else 'no'} (p = {u0['whiteness_p']:.2g})")
    if r.fit_percent < GOOD_FIT_PERCENT:
        lines.append(f"  WARNING: the held-out fit is below {GOOD_FIT_PERCENT:g} %: check the excitation, the order "
                     "and the validation page before designing from this model")
    elif not t["white"] and t["independent"]:
        lines.append("  (coloured residuals independent of the input: the noise is not white, the dynamics are "
                     "what the input explains)")
    if f["band_hz"]:
        lines.append(f"  frequency response against the H1 estimate where the coherence is >= {f['coherence_min']:g} "
                     f"({f['points']} points, {f['band_hz'][0]:.1f}-{f['band_hz'][1]:.1f} Hz): gain within "
                     f"{f['max_gain_error_db']:.2f} dB (median {f['median_gain_error_db']:.2f} dB)")
    else:
        lines.append(f"  frequency response: no frequency with coherence >= {f['coherence_min']:g} to compare against")
    return lines
