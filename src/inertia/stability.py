"""Cheap estimates of a scene's stiffest time scales (the seed's O(1/sqrt(K)) and O(1/D)).

These are the per-particle bounds of docs/reference/integrators.md: omega_max ~ sqrt(max_i sum_s k_s / m_i) over
each particle's springs, and the damping rate ~ max_i sum_s c_s / m_i (c = D/L for along-spring damping).
"""
from __future__ import annotations

import math

import numpy as np

from .errors import SceneError
from .system import System


def stiffness_rates(system: System) -> tuple[float, float]:
    """Cheap (omega_max, damping_rate_max) estimates, in rad/s and 1/s, over the free particles.

    Per particle: the sums of its forces' linear stiffness and damping coefficients over its mass
    (``Force.per_particle_rates``); 0 where there are none.

    Args:
        system: a finalized System.
    """
    k = np.zeros(system.n)
    c = np.zeros(system.n)
    for f in system.forces:
        rates = f.per_particle_rates(system.n)
        if rates is not None:
            k += rates[0]
            c += rates[1]
    free = system.free
    if not np.any(free):
        return 0.0, 0.0
    omega = math.sqrt(float(np.max(k[free] / system.mass[free])))
    rate = float(np.max(c[free] / system.mass[free]))
    return omega, rate


def eigen_rates(system: System, x=None, v=None, t: float = 0.0, forces=None) -> tuple[float, float]:
    """(omega_max, damping_rate_max) at a state, in rad/s and 1/s: the largest eigenvalues of M^-1 K and M^-1 C.

    By Lanczos on the forces' analytic Jacobians, each force as it acts whenever it does
    (``Force.acting_always``: an anchor acting later counts, so that the limits hold over the whole run); the
    per-particle estimate (``stiffness_rates``) where Lanczos fails or the Jacobian is not finite.

    Args:
        system: a finalized System.
        x: positions (N, dim), m (default the initial state's).
        v: velocities (N, dim), m/s (default the initial state's).
        t: time, s.
        forces: the forces counted (default all of the system's).
    """
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    from .solve.assembly import Assembler
    system.finalize()
    x = system.x0 if x is None else x
    v = system.v0 if v is None else v
    try:
        asm = Assembler(system, [f.acting_always() for f in (system.forces if forces is None else forces)])
    except SceneError:  # a force without analytic Jacobians: the per-particle estimate
        return stiffness_rates(system)
    if asm.nf == 0:
        return 0.0, 0.0
    M = sp.diags(np.repeat(system.mass[asm.free], system.dim))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # a non-finite Jacobian is caught below
        J_v = asm.jacobian(x, v, t, 1.0, 0.0, "symmetric").tocsr()  # M - dF/dv
        J_xv = asm.jacobian(x, v, t, 1.0, 1.0, "symmetric").tocsr()  # M - dF/dv - dF/dx
    scale = sp.diags(np.repeat(1.0 / np.sqrt(system.mass[asm.free]), system.dim))
    rates = []
    for A in (J_xv - J_v, J_v - M):  # K, C
        A = (scale @ A @ scale).tocsr()
        A = 0.5 * (A + A.T)
        if not np.all(np.isfinite(A.data)):  # a singular force (a particle at a point mass's centre)
            return stiffness_rates(system)
        if A.nnz == 0 or abs(A).max() == 0.0:
            rates.append(0.0)
            continue
        try:
            if A.shape[0] <= 64:
                lam = float(np.max(np.linalg.eigvalsh(A.toarray())))
            else:
                # a fixed start vector: the estimate (and dt = "auto") repeats from run to run
                v0 = np.random.default_rng(0).standard_normal(A.shape[0])
                lam = float(spla.eigsh(A, k=1, which="LA", tol=1e-6, maxiter=20000, v0=v0,
                                       return_eigenvectors=False)[0])
        except (spla.ArpackNoConvergence, np.linalg.LinAlgError):
            return stiffness_rates(system)
        rates.append(max(lam, 0.0))
    return math.sqrt(rates[0]), rates[1]


def step_limits(system: System, integrator, rates: tuple[float, float] | None = None) -> dict:
    """The largest stable step of ``integrator`` on a system, from its declared test-equation limits.

    Args:
        system: a finalized System.
        integrator: an Integrator (its ``properties`` give the limits in omega h and D h).
        rates: (omega_max rad/s, damping rate 1/s); default the cheap estimate ``stiffness_rates``.

    Returns:
        dict of ``omega_max``, ``damping_rate_max`` and the steps in s ``dt_spring``, ``dt_damping``,
        ``dt_monotone`` and ``dt_stable`` (the smaller of the first two); inf where there is no limit.
    """
    omega, rate = stiffness_rates(system) if rates is None else rates
    props = integrator.properties

    def limit(z, scale):
        if scale <= 0 or math.isinf(z):
            return math.inf
        return z / scale

    out = {"omega_max": omega, "damping_rate_max": rate,
           "dt_spring": limit(props.stability_omega_h, omega),
           "dt_damping": limit(props.stability_Dh, rate),
           "dt_monotone": limit(props.monotone_Dh, rate)}
    out["dt_stable"] = min(out["dt_spring"], out["dt_damping"])
    return out


def advise(system: System, fps: float = 60.0, safety: float = 0.5) -> list[dict]:
    """For every registered integrator, the largest stable step on this system and what dt = "auto" takes.

    From Lanczos estimates of omega_max and the damping rate at the initial state (what ``inertia advise``
    prints). Unconditionally stable methods are given a quarter frame: they pay off when the stiff scales
    O(1/sqrt(K)) and O(1/D) need not be resolved.

    Args:
        system: a finalized System.
        fps: the frame rate, frames per second (dt = "auto" takes at most a quarter frame).
        safety: the fraction of the stable step that dt = "auto" takes.

    Returns:
        One dict per integrator: ``integrator``, ``family``, the keys of
        [``step_limits``][inertia.stability.step_limits], ``dt_auto`` and ``resolve_spring`` / ``resolve_damping`` (a
        tenth of the stiffest time scales, s).
    """
    from .integrators import INTEGRATORS
    rates = eigen_rates(system)
    rows = []
    for name, cls in INTEGRATORS.items():
        integ = cls()
        lim = step_limits(system, integ, rates)
        rows.append({"integrator": name, "family": integ.family, **lim,
                     "dt_auto": auto_step(lim, fps, safety),
                     "resolve_spring": 0.1 / rates[0] if rates[0] > 0 else math.inf,
                     "resolve_damping": 0.1 / rates[1] if rates[1] > 0 else math.inf})
    return rows


def explicit_note(system: System) -> str | None:
    """A sentence naming the forces of ``system`` that the implicit and mixed methods treat explicitly (tree
    gravity): their own time scales (an orbit, a close encounter) still limit the step of every method; None if
    there are none.
    """
    names = [f"{f.type_name} ({f.describe().get('method', 'no Jacobian')})" for f in system.forces
             if f.treated_explicitly]
    if not names:
        return None
    return (f"{', '.join(names)}: treated explicitly by the implicit and mixed methods (held at the step's "
            f"predicted positions, no Jacobian), so its time scales limit dt for every method and are not in the "
            f"limits below")


def auto_step(limits: dict, fps: float, safety: float) -> float:
    """What dt = "auto" takes, s: ``safety`` times the stable step of ``limits``, at most a quarter frame.

    Args:
        limits: a dict of [``step_limits``][inertia.stability.step_limits].
        fps: frames per second.
        safety: the fraction of the stable step.
    """
    quarter = 0.25 / fps
    if limits["dt_stable"] == 0.0:
        return 0.0
    return min(safety * limits["dt_stable"], quarter)


def explain_limits(system: System, integrator, dt: float) -> str:
    """A sentence naming the stiffest spring's stability limit, for divergence messages and warnings.

    Args:
        system: a finalized System.
        integrator: the Integrator that ran (or was asked for).
        dt: the step that was taken, s.
    """
    lim = step_limits(system, integrator)
    props = integrator.properties
    parts = []
    if lim["omega_max"] > 0:
        w = lim["omega_max"]
        if props.stability_omega_h == 0:
            parts.append(f"the stiffest spring has omega = sqrt(k/m) = {w:.4g} rad/s and {integrator.name} is "
                         f"unstable on springs for every step (use symplectic_euler or an implicit method)")
        elif math.isfinite(lim["dt_spring"]):
            parts.append(f"the stiffest spring has omega = sqrt(k/m) = {w:.4g} rad/s, so {integrator.name} "
                         f"(stable for omega h <= {props.stability_omega_h:.3g}) needs dt <= {lim['dt_spring']:.3g} s")
    if lim["damping_rate_max"] > 0 and math.isfinite(lim["dt_damping"]):
        parts.append(f"the strongest damping rate is {lim['damping_rate_max']:.4g} 1/s, so it needs "
                     f"dt <= {lim['dt_damping']:.3g} s (D h <= {props.stability_Dh:.3g})")
    if not parts:
        return f"dt was {dt:g} s."
    return "; ".join(parts) + f"; dt was {dt:g} s."
