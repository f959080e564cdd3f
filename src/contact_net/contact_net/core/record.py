"""What data synthesis stores per example (:class:`Record`) and returns per task (:class:`GenResult`).

A record is small on purpose: a JSON-able ``meta`` (the recipe, scale, hand, seeds, friction, palm pose, joint
positions by name, ...) and a few tiny arrays (contact indices into the derived cloud, contact points,
forces, the wrench); everything else of an :class:`~contact_net.core.example.Example` (cloud, normals,
regions, heatmaps, motion) is derived from it deterministically (``contact_net.core.synthesis.rigid.derive``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class Record:
    """One stored example.

    ``kind``: the object type (``"rigid"``, ...). ``meta``: JSON-able. ``arrays`` (rigid):
    ``contact_indices`` int16 (k,) into the derived 2048-point cloud; ``contact_points`` float32 (k, 3), m,
    object frame; ``forces`` float32 (k, 3), N, object frame (pushing on the object); ``wrench`` float32 (6,),
    [F (N), τ (N m) about the object-frame origin = centre of mass].
    """

    kind: str
    meta: dict[str, Any]
    arrays: dict[str, np.ndarray]

    def nbytes(self) -> int:
        """Bytes of the arrays (the meta is stored as JSON next to them)."""
        return int(sum(a.nbytes for a in self.arrays.values()))

    def meta_json(self) -> str:
        return json.dumps(self.meta, sort_keys=True, separators=(",", ":"))

    def equals(self, other: Record) -> bool:
        """Same kind, meta and arrays (dtypes and values)."""
        return (self.kind == other.kind and self.meta_json() == other.meta_json()
                and self.arrays.keys() == other.arrays.keys()
                and all(self.arrays[k].dtype == other.arrays[k].dtype
                        and np.array_equal(self.arrays[k], other.arrays[k]) for k in self.arrays))


@dataclass
class GenResult:
    """The records of one generation task and its counters: ``attempted``, ``kept`` and one counter per
    rejection reason (named by the generator, e.g. ``palm_collision``, ``validation_failed``)."""

    records: list[Record] = field(default_factory=list)
    stats: dict[str, int] = field(default_factory=dict)

    def count(self, key: str, n: int = 1) -> None:
        self.stats[key] = self.stats.get(key, 0) + n
