"""Contact events as data: what the contact stage produces, the recorders store and the plots count."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: event kinds, the values of ``Events.kind``; KIND_NAMES[kind] is the kind's name
COLLISION, CONTACT, INTERFERENCE = 0, 1, 2
KIND_NAMES = ("collision", "contact", "interference")


@dataclass
class Events:
    """Contacts as data: one row per event. ``kind`` 0 = collision, 1 = contact, 2 = interference push-out;
    ``time`` the time of impact (the step's end for contact); ``impulse`` m dv, the change the collider made."""

    particle: np.ndarray
    collider: np.ndarray
    time: np.ndarray
    normal: np.ndarray
    impulse: np.ndarray
    kind: np.ndarray

    @classmethod
    def empty(cls, dim: int, writeable: bool = True) -> "Events":
        """No events, in ``dim`` dimensions; with read-only columns where not ``writeable`` (a shared value)."""
        out = cls(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros((0, dim)),
                  np.zeros((0, dim)), np.zeros(0, np.int8))
        for column in vars(out).values():
            column.flags.writeable = writeable
        return out

    @classmethod
    def concat(cls, items: list["Events"], dim: int) -> "Events":
        """The rows of ``items``, in order (empty, in ``dim`` dimensions, when there are none)."""
        if not items:
            return cls.empty(dim)
        return cls(*(np.concatenate([getattr(e, f) for e in items]) for f in
                     ("particle", "collider", "time", "normal", "impulse", "kind")))

    def __len__(self) -> int:
        return len(self.particle)

    def select(self, mask) -> "Events":
        """The rows where ``mask`` (a boolean array or indices) selects."""
        return Events(*(getattr(self, f)[mask] for f in
                        ("particle", "collider", "time", "normal", "impulse", "kind")))

    def only(self, kind: int) -> "Events":
        """The rows of one ``kind`` (0 collision, 1 contact, 2 interference push-out)."""
        return self.select(self.kind == kind)

    def without(self, kind: int) -> "Events":
        """The rows of every kind but ``kind``."""
        return self.select(self.kind != kind)

    def as_dict(self) -> dict:
        """The six columns by name: particle, collider, time (s), normal, impulse (kg m/s), kind."""
        return {"particle": self.particle, "collider": self.collider, "time": self.time, "normal": self.normal,
                "impulse": self.impulse, "kind": self.kind}
