"""Validation of an identified model as the field does it (Ljung, *System Identification*,
ch. 16):

- the simulated-output fit on held-out data, 100 (1 - |y - y_sim| / |y - mean y|) in percent
  (the normalized RMS fit of MATLAB's ``compare``), the initial state estimated on that data;
- the residuals, the simulated output's errors on the held-out data (the model is an
  output-error model: B and D are fitted on that error, and its noise model is white noise at
  the output), tested for whiteness and for independence from past and future inputs, each at
  the 99 % level: the autocorrelation at lags 1..M against the band +/-2.58/sqrt(N) and the
  portmanteau statistic N (N + 2) sum r(k)^2 / (N - k)
  against chi-square(M); the input cross-correlation at lags -M..M with the statistic
  N r^T R_u^-1 r against chi-square(2M + 1) (R_u the input's normalized autocorrelation, so
  that a coloured input such as a chirp is accounted for), both signals first whitened by an
  AR(10) model of the residuals, so that coloured residuals are accounted for too;
- the model's frequency response against the non-parametric H1 estimate (cross over auto
  spectrum, Welch) from the same data, where the coherence says the estimate is good.
"""
import numpy as np
import scipy.linalg
import scipy.signal
import scipy.stats


LAGS = 25
CONFIDENCE = 0.99
COHERENCE_MIN = 0.9
PREWHITEN_ORDER = 10
#: the H1 estimate needs this many Welch segments at the least (one segment has coherence 1)
MIN_AVERAGES = 8


def fit_percent(model, u, y):
    """Normalized RMS fit of the simulated output on (u, y), x0 estimated; (fit %, y_sim)."""
    from .estimate import output_regressors
    n = model.order
    R = output_regressors(model.A, model.C, u, False)
    y_b = R[:, :n] @ model.B + model.D * u
    # the initial state alone by least squares: B and D stay the model's
    H = R[:, n:2 * n]
    scale = np.linalg.norm(H, axis=0)
    scale[scale == 0] = 1.0
    x0, *_ = np.linalg.lstsq(H / scale, y - y_b, rcond=None)
    ysim = y_b + H @ (x0 / scale)
    return 100.0 * (1.0 - np.linalg.norm(y - ysim) / np.linalg.norm(y - y.mean())), ysim


def _xcorr(a, b, lags):
    """Normalized cross-correlation r_ab(k) = sum a(t) b(t - k) / (N sigma_a sigma_b), for k in lags."""
    N = a.shape[0]
    a = a - a.mean()
    b = b - b.mean()
    den = N * a.std() * b.std()
    out = []
    for k in lags:
        if k >= 0:
            out.append(float(a[k:] @ b[:N - k]) / den)
        else:
            out.append(float(a[:N + k] @ b[-k:]) / den)
    return np.array(out)


def _prewhitened(e, u, order=PREWHITEN_ORDER):
    """e and u through the inverse of an AR(order) model of e (Yule-Walker)."""
    r = _xcorr(e, e, np.arange(0, order + 1))
    try:
        a = scipy.linalg.solve_toeplitz(r[:-1], r[1:])
    except np.linalg.LinAlgError:
        return e, u
    w = np.concatenate([[1.0], -a])
    return scipy.signal.lfilter(w, [1.0], e)[order:], scipy.signal.lfilter(w, [1.0], u)[order:]


def residual_tests(e, u, lags=LAGS, confidence=CONFIDENCE):
    """Whiteness of e and its independence of u, at ``confidence``; dict of the correlations,
    the band, the statistics and their p-values, and a verdict for each."""
    N = e.shape[0]
    band = scipy.stats.norm.ppf(0.5 + confidence / 2) / np.sqrt(N)
    k = np.arange(1, lags + 1)
    r_ee = _xcorr(e, e, k)
    q = N * (N + 2) * float(np.sum(r_ee ** 2 / (N - k)))
    p_white = float(scipy.stats.chi2.sf(q, lags))
    # The cross-correlation's chi-square law holds for white residuals; coloured ones (an
    # output-error model's usually are) are first whitened, with the input through the same
    # filter: an autoregression of the residuals by Yule-Walker (Ljung, sec. 16.6).
    ew, uw = _prewhitened(e, u)
    kk = np.arange(-lags, lags + 1)
    r_eu = _xcorr(ew, uw, kk)
    r_uu = _xcorr(uw, uw, np.arange(0, 2 * lags + 1))
    Ru = scipy.linalg.toeplitz(r_uu)
    try:
        s = N * float(r_eu @ np.linalg.solve(Ru, r_eu))
    except np.linalg.LinAlgError:
        s = N * float(r_eu @ np.linalg.lstsq(Ru, r_eu, rcond=None)[0])
    p_indep = float(scipy.stats.chi2.sf(s, 2 * lags + 1))
    alpha = 1.0 - confidence
    return {"lags": int(lags), "confidence": confidence, "band": float(band),
            "autocorrelation": r_ee.tolist(), "cross_correlation": r_eu.tolist(),
            "auto_outside_band": int(np.sum(np.abs(r_ee) > band)),
            "cross_outside_band": int(np.sum(np.abs(r_eu) > band)),
            "whiteness_statistic": q, "whiteness_p": p_white, "white": p_white > alpha,
            "independence_statistic": s, "independence_p": p_indep, "independent": p_indep > alpha}


def frequency_check(model, u, y, fs, coherence_min=COHERENCE_MIN):
    """The model against the H1 estimate where the coherence is at least ``coherence_min``:
    frequencies, H1, coherence, the model's response, and the largest and median gain error
    in dB over those frequencies."""
    nper = 2 ** int(np.log2(max(u.shape[0] // MIN_AVERAGES, 1)))
    if nper < 32:
        return {"f_hz": np.zeros(0), "H1": np.zeros(0), "coherence": np.zeros(0), "model": np.zeros(0),
                "good": np.zeros(0, bool), "points": 0, "coherence_min": coherence_min, "band_hz": None,
                "max_gain_error_db": None, "median_gain_error_db": None}
    f, Puu = scipy.signal.welch(u, fs, nperseg=nper)
    _, Puy = scipy.signal.csd(u, y, fs, nperseg=nper)
    _, coh = scipy.signal.coherence(u, y, fs, nperseg=nper)
    with np.errstate(divide="ignore", invalid="ignore"):
        H1 = Puy / Puu
    G = model.freqresp(f)
    good = (coh >= coherence_min) & (f > 0) & np.isfinite(H1) & (np.abs(H1) > 0)
    with np.errstate(divide="ignore"):
        err_db = 20 * np.log10(np.abs(G[good]) / np.abs(H1[good]))
    out = {"f_hz": f, "H1": H1, "coherence": coh, "model": G, "good": good,
           "points": int(good.sum()), "coherence_min": coherence_min}
    if good.any():
        out.update(band_hz=[float(f[good].min()), float(f[good].max())],
                   max_gain_error_db=float(np.max(np.abs(err_db))),
                   median_gain_error_db=float(np.median(np.abs(err_db))))
    else:
        out.update(band_hz=None, max_gain_error_db=None, median_gain_error_db=None)
    return out
