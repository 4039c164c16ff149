"""Atomic writes: a file is written under a temporary sibling name and replaces its target only when the
writing succeeded, so a failed or interrupted write leaves whatever the user had untouched.

    with atomic_path(out / "summary.json") as tmp:
        tmp.write_text(text)
"""
from __future__ import annotations

import os
from pathlib import Path


class atomic_path:  # noqa: N801 (a context manager, named like contextlib's)
    """The temporary sibling ``part`` of ``path``: ``NAME.part``, or ``STEM.part.SUFFIX`` with ``keep_suffix``
    (for writers such as ffmpeg, Pillow, matplotlib and USD that take the format from the file name).

    ``with atomic_path(path) as tmp:`` yields ``tmp``; it replaces ``path`` when the block succeeds and is
    removed on any exception (KeyboardInterrupt included). A writer that outlives one block (a recorder)
    calls ``commit`` or ``discard`` itself."""

    def __init__(self, path, keep_suffix: bool = False):
        self.path = Path(path)
        name = f"{self.path.stem}.part{self.path.suffix}" if keep_suffix else f"{self.path.name}.part"
        self.part = self.path.with_name(name)

    def commit(self) -> Path:
        """Replace ``path`` with the finished temporary; returns ``path``."""
        os.replace(self.part, self.path)
        return self.path

    def discard(self) -> None:
        """Remove the temporary if it exists; ``path`` stays as it was."""
        self.part.unlink(missing_ok=True)

    def __enter__(self) -> Path:
        return self.part

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            self.commit()
        else:
            self.discard()
        return False
