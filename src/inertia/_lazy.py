"""Names a package loads from its submodules on first use (PEP 562), so importing the package stays cheap."""
from __future__ import annotations

import importlib
from collections.abc import Callable


def lazy(package: str, namespace: dict, table: dict[str, str]) -> tuple[Callable[[str], object],
                                                                         Callable[[], list[str]]]:
    """The ``__getattr__`` and ``__dir__`` of a package whose names load from their submodules on first use.

    A name of ``table`` is imported from its submodule, any other name as a submodule of the package itself
    (``inertia.trajectory``); either is then kept in ``namespace``, so it is looked up once.

    Args:
        package: the package's ``__name__``.
        namespace: the package's ``globals()``.
        table: public name -> the submodule (relative to the package, without the dot) that defines it.

    Returns:
        (``__getattr__``, ``__dir__``) for the package's module scope; ``__dir__`` lists the table's names
        beside what is already loaded.
    """

    def __getattr__(name: str):
        if name in table:
            value = getattr(importlib.import_module(f".{table[name]}", package), name)
        else:
            try:
                value = importlib.import_module(f".{name}", package)
            except ModuleNotFoundError as exc:
                if exc.name != f"{package}.{name}":
                    raise
                raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(table))

    return __getattr__, __dir__
