"""Exceptions a user can cause. The CLI prints them without a traceback."""
from __future__ import annotations

import contextlib

#: a report of several mistakes lists this many (and says how many more there are)
MAX_LISTED = 20


class InertiaError(Exception):
    """Base class for every error inertia raises on purpose."""


class SceneError(InertiaError, ValueError):
    """A malformed scene or bad parameter: says what, where (file, key path, line) and how to fix it.

    Args:
        message: what is wrong and how to fix it.
        key: the key path in the scene (``forces[2].K``).
        file: the scene file.
        line: the line of the key in the file.
        errors: the mistakes of a report of several (each a SceneError), () for one.
    """

    def __init__(self, message: str, *, key: str | None = None, file: str | None = None,
                 line: int | None = None, errors: tuple["SceneError", ...] = ()):
        self.message = message
        self.key = key
        self.file = file
        self.line = line
        #: the mistakes of a report of several (each a SceneError with its own key and line); () for one
        self.errors = tuple(errors)
        super().__init__(self._format())

    @classmethod
    def several(cls, errors: list["SceneError"]) -> "SceneError":
        """One error reporting every mistake of ``errors``, in the given order: the first's key, file and line,
        and a message of one ``FILE:LINE: KEY: message`` line each (the error itself when there is one), the
        first MAX_LISTED of them and how many more."""
        if len(errors) == 1:
            return errors[0]
        first = errors[0]
        listing = "\n".join("  " + str(e) for e in errors[:MAX_LISTED])
        if len(errors) > MAX_LISTED:
            listing += f"\n  ... and {len(errors) - MAX_LISTED} more"
        return cls(f"{len(errors)} mistakes in the scene:\n{listing}", key=first.key, file=first.file,
                   line=first.line, errors=tuple(errors))

    def _format(self) -> str:
        if self.errors:
            return self.message  # each listed mistake names its own place
        where = []
        if self.file:
            where.append(str(self.file) + (f":{self.line}" if self.line else ""))
        if self.key:
            where.append(self.key)
        return (": ".join(where) + ": " if where else "") + self.message

    def located(self, file: str | None) -> "SceneError":
        """The same error, naming the scene file it came from."""
        if self.errors:
            return SceneError.several([e.located(file) for e in self.errors])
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
    """The run blew up: non-finite values or energy growth by orders of magnitude.

    Args:
        message: where, and how the energy grew, with the likely cause (a step above a stability limit).
        step: the step at which it was detected.
        t: the time then, s.
        integrator: the integrator's name.
        result: the run up to the failure (``inertia.simulation.RunResult``), when the loop raised it.
    """

    def __init__(self, message: str, *, step: int, t: float, integrator: str, result=None):
        self.step = step
        self.t = t
        self.integrator = integrator
        #: the run up to the failure (inertia.simulation.RunResult), when the loop raised it
        self.result = result
        super().__init__(message)
