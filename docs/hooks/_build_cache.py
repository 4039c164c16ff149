"""What the docs hooks share: the cache folder under build/ and the key that says when a cached result is stale."""
from __future__ import annotations

import hashlib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CACHE = ROOT / "build" / "docs"


def source_key(*inputs: Path) -> str:
    """A hash of the given files and of every file of src/inertia: a cached result made from them is current
    while this key is unchanged."""
    h = hashlib.sha256()
    for path in [*inputs, *sorted((ROOT / "src" / "inertia").rglob("*.py"))]:
        h.update(path.read_bytes())
    return h.hexdigest()[:16]
