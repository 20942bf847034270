"""C emission of the q31 precision: the plan's words (codegen/fixed.py) rendered through
source_q31.c.j2 beside ykrt_q31.h, with the same header, CMake fragment and README as float."""
import hashlib
import json

import numpy as np

from .. import __version__
from . import fixed
from .reference import SV_PROBATION_DWELLS


def _body(values):
    v = np.atleast_1d(np.asarray(values, np.int64)).ravel()
    if v.size == 0:
        v = np.zeros(1, np.int64)   # C has no empty arrays; the element is never read
    return {"size": int(v.size), "body": ", ".join(str(int(x)) for x in v)}


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return float(x)
    return x


def serialize(design, P, base_doc):
    """The float64 design document with the q31 plan (formats, shifts, words) in it; its hash."""
    keep = {k: v for k, v in P.items() if k not in ("simulated", "scenarios", "origin", "bound")}
    doc = dict(base_doc, precision="q31", q31=_jsonable(keep),
               q31_bounds=_jsonable({"bound": P["bound"], "from": P["origin"]}))
    canon = json.dumps(doc, sort_keys=True, separators=(",", ":"))
    return doc, hashlib.sha256(canon.encode()).hexdigest()


def _linear(prefix, w, state, n_macro, inputs, arrays, name, share_a=None):
    """The call of one linear part; inputs [(array name, scalar expression)]; share_a: the
    prefix whose pole words this part uses."""
    for (vname, _), b in zip(inputs, w["b"]):
        arrays.append(dict(name=vname, **_body(b)))
    a = share_a or prefix
    if not share_a:
        if w["kind"] == "dense":
            arrays.append(dict(name=f"{prefix}_A", **_body(w["A"])))
        else:
            for k, key in (("re", "pair_re"), ("im", "pair_im"), ("real", "real"), ("dense", "dense")):
                arrays.append(dict(name=f"{prefix}_{k}", **_body(w[key])))
    (v1, s1) = inputs[0]
    (v2, s2) = inputs[1] if len(inputs) > 1 else (None, "0")
    b2 = f"{name}_{v2}" if v2 else "0"
    tail = f"s->{state}, {name}_{v1}, {s1}, {b2}, {s2}, tmp, &s->n_qsat);"
    if w["kind"] == "dense":
        n = int(np.asarray(w["A"]).shape[0])
        return {"call": f"ykq_dense_step({n_macro}, {name}_{a}_A, {tail}", "tmp": n}
    call = (f"ykq_modal_step({w['n_pairs']}, {w['n_real']}, {w['n_dense']}, {name}_{a}_re, {name}_{a}_im, "
            f"{name}_{a}_real, {name}_{a}_dense, {tail}")
    return {"call": call, "tmp": max(1, int(w["n_dense"]))}


def context(design, P, NAME, name):
    """The template context of the q31 source (arrays, constants, calls)."""
    F, S = P["F"], P["SH"]
    arrays = []
    for k in ("obs_C", "obs_F", "t12_C", "fz_C", "theta0"):
        arrays.append(dict(name=k, **_body(P[k])))
    linear = [
        _linear("fz", P["fz"], "xf", f"{NAME}_NF", [("fz_B", "eps")], arrays, name),
        _linear("t12", P["t12v"], "xv", f"{NAME}_NT", [("t12_Bv", "s->r")], arrays, name),
        _linear("t12", P["t12c"], "xc", f"{NAME}_NT", [("t12_Bc", "s->yq")], arrays, name, share_a="t12"),
        _linear("obs", P["obs"], "xh", f"{NAME}_N", [("obs_B", "s->u"), ("obs_L", "eps")], arrays, name),
    ]
    if P["reg_period"]:
        arrays.append(dict(name="reg_rows", **_body(P["reg_rows"])))
        arrays.append(dict(name="reg_targets", **_body(P["reg_targets"])))
    consts = [{"name": "sh_" + k.lower(), "value": str(v)} for k, v in S.items()]
    ints = {"umax_u": P["UMAX_u"], "umax_yq": P["UMAX_yq"], "ymax": P["YMAX"], "tmax": P["TMAX"],
            "p0": P["P0"], "dmax": P["DMAX"], "il": P["IL"], "u_lim": P["U_LIM"]}
    for k, v in P["bank_consts"].items():
        if isinstance(v, list):     # a Kautz pole pair per section: arrays kautz_b, kautz_c, ...
            arrays.append(dict(name=f"kautz_{k[1:]}", **_body(np.asarray(v, np.int64))))
        else:
            ints[k] = v
    if P["vf"]:
        ints.update(il_min=P["IL_MIN"], vf_a=P["VF_A"], vf_g=P["VF_G"], vf_smax=P["VF_SMAX"])
    if P["sv"]:
        ints.update(kappa=P["KAPPA"], growth=P["GROWTH"], f_kappa=P["F_kappa"], floor=P["FLOOR"],
                    theta_watch=P["THETA_WATCH"], avg=P["SV_AVG"])
    consts += [{"name": k, "value": str(int(v))} for k, v in ints.items()]
    consts.append({"name": "holdoff", "value": f"{P['holdoff']}u"})
    if P["sv"]:
        consts += [{"name": "sv_" + k, "value": f"{P['sv_' + k]}u"} for k in
                   ("window", "growth_windows", "ratio_windows", "dwell_windows", "dwell_max_windows", "avg_windows")]
        consts.append({"name": "sv_probation_dwells", "value": f"{SV_PROBATION_DWELLS}u"})
    q = {"F_y": F["y"], "F_u": F["u"], "F_theta": F["theta"]}
    ud = [("U", F["U"]), ("PHI", F["phi"]), ("F", F["f"]), ("D", F["D"]), ("G", F["g"]), ("BETA", F["beta"])]
    return dict(arrays=arrays, consts=consts, linear=linear, q=q, q31=True, fa=P["FA"], fk=P["FK"], ud_formats=ud,
                tmp_size=max([1] + [part["tmp"] for part in linear]),
                vf_s0=str(int(P["VF_S0"])) if P["vf"] else "0", division=P["division"],
                newton_c1=fixed.NEWTON_C1, newton_c2=fixed.NEWTON_C2, version=__version__)
