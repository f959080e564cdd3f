"""Deformable examples: cloth (2-D), plasticine (3-D) and rope (1-D), simulated in pybullet.

Each kind has the generator API of ``contact_net.core.synthesis.rigid``: ``generate(task) -> GenResult`` with a task
``{"kind": "cloth" | "plasticine" | "rope", "recipe": {...}, "seed": int, "count": int}`` and
``derive(record) -> Example``.

What is simulated (seed paper, section II.B and II.C; docs/REFERENCE.md §2)
----------------------------------------------------------------------
- **Cloth**: a square/towel or a T-shirt outline as a triangulated grid sheet (≤ 3500 vertices, one
  connected component), a pybullet mass-spring soft body. It is dropped flat onto the table from a few
  centimetres (the initial state); then one or two keypoints are grasped and either dragged along a random
  lifted path or folded across one of the garment's fold lines. Recorded: density, friction, stretch,
  bend and damping stiffness.
- **Plasticine**: a soft lump (a rounded, tapered, bent box) as a neo-Hookean tetrahedral volume. Its
  2048 surface points are K-means-clustered into 100 clusters; one cluster is pulled along one random
  displacement. ``applyExternalForce`` does nothing on soft bodies, so the cluster's mesh nodes are
  anchored to a kinematic gripper body that is moved. Recorded: friction, Young's modulus, Poisson ratio
  (and density). 100 examples per object by default.
- **Rope**: a chain of capsules joined by point-to-point constraints, laid on the table along a random
  smooth curve; one or two segments are grasped and moved (lifted, carried, put down).

The gripper follows a smooth (smoothstep-timed) polyline; the example's state is read while it is held
at its last waypoint after a short hold. Self-collision is off (a folded layer may sink through the layer
below onto the table; the motion field is unaffected in the plane).

What is stored (a :class:`~contact_net.core.record.Record`)
-----------------------------------------------------------
The recipe, seed, physical parameters and action in ``meta``; in ``arrays`` the simulated state at the
level of the simulation mesh, which is what makes the derivation cheap and exact:

====================  ===========================================================  ================
array                 content                                                      dtype
====================  ===========================================================  ================
``nodes_initial``     cloth/plasticine mesh nodes, initial state, world frame      int16 (n, 3)
``nodes_final``       the same after the action                                    int16 (n, 3)
``grasp_nodes``       grasped (anchored) mesh nodes                                int32 (g,)
``segments_*``        rope segment ``pos`` (int16 (s, 3)) and ``quat`` (int16 (s, 4))
                      for ``initial`` and ``final``
``grasp_segments``    grasped rope segments                                        int32 (g,)
``gripper_displacement``  per gripper, final minus initial position, metres        float32 (m, 3)
====================  ===========================================================  ================

Positions are fixed point with step :data:`POSITION_STEP_M` = 2⁻¹⁴ m (61 µm, range ±2 m, exact in float32);
quaternions (x, y, z, w) with step 1/32767. A cloth of 300 nodes stores 3.6 kB, a plasticine lump of 125
nodes 1.5 kB, a rope of 24 segments 0.7 kB, plus a few hundred bytes of JSON.

How an :class:`Example` is derived (deterministic, no simulation)
-----------------------------------------------------------------
The recipe rebuilds the mesh (or the rope's capsules); 2048 surface points are fixed per recipe as
barycentric coordinates on the rest mesh (area-uniform candidates, then farthest-point sampling) and
interpolated on the initial and final node positions: ``points`` = initial, ``motion`` = final − initial.
The object frame is the world frame (z up, table at z = 0) translated to the initial state's centre of
mass (area centroid of the sheet, volume centroid of the tets, mean of the equal-mass segments). Normals
are interpolated vertex normals (up for a flat cloth, outward for the volume, radial for the rope).
Contacts are the cloud points nearest to the grasped points (up to 4); ``contact_forces`` are their
grippers' displacements (metres). Heatmap and force map are those of the rigid examples
(:mod:`contact_net.core.surface`: graph-geodesic Gaussian per contact on the k-NN graph, σ = longest
bounding-box edge / 25, max over contacts; each point gets its dominant contact's displacement times that
kernel, scaled to a largest norm of 1, never NaN). Region mask: all ones; ``region_id``: the 100 K-means
clusters for plasticine (``surface.compute_regions`` on the rest shape), -1 (none) otherwise. Surface
samples and clusters depend only on the recipe and are cached in memory per process.

Modules
-------
:mod:`.cloth`, :mod:`.plasticine` and :mod:`.rope` each hold one kind: its physical parameters, recipe
sampler, geometry, ``simulate(world, recipe, seed) -> Record`` and ``derive(record) -> Example``;
:mod:`.simulation` the pybullet world and checks they share, :mod:`.derivation` the shared derivation,
:mod:`.common` versions, hands and the fixed-point encoding. This module is the generator API.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from contact_net.core.example import Example
from contact_net.core.record import GenResult, Record
from contact_net.core.synthesis.deformable import cloth, plasticine, rope
from contact_net.core.synthesis.deformable.cloth import ClothPhysics
from contact_net.core.synthesis.deformable.common import DERIVE_VERSION, HANDS, POSITION_STEP_M, recipe_key
from contact_net.core.synthesis.deformable.plasticine import PlasticinePhysics
from contact_net.core.synthesis.deformable.rope import RopePhysics
from contact_net.core.synthesis.deformable.simulation import Rejected, World

__all__ = [
    "DERIVE_VERSION",
    "HANDS",
    "KINDS",
    "POSITION_STEP_M",
    "ClothPhysics",
    "PlasticinePhysics",
    "RopePhysics",
    "derive",
    "generate",
    "recipe_key",
    "sample_recipes",
]

KINDS = ("cloth", "plasticine", "rope")
_MAX_ATTEMPT_FACTOR = 3  # attempts per requested example before a task gives up
_KIND_MODULES = {"cloth": cloth, "plasticine": plasticine, "rope": rope}  # each: sample_recipe, simulate, derive
_SEED_TAG = {"cloth": 1, "plasticine": 2, "rope": 3}


def sample_recipes(kind: str, rng: np.random.Generator, n: int) -> list[dict[str, Any]]:
    """``n`` object recipes of a deformable ``kind`` (each a JSON-able dict that rebuilds its mesh)."""
    if kind not in _KIND_MODULES:
        raise KeyError(f"unknown deformable kind {kind!r}; kinds are {KINDS}")
    return [_KIND_MODULES[kind].sample_recipe(rng) for _ in range(n)]


def generate(task: dict[str, Any]) -> GenResult:
    """Simulate ``task["count"]`` examples of one deformable object (``task["recipe"]``).

    Attempt ``i`` is seeded by ``(task["seed"], i)``; attempts stop at ``count`` kept examples or after
    ``3 × count`` attempts, so a task's output depends on the task alone. ``stats`` counts ``attempted``,
    ``kept`` and each rejection reason (``unstable``, ``not_flat``, ``penetration``, ``anchor_slip``,
    ``small_motion``, ``out_of_range``, ``bad_initial``).
    """
    kind = task["kind"]
    if kind not in _KIND_MODULES:
        raise KeyError(f"deformable.generate: unknown kind {kind!r}; kinds are {KINDS}")
    count = int(task["count"])
    stats: dict[str, int] = {"attempted": 0, "kept": 0}
    records: list[Record] = []
    world = World()
    try:
        for attempt in range(_MAX_ATTEMPT_FACTOR * count):
            if len(records) == count:
                break
            seed = int(np.random.SeedSequence([int(task["seed"]), _SEED_TAG[kind], attempt]).generate_state(1)[0])
            stats["attempted"] += 1
            try:
                record = _KIND_MODULES[kind].simulate(world, task["recipe"], seed)
            except Rejected as exc:
                stats[exc.reason] = stats.get(exc.reason, 0) + 1
                continue
            except ValueError as exc:  # the int16 encoding's range
                if "±2 m" not in str(exc):
                    raise
                stats["out_of_range"] = stats.get("out_of_range", 0) + 1
                continue
            record.meta["task_seed"] = int(task["seed"])
            record.meta["attempt"] = attempt
            records.append(record)
            stats["kept"] += 1
    finally:
        world.close()
    return GenResult(records, stats)


def derive(record: Record) -> Example:
    """The full :class:`Example` of a deformable record (deterministic; no simulation)."""
    if record.kind not in _KIND_MODULES:
        raise KeyError(f"deformable.derive: unknown kind {record.kind!r}; kinds are {KINDS}")
    return _KIND_MODULES[record.kind].derive(record)
