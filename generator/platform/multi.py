"""The platform's design: one regulator per strut, each designed on its own strut's model
(decentralized, as the paper proposes), one for all on the struts' mean model, or one per
strut-space mode (the coupling taken into account); and the check of the six together on
the coupled platform with theta frozen (docs/hexapod.md)."""
from dataclasses import dataclass, field

import numpy as np

from ..design import assembly as designmod
from ..design import plant as plantmod
from ..design import youla
from ..errors import YkgenError
from . import hexapod
from .. import libm

N_CHANNELS = 6


@dataclass
class PlatformDesign:
    name: str
    precision: str
    platform: hexapod.Hexapod
    channels: list            # the Design of each channel (channels sharing a design share the object)
    mix: np.ndarray = None    # modal design: channel j's measurement is mix[:, j] . y, strut i's command mix[i] . u
    config: dict = field(default_factory=dict)
    source: str = ""

    @property
    def groups(self):
        """The distinct designs, each with the channels that use it: [(design, [channels])]."""
        out = []
        for i, d in enumerate(self.channels):
            for g in out:
                if g[0] is d:
                    g[1].append(i)
                    break
            else:
                out.append((d, [i]))
        return out

    def unit_names(self):
        """The C unit of each distinct design: NAME_ch when the six share one, else NAME_ch0, ..."""
        g = self.groups
        return [f"{self.name}_ch"] if len(g) == 1 else [f"{self.name}_ch{j}" for j in range(len(g))]

    @property
    def fs(self):
        return self.platform.fs


def _strut_plant(params, name):
    pl = plantmod.strut({k: v for k, (v, _) in params.items()})
    return plantmod.Plant(name, pl.secondary, pl.primary, pl.notes)


def build(cfg, file=None):
    """The PlatformDesign of a checked design dict whose plant is the hexapod."""
    if len(cfg["name"]) > designmod.cfgmod.MAX_PREFIX - 4:
        raise YkgenError(f"a platform's name may have at most {designmod.cfgmod.MAX_PREFIX - 4} characters (its "
                         f"channels' units are NAME_ch0 to NAME_ch5), got {len(cfg['name'])}", file, "name")
    try:
        hx = hexapod.build(cfg["hexapod"])
    except YkgenError as e:
        raise e.located(file)
    h = cfg["hexapod"]
    params = [hexapod.strut_parameters(hx, i) for i in range(N_CHANNELS)]
    mix = None
    names = [f"strut {i + 1}" for i in range(N_CHANNELS)]
    if h["design_on"] in ("nominal", "modal"):
        # on the struts' mean parameters
        mean = {k: (float(np.mean([p[k][0] for p in params])), params[0][k][1]) for k in params[0]}
        params = [mean] * N_CHANNELS
    if h["design_on"] == "modal":
        m, mb, V = hexapod.modes(hx)
        params = [dict(mean, payload_mass_kg=(float(m[j]), "the payload's mass in this strut-space mode"),
                       base_mass_kg=(float(mb[j]), "the base's mass in this strut-space mode")) for j in range(N_CHANNELS)]
        mix = V
        names = [f"mode {j + 1}" for j in range(N_CHANNELS)]
    channels, seen = [], {}
    for i, p in enumerate(params):
        key = tuple(sorted((k, v) for k, (v, _) in p.items()))
        if key not in seen:
            seen[key] = designmod.build(cfg, file=file, plant=_strut_plant(p, names[i]))
        channels.append(seen[key])
    return PlatformDesign(cfg["name"], cfg["precision"], hx, channels, mix, cfg, str(file or ""))


# ----------------------------------------------------------------------------------------
# The coupled loop with theta frozen
# ----------------------------------------------------------------------------------------

def controller(d, theta):
    """The regulator of design ``d`` with theta frozen, as a linear map from the measurement y
    to the command u: (A, B, C), D = 0 (F(z) is strictly proper). States [x^, Q's]. The
    observer x^+ = A~ x^ + B~ u + Lp eps with eps = y - C~ x^, u = F x^ + Q eps."""
    c = d.central
    A2, B2, C2, D2 = youla.q_state_space(d.basis, d.Fz, theta)
    assert D2 == 0.0
    N, m = c.N, A2.shape[0]
    A = np.zeros((N + m, N + m))
    A[:N, :N] = c.Atil + np.outer(c.Btil, c.F) - np.outer(c.Lp, c.Ctil)
    A[:N, N:] = np.outer(c.Btil, C2)
    A[N:, :N] = -np.outer(B2, c.Ctil)
    A[N:, N:] = A2
    return A, np.concatenate([c.Lp, B2]), np.concatenate([c.F, C2])


def coupled_loop(hx, controllers, mix=None):
    """The platform with the six controllers [(A, B, C)] closed around it: the state matrix.
    With ``mix`` (V), controller j takes V[:, j] . y and its command reaches the struts as
    V[:, j] u_j; without it, controller i is strut i's."""
    n = hx.n
    V = np.eye(N_CHANNELS) if mix is None else mix
    sizes = [a.shape[0] for a, _, _ in controllers]
    tot = n + sum(sizes)
    A = np.zeros((tot, tot))
    A[:n, :n] = hx.A
    o = n
    for j, (Ak, Bk, Ck) in enumerate(controllers):
        m = Ak.shape[0]
        A[:n, o:o + m] = np.outer(hx.Bu @ V[:, j], Ck)
        A[o:o + m, :n] = np.outer(Bk, V[:, j] @ hx.Cy)
        A[o:o + m, o:o + m] = Ak
        o += m
    return A


def coupled_radius(pd, thetas, hx=None):
    """Largest |pole| of the coupled platform with channel i's theta frozen at thetas[i]."""
    hx = hx or pd.platform
    A = coupled_loop(hx, [controller(d, th) for d, th in zip(pd.channels, thetas)], pd.mix)
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def theta_sets(pd):
    """The theta values the check freezes, named: 0 (the central loops), theta* of the design
    tones, and theta* of single tones across their range (design.tone_set_thetas, the values
    the supervisor's bound and the uncertainty check take), each channel at its own design's
    theta for the same tones."""
    d0 = pd.channels[0]
    tones = list(d0.tones_hz)
    sets = [tones] + ([[float(x)] for x in libm.geomspace(min(tones), max(tones), designmod.SUPERVISOR_SINGLE_TONES)]
                      if len(tones) > 1 else [])
    per = {id(d): designmod.tone_set_thetas(d.G, d.central, d.basis, d.Fz, d.tones_hz) for d, _ in pd.groups}
    out = [("central", [np.zeros(d.basis.n_q) for d in pd.channels])]
    for j, ts in enumerate(sets):
        out.append((f"theta* at {', '.join(f'{f:.4g}' for f in ts)} Hz", [per[id(d)][j] for d in pd.channels]))
    return out


def check(pd, hx=None):
    """The coupled loop's largest |pole| at each frozen theta: [(name, radius)] and whether all
    are stable."""
    rows = [(name, coupled_radius(pd, th, hx)) for name, th in theta_sets(pd)]
    return rows, all(r < 1.0 for _, r in rows)
