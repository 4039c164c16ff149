"""Exceptions a user can cause. The CLI prints them without a traceback."""
from __future__ import annotations

import contextlib


class InertiaError(Exception):
    """Base class for every error inertia raises on purpose."""


class SceneError(InertiaError, ValueError):
    """A malformed scene or bad parameter: says what, where (file, key path, line) and how to fix it."""

    def __init__(self, message: str, *, key: str | None = None, file: str | None = None,
                 line: int | None = None):
        self.message = message
        self.key = key
        self.file = file
        self.line = line
        super().__init__(self._format())

    def _format(self) -> str:
        where = []
        if self.file:
            where.append(str(self.file) + (f":{self.line}" if self.line else ""))
        if self.key:
            where.append(self.key)
        return (": ".join(where) + ": " if where else "") + self.message

    def located(self, file: str | None) -> "SceneError":
        """The same error, naming the scene file it came from."""
        return SceneError(self.message, key=self.key, file=file, line=self.line)


@contextlib.contextmanager
def under_key(prefix: str):
    """Prefix the key of SceneErrors raised inside with ``prefix`` (``forces[2]`` + ``K``: ``forces[2].K``)."""
    try:
        yield
    except SceneError as exc:
        key = prefix if not exc.key else (exc.key if exc.key.startswith(prefix) else f"{prefix}.{exc.key}")
        raise SceneError(exc.message, key=key) from None


class DivergenceError(InertiaError, ArithmeticError):
    """The run blew up: non-finite values or energy growth by orders of magnitude."""

    def __init__(self, message: str, *, step: int, t: float, integrator: str, result=None):
        self.step = step
        self.t = t
        self.integrator = integrator
        #: the run up to the failure (inertia.simulation.RunResult), when the loop raised it
        self.result = result
        super().__init__(message)
