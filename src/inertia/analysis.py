"""The seed's three test equations, run through an integrator's own step code.

Every measurement here treats the integrator as a black box on State (so it works for a user's own method):
- a = g: is the parabola reproduced exactly?
- a = -K x: the spectral radius of the one-step map as a function of omega h, hence the stability limit and
  the numerical damping per period;
- a = -D v: the spectral radius and the sign of the eigenvalues as functions of D h, hence the stability and
  monotonicity limits;
- the convergence order on the undamped oscillator (fit of log error against log h).
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from .forces import Anchor, Drag, Gravity
from .integrators import ALWAYS, NEVER, Stepper, make_integrator
from .system import State, System


def model_problem(kind: str, coefficient: float = 1.0, x0=(1.0, 0.0), v0=(0.0, 0.0)) -> System:
    """One unit-mass particle in 2-D under a = g ("gravity"), a = -K x ("spring") or a = -D v ("drag").

    Args:
        kind: ``"gravity"``, ``"spring"`` or ``"drag"``.
        coefficient: g (m/s^2), K (1/s^2, unit mass) or D (1/s).
        x0: the initial position, m.
        v0: the initial velocity, m/s.
    """
    s = System(dim=2)
    s.add_particles([x0], [v0], mass=1.0)
    if kind == "spring":
        s.add_force(Anchor([0], K=coefficient, target=[0.0, 0.0], rest_length=0.0))
    elif kind == "drag":
        s.add_force(Drag(coefficient))
    elif kind == "gravity":
        s.add_force(Gravity([0.0, -coefficient]))
    else:
        raise ValueError(f"unknown test equation {kind!r}")
    return s.finalize()


def _stepper(spec, system: System) -> Stepper:
    """The integrator bound to ``system``, its implicit solves tightened to round-off: the lab measures the
    method, not the Newton tolerance."""
    integ = spec() if isinstance(spec, type) else make_integrator(spec)
    return integ.with_solve(replace(integ.solve_settings, newton_rtol=1e-12)).bind(system)


def _vector_fields(state: State):
    return [("x", state.x), ("v", state.v)] + [(k, c) for k, c in sorted(state.carried.items())
                                                if isinstance(c, np.ndarray)]


def _flatten(state: State) -> np.ndarray:
    return np.concatenate([a.ravel() for _, a in _vector_fields(state)])


def _unflatten(template: State, vec: np.ndarray) -> State:
    out = template.copy()
    pos = 0
    for name, arr in _vector_fields(template):
        block = vec[pos:pos + arr.size].reshape(arr.shape)
        pos += arr.size
        if name == "x":
            out.x = block.copy()
        elif name == "v":
            out.v = block.copy()
        else:
            out.carried[name] = block.copy()
    return out


def step_matrix(spec, kind: str, coefficient: float, h: float) -> np.ndarray:
    """The linear one-step map of the integrator on a = -K x or a = -D v (unit mass, step h).

    On its whole state (x, v and what it carries), in steady stepping (one step taken first so carried steps
    equal h).

    Args:
        spec: the integrator: a name, a table ``{"name": ..., **parameters}``, an Integrator or its class.
        kind: ``"spring"`` or ``"drag"``.
        coefficient: K (1/s^2) or D (1/s).
        h: the step, s.
    """
    system = model_problem(kind, coefficient)
    stepper = _stepper(spec, system)
    s1 = stepper.step(stepper.start(system.initial_state()), h)
    cols = []
    n = _flatten(s1).size
    for k in range(n):
        e = np.zeros(n)
        e[k] = 1.0
        cols.append(_flatten(stepper.step(_unflatten(s1, e), h)))
    return np.array(cols).T


def eigenvalues(spec, kind: str, z: float) -> np.ndarray:
    """Eigenvalues of the step map at omega h = z (kind "spring") or D h = z (kind "drag"), with h = 1.

    Args:
        spec: the integrator: a name, a table ``{"name": ..., **parameters}``, an Integrator or its class.
        kind: ``"spring"`` or ``"drag"``.
        z: omega h or D h.
    """
    coefficient = z * z if kind == "spring" else z
    return np.linalg.eigvals(step_matrix(spec, kind, coefficient, 1.0))


def spectral_radius(spec, kind: str, z: float) -> float:
    """The largest eigenvalue modulus of the step map at omega h = z or D h = z (> 1: unstable).

    Args:
        spec: the integrator: a name, a table ``{"name": ..., **parameters}``, an Integrator or its class.
        kind: ``"spring"`` or ``"drag"``.
        z: omega h or D h.
    """
    return float(np.max(np.abs(eigenvalues(spec, kind, z))))


def _is_stable(spec, kind, z, tol=1e-10):
    return spectral_radius(spec, kind, z) <= 1.0 + tol


def _is_monotone(spec, kind, z, tol=1e-10):
    lam = eigenvalues(spec, kind, z)
    lam = lam[np.abs(lam) > tol]
    return bool(np.all(np.abs(lam.imag) <= tol) and np.all(lam.real >= -tol) and np.all(lam.real <= 1 + tol))


Z_MIN = 0.05  # a limit below this is reported as NEVER: the method fails there already, asymptotically


def _limit(predicate, z_max: float, rel_tol: float = 1e-6) -> float:
    """Largest z with predicate true on [Z_MIN, z], scanning a log grid then bisecting; ALWAYS if it holds
    out to z_max, NEVER if it fails at Z_MIN (for a consistent method, rho - 1 ~ c z^p then fails for every
    z > 0: forward Euler's sqrt(1 + z^2), RK2's sqrt(1 + z^4/4))."""
    grid = np.geomspace(Z_MIN, z_max, 200)
    good = 0.0
    for z in grid:
        if predicate(z):
            good = z
            continue
        if good == 0.0:
            return NEVER
        lo, hi = good, z
        while hi - lo > rel_tol * hi:
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if predicate(mid) else (lo, mid)
        return lo
    return ALWAYS


def stability_limit_omega_h(spec, z_max: float = 1e3) -> float:
    """Largest omega h for which the method is stable on a = -K x (inf: always; 0: never).

    Args:
        spec: the integrator: a name, a table ``{"name": ..., **parameters}``, an Integrator or its class.
        z_max: the largest omega h tried; a method stable up to it is reported as always stable.

    Example:
        ```python
        analysis.stability_limit_omega_h("symplectic_euler")     # 2.0 (to 1e-6)
        ```
    """
    return _limit(lambda z: _is_stable(spec, "spring", z), z_max)


def stability_limit_Dh(spec, z_max: float = 1e3) -> float:
    """Largest D h for which the method is stable on a = -D v (inf: always; 0: never).

    Args:
        spec: the integrator: a name, a table ``{"name": ..., **parameters}``, an Integrator or its class.
        z_max: the largest D h tried.
    """
    return _limit(lambda z: _is_stable(spec, "drag", z), z_max)


def monotonicity_limit_Dh(spec, z_max: float = 1e3) -> float:
    """Largest D h for which a = -D v decays without a sign flip of v from step to step.

    Args:
        spec: the integrator: a name, a table ``{"name": ..., **parameters}``, an Integrator or its class.
        z_max: the largest D h tried.
    """
    return _limit(lambda z: _is_monotone(spec, "drag", z), z_max)


def damping_per_period(spec, omega_h: float) -> float:
    """Amplitude ratio over one period 2 pi / omega on a = -K x: rho^(2 pi / (omega h)); 1 = no damping.

    Args:
        spec: the integrator: a name, a table ``{"name": ..., **parameters}``, an Integrator or its class.
        omega_h: omega h, the step in units of 1/omega.
    """
    rho = spectral_radius(spec, "spring", omega_h)
    return float(rho ** (2.0 * math.pi / omega_h))


def constant_acceleration_error(spec, h: float = 0.1, steps: int = 20, g: float = 9.81) -> float:
    """Max position error, m, against the exact parabola x = x0 + v0 t - g t^2/2 e_y.

    Args:
        spec: the integrator: a name, a table ``{"name": ..., **parameters}``, an Integrator or its class.
        h: the step, s.
        steps: the number of steps.
        g: the acceleration, m/s^2.
    """
    x0, v0 = np.array([0.3, 1.0]), np.array([1.5, 2.0])
    system = model_problem("gravity", g, x0=x0, v0=v0)
    stepper = _stepper(spec, system)
    state = stepper.start(system.initial_state())
    err = 0.0
    for k in range(1, steps + 1):
        state = stepper.step(state, h)
        t = k * h
        exact = x0 + v0 * t + 0.5 * t * t * np.array([0.0, -g])
        err = max(err, float(np.max(np.abs(state.x[0] - exact))))
    return err


def oscillator_error(spec, h: float, T: float = 2.0, omega: float = 1.0, alternate: float = 1.0) -> float:
    """Error in (x, v) at time T on x'' = -omega^2 x, x(0) = 1, v(0) = 0.

    Steps of h (``round(T/h)`` of them); with ``alternate`` != 1 the steps alternate between h and
    alternate * h (the last one shortened to land on T): a changing step, which the staggered methods must take
    at second order.

    Args:
        spec: the integrator: a name, a table ``{"name": ..., **parameters}``, an Integrator or its class.
        h: the step, s.
        T: the end time, s.
        omega: the angular frequency, rad/s.
        alternate: the ratio of every other step to h.
    """
    system = model_problem("spring", omega * omega)
    stepper = _stepper(spec, system)
    state = stepper.start(system.initial_state())
    if alternate == 1.0:
        n = int(round(T / h))
        for _ in range(n):
            state = stepper.step(state, T / n)
    else:
        k = 0
        while state.t < T - 1e-12:
            state = stepper.step(state, min(h if k % 2 == 0 else alternate * h, T - state.t))
            k += 1
    state = stepper.synchronize(state)
    exact_x, exact_v = math.cos(omega * T), -omega * math.sin(omega * T)
    return float(math.hypot(state.x[0, 0] - exact_x, (state.v[0, 0] - exact_v) / omega))


def convergence_order(spec, steps=(20, 40, 80, 160, 320), T: float = 2.0, alternate: float = 1.0) -> float:
    """Slope of log error against log h on the undamped oscillator (``alternate``: see oscillator_error).

    Args:
        spec: the integrator: a name, a table ``{"name": ..., **parameters}``, an Integrator or its class.
        steps: the numbers of steps to T of the fit.
        T: the end time, s.
        alternate: the ratio of every other step to h.
    """
    hs = np.array([T / n for n in steps])
    errs = np.array([oscillator_error(spec, h, T, alternate=alternate) for h in hs])
    return float(np.polyfit(np.log(hs), np.log(errs), 1)[0])


def damped_oscillator_error(spec, n: int, T: float = 2.0, omega: float = 2.0, zeta: float = 0.15) -> float:
    """Error in x at time T after n steps on x'' = -omega^2 x - 2 zeta omega x' (x(0) = 1, v(0) = 0).

    A force that depends on v, which methods evaluating it at a lagging velocity take at first order only.

    Args:
        spec: the integrator: a name, a table ``{"name": ..., **parameters}``, an Integrator or its class.
        n: the number of steps.
        T: the end time, s.
        omega: the undamped angular frequency, rad/s.
        zeta: the damping ratio.
    """
    system = System(dim=2)
    system.add_particles([(1.0, 0.0)], [(0.0, 0.0)], mass=1.0)
    system.add_force(Anchor([0], K=omega * omega, target=[0.0, 0.0], rest_length=0.0, damping=2 * zeta * omega,
                            damping_model="simple"))
    stepper = _stepper(spec, system.finalize())
    state = stepper.start(system.initial_state())
    for _ in range(n):
        state = stepper.step(state, T / n)
    state = stepper.synchronize(state)
    wd = omega * math.sqrt(1.0 - zeta * zeta)
    exact = math.exp(-zeta * omega * T) * (math.cos(wd * T) + zeta * omega / wd * math.sin(wd * T))
    return abs(float(state.x[0, 0]) - exact)


def damped_convergence_order(spec, steps=(100, 200, 400, 800), T: float = 2.0) -> float:
    """Slope of log error against log h on the damped oscillator (damped_oscillator_error).

    Args:
        spec: the integrator: a name, a table ``{"name": ..., **parameters}``, an Integrator or its class.
        steps: the numbers of steps to T of the fit.
        T: the end time, s.
    """
    errs = np.array([damped_oscillator_error(spec, n, T) for n in steps])
    return float(np.polyfit(np.log(T / np.array(steps)), np.log(errs), 1)[0])


def drag_factor(spec, Dh: float) -> float:
    """The velocity's one-step factor on a = -D v; negative means v flips sign from step to step.

    The step map's eigenvalue of largest modulus other than the position's 1.

    Args:
        spec: the integrator: a name, a table ``{"name": ..., **parameters}``, an Integrator or its class.
        Dh: D h.
    """
    lam = eigenvalues(spec, "drag", Dh)
    lam = lam[np.abs(lam - 1.0) > 1e-9]
    if len(lam) == 0:
        return 1.0
    k = int(np.argmax(np.abs(lam)))
    return float(lam[k].real) if abs(lam[k].imag) < 1e-12 else float(np.abs(lam[k]))


def period_error(spec, omega_h: float) -> float:
    """Relative period error on a = -K x: T_numerical / T - 1.

    From the phase of the step map's oscillating eigenvalue pair (nan where the method has no oscillating pair
    there).

    Args:
        spec: the integrator: a name, a table ``{"name": ..., **parameters}``, an Integrator or its class.
        omega_h: omega h.
    """
    lam = eigenvalues(spec, "spring", omega_h)
    osc = lam[np.abs(lam.imag) > 1e-12]
    if len(osc) == 0:
        return float("nan")
    theta = float(np.max(np.abs(np.angle(osc))))
    return omega_h / theta - 1.0


def measure(spec) -> dict:
    """Everything the lab measures for one integrator, by running its own step code.

    Args:
        spec: the integrator: a name, a table ``{"name": ..., **parameters}``, an Integrator or its class.

    Returns:
        dict of ``order``, ``constant_acceleration_error`` (m), the limits ``stability_omega_h``,
        ``stability_Dh``, ``monotone_Dh``, and ``damping_per_period`` and ``period_error`` at omega h = 0.1,
        0.5 and 1.
    """
    return {
        "order": convergence_order(spec),
        "constant_acceleration_error": constant_acceleration_error(spec),
        "stability_omega_h": stability_limit_omega_h(spec),
        "stability_Dh": stability_limit_Dh(spec),
        "monotone_Dh": monotonicity_limit_Dh(spec),
        "damping_per_period": {z: damping_per_period(spec, z) for z in (0.1, 0.5, 1.0)},
        "period_error": {z: period_error(spec, z) for z in (0.1, 0.5, 1.0)},
    }


def write_plots(spec, path, label: str | None = None) -> None:
    """Spectral radius against omega h and D h; damping per period and period error against omega h.

    Args:
        spec: the integrator: a name, a table ``{"name": ..., **parameters}``, an Integrator or its class.
        path: the image file to write (PNG, SVG, PDF: by its suffix).
        label: the figure's title (default the integrator's name).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    label = label or (spec if isinstance(spec, str) else spec.get("name", "integrator"))
    z = np.geomspace(0.01, 100.0, 120)
    fig = Figure(figsize=(15, 4.2))
    FigureCanvasAgg(fig)
    ax = fig.subplots(1, 3)
    ax[0].loglog(z, [spectral_radius(spec, "spring", q) for q in z], label="a = -K x (omega h)")
    ax[0].loglog(z, [abs(drag_factor(spec, q)) for q in z], label="a = -D v: |velocity factor| (D h)")
    ax[0].axhline(1.0, color="k", lw=0.8)
    ax[0].set_xlabel("omega h, D h")
    ax[0].set_ylabel("spectral radius")
    ax[0].legend()
    zs = z[z <= 3.0]
    ax[1].semilogx(zs, [damping_per_period(spec, q) for q in zs])
    ax[1].set_xlabel("omega h")
    ax[1].set_ylabel("amplitude ratio per period")
    ax[1].set_ylim(0, 1.5)
    ax[2].semilogx(zs, [period_error(spec, q) for q in zs])
    ax[2].set_xlabel("omega h")
    ax[2].set_ylabel("relative period error")
    for a in ax:
        a.grid(alpha=0.3)
    fig.suptitle(label)
    fig.tight_layout()
    fig.savefig(path)
