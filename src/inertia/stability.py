"""Cheap estimates of a scene's stiffest time scales (the seed's O(1/sqrt(K)) and O(1/D)).

These are the per-particle bounds of reference/integrators.md: omega_max ~ sqrt(max_i sum_s k_s / m_i) over
each particle's springs, and the damping rate ~ max_i sum_s c_s / m_i (c = D/L for along-spring damping).
"""
from __future__ import annotations

import math

import numpy as np

from .forces.drag import Drag
from .system import System


def stiffness_rates(system: System) -> tuple[float, float]:
    """(omega_max, damping_rate_max) estimates in 1/s over free particles (0 where there are none)."""
    k = np.zeros(system.n)
    c = np.zeros(system.n)
    for f in system.forces:
        if hasattr(f, "stiffness_per_particle"):
            k += f.stiffness_per_particle(system.n)
            c += f.damping_per_particle(system.n)
        elif isinstance(f, Drag):
            np.add.at(c, f.idx, f.coeff)
    free = system.free
    if not np.any(free):
        return 0.0, 0.0
    omega = math.sqrt(float(np.max(k[free] / system.mass[free])))
    rate = float(np.max(c[free] / system.mass[free]))
    return omega, rate


def step_limits(system: System, integrator) -> dict:
    """The largest stable step for ``integrator`` from its declared test-equation limits and the scene's
    estimated omega_max and damping rate (inf where the method has no limit)."""
    omega, rate = stiffness_rates(system)
    props = integrator.properties

    def limit(z, scale):
        if scale <= 0 or math.isinf(z):
            return math.inf
        return z / scale

    return {"omega_max": omega, "damping_rate_max": rate,
            "dt_spring": limit(props.stability_omega_h, omega),
            "dt_damping": limit(props.stability_Dh, rate)}


def explain_limits(system: System, integrator, dt: float) -> str:
    """A sentence naming the stiffest spring's stability limit, for divergence messages and warnings."""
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
