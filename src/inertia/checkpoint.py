"""What a run needs to continue exactly from a recorded frame, as a value, and its HDF5 form.

A ``Checkpoint`` holds the whole evolving state of the loop at a frame: the State (t, x, v and what the
method carries), the step controller, the step and counter totals, the contact stage's counts, the divergence
monitor's reference energy and what the implicit solver carries from step to step (its warm starts). A run
continued from it repeats the uninterrupted run bit for bit.

The solver's frozen arrays (read-only through every array they view, such as PARDISO's analysed matrix, which
changes only with a new analysis) are kept beside the slots, in ``kept/``, under a digest of their contents:
written once and named by both slots while they do not change; a dataset there that no complete slot names is
deleted. The other arrays are rewritten in place in each slot."""
from __future__ import annotations

import hashlib
import json
import weakref
from dataclasses import dataclass

import numpy as np

from .system import State

#: the layout of a checkpoint group; a file with another is refused
CHECKPOINT_VERSION = 2


@dataclass
class Checkpoint:
    """The loop's state at recorded frame ``frame`` (module docstring)."""

    frame: int
    state: State
    control: dict
    steps: int
    stats: dict
    contact: dict | None
    monitor: tuple[float, float]
    solver: dict

    def write(self, group) -> None:
        """Into an HDF5 group (a slot: ``checkpoint/a`` or ``checkpoint/b``), overwriting an earlier checkpoint's
        datasets in place where their shapes match (the file does not grow from checkpoint to checkpoint), the
        solver's arrays into the slots' shared ``kept/`` (module docstring); ``complete`` is false while it is
        written, and ``kept/`` loses nothing the other slot names."""
        group.attrs["complete"] = False
        group.attrs["version"] = CHECKPOINT_VERSION
        group.attrs["frame"] = self.frame
        group.attrs["t"] = self.state.t
        scalars, arrays = _split(self.solver)
        kept = _keep(group.parent, {k: a for k, a in arrays.items() if _frozen(a)})
        carried_scalars, carried_arrays = _split(self.state.carried)
        meta = json.dumps({"control": self.control, "steps": self.steps, "stats": self.stats,
                           "contact": self.contact, "monitor": list(self.monitor), "solver": scalars,
                           "kept": kept, "carried": carried_scalars}).encode()
        # the scalars as bytes in a dataset padded to a power of two, rewritten in place (a rewritten string
        # attribute would take new file space at every checkpoint)
        group.attrs["meta_length"] = len(meta)
        padded = np.zeros(max(4096, 1 << (len(meta) - 1).bit_length()), np.uint8)
        padded[:len(meta)] = np.frombuffer(meta, np.uint8)
        wanted = {"meta": padded, "x": self.state.x, "v": self.state.v,
                  **{f"carried/{k}": a for k, a in carried_arrays.items()},
                  **{f"solver/{k}": a for k, a in arrays.items() if k not in kept}}
        for prefix in ("carried", "solver"):
            for key in list(group.get(prefix, {})):
                if f"{prefix}/{key}" not in wanted:
                    del group[f"{prefix}/{key}"]
        for name, value in wanted.items():
            value = np.asarray(value)
            old = group.get(name)
            if old is not None and old.shape == value.shape and old.dtype == value.dtype:
                old[...] = value
            else:
                if old is not None:
                    del group[name]
                group.create_dataset(name, data=value)
        group.file.flush()
        group.attrs["complete"] = True
        if len(group.parent.get("kept", ())) > len(set(kept.values())):  # some are this slot's no longer
            _forget_unnamed(group.parent)

    @classmethod
    def read(cls, group) -> "Checkpoint":
        """The checkpoint written into the HDF5 ``group`` by ``write``."""
        meta = _meta(group)
        carried = dict(meta["carried"])
        carried.update({k: group[f"carried/{k}"][()] for k in group.get("carried", {})})
        solver = dict(meta["solver"])
        solver.update({k: group[f"solver/{k}"][()] for k in group.get("solver", {})})
        solver.update({k: group.parent[f"kept/{digest}"][()] for k, digest in meta["kept"].items()})
        state = State(float(group.attrs["t"]), group["x"][()], group["v"][()], carried)
        return cls(int(group.attrs["frame"]), state, meta["control"], meta["steps"], meta["stats"],
                   meta["contact"], tuple(meta["monitor"]), solver)


def _split(items: dict) -> tuple[dict, dict]:
    """(JSON scalars, arrays) of a flat dict."""
    scalars = {k: v for k, v in items.items() if not isinstance(v, np.ndarray)}
    arrays = {k: v for k, v in items.items() if isinstance(v, np.ndarray)}
    return scalars, arrays


def _meta(group) -> dict:
    """The JSON scalars of the slot ``group``."""
    return json.loads(group["meta"][:int(group.attrs["meta_length"])].tobytes())


#: id -> (weak reference, digest) of the frozen arrays digested so far (they do not change: digested once)
_digests: dict[int, tuple[weakref.ref, str]] = {}


def freeze(a: np.ndarray) -> None:
    """Make ``a`` and every array it views read-only, so that a checkpoint may store it once (``_frozen``)."""
    while isinstance(a, np.ndarray):
        a.flags.writeable = False
        a = a.base


def _frozen(a: np.ndarray) -> bool:
    """Whether ``a`` and every array it views are read-only, so that its values cannot change."""
    while isinstance(a, np.ndarray):
        if a.flags.writeable:
            return False
        a = a.base
    return a is None


def _digest(a: np.ndarray) -> str:
    """A digest of ``a``'s dtype, shape and values, computed once per frozen array (``_frozen``)."""
    key = id(a)
    hit = _digests.get(key)
    if hit is not None and hit[0]() is a:
        return hit[1]
    h = hashlib.blake2b(f"{a.dtype.str}{a.shape}".encode(), digest_size=16)
    h.update(np.ascontiguousarray(a).data)
    digest = h.hexdigest()

    def forget(ref, key=key):
        if _digests.get(key, (None,))[0] is ref:
            del _digests[key]
    _digests[key] = (weakref.ref(a, forget), digest)
    return digest


def _keep(parent, arrays: dict) -> dict:
    """{name: digest} of ``arrays``, each written into ``parent``'s ``kept/`` unless it is there already."""
    names = {}
    for name, a in arrays.items():
        digest = names[name] = _digest(a)
        if f"kept/{digest}" not in parent:
            parent.create_dataset(f"kept/{digest}", data=a)
    return names


def _forget_unnamed(parent) -> None:
    """Delete the datasets of ``parent``'s ``kept/`` that no complete slot names."""
    if "kept" not in parent:
        return
    named = set()
    for g in _complete_slots(parent):
        named.update(_meta(g)["kept"].values())
    for digest in list(parent["kept"]):
        if digest not in named:
            del parent[f"kept/{digest}"]


def _complete_slots(parent, version: int = CHECKPOINT_VERSION) -> list:
    """The slots of the checkpoint group ``parent`` that are complete and of layout ``version``."""
    slots = [parent.get(slot) for slot in ("a", "b")]
    return [g for g in slots if g is not None and g.attrs.get("complete", False) and g.attrs.get("version") == version]


def older_layouts(file) -> list[int]:
    """The layouts of an open trajectory file's complete checkpoints that this inertia does not read."""
    slots = [file.get(f"checkpoint/{slot}") for slot in ("a", "b")]
    return sorted({int(g.attrs.get("version", 0)) for g in slots if g is not None and g.attrs.get("complete", False)
                   and g.attrs.get("version") != CHECKPOINT_VERSION})


def latest(file) -> Checkpoint | None:
    """The complete checkpoint of the latest frame in an open trajectory file (two slots, written in turn, so
    that one is always complete), or None."""
    slots = _complete_slots(file["checkpoint"]) if "checkpoint" in file else []
    best = max(slots, key=lambda g: g.attrs["frame"], default=None)
    return None if best is None else Checkpoint.read(best)
