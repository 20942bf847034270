"""BatchRegulator against R independent Regulators, bit for bit: every key of state() of
every run, after init and after every update, on verify's random sequences (NaN,
infinities, spikes beyond the limit; adaptation frozen, resumed and reset at different
samples in different runs), for both built-in designs, every basis kind, both realizations
and both precisions, and with limits low enough that the command clips and theta hits its
bound."""
import functools

import numpy as np
import pytest

from ykgen.codegen import batch as B
from ykgen.design import assembly as D
from ykgen.codegen.reference import STATUS_INVALID_INPUT, STATUS_SATURATED, Regulator, seq_dot
from ykgen.design.rls import bierman_update
from ykgen.codegen.verify import random_sequence

FREEZE, RESUME, CLEAR = 1, 2, 3     # 1 and 2 as in verify's random_sequence; 3: clear_status
FLOAT_KEYS = ("u", "theta", "D", "U", "xh", "xv", "xc", "xf", "bank_r", "bank_v", "psi", "p_r", "r", "yq", "vf_s",
              "sv_sums", "theta_snap")


@functools.lru_cache(maxsize=None)
def _design(spec, items):
    return D.load_design(spec, {k: list(v) if isinstance(v, tuple) else v for k, v in items})


def coeffs(spec, realization="modal", **ov):
    """The design's coefficient set (the loaded designs are shared by the tests)."""
    # the batch reference runs designs without a supervisor
    return dict(D.coefficients(_design(spec, tuple(sorted(ov.items()))), realization), supervisor=None)


def _bits(a):
    return a.view(np.uint32 if a.dtype == np.float32 else np.uint64)


def _first_difference(s_ref, s_bat):
    """The first key where the two state() dicts differ (None if none): dtype, shape, or
    bits, except that a NaN of the reference matches a NaN of any payload."""
    assert s_ref.keys() == s_bat.keys() and set(FLOAT_KEYS) | {"status"} == set(s_ref)
    for k in s_ref:
        if s_ref[k].dtype != s_bat[k].dtype or s_ref[k].shape != s_bat[k].shape:
            return k
    if not np.array_equal(s_ref["status"], s_bat["status"]):
        return "status"
    a = np.concatenate([s_ref[k] for k in FLOAT_KEYS])
    b = np.concatenate([s_bat[k] for k in FLOAT_KEYS])
    if np.array_equal(_bits(a), _bits(b)):
        return None
    for k in FLOAT_KEYS:
        x, y = s_ref[k], s_bat[k]
        if not np.all((_bits(x) == _bits(y)) | (np.isnan(x) & np.isnan(y))):
            return k
    return None


def inputs(c, runs, n, seed):
    """Measurements (n, runs) and actions (n, runs): verify's random sequences, each run's
    actions moved to other samples, the last run never frozen, a clear_status in run 0, and
    one sample invalid in every run at once."""
    rng = np.random.default_rng(seed)
    Y = np.empty((n, runs))
    A = np.zeros((n, runs), np.uint8)
    for i in range(runs):
        ys, acts = random_sequence(rng, n, c)
        Y[:, i] = ys
        A[:, i] = np.roll(acts, -(i * n) // (2 * runs))
    if runs > 1:
        A[:, -1] = 0
    A[n // 5, 0] = CLEAR
    Y[n // 3, :] = np.nan
    return Y, A


def lockstep(c, precision, Y, A, perturb=None):
    """R Regulators and one BatchRegulator on the same measurements and actions; the batch's
    state(i) and output()[i] compared with Regulator i's after init and after every update.
    ``perturb`` = (sample, run): that run's measurement one ulp higher, in the batch only.
    Returns ({run: (first differing sample, key)}, the Regulators, what the runs went
    through: samples with runs adapting and runs frozen, with valid and invalid
    measurements at once, and the runs whose theta left theta0)."""
    n, R = Y.shape
    t = B.DTYPES[precision]
    refs = [Regulator(c, precision) for _ in range(R)]
    bat = B.BatchRegulator(c, precision, R)
    first = {}
    seen = {"mixed_adapt": False, "mixed_valid": False, "adapted": set()}

    def compare(k):
        u = bat.output()
        assert u.shape == (R,) and u.dtype == t
        for i, ref in enumerate(refs):
            if i not in first:
                key = _first_difference(ref.state(), bat.state(i))
                if key is None and _bits(np.array([ref.output()], t)) != _bits(u[i:i + 1]):
                    key = "output"
                if key is not None:
                    first[i] = (k, key)
            if np.any(ref.theta != ref.theta0):
                seen["adapted"].add(i)

    compare(-1)
    y_max = t(c["y_max"])
    with np.errstate(all="ignore"):     # the references meet NaN and infinities as values
        for k in range(n):
            a = A[k]
            for i in np.flatnonzero(a == FREEZE):
                refs[i].adapt = False
                bat.adapt[i] = False
            resume = a == RESUME
            for i in np.flatnonzero(resume):
                refs[i].adapt = True
                refs[i].reset_adaptation()
            if resume.any():
                bat.adapt[resume] = True
                bat.reset_adaptation(resume)
            clear = a == CLEAR
            for i in np.flatnonzero(clear):
                refs[i].clear_status(STATUS_SATURATED | STATUS_INVALID_INPUT)
            if clear.any():
                bat.clear_status(STATUS_SATURATED | STATUS_INVALID_INPUT, clear)
            y = Y[k].astype(t)
            n_valid = np.count_nonzero(np.isfinite(y) & (np.abs(y) <= y_max))
            seen["mixed_valid"] |= 0 < n_valid < R
            seen["mixed_adapt"] |= 0 < sum(r.adapt for r in refs) < R
            for i, ref in enumerate(refs):
                ref.update(y[i])
            if perturb is not None and perturb[0] == k:
                y[perturb[1]] = np.nextafter(y[perturb[1]], t(np.inf))
            bat.update(y)
            compare(k)
    return first, refs, seen


def counters(refs):
    """(n_invalid, n_saturated, n_resets) of each run, as the references counted them."""
    return np.array([[r.n_invalid, r.n_saturated, r.n_resets] for r in refs])


def _basis_overrides(basis):
    if basis == "kautz_tones":      # the Kautz basis with a pole pair at each design tone
        return {"youla.basis": "kautz", "youla.kautz_frequency_hz": "tones"}
    ov = {"youla.basis": basis}
    if basis == "spaced_delay":
        ov.update({"youla.n_q": 6, "youla.spacing": 3})
    return ov


# Every basis kind, each in both realizations and both precisions; both designs (GIPSA's
# modal observer has a dense block besides its pairs).
CASES = [("strut", "kautz", "modal", "float32"), ("strut", "kautz", "dense", "float64"),
         ("strut", "laguerre", "modal", "float64"), ("strut", "laguerre", "dense", "float32"),
         ("strut", "delay", "modal", "float32"), ("strut", "delay", "dense", "float64"),
         ("strut", "spaced_delay", "modal", "float64"), ("strut", "spaced_delay", "dense", "float32"),
         ("gipsa", "kautz", "modal", "float64"), ("gipsa", "kautz", "dense", "float32"),
         ("gipsa", "spaced_delay", "modal", "float32"), ("gipsa", "spaced_delay", "dense", "float64"),
         ("strut", "kautz_tones", "modal", "float32")]


@pytest.mark.parametrize("spec,basis,realization,precision", CASES)
def test_batch_is_bit_identical_to_single_regulators(spec, basis, realization, precision):
    c = coeffs(spec, realization, **_basis_overrides(basis))
    assert c["observer"]["kind"] == realization and c["basis"]["kind"] == basis.split("_tones")[0]
    assert (np.ndim(c["basis"]["kautz_b"]) > 0) == basis.endswith("_tones")
    Y, A = inputs(c, 4, 160, seed=CASES.index((spec, basis, realization, precision)))
    first, refs, seen = lockstep(c, precision, Y, A)
    assert first == {}, first
    assert seen["mixed_adapt"] and seen["mixed_valid"] and len(seen["adapted"]) == 4
    assert np.all(counters(refs)[:, 0] >= 1)         # every run met invalid samples


# the limits of a design low enough that most runs clip and restart the adaptation, some
# more often than others (the coefficient set is what both regulators read them from)
# the paper's P(0) = 1000 makes the first steps large enough to cross the low theta bound
LOW_LIMITS = {"u_max": 0.05, "theta_max": 0.2, "p0": 1000.0, "d_max": 1000.0}


@pytest.mark.parametrize("spec,basis,realization,precision", [("strut", "kautz", "modal", "float32"),
                                                             ("gipsa", "spaced_delay", "dense", "float64"),
                                                             ("gipsa", "kautz", "modal", "float32")])
def test_clipped_commands_and_theta_resets(spec, basis, realization, precision):
    c = dict(coeffs(spec, realization, **_basis_overrides(basis)), **LOW_LIMITS)
    Y, A = inputs(c, 6, 160, seed=11)
    first, refs, seen = lockstep(c, precision, Y, A)
    assert first == {}, first
    n = counters(refs)
    assert np.count_nonzero(n[:, 1]) >= 3 and np.count_nonzero(n[:, 2]) >= 3, n
    assert len(set(n[:, 2])) >= 3, n                 # the runs reset at different times


def test_constant_forgetting_no_prior_no_holdoff():
    """The other side of each design switch: no variable forgetting, no regularization rows,
    no holdoff; the smallest basis the design allows (n_q = 2, one tone); one run, and eight
    with the low limits."""
    c = coeffs("strut", "modal", **{"youla.basis": "laguerre", "youla.n_q": 2, "youla.tones_hz": (35.0,),
                                    "adaptation.forgetting_min": None, "adaptation.regularization": 0.0,
                                    "safety.resume_holdoff_s": 0.0})
    assert c["vf"] is None and c["reg_period"] == 0 and c["holdoff"] == 0
    for cc, runs, precision in ((c, 1, "float64"), (dict(c, **LOW_LIMITS), 8, "float32")):
        Y, A = inputs(cc, runs, 150, seed=runs)
        first, refs, _ = lockstep(cc, precision, Y, A)
        assert first == {}, (runs, first)
    assert np.count_nonzero(counters(refs)[:, 2]) >= 2
    # the same switches on a delay bank, from its coefficient set
    c = dict(coeffs("strut", "dense", **_basis_overrides("delay")), vf=None, reg_period=0, holdoff=0)
    first, _, _ = lockstep(c, "float64", *inputs(c, 4, 150, seed=9))
    assert first == {}, first


def test_the_loop_sums_as_well(monkeypatch):
    """With many runs the sums are Python loops instead of accumulate: the same bits."""
    monkeypatch.setattr(B, "ACCUMULATE_MAX_SUMS", 0)
    c = dict(coeffs("gipsa", "modal", **_basis_overrides("kautz")), **LOW_LIMITS)
    Y, A = inputs(c, 5, 150, seed=3)
    first, refs, _ = lockstep(c, "float32", Y, A)
    assert first == {}, first
    assert np.count_nonzero(counters(refs)[:, 2]) >= 2


def test_many_runs():
    """Enough runs that the U-D update switches between its two schedules from one sample
    to the next, as the number of adapting runs crosses ACCUMULATE_MAX_SUMS / n_q (no
    holdoff, so that most runs adapt on most samples)."""
    c = dict(coeffs("strut", "modal", **_basis_overrides("kautz")), theta_max=0.2, holdoff=0)
    R = 56
    assert R * c["basis"]["n_q"] > B.ACCUMULATE_MAX_SUMS
    first, refs, _ = lockstep(c, "float32", *inputs(c, R, 70, seed=8))
    assert first == {}, first
    assert np.count_nonzero(counters(refs)[:, 2]) >= 5


def test_one_ulp_in_one_run_is_seen_in_that_run_only():
    """The comparison is not vacuous: one run's measurement one ulp higher in the batch is
    found at that sample, in that run, and the other runs still agree to the end."""
    c = coeffs("strut", "modal", **_basis_overrides("kautz"))
    Y, A = inputs(c, 4, 100, seed=2)
    k = 50
    assert np.isfinite(Y[k, 2]) and abs(Y[k, 2]) < c["y_max"]
    first, _, _ = lockstep(c, "float32", Y, A, perturb=(k, 2))
    assert list(first) == [2] and first[2][0] == k, first


# ---- the building blocks on their own -------------------------------------------------------

@pytest.mark.parametrize("t", [np.float32, np.float64])
@pytest.mark.parametrize("max_sums", [10 ** 9, 0])
def test_sums_are_sequential(monkeypatch, t, max_sums):
    """_seq_sum (accumulate, and the loop) against reference.seq_dot, on sums where another
    order gives other bits, and on -0.0s (which an added +0.0 would turn into +0.0)."""
    monkeypatch.setattr(B, "ACCUMULATE_MAX_SUMS", max_sums)
    rng = np.random.default_rng(1)
    a = (rng.standard_normal((7, 3, 40)) * 10.0 ** rng.integers(-8, 8, (7, 3, 40))).astype(t)
    big = 1e8 if t is np.float32 else 1e17           # 1 is below half an ulp of big
    a[0, 0] = [big, 1.0, -big, 1.0] + [1.0] * 36
    a[0, 1] = -0.0
    x = np.ones(40, t)
    got = B._seq_sum(a * x)
    want = np.array([[seq_dot(a[i, j], x) for j in range(3)] for i in range(7)], t)
    assert np.array_equal(_bits(got), _bits(want))
    assert got[0, 0] == 37.0 and np.signbit(got[0, 1])


@pytest.mark.parametrize("t", [np.float32, np.float64])
@pytest.mark.parametrize("max_sums", [10 ** 9, 0])
def test_bierman_matches_the_scalar_update(monkeypatch, t, max_sums):
    """_bierman (accumulate, and loops) against rls.bierman_update run by run: U, D and K
    bit for bit, with -0.0 regressors, D clipped to d_max, a per-run 1/lambda, n = 1, and
    NaN and infinite regressors."""
    monkeypatch.setattr(B, "ACCUMULATE_MAX_SUMS", max_sums)
    rng = np.random.default_rng(4)
    m = 9
    for n in (1, 2, 6, 10):
        U = np.triu(rng.standard_normal((m, n, n)) * 0.3, 1).astype(t) + np.eye(n, dtype=t)
        Dv = (10.0 ** rng.uniform(-3, 3, (m, n))).astype(t)
        phi = (rng.standard_normal((m, n)) * 10.0 ** rng.integers(-4, 3, (m, n))).astype(t)
        phi[0] = -0.0
        phi[1, 0] = np.nan
        phi[2, -1] = np.inf
        inv_lambda = (1.0 + rng.uniform(0, 0.05, m)).astype(t)
        d_max = t(50.0)
        U_in, D_in = U.copy(), Dv.copy()
        with np.errstate(all="ignore"):
            Ub, Db, K = B._bierman(U_in, D_in, phi, inv_lambda, d_max, t)
            assert np.array_equal(_bits(U_in), _bits(U)) and np.array_equal(_bits(D_in), _bits(Dv))  # not in place
            for r in range(m):
                Us = [[t(U[r, i, j]) for j in range(n)] for i in range(n)]
                Ds = [t(v) for v in Dv[r]]
                Ks = bierman_update(Us, Ds, [t(v) for v in phi[r]], inv_lambda[r], d_max)
                for name, want, got in (("K", np.array(Ks, t), K[r]), ("D", np.array(Ds, t), Db[r]),
                                        ("U", np.array(Us, t), Ub[r])):
                    same = (_bits(want) == _bits(got)) | (np.isnan(want) & np.isnan(got))
                    assert np.all(same), (n, r, name)
        assert np.any(Db == d_max)


def test_batch_interface():
    c = coeffs("strut", "modal", **_basis_overrides("kautz"))
    bat = B.BatchRegulator(c, "float64", 3)
    assert bat.output().shape == (3,) and bat.adapt.dtype == bool and bat.adapt.all()
    assert _first_difference(Regulator(c, "float64").state(), bat.state(1)) is None
    with pytest.raises(ValueError):
        B.BatchRegulator(c, "float64", 0)
