"""Plain-text design summary for the terminal (analysis path: float64, numpy freely)."""
import numpy as np

from ..design import youla


def _fz(lam, dt):
    lam = lam[np.abs(lam) > 0]
    s = np.log(lam.astype(complex)) / dt
    return [(abs(x) / (2 * np.pi), -x.real / abs(x) if abs(x) else 1.0) for x in s if x.imag >= 0]


def design_summary(d):
    c = d.central
    lines = [f"design {d.name}: plant {d.plant.name}, {d.plant.fs:g} Hz, order n = {d.G.n}, "
             f"N = n + n_b = {c.N}; precision {d.precision}; realization {d.realization}"]
    lines.append(f"reference model Sigma_b at {c.ref_frequency_hz:.2f} Hz")
    cl = np.linalg.eigvals(c.Atil + np.outer(c.Btil, c.F))
    ob = np.linalg.eigvals(c.Atil - np.outer(c.Lp, c.Ctil))
    lines.append(f"max |pole|: regulator (A~ + B~F) {np.max(np.abs(cl)):.6f}, observer (A~ - L_p C~) {np.max(np.abs(ob)):.6f}")
    lines.append("T12 poles (Hz, damping): " + ", ".join(f"{f:.1f}/{z:.3f}" for f, z in sorted(_fz(np.linalg.eigvals(d.A_cl), d.G.dt))))
    b = d.basis
    extra = {"spaced_delay": f", spacing {b.spacing}", "laguerre": f", pole {b.pole:.4f}",
             "kautz": (f", pole pair at {b.kautz_hz:.1f} Hz" if np.ndim(b.kautz_hz) == 0 else
                       ", pole pairs at " + ", ".join(f"{f:g}" for f in b.kautz_hz) + " Hz")
             + f", damping {d.config['youla']['kautz_damping']:g}"}.get(b.kind, "")
    lines.append(f"Q basis {b.kind}, n_q = {b.n_q}{extra}; F(z) corner {d.filter_corner_hz:g} Hz")
    reg = (f"; noise prior: one fictitious measurement every {d.reg_period} updates" if d.reg_period
           else "; no noise prior")
    lines.append(f"RLS: lambda {d.forgetting}, P(0) = {d.p0:g} I, D bound {d.d_max:g}{reg}")
    lines.append("theta* at tones " + ", ".join(f"{t:g}" for t in d.tones_hz) + " Hz: " +
                 np.array2string(d.theta_star, precision=4, max_line_width=1000))
    f = np.linspace(0.5, 0.5 * d.plant.fs - 0.5, 4000)
    S0 = youla.t_blocks(d.G, c, f)[0]
    S = youla.sensitivity(d.G, c, d.basis, d.Fz, d.theta_star, f)
    lines.append(f"LQG sensitivity: max {20 * np.log10(np.max(np.abs(S0))):.2f} dB, at "
                 f"{c.ref_frequency_hz:.1f} Hz {20 * np.log10(abs(youla.t_blocks(d.G, c, [c.ref_frequency_hz])[0][0])):.2f} dB")
    lines.append(f"with theta*: max {20 * np.log10(np.max(np.abs(S))):.2f} dB at {f[np.argmax(np.abs(S))]:.1f} Hz")
    lines += adaptation_outlook(d)
    lines.append("central loop (Q = 0) on the plant with every modal frequency scaled: " + ", ".join(
        f"x{s:g} {'stable' if r < 1 else 'UNSTABLE'} (max |pole| {r:.6f})" for s, r in robust_central(d)))
    return "\n".join(lines)


def robust_central(d, scales=(0.9, 1.1)):
    """The central loop's largest closed-loop pole on the design model with every modal
    frequency scaled (the simulator's `plant_frequency_scale` perturbation)."""
    from ..design.plant import perturbed
    out = []
    for s in scales:
        A = youla.interconnection(perturbed(d.G, s), d.central)[0]
        out.append((s, float(np.max(np.abs(np.linalg.eigvals(A))))))
    return out


#: adaptation_outlook warns of a design tone suppressed by less than this in steady state
OUTLOOK_DB = 20.0


def adaptation_outlook(d):
    """Where the adaptation settles on the design tones (youla.adapted_theta) at the design's
    tone amplitude and noise level: each tone's suppression, and a warning for a tone the
    least-squares adaptation will leave because cancelling it amplifies more noise."""
    from ..design.assembly import design_noise_std
    sigma = design_noise_std(d.config)
    amp = d.config["simulation"]["tone_amplitude"]
    prior = d.config["adaptation"]["regularization"] if d.reg_period else 0.0
    _, S = youla.adapted_theta(d.G, d.central, d.basis, d.Fz, d.tones_hz, amp, sigma, prior)
    db = -20 * np.log10(np.maximum(S, 1e-300))
    lines = [f"adaptation's steady state at the design tones (amplitude {amp:g}, noise {sigma:g}): "
             + ", ".join(f"{t:g} Hz {x:.1f} dB" for t, x in zip(d.tones_hz, db))]
    weak = [(t, x) for t, x in zip(d.tones_hz, db) if x < OUTLOOK_DB]
    if weak:
        lines.append("warning: " + ", ".join(f"{t:g} Hz ({x:.1f} dB)" for t, x in weak)
                     + f" below {OUTLOOK_DB:g} dB: Q cannot be large there without amplifying more sensor noise"
                     " than the tone; a pole pair at each tone (youla.kautz_frequency_hz = \"tones\"), a larger"
                     " youla.n_q or less noise helps")
    return lines
