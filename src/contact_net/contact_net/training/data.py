"""The training data: hand clouds, endless resumable batches, network tensors, and the object-level split."""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any

import numpy as np

from contact_net.core.example import Example
from contact_net.core.hand_clouds import hand_cloud
from contact_net.core.network.config import NetConfig, TrainConfig

HandCloudFn = Callable[[str], np.ndarray]
PER_POINT_FIELDS = ("points", "normals", "region_id", "region_mask", "motion", "heatmap", "forcemap")


def default_hand_cloud(name: str) -> np.ndarray:
    """The (2048, 6) cloud of a named hand (``contact_description.hands``)."""
    return np.asarray(hand_cloud(name), dtype=np.float32)


class HandCache:
    """Memoised hand-cloud lookups (each hand's cloud is read once)."""

    def __init__(self, fn: HandCloudFn | None = None):
        self.fn = fn or default_hand_cloud
        self._cache: dict[str, np.ndarray] = {}

    def __call__(self, name: str) -> np.ndarray:
        if name not in self._cache:
            cloud = np.asarray(self.fn(name), dtype=np.float32)
            if cloud.ndim != 2 or cloud.shape[1] != 6:
                raise ValueError(f"hand cloud {name!r} has shape {cloud.shape}, expected (N, 6)")
            self._cache[name] = cloud
        return self._cache[name]


class BatchStream:
    """Endless batches from a re-iterable of Examples, epoch after epoch, with a resumable position.

    The position is ``(epoch, offset)``: examples consumed in the current epoch. Restoring re-opens the epoch
    (calling ``data.set_epoch(epoch)`` when the data has it, e.g. to reshuffle) and skips ``offset`` examples.
    """

    def __init__(self, data: Iterable[Example], batch_size: int):
        self.data, self.batch_size = data, batch_size
        self.epoch, self.offset = 0, 0
        self._it: Iterator[Example] | None = None

    def state(self) -> dict[str, int]:
        return {"epoch": self.epoch, "offset": self.offset}

    def restore(self, state: dict[str, Any]) -> None:
        self.epoch, skip = int(state.get("epoch", 0)), int(state.get("offset", 0))
        self._open()
        for _ in range(skip):
            next(self._it)
        self.offset = skip

    def _open(self) -> None:
        if hasattr(self.data, "set_epoch"):
            self.data.set_epoch(self.epoch)
        self._it = iter(self.data)

    def next_batch(self) -> list[Example]:
        if self._it is None:
            self._open()
        batch: list[Example] = []
        empty_epochs = 0
        while len(batch) < self.batch_size:
            try:
                batch.append(next(self._it))
                self.offset += 1
                empty_epochs = 0
            except StopIteration:
                if self.offset == 0:
                    empty_epochs += 1
                    if empty_epochs > 1:
                        raise ValueError("the training data yields no examples") from None
                self.epoch, self.offset = self.epoch + 1, 0
                self._open()
        return batch


def resample_indices(n: int, target: int, rng: np.random.Generator) -> np.ndarray:
    """Indices (target,) into n points: a random subset when n > target, all points plus random repeats else."""
    if n >= target:
        return np.sort(rng.choice(n, size=target, replace=False)) if n > target else np.arange(n)
    return np.concatenate([np.arange(n), rng.choice(n, size=target - n, replace=True)])


def prepare_batch(examples: Sequence[Example], hands: HandCloudFn, net: NetConfig, train: TrainConfig,
                  rng: np.random.Generator, device: Any = "cpu", augment: bool = True) -> dict[str, Any]:
    """Examples → network tensors: ``obj (B, N, 25)``, ``heat (B, N)``, ``force (B, N, 3)``, the distinct hand
    clouds ``hand (H, Nh, 6)`` and ``hand_index (B,)`` (which hand each example uses).

    With ``augment``: a rigid example is cut to one camera's view with ``partial_view_prob``
    (:func:`partial_view`), the ground-truth heatmap becomes the contact hint in ``hint_prob`` of the examples, a
    rigid example's region mask is replaced by all ones with ``region_all_ones_prob``, and every physical
    property is marked absent with ``physics_dropout``.
    """
    import torch  # with the network, only when batches are made: this module is also the CLI's data side

    from contact_net.core.network.model import encode_inputs

    objs, heats, forces = [], [], []
    hand_names: list[str] = []
    hand_index = []
    for ex in examples:
        if augment and ex.object_type == "rigid" and train.partial_view_prob > 0 \
                and rng.random() < train.partial_view_prob:
            ex = partial_view(ex, rng, train.partial_view_distance)
        if ex.num_points != net.num_points:
            ex = subset(ex, resample_indices(ex.num_points, net.num_points, rng))
        hint = ex.heatmap if augment and rng.random() < train.hint_prob else None
        if augment and ex.object_type == "rigid" and rng.random() < train.region_all_ones_prob:
            ex = with_arrays(ex, region_mask=np.ones(ex.num_points, np.uint8))
        if augment and rng.random() < train.physics_dropout:
            ex = with_arrays(ex, physics=np.full_like(ex.physics, np.nan))
        objs.append(encode_inputs(ex, net, hint=hint).channels)
        if ex.hand not in hand_names:
            hand_names.append(ex.hand)
        hand_index.append(hand_names.index(ex.hand))
        heats.append(ex.heatmap)
        forces.append(ex.forcemap)

    def t(arrays: list[np.ndarray]) -> torch.Tensor:
        return torch.from_numpy(np.stack(arrays).astype(np.float32)).to(device)

    return {"obj": t(objs), "hand": t([hands(name) for name in hand_names]), "heat": t(heats), "force": t(forces),
            "hand_index": torch.tensor(hand_index, dtype=torch.long, device=device)}


def visible_indices(points: np.ndarray, normals: np.ndarray, camera: np.ndarray) -> np.ndarray:
    """Indices of the points (m) a pinhole camera at ``camera`` (3,) sees: Open3D's hidden-point removal (Katz et
    al. 2007) over the cloud, keeping only points whose outward normal faces the camera."""
    import open3d as o3d

    pts = np.asarray(points, dtype=np.float64)
    cam = np.asarray(camera, dtype=np.float64)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    dist = float(np.linalg.norm(pts - cam, axis=1).max())
    _, idx = cloud.hidden_point_removal(cam, 100.0 * dist)
    idx = np.sort(np.asarray(idx, dtype=np.int64))
    facing = ((cam - pts[idx]) * np.asarray(normals, dtype=np.float64)[idx]).sum(1) > 0
    return idx[facing]


def partial_view(ex: Example, rng: np.random.Generator, distance: tuple[float, float] = (2.0, 4.0),
                 tries: int = 4, min_points: int = 64) -> Example:
    """The example as one camera sees it: the points visible (:func:`visible_indices`) from a viewpoint in a
    uniformly random direction from the cloud's centroid, at ``distance`` × the cloud's radius (largest distance
    from the centroid). Contacts out of view are dropped; the view is re-drawn (up to ``tries`` times) until at
    least one contact and ``min_points`` points are visible, else the example is returned whole."""
    pts = np.asarray(ex.points, dtype=np.float64)
    centre = pts.mean(axis=0)
    radius = float(np.linalg.norm(pts - centre, axis=1).max())
    contacts = ex.contacts
    for _ in range(tries):
        direction = rng.normal(size=3)
        direction /= max(float(np.linalg.norm(direction)), 1e-12)
        camera = centre + direction * radius * rng.uniform(*distance)
        idx = visible_indices(pts, ex.normals, camera)
        if len(idx) >= min_points and (len(contacts) == 0 or np.isin(contacts, idx).any()):
            return subset(ex, idx)
    return ex


def subset(ex: Example, idx: np.ndarray) -> Example:
    """The example restricted to points ``idx`` (contacts re-indexed; contacts not kept are dropped)."""
    remap = np.full(ex.num_points, -1, np.int64)
    remap[idx[::-1]] = np.arange(len(idx))[::-1]  # first occurrence wins
    contacts = np.array([remap[c] if c >= 0 else -1 for c in ex.contact_indices], np.int32)
    values = {k: getattr(ex, k)[idx] for k in PER_POINT_FIELDS}
    return Example(object_type=ex.object_type, hand=ex.hand, physics=ex.physics, contact_indices=contacts,
                   contact_forces=ex.contact_forces, wrench=ex.wrench, source=ex.source, **values)


def with_arrays(ex: Example, **arrays: np.ndarray) -> Example:
    values = {**ex.arrays(), **arrays}
    return Example(object_type=ex.object_type, hand=ex.hand, source=ex.source, **values)


def object_key(ex: Example) -> str:
    """The identity of an example's object, for held-out splits, from its ``source``.

    Rigid sources read ``family:recipe_seed@scale/hand/...`` (the object is ``family:recipe_seed``, whatever its
    scale or hand), deformable ones ``kind:object_id:seed`` (the object is ``kind:object_id``). Without a source,
    a hash of the rounded cloud.
    """
    if not ex.source:
        return hashlib.sha1(np.round(ex.points, 4).tobytes()).hexdigest()
    head = ex.source.split("@", 1)[0]
    if "@" not in ex.source and head.count(":") >= 2:
        head = head.rsplit(":", 1)[0]
    return head


def is_held_out(key: str, val_fraction: float, seed: int = 0) -> bool:
    """Deterministic object-level split: a key is held out with probability ``val_fraction``."""
    h = int.from_bytes(hashlib.sha1(f"{seed}:{key}".encode()).digest()[:8], "little")
    return (h / 2**64) < val_fraction


class ObjectSplit:
    """A re-iterable view of ``data`` with only the training (or only the held-out) objects."""

    def __init__(self, data: Iterable[Example], held_out: bool, val_fraction: float, seed: int = 0):
        self.data, self.held_out, self.val_fraction, self.seed = data, held_out, val_fraction, seed

    def set_epoch(self, epoch: int) -> None:
        if hasattr(self.data, "set_epoch"):
            self.data.set_epoch(epoch)

    def __iter__(self) -> Iterator[Example]:
        for ex in self.data:
            if is_held_out(object_key(ex), self.val_fraction, self.seed) == self.held_out:
                yield ex
