"""The page's controls: play / pause / step / reset, the integrator and its parameters, dt on a logarithmic
slider with the advisor's limits marked, a slider for every force's and collider's parameters, the mouse
spring's K, the energy plot, the status line and the save button. Each control calls one LiveSession
command; values the server sets itself (client None) call nothing."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .session import Frame

#: collider keys and their slider ranges
COLLIDER_KEYS = {"restitution": (0.0, 1.0), "friction": (0.0, 2.0)}
#: body tables whose spring parameters get sliders, and those keys
BODY_KEYS = ("damping", "damping_ratio")
DAMPING_MODELS = ("along", "simple")
#: force keys that are not parameters to slide
FIXED_KEYS = {"type", "group", "particles", "pairs", "collider", "keyframes", "class", "params", "rest_length",
              "between", "interpolation"}


def _user(event) -> bool:
    """Whether a GUI event came from a page (not from the server setting a value)."""
    return event.client is not None


def _range(value: float) -> tuple[float, float, float]:
    """(min, max, step) of a slider for a parameter now at ``value`` >= 0."""
    top = 4.0 * value if value > 0 else 1.0
    return 0.0, top, top / 400.0


def _vector_range(values) -> tuple[float, float, float]:
    top = max(2.0 * max(abs(float(c)) for c in values), 1.0)
    return -top, top, top / 400.0


class Controls:
    """The GUI of one LiveApp (shared by every page).

    Args:
        app: the LiveApp whose server's GUI the controls fill and whose session they drive.
    """

    def __init__(self, app):
        self.app = app
        self.session = s = app.session
        gui = app.server.gui
        self.status = gui.add_markdown("")
        self.error = gui.add_markdown("")
        with gui.add_folder("Run"):
            self.play = gui.add_button("Play")
            self.step = gui.add_button("Step")
            self.reset = gui.add_button("Reset")
            self.play.on_click(lambda _: app._command(s.pause if s.playing else s.play))
            self.step.on_click(lambda _: app._command(s.step))
            self.reset.on_click(lambda _: app._command(s.reset))
        with gui.add_folder("Integrator"):
            self.integrator = gui.add_dropdown("method", tuple(s.integrators()), initial_value=s.integrator.name)
            params = s.integrator.params if s.integrator.name == "newmark" else {"beta": 0.25, "gamma": 0.5}
            self.beta = gui.add_number("newmark beta", float(params["beta"]), step=0.01,
                                       visible=s.integrator.name == "newmark")
            self.gamma = gui.add_number("newmark gamma", float(params["gamma"]), step=0.01,
                                        visible=s.integrator.name == "newmark")
            self.integrator.on_update(self._switch)
            self.beta.on_update(self._switch)
            self.gamma.on_update(self._switch)
            lg = math.log10(s.dt)
            self.dt_slider = gui.add_slider("log10 dt", round(lg - 2.0, 2), round(lg + 1.5, 2), 0.01,
                                            round(lg, 2), marks=self._marks(),
                                            hint="the advisor's limits: S stability, M monotone decay")
            self.dt_number = gui.add_number("dt (s)", s.dt, min=1e-9, step=1e-6)
            self.dt_slider.on_update(lambda e: _user(e) and app._command(self._set_dt, 10.0 ** e.target.value))
            self.dt_number.on_update(lambda e: _user(e) and app._command(self._set_dt, float(e.target.value)))
        with gui.add_folder("Forces"):
            self._parameters(gui)
        with gui.add_folder("Mouse spring"):
            k = s.mouse_k if s.mouse_k is not None else s.default_mouse_k()
            self.mouse_k = gui.add_slider("K (N/m)", 0.0, round(10 * k, 6), round(k / 100, 8), round(k, 6),
                                          hint="drag a particle; shift-click pins or frees one")
            self.mouse_k.on_update(lambda e: _user(e) and app._command(s.set_mouse_k, float(e.target.value)))
        from viser import uplot
        self.energy = gui.add_uplot(
            (np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1)),
            (uplot.Series(label="t (s)"), uplot.Series(label="kinetic", stroke="#1f77b4", width=2),
             uplot.Series(label="potential", stroke="#2ca02c", width=2),
             uplot.Series(label="total", stroke="#d62728", width=2)),
            title="energy (J)", aspect=1.6, scales={"x": uplot.Scale(time=False, auto=True)})
        with gui.add_folder("Keep"):
            self.folder = gui.add_text("folder", "out/live")
            self.save = gui.add_button("Save scene.toml + trajectory.h5")
            self.save.on_click(lambda _: self._save())

    # ---- the controls' commands ---------------------------------------------------------------------------
    def _switch(self, event) -> None:
        if not _user(event):
            return
        name = self.integrator.value
        params = {"beta": float(self.beta.value), "gamma": float(self.gamma.value)} if name == "newmark" else {}
        self.beta.visible = self.gamma.visible = name == "newmark"
        self.app._command(self.session.set_integrator, name, **params)
        self.dt_slider.marks = self._marks()

    def _set_dt(self, dt: float) -> None:
        self.session.set_dt(dt)
        self.dt_slider.value = round(math.log10(dt), 2)
        self.dt_number.value = dt

    def _marks(self):
        """The dt slider's marks: the advisor's stability (S) and monotonicity (M) limits of the method."""
        lim = self.session.describe_limits()
        marks = []
        for key, label in (("dt_stable", "S"), ("dt_monotone", "M")):
            if math.isfinite(lim[key]) and lim[key] > 0:
                marks.append((round(math.log10(lim[key]), 2), label))
        return tuple(marks) or None

    def _parameters(self, gui) -> None:
        """A slider (a dropdown for damping_model) for every parameter of the scene's forces, its bodies'
        springs and its colliders, each setting its scene key."""
        data = self.session.data
        for table in ("grid", "chain"):
            for i, spec in enumerate(data.get(table, [])):
                for kind, value in (spec.get("stiffness") or {}).items() if table == "grid" else \
                        [("stiffness", spec.get("stiffness", 100.0))]:
                    key = f"{table}[{i}].stiffness.{kind}" if table == "grid" else f"{table}[{i}].stiffness"
                    self._slider(gui, key, f"{spec['name']} {kind}", float(value))
                for name in BODY_KEYS:
                    if name in spec:
                        self._slider(gui, f"{table}[{i}].{name}", f"{spec['name']} {name}", float(spec[name]))
                self._model(gui, f"{table}[{i}].damping_model", f"{spec['name']} damping model",
                            spec.get("damping_model", "along"))
        for i, spec in enumerate(data.get("forces", [])):
            kind = spec["type"]
            values = dict(spec)
            if kind == "gravity" and "g" not in values:
                values["g"] = [0.0, -9.81, 0.0][:data["dim"]]
            if kind == "drag" and "wind" not in values:
                values["wind"] = [0.0] * data["dim"]
            for name, value in values.items():
                key, label = f"forces[{i}].{name}", f"{kind} {name}"
                if name in FIXED_KEYS or isinstance(value, bool):
                    continue
                if name == "damping_model":
                    self._model(gui, key, label, value)
                elif isinstance(value, (int, float)):
                    self._slider(gui, key, label, float(value))
                elif isinstance(value, list) and len(value) == data["dim"] and \
                        all(isinstance(c, (int, float)) for c in value):  # a vector (g, wind), not a list per particle
                    self._vector(gui, key, label, [float(c) for c in value])
        for i, spec in enumerate(data.get("colliders", [])):
            for name, (lo, hi) in COLLIDER_KEYS.items():
                value = float(spec.get(name, 0.0))
                handle = gui.add_slider(f"{spec['type']} {name}", lo, hi, 0.01, value)
                handle.on_update(self._setter(f"colliders[{i}].{name}"))

    def _setter(self, key: str, convert=float):
        return lambda e: _user(e) and self.app._command(self.session.set, key, convert(e.target.value))

    def _slider(self, gui, key: str, label: str, value: float) -> None:
        lo, hi, step = _range(abs(value))
        gui.add_slider(label, lo, hi, step, value).on_update(self._setter(key))

    def _model(self, gui, key: str, label: str, value: str) -> None:
        gui.add_dropdown(label, DAMPING_MODELS, initial_value=value).on_update(self._setter(key, str))

    def _vector(self, gui, key: str, label: str, values: list[float]) -> None:
        lo, hi, step = _vector_range(values)
        handles = [gui.add_slider(f"{label} {'xyz'[c]}", lo, hi, step, v) for c, v in enumerate(values)]

        def update(event) -> None:
            if _user(event):
                self.app._command(self.session.set, key, [float(h.value) for h in handles])
        for h in handles:
            h.on_update(update)

    def _save(self) -> None:
        paths = self.app._command(self.session.save, Path(self.folder.value))
        if paths is not None:
            self.app.message = "wrote " + ", ".join(map(str, paths))

    # ---- what the loop shows ----------------------------------------------------------------------------
    def show(self, frame: Frame, plot: bool) -> None:
        """Put ``frame`` on the page: the status line, the play button's label and (with ``plot``) the
        energy plot."""
        s = self.session
        speed = f"{frame.speed:.2f} x real time"
        behind = (f"; **behind wall time by {frame.lag_s + frame.behind_s:.2f} s**"
                  if frame.lag_s + frame.behind_s > 0.05 else "")
        lines = [f"t = {frame.t:.3f} s, {s.integrator.name}, dt = {s.dt:.3g} s, "
                 f"{'playing' if frame.playing else 'paused'}, {speed}{behind}",
                 f"energy: kinetic {frame.kinetic:.4g} J, potential {frame.potential:.4g} J, "
                 f"total {frame.kinetic + frame.potential:.4g} J"]
        if frame.divergence is not None:
            lines.append(f"**{frame.divergence}** Press Reset to start again.")
        text = "\n\n".join(lines)
        if self.status.content != text:
            self.status.content = text
        if self.error.content != self.app.message:
            self.error.content = self.app.message
        label = "Pause" if frame.playing else "Play"
        if self.play.label != label:
            self.play.label = label
        if plot and len(frame.energy[0]):
            t, ke, pe = (np.asarray(a, dtype=float) for a in frame.energy)
            self.energy.data = (t, ke, pe, ke + pe)
