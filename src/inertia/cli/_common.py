"""What the commands share: exit codes, argument types, the integrator option, output paths, consent."""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from ..errors import InertiaError, SceneError

EXIT_OK, EXIT_BAD_INPUT, EXIT_DIVERGED = 0, 2, 3
EXIT_PIPE = 128 + 13  # what a shell reports for a process ended by SIGPIPE


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # usage errors are bad input too
        self.print_usage(sys.stderr)
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def _positive(text: str) -> float:
    """argparse type: a positive finite number (the option is named in argparse's message)."""
    try:
        z = float(text)
    except ValueError:
        z = math.nan
    if not (math.isfinite(z) and z > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return z


def _count(text: str) -> int:
    try:
        k = int(text)
    except ValueError:
        k = -1
    if k < 0:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 0, got {text!r}")
    return k


def _dt(text: str) -> float | str:
    """argparse type for --dt: a positive number or "auto", as ``dt`` in a scene's [run] table."""
    if text.strip().lower() == "auto":
        return "auto"
    try:
        return _positive(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected a positive number or auto, got {text!r}") from None


def _option_value(text: str):
    """A parameter value from the command line, read as TOML (0.3, 1e-3, true, "word"); a bare word that is
    not TOML is a string (preset=fox_goodwin)."""
    import tomllib
    try:
        return tomllib.loads(f"value = {text}")["value"]
    except tomllib.TOMLDecodeError:
        return text


def _parse_integrator(text: str, where: str):
    """The integrator spec of ``NAME`` or ``NAME:KEY=VALUE,...`` (a name or a scene's integrator table),
    checked here so that a bad name or value is blamed on ``where`` (the option), not on the scene file."""
    from ..integrators import make_integrator
    name, colon, rest = (part.strip() for part in text.partition(":"))
    if not name:
        raise SceneError(f"expected NAME or NAME:KEY=VALUE,..., got {text!r}", key=where)
    spec: str | dict = name
    if colon:
        spec = {"name": name}
        for item in rest.split(","):
            key, eq, value = (part.strip() for part in item.partition("="))
            if not (key and eq and value) or key == "name":
                raise SceneError(f"expected KEY=VALUE after {name}:, got {item.strip()!r}", key=where)
            if key in spec:
                raise SceneError(f"{key} is given twice", key=where)
            spec[key] = _option_value(value)
    try:
        make_integrator(spec)
    except SceneError as exc:
        raise SceneError(exc.message, key=where) from None
    return spec


def _output(path: Path, folder: bool, given: bool) -> Path:
    """An output path checked before anything is written: a folder output must not be an existing file (nor
    lie under one), a file output must not be an existing folder."""
    where = "-o: " if given else ""
    if not folder and path.is_dir():
        raise InertiaError(f"{where}{path} is a folder, not a file; name the file to write")
    for p in (path, *path.parents) if folder else path.parents:
        if p.exists():
            if not p.is_dir():
                raise InertiaError(f"{where}{p} is a file, not a folder" + (f" (in {path})" if p != path else ""))
            break
    return path


def _allow_python(parser: argparse.ArgumentParser) -> None:
    """The consent a scene's ``type = "python"`` forces need to import their module (they run code)."""
    parser.add_argument("--allow-python", action="store_true",
                        help='let the scene\'s type = "python" forces import and run their module')
