"""The built-in cubic-hexapod Stewart platform: a rigid payload on six of the built-in struts,
linearized about the nominal pose (docs/hexapod.md).

Coordinates. The platform frame has its origin at the cube's centre and z along the cube
diagonal that runs from the base to the payload. The six struts lie on the six edges of the
cube that touch neither end of that diagonal (a zig-zag around it): each strut's base joint on
an edge's lower half, its payload joint on the upper half, adjacent struts orthogonal.

Mechanics. Each strut is the built-in strut's axial chain (plant._strut_continuous): base end
-[piezo]- actuator head -[spring]- flange -[rod, force sensor]- payload end. The ends move
with the rigid base and the rigid payload: strut i's end elongates by J[i] q, q a body's
small displacement [translation, rotation] about its reference point, J[i] = [s_i, r_i x s_i]
(s_i the strut's unit vector, r_i the joint's position from the reference point). The joints
are flexure joints that carry axial force only. The base plate hangs on its rope suspension
(a 6-DOF pendulum at the strut's base_suspension_hz, 5 % damped), the payload is free
(microgravity), the vibration generator applies a wrench to the base.

Why the struts couple. Seen from the struts, a body of mass matrix M has the mass matrix
J^-T M J^-1. In the cubic configuration J^T J = diag(2, 2, 2, a^2/2, a^2/2, 2 a^2) (cube edge
a, reference point at the cube's centre), so a body with mass m and inertia
m a^2 diag(1/4, 1/4, 1) about the centre would look like six independent masses m/2: the six
struts six copies of the single strut, the paper's decoupling. No rigid body has that inertia
(Izz may not exceed Ixx + Iyy), so every real payload couples the struts, more so with its
centre of mass away from the cube's centre; coupling_scale scales that coupling.
"""
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.signal

from ..errors import YkgenError
from ..design.plant import STRUT_PARAMETERS, StateSpace


#: The struts' parameters that manufacturing spreads (strut_spread): the stiffnesses, the
#: moving masses inside the strut, the dampings and the actuator's gain. The payload, the base
#: and the electronics' corners are the platform's, not a strut's.
SPREAD_PARAMETERS = ("spring_stiffness_N_per_m", "spring_damping_ratio", "flange_mass_kg", "rod_stiffness_N_per_m",
                     "rod_damping_ratio", "actuator_mass_kg", "piezo_stiffness_N_per_m", "piezo_damping_ratio",
                     "piezo_gain_m_per_V")

#: The rope suspension's damping ratio (as the single strut's base plate).
SUSPENSION_DAMPING = 0.05


def _frame():
    """Rows: the platform frame's axes in cube coordinates (z along the diagonal)."""
    ez = np.ones(3) / np.sqrt(3.0)
    ex = np.array([1.0, -1.0, 0.0]) / np.sqrt(2.0)
    return np.stack([ex, np.cross(ez, ex), ez])


def cubic_joints(edge):
    """Base and payload joints (6 x 3 each, metres, platform frame) of the cubic configuration
    with cube edge ``edge``: each strut spans the middle half of its cube edge."""
    lo = [(1, 0, 0), (0, 1, 0), (0, 1, 0), (0, 0, 1), (0, 0, 1), (1, 0, 0)]
    hi = [(1, 1, 0), (1, 1, 0), (0, 1, 1), (0, 1, 1), (1, 0, 1), (1, 0, 1)]
    R = _frame()
    base, top = [], []
    for a, b in zip(lo, hi):
        va = edge * (np.array(a, float) - 0.5)
        vb = edge * (np.array(b, float) - 0.5)
        base.append(R @ (va + 0.25 * (vb - va)))
        top.append(R @ (va + 0.75 * (vb - va)))
    return np.array(base), np.array(top)


def jacobian(base_joints, payload_joints, ref):
    """Strut elongations per unit [translation, rotation] of a body about ``ref``, evaluated
    at the joints in ``payload_joints`` (6 x 6, one row per strut)."""
    s = payload_joints - base_joints
    s = s / np.linalg.norm(s, axis=1, keepdims=True)
    return np.hstack([s, np.cross(payload_joints - ref, s)])


def disk_inertia(J, mass):
    """The default inertia (about the centre of mass, platform frame): the flat plate that
    comes closest to decoupling the struts. A body looks like six independent masses to the
    struts when its mass matrix is proportional to J^T J; in the cubic configuration that asks
    for m a^2 diag(1/4, 1/4, 1), which no rigid body has (Izz may not exceed Ixx + Iyy). The
    thin disk m a^2 diag(1/4, 1/4, 1/2) matches the tilts and comes as close as a body can in
    torsion; its remaining coupling is the platform's own."""
    G = J.T @ J
    R = mass * G[3:, 3:] / (np.trace(G[:3, :3]) / 3.0)
    w, V = np.linalg.eigh(R)
    w = np.minimum(w, [w[1] + w[0], w[0] + w[2], w[0] + w[1]])
    return (V * w) @ V.T


def body_mass_matrix(mass, inertia, com, ref):
    """The 6 x 6 mass matrix of a rigid body about the point ``ref`` (its centre of mass at
    ``com``, ``inertia`` about the centre of mass): the parallel-axis theorem in matrix form."""
    c = np.asarray(com, float) - np.asarray(ref, float)
    X = np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])
    M = np.zeros((6, 6))
    M[:3, :3] = mass * np.eye(3)
    M[:3, 3:] = -mass * X
    M[3:, :3] = mass * X
    M[3:, 3:] = inertia - mass * X @ X
    return M


@dataclass
class Hexapod:
    """The linearized platform at its sample rate. Inputs: the six piezo commands u (V) and
    the base wrench w (N, N m; in config.DOF_NAMES order); outputs: the six force sensors y (V) and the
    payload's acceleration a (m/s^2, rad/s^2, about its reference point)."""
    A: np.ndarray          # (n, n)
    Bu: np.ndarray         # (n, 6)
    Bw: np.ndarray         # (n, 6)
    Cy: np.ndarray         # (6, n)
    Ca: np.ndarray         # (6, n)
    dt: float
    J: np.ndarray          # payload Jacobian (6 x 6)
    struts: list           # each strut's parameters {name: (value, reason)} as plant.strut takes them
    strut_mass: np.ndarray     # the payload's mass matrix seen from the struts (6 x 6)
    strut_base_mass: np.ndarray    # the base's, likewise
    notes: dict = field(default_factory=dict)

    @property
    def fs(self):
        return 1.0 / self.dt

    @property
    def n(self):
        return self.A.shape[0]

    def coupling(self):
        """How far the struts are from independent: the largest off-diagonal element of the
        payload's and the base's strut-space mass matrices, scaled by their diagonals (0:
        decoupled)."""
        return max(coupling_index(self.strut_mass), coupling_index(self.strut_base_mass))


def coupling_index(Ms):
    d = np.sqrt(np.diag(Ms))
    N = Ms / np.outer(d, d)
    return float(np.max(np.abs(N - np.diag(np.diag(N)))))


def _spread(rng, spread):
    """Each strut's parameters, the spread ones scaled by independent factors in
    [1 - spread, 1 + spread] (uniform)."""
    out = []
    for _ in range(6):
        p = dict(STRUT_PARAMETERS)
        f = 1.0 + spread * rng.uniform(-1.0, 1.0, len(SPREAD_PARAMETERS))
        for k, x in zip(SPREAD_PARAMETERS, f):
            p[k] = (p[k][0] * x, p[k][1])
        out.append(p)
    return out


def _check_geometry(base, top):
    for name, a in (("base_joints_m", base), ("payload_joints_m", top)):
        if a.shape != (6, 3) or not np.all(np.isfinite(a)):
            raise YkgenError(f"{name} must be six finite [x, y, z] points, got shape {a.shape}", key=f"hexapod.{name}")
    L = np.linalg.norm(top - base, axis=1)
    scale = max(float(np.max(np.abs(np.concatenate([base, top])))), 1e-300)
    if np.min(L) <= 1e-9 * scale:
        i = int(np.argmin(L))
        raise YkgenError(f"strut {i + 1} has zero length (its base and payload joints coincide): not a hexapod",
                         key="hexapod.payload_joints_m")
    J = jacobian(base, top, np.zeros(3))
    sv = np.linalg.svd(J * np.r_[1, 1, 1, [1 / scale] * 3], compute_uv=False)
    if sv[-1] < 1e-6 * sv[0]:
        raise YkgenError(f"the struts' Jacobian is singular (condition number {sv[0] / max(sv[-1], 1e-300):.2g}): "
                         "the six struts do not hold the payload in all six degrees of freedom", key="hexapod")


def _check_body(inertia, what):
    I = np.asarray(inertia, float)
    key = f"hexapod.{what}_inertia_kg_m2"
    if not np.all(np.isfinite(I)):
        raise YkgenError(f"the {what}'s inertia must be finite", key=key)
    if np.max(np.abs(I - I.T)) > 1e-9 * np.max(np.abs(I)):
        raise YkgenError(f"the {what}'s inertia matrix must be symmetric", key=key)
    lam = np.linalg.eigvalsh(0.5 * (I + I.T))
    if lam[2] > 1e6:
        raise YkgenError(f"the {what}'s inertia must be at most 1e6 kg m^2, got {lam[2]:.3g}", key=key)
    if lam[0] <= 1e-12 * max(lam[2], 1e-300) or lam[0] < 1e-12:
        raise YkgenError(f"the {what}'s inertia matrix must be positive definite (its eigenvalues are "
                         f"{', '.join(f'{x:.3g}' for x in lam)} kg m^2)", key=key)
    if lam[2] > lam[0] + lam[1] + 1e-9 * lam[2]:
        raise YkgenError(f"the {what}'s inertia is not that of a rigid body (principal moments "
                         f"{', '.join(f'{x:.3g}' for x in lam)} violate the triangle inequality)", key=key)


def _inertia(v, J, mass):
    if v is None or (isinstance(v, str) and v == "auto"):
        return disk_inertia(J, mass)
    a = np.asarray(v, float)
    return np.diag(a) if a.shape == (3,) else a


def _base_jacobian(base, top):
    """The base ends' elongations per unit base displacement about the cube's centre."""
    J = jacobian(base, top, np.zeros(3))
    return np.hstack([J[:, :3], np.cross(base, J[:, :3])])


def _scaled(M, J, kappa, what):
    """The body's mass matrix with the off-diagonal part of its strut-space mass matrix
    J^-T M J^-1 scaled by kappa: 1 is the body itself, 0 the paper's decoupled idealization
    (each strut carries its own share, nothing else), above 1 a platform coupled more strongly
    than this one, to find how much coupling the design holds."""
    if kappa == 1.0:
        return M
    Ji = np.linalg.inv(J)
    Ms = Ji.T @ M @ Ji
    Mk = np.diag(np.diag(Ms)) + kappa * (Ms - np.diag(np.diag(Ms)))
    if np.linalg.eigvalsh(Mk)[0] <= 0:
        raise YkgenError(f"coupling_scale {kappa:g} makes the {what}'s mass matrix indefinite: the coupling cannot "
                         "grow that far", key="hexapod.coupling_scale")
    return J.T @ Mk @ J


def build(cfg, dt=None):
    """The platform of a design file's [hexapod] table (config.HEXAPOD, defaults filled in)."""
    h = cfg
    if h.get("base_joints_m") is not None or h.get("payload_joints_m") is not None:
        if h.get("base_joints_m") is None or h.get("payload_joints_m") is None:
            raise YkgenError("give both base_joints_m and payload_joints_m, or neither (the cubic configuration)",
                             key="hexapod")
        base, top = np.asarray(h["base_joints_m"], float), np.asarray(h["payload_joints_m"], float)
    else:
        base, top = cubic_joints(h["cube_edge_m"])
    _check_geometry(base, top)
    com = np.asarray(h["payload_com_m"], float)
    Jc = jacobian(base, top, np.zeros(3))     # about the cube's centre
    for what in ("payload", "base"):
        m = h[f"{what}_mass_kg"]
        if not (np.isfinite(m) and m > 0):
            raise YkgenError(f"the {what}'s mass must be positive, got {m:g}", key=f"hexapod.{what}_mass_kg")
    Ip = _inertia(h["payload_inertia_kg_m2"], Jc, h["payload_mass_kg"])
    Ib = _inertia(h["base_inertia_kg_m2"], Jc, h["base_mass_kg"])
    _check_body(Ip, "payload")
    _check_body(Ib, "base")
    Mp = _scaled(body_mass_matrix(h["payload_mass_kg"], Ip, com, com), jacobian(base, top, com),
                 h["coupling_scale"], "payload")
    Mb = _scaled(body_mass_matrix(h["base_mass_kg"], Ib, np.zeros(3), np.zeros(3)), _base_jacobian(base, top),
                 h["coupling_scale"], "base")
    struts = _spread(np.random.default_rng(int(h["spread_seed"])), float(h["strut_spread"]))
    return assemble(base, top, com, Mp, Mb, struts, dt)


def assemble(base, top, com, Mp, Mb, struts, dt=None):
    """The coupled platform (continuous mechanics, each strut's electronics, then a zero-order
    hold). Generalized coordinates [q_b (6), x_a (6), x_f (6), q_p (6)]: base and payload
    displacements about the cube's centre and the payload's centre of mass, the actuator
    heads' and the flanges' axial displacements."""
    Jb = _base_jacobian(base, top)
    Jp = jacobian(base, top, com)
    v = [{k: val for k, (val, _) in p.items()} for p in struts]
    dt = dt or 1.0 / v[0]["sample_rate_hz"]
    nq = 24
    ib, ia, iff, ip = 0, 6, 12, 18

    def row(kind, i):
        r = np.zeros(nq)
        if kind == "b":
            r[ib:ib + 6] = Jb[i]
        elif kind == "p":
            r[ip:ip + 6] = Jp[i]
        else:
            r[(ia if kind == "a" else iff) + i] = 1.0
        return r

    M = scipy.linalg.block_diag(Mb, np.diag([p["actuator_mass_kg"] for p in v]),
                                np.diag([p["flange_mass_kg"] for p in v]), Mp)
    K = np.zeros((nq, nq))
    Cd = np.zeros((nq, nq))
    # the rope suspension: a pendulum of every base DOF at the same frequency
    wh = 2 * np.pi * v[0]["base_suspension_hz"]
    K[:6, :6] = wh ** 2 * Mb
    Cd[:6, :6] = 2 * SUSPENSION_DAMPING * wh * Mb
    Fu = np.zeros((nq, 6))
    Cf = np.zeros((6, 2 * nq))
    Ms = np.linalg.inv(Jp).T @ Mp @ np.linalg.inv(Jp)
    for i, p in enumerate(v):
        # dampers from each element's damping ratio about its local mode, as the single strut:
        # the spring's about the payload mass this strut carries (the strut-space diagonal)
        ms = Ms[i, i]
        cs = 2 * p["spring_damping_ratio"] * np.sqrt(p["spring_stiffness_N_per_m"] * ms)
        cr = 2 * p["rod_damping_ratio"] * np.sqrt(p["rod_stiffness_N_per_m"] * p["flange_mass_kg"])
        ca = 2 * p["piezo_damping_ratio"] * np.sqrt(p["piezo_stiffness_N_per_m"] * p["actuator_mass_kg"])
        for a, b, k, c in (("b", "a", p["piezo_stiffness_N_per_m"], ca), ("a", "f", p["spring_stiffness_N_per_m"], cs),
                           ("f", "p", p["rod_stiffness_N_per_m"], cr)):
            d = row(b, i) - row(a, i)
            K += k * np.outer(d, d)
            Cd += c * np.outer(d, d)
        # the piezo's blocked force pushes the head and reacts on the base end
        Fu[:, i] = p["piezo_stiffness_N_per_m"] * p["piezo_gain_m_per_V"] * (row("a", i) - row("b", i))
        d = row("f", i) - row("p", i)
        Cf[i, :nq] = p["rod_stiffness_N_per_m"] * d
        Cf[i, nq:] = cr * d
    Fw = np.zeros((nq, 6))
    Fw[:6, :6] = np.eye(6)
    Minv = np.linalg.inv(M)
    Am = np.block([[np.zeros((nq, nq)), np.eye(nq)], [-Minv @ K, -Minv @ Cd]])
    Bm = np.vstack([np.zeros((nq, 12)), Minv @ np.hstack([Fu, Fw])])
    # the payload's acceleration: its rows of the second derivative
    Cacc = Am[nq + ip:nq + ip + 6]
    # each strut's electronics: charge amplifier high-pass, then the anti-alias Butterworth
    nm = 2 * nq
    n = nm + 18
    A = np.zeros((n, n))
    A[:nm, :nm] = Am
    C = np.zeros((6, n))
    for i, p in enumerate(v):
        g = p["sensor_gain_V_per_N"]
        w_hp = 2 * np.pi * p["charge_amp_highpass_hz"]
        w_aa = 2 * np.pi * p["antialias_hz"]
        Ah, Bh, Ch, Dh = scipy.signal.tf2ss([1.0, 0.0], [1.0, w_hp])
        Aa, Ba, Ca, _ = scipy.signal.tf2ss([w_aa ** 2], [1.0, np.sqrt(2) * w_aa, w_aa ** 2])
        j = nm + 3 * i
        A[j:j + 1, :nm] = Bh @ (g * Cf[i:i + 1])
        A[j:j + 1, j:j + 1] = Ah
        A[j + 1:j + 3, :nm] = Ba @ (Dh * g * Cf[i:i + 1])
        A[j + 1:j + 3, j:j + 1] = Ba @ Ch
        A[j + 1:j + 3, j + 1:j + 3] = Aa
        C[i, j + 1:j + 3] = Ca.ravel()
    B = np.vstack([Bm, np.zeros((18, 12))])
    Ca_full = np.hstack([Cacc, np.zeros((6, 18))])
    Ad, Bd, _, _, _ = scipy.signal.cont2discrete((A, B, C, np.zeros((6, 12))), dt, "zoh")
    lam = np.linalg.eigvals(Am)
    modes = sorted(float(abs(x) / (2 * np.pi)) for x in lam if x.imag > 0)
    notes = {"mechanical_modes_hz": modes, "strut_mass_kg": [float(x) for x in np.diag(Ms)]}
    if not (np.all(np.isfinite(Ad)) and np.all(np.isfinite(Bd))):
        raise YkgenError("the platform's model is not finite: its masses, inertias or geometry are out of any "
                         "physical range", key="hexapod")
    Mbs = np.linalg.inv(Jb).T @ Mb @ np.linalg.inv(Jb)
    return Hexapod(Ad, Bd[:, :6], Bd[:, 6:], C, Ca_full, dt, Jp, struts, Ms, Mbs, notes)


def strut_parameters(hx, i):
    """The parameters of strut i's own model (plant.strut): its parameters, with the payload
    mass it carries (the strut-space mass matrix's diagonal) and the base mass behind it."""
    p = dict(hx.struts[i])
    p["payload_mass_kg"] = (_round(hx.strut_mass[i, i]), "the payload's mass seen from this strut")
    p["base_mass_kg"] = (_round(hx.strut_base_mass[i, i]), "the base plate's mass seen from this strut")
    return p


def _round(x):
    """To 12 significant digits: struts that carry the same mass up to the rounding of the
    strut-space transform share one design (and one set of coefficients in the C)."""
    return float(f"{float(x):.12g}")


def modes(hx):
    """The platform's strut-space modes: M_s = V diag(m) V^T, the payload's strut-space mass
    matrix. With identical struts, each column of V is a combination of the struts that moves
    as one single strut carrying the mass m (and the base's mass V^T M_bs V on the diagonal,
    exact where the two matrices share their eigenvectors): (m, base masses, V)."""
    m, V = np.linalg.eigh(hx.strut_mass)
    # a sign convention: each mode's largest strut component positive
    V = V * np.sign(V[np.argmax(np.abs(V), axis=0), np.arange(6)])
    mb = np.einsum("im,ij,jm->m", V, hx.strut_base_mass, V)
    return np.array([_round(x) for x in m]), np.array([_round(x) for x in mb]), V


def passive_modes(J, Mp, k_axial):
    """Natural frequencies (Hz) of a rigid payload (mass matrix Mp about J's reference point)
    on six massless struts of axial stiffness k_axial, the base clamped."""
    K = J.T @ np.diag(np.broadcast_to(k_axial, 6)) @ J
    lam = scipy.linalg.eigh(K, Mp, eigvals_only=True)
    return np.sqrt(lam) / (2 * np.pi)


def single_path(hx, i, j=None, which="u"):
    """A SISO discrete path of the platform as a StateSpace: from strut j's command (which="u")
    or base DOF j (which="w") to strut i's sensor; j defaults to i."""
    j = i if j is None else j
    B = hx.Bu[:, j] if which == "u" else hx.Bw[:, j]
    return StateSpace(hx.A, B, hx.Cy[i], hx.dt)
