"""Contact prediction for one object cloud: the network, contact selection, and contact forces (ROS-free).

:class:`ContactPredictor` answers a :class:`ContactQuery` (an object cloud of any size with normals, a hand
name, a target motion, a region mask, the object type and physical properties) with K proposals, each a
per-point contact heatmap and force map mapped back onto the *input* points, the contacts selected on it, and
the forces at those contacts:

1. validation (bad input raises :class:`~contact_common.errors.ContactError` with a code);
2. resampling to the network's 2048 points (seeded), keeping the index map back to the input;
3. the network: the object/hand encoders once, the decoders for K standard-normal latent samples in one batch;
4. contact selection inside the region mask. Rigid (and articulated) objects, ``selection="wrench"`` (the
   default): ``NMSConfig.candidates`` points spread over the hottest decile of each heatmap
   (:func:`select_candidates`, farthest-point sampling), among which :func:`greedy_contacts` picks the few
   whose linearised friction pyramids realise the step-5 wrench best (forward selection by the non-negative
   least-squares residual, :func:`pyramid_residual`); ``selection="nms"``: the ``max_contacts`` hottest
   peaks of a non-maximum suppression (:func:`select_contacts`, docs/REFERENCE.md §3.1, radius halving until
   enough peaks), as the original; ``selection="random"`` (an
   ablation for ``bench/contact_net.py``): the same greedy selection over as many uniformly random points
   of the region (the heatmap only orders them). Deformables: the NMS peaks, whatever ``selection`` says;
5. rigid (and articulated) objects: the wrench implied by the motion (:func:`~contact_net.core.example.
   wrench_from_motion`, about the hull centroid) distributed over the contacts by a friction-cone convex
   program (:class:`~contact_geometry.wrench.FrictionConeProgram`), whose residual says how well the contacts
   can realise it (and ranks the proposals); deformables: the force map's vector at each contact, scaled by the
   local target displacement.

Frames and units: everything the caller gives and gets back is in the caller's frame, in metres and newtons.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from contact_common.errors import ContactError
from contact_geometry.mass import hull_centroid_inertia
from contact_geometry.wrench import (
    ForceSolution,
    FrictionConeProgram,
    greedy_contacts,
    pyramid_generators,
    pyramid_solution,
    unit_wrench,
)
from contact_net.core.example import MASS, OBJECT_TYPES, PHYSICS_SLOTS, wrench_from_motion

MIN_POINTS = 16
RIGID_TYPES = ("rigid", "articulated")
DEFAULT_FRICTION = 0.5  # docs/REFERENCE.md §2.5: the original's inference default for rigid objects
SELECTIONS = ("wrench", "nms", "random")  # rigid contact selection (module docstring, step 4)

# ---------------------------------------------------------------------------------------------------------------
# contact selection
# ---------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class NMSConfig:
    """Non-maximum suppression over a heatmap (docs/REFERENCE.md §3.1) and the wrench-aware selection among its peaks
    (:func:`greedy_contacts`); ``radius`` in normalised object units."""

    radius: float = 0.2  # × the object's half-size L → metres
    percentile: float = 90.0  # candidates: points above this percentile of the min-max normalised heat
    min_group: int = 3  # a peak needs this many candidates within the radius (itself included)
    min_value: float = 0.25  # normalised heat of a peak
    min_mean: float = 0.05  # mean normalised heat of its neighbourhood
    target_contacts: int = 3  # halve the radius until this many peaks (capped by max_contacts) ...
    max_halvings: int = 3  # ... at most this many times
    candidates: int = 24  # wrench-aware selection: choose among this many points spread over the hottest decile
    selection_tolerance: float = 0.01  # ... and stop adding contacts once the pyramid residual is at most this


def select_contacts(points: np.ndarray, heat: np.ndarray, radius_m: float, max_contacts: int,
                    cfg: NMSConfig = NMSConfig(), allowed: np.ndarray | None = None) -> np.ndarray:
    """Indices of up to ``max_contacts`` heatmap peaks, hottest first.

    ``points (N, 3)`` metres, ``heat (N,)``, ``allowed (N,)`` bool (the region mask; others are never chosen).
    A point is a peak when it is the hottest candidate within ``radius_m``, has ``min_group`` candidates there,
    normalised heat above ``min_value`` and neighbourhood mean above ``min_mean``. The radius is halved (up to
    ``max_halvings`` times) until ``target_contacts`` peaks appear; the largest set found wins. Without any
    peak the hottest allowed point is returned alone (empty only when nothing is allowed).
    """
    heat = np.asarray(heat, dtype=np.float64)
    ok = np.isfinite(heat) if allowed is None else (np.asarray(allowed, bool) & np.isfinite(heat))
    if not ok.any() or max_contacts < 1:
        return np.zeros(0, np.int64)
    cand_all = np.flatnonzero(ok)
    h = heat[cand_all]
    lo, hi = float(h.min()), float(h.max())
    if hi - lo < 1e-12:
        return cand_all[:1].astype(np.int64)
    h = (h - lo) / (hi - lo)
    keep = h >= np.percentile(h, cfg.percentile)
    cand, hc = cand_all[keep], h[keep]
    p = np.asarray(points, dtype=np.float64)[cand]
    # Squared distances between the candidates (~10 % of the points), one coordinate at a time: the same sums
    # as reducing an (n, n, 3) array over its last axis, in a tenth of the time.
    d2 = sum((p[:, None, c] - p[None, :, c]) ** 2 for c in range(3))
    # A peak has no hotter candidate within the radius (on a plateau the lowest index counts as hotter, so a
    # plateau gives one peak): the squared distance to the nearest hotter candidate decides it for every radius.
    order = np.arange(len(cand))
    hotter = (hc[None, :] > hc[:, None]) | ((hc[None, :] == hc[:, None]) & (order[None, :] < order[:, None]))
    nearest_hotter = np.where(hotter, d2, np.inf).min(axis=1)
    target = min(cfg.target_contacts, max_contacts)
    best = np.zeros(0, np.int64)
    r = radius_m
    for _ in range(cfg.max_halvings + 1):
        near = d2 <= r * r
        size = near.sum(axis=1)
        mean = (near @ hc) / size
        is_peak = (nearest_hotter > r * r) & (size >= cfg.min_group) & (hc > cfg.min_value) & (mean > cfg.min_mean)
        peaks = np.flatnonzero(is_peak)
        if len(peaks) > len(best):
            best = peaks
        if len(best) >= target:
            break
        r *= 0.5
    if len(best) == 0:
        return cand_all[int(np.argmax(h))][None].astype(np.int64)
    best = best[np.argsort(-hc[best], kind="stable")]
    return cand[best[:max_contacts]].astype(np.int64)


def select_candidates(points: np.ndarray, heat: np.ndarray, cfg: NMSConfig = NMSConfig(),
                      allowed: np.ndarray | None = None, max_contacts: int = 1) -> np.ndarray:
    """Indices of up to ``max(cfg.candidates, max_contacts)`` points spread over the hot part of a heatmap,
    hottest first: farthest-point sampling, from the hottest allowed point, over the allowed points whose
    min-max normalised heat is at or above its ``cfg.percentile``-th percentile (the NMS's candidate set).

    Spread matters more than peakedness here: the wrench-aware selection needs contacts that can push in
    different directions, and the NMS's peak rules drop exactly those (the far edges of a hot blob).
    """
    heat = np.asarray(heat, dtype=np.float64)
    ok = np.isfinite(heat) if allowed is None else (np.asarray(allowed, bool) & np.isfinite(heat))
    cand = np.flatnonzero(ok)
    if len(cand) == 0:
        return np.zeros(0, np.int64)
    h = heat[cand]
    cand = cand[h >= np.percentile(h, cfg.percentile)]
    m = min(max(cfg.candidates, max_contacts), len(cand))
    p = np.asarray(points, dtype=np.float64)[cand]
    first = int(np.argmax(heat[cand]))
    picked = [first]
    d2 = ((p - p[first]) ** 2).sum(axis=1)
    for _ in range(m - 1):
        nxt = int(np.argmax(d2))
        if d2[nxt] <= 0.0:
            break  # only duplicates are left
        picked.append(nxt)
        d2 = np.minimum(d2, ((p - p[nxt]) ** 2).sum(axis=1))
    out = cand[np.asarray(picked, np.int64)]
    return out[np.argsort(-heat[out], kind="stable")].astype(np.int64)


# ---------------------------------------------------------------------------------------------------------------
# queries and results
# ---------------------------------------------------------------------------------------------------------------


@dataclass
class ContactQuery:
    """One request, in the caller's frame (metres)."""

    points: np.ndarray  # (N, 3)
    normals: np.ndarray  # (N, 3), outward
    hand: str
    motion: np.ndarray | None = None  # (N, 3) target displacement per point [m]
    target_pose_delta: np.ndarray | None = None  # (4, 4) rigid motion, target = T @ p; used when motion is None
    region_mask: np.ndarray | None = None  # (N,) 1 = may be touched; None/empty = all
    object_type: str = "rigid"
    physics: np.ndarray | None = None  # (6,) PHYSICS_SLOTS raw SI, NaN = absent; None = all absent
    contact_hint: np.ndarray | None = None  # (N,) in [0, 1]: contacts the caller already wants (channels 10-11)


@dataclass
class ContactProposal:
    """One latent sample's answer, on the input points."""

    contact: np.ndarray  # (N,) heat in [0, 1]
    force: np.ndarray  # (N, 3) force-map vectors (largest norm ≈ 1)
    contact_indices: np.ndarray  # (k,) into the input points, hottest first
    contact_points: np.ndarray  # (k, 3) metres
    contact_forces: np.ndarray  # (k, 3) rigid: N; deformable: displacement m
    wrench_residual: float  # rigid: relative residual of the friction-cone program; NaN for deformables
    score: float  # higher is better (1 - residual for rigid; mean contact heat for deformables)


@dataclass
class Prediction:
    proposals: list[ContactProposal]  # best first
    target_wrench: np.ndarray | None  # (6,) [F N, τ N·m about the query frame's origin], |[F, τ_c / L]| = 1
    object_scale: float  # L [m]
    sample_index: np.ndarray  # (2048,) input index of each network point
    timings: dict[str, float] = field(default_factory=dict)  # seconds per stage
    inference_time_s: float = 0.0

    @property
    def best(self) -> ContactProposal:
        return self.proposals[0]


# ---------------------------------------------------------------------------------------------------------------
# the predictor
# ---------------------------------------------------------------------------------------------------------------


def shipped_checkpoint() -> Path:
    """The checkpoint shipped with the package (``contact_net/checkpoints/compact.safetensors``)."""
    from importlib.resources import files

    return Path(str(files("contact_net") / "checkpoints" / "compact.safetensors"))


def hand_cloud_lookup(extra_dir: str | Path | None = None) -> Callable[[str], np.ndarray]:
    """Name → (2048, 6) hand cloud: ``extra_dir/<name>.npy`` first (``contact_net hand-cloud --out``), then
    :func:`contact_net.core.hand_clouds.hand_cloud`. Raises ``KeyError`` for an unknown hand."""

    def lookup(name: str) -> np.ndarray:
        if not name or "/" in name or name.startswith("."):
            raise KeyError(name)
        if extra_dir:
            path = Path(extra_dir) / f"{name}.npy"
            if path.is_file():
                return np.load(path)
        try:
            from contact_net.core.hand_clouds import hand_cloud
        except ImportError as exc:  # the hands module is not there: only extra_dir hands are known
            raise KeyError(name) from exc
        try:
            return hand_cloud(name)
        except (KeyError, ValueError, FileNotFoundError) as exc:
            raise KeyError(name) from exc

    return lookup


class ContactPredictor:
    """Load a checkpoint once; :meth:`predict` answers queries (see the module docstring).

    ``selection`` picks the rigid contacts: ``"wrench"`` (default), ``"nms"`` or ``"random"`` (module docstring).
    """

    def __init__(self, checkpoint: str | Path | None = None, *, device: str = "cpu",
                 hand_cloud: Callable[[str], np.ndarray] | None = None, nms: NMSConfig = NMSConfig(),
                 forces: FrictionConeProgram | None = None, num_threads: int = 0, selection: str = "wrench"):
        import torch

        from contact_net.core.network.checkpoint import load_checkpoint

        if selection not in SELECTIONS:
            raise ValueError(f"selection must be one of {SELECTIONS}, got {selection!r}")
        if num_threads > 0:
            torch.set_num_threads(num_threads)
        path = Path(checkpoint) if checkpoint else shipped_checkpoint()
        try:
            ckpt = load_checkpoint(path)
        except FileNotFoundError:
            hint = " (no checkpoint is shipped yet: train one with `contact_net train`)" if not checkpoint else ""
            raise ContactError("CHECKPOINT_UNAVAILABLE", f"no checkpoint at {path}{hint}") from None
        except Exception as exc:  # noqa: BLE001 - a broken file must say so, whatever the reader raised
            raise ContactError("CHECKPOINT_UNAVAILABLE", f"cannot read checkpoint {path}: {exc}") from None
        self.checkpoint_path = path
        self.metrics = ckpt.metrics
        self.cfg = ckpt.net_config
        self.device = torch.device(device)
        self.model = ckpt.build_model(self.device).for_inference()
        self.hand_cloud = hand_cloud or hand_cloud_lookup()
        self.nms = nms
        self.selection = selection
        self.forces = forces or FrictionConeProgram()
        self._hand_features: dict[str, object] = {}
        if self.device.type == "cpu":
            from contact_net.core.network.kernels import warm_up

            warm_up()  # the encoder's compiled geometry: compile or load now, not inside the first query

    # ---- inputs -----------------------------------------------------------------------------------------
    def hand_feature(self, name: str):
        """The hand encoder's output for a named hand (computed once per hand)."""
        import torch

        if name not in self._hand_features:
            try:
                cloud = np.asarray(self.hand_cloud(name), dtype=np.float32)
            except KeyError:
                raise ContactError("UNKNOWN_HAND", f"no hand cloud named {name!r}") from None
            if cloud.ndim != 2 or cloud.shape[1] != 6 or not np.isfinite(cloud).all():
                raise ContactError("UNKNOWN_HAND", f"hand cloud {name!r} is not a finite (N, 6) array")
            with torch.inference_mode():
                hand = torch.from_numpy(cloud).unsqueeze(0).to(self.device)
                self._hand_features[name] = self.model.encode_hand(hand)
        return self._hand_features[name]

    @staticmethod
    def validate(query: ContactQuery) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(points, unit normals, motion, region mask (bool), physics) as float64/bool; raises ContactError."""
        pts = np.asarray(query.points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ContactError("INVALID_INPUT", f"points must be (N, 3), got shape {pts.shape}")
        n = len(pts)
        if n < MIN_POINTS:
            raise ContactError("INVALID_INPUT", f"the object cloud has {n} points; at least {MIN_POINTS} are needed")
        if not np.isfinite(pts).all():
            raise ContactError("INVALID_INPUT", "the object cloud has NaN or infinite coordinates")
        if float(np.ptp(pts, axis=0).max()) < 1e-6:
            raise ContactError("INVALID_INPUT", "the object cloud has no extent (all points coincide)")
        normals = np.asarray(query.normals, dtype=np.float64)
        if normals.shape != (n, 3):
            raise ContactError("INVALID_INPUT", f"normals must be ({n}, 3) like the points, got {normals.shape}")
        if not np.isfinite(normals).all():
            raise ContactError("INVALID_INPUT", f"{int((~np.isfinite(normals)).any(1).sum())} normals are NaN or "
                               "infinite")
        length = np.linalg.norm(normals, axis=1)
        if (length < 1e-6).any():
            raise ContactError("INVALID_INPUT", f"{int((length < 1e-6).sum())} normals have zero length")
        normals = normals / length[:, None]
        if query.object_type not in OBJECT_TYPES:
            raise ContactError("INVALID_INPUT", f"object_type {query.object_type!r} is not one of {OBJECT_TYPES}")
        mask = np.ones(n, bool) if query.region_mask is None or len(query.region_mask) == 0 else None
        if mask is None:
            raw = np.asarray(query.region_mask).reshape(-1)
            if len(raw) != n:
                raise ContactError("INVALID_INPUT", f"region_mask has {len(raw)} values for {n} points")
            mask = raw > 0
            if not mask.any():
                raise ContactError("INVALID_INPUT", "region_mask selects no point")
        if query.motion is not None and len(query.motion) > 0:
            motion = np.asarray(query.motion, dtype=np.float64)
            if motion.size != 3 * n:
                raise ContactError("INVALID_INPUT", f"point motion has {motion.size} values; {n} points need {3 * n}")
            motion = motion.reshape(n, 3)
        elif query.target_pose_delta is not None:
            t = np.asarray(query.target_pose_delta, dtype=np.float64)
            if t.shape != (4, 4) or not np.isfinite(t).all():
                raise ContactError("INVALID_INPUT", "target_pose_delta must be a finite 4x4 transform")
            motion = pts @ t[:3, :3].T + t[:3, 3] - pts
        else:
            raise ContactError("INVALID_INPUT", "no motion: give point_motion or target_pose_delta")
        if not np.isfinite(motion).all():
            raise ContactError("INVALID_INPUT", "the point motion has NaN or infinite values")
        peak = float(np.linalg.norm(motion, axis=1).max())
        if peak < 1e-9:
            raise ContactError("INVALID_INPUT", "the target motion is zero everywhere: there is nothing to do")
        physics = (np.full(len(PHYSICS_SLOTS), np.nan) if query.physics is None
                   else np.asarray(query.physics, dtype=np.float64).reshape(-1))
        if physics.shape != (len(PHYSICS_SLOTS),):
            raise ContactError("INVALID_INPUT", f"physics must have {len(PHYSICS_SLOTS)} slots {PHYSICS_SLOTS}")
        bad = [PHYSICS_SLOTS[i] for i in range(len(physics)) if np.isfinite(physics[i]) and physics[i] < 0]
        if bad or np.isinf(physics).any():
            raise ContactError("INVALID_INPUT", f"physical properties must be finite and >= 0 (NaN = absent): {bad}")
        if query.contact_hint is not None and len(query.contact_hint) not in (0, n):
            raise ContactError("INVALID_INPUT", f"contact_hint has {len(query.contact_hint)} values for {n} points")
        return pts, normals, motion, mask, physics

    # ---- prediction ---------------------------------------------------------------------------------------
    def predict(self, query: ContactQuery, num_samples: int = 10, max_contacts: int = 4,
                seed: int = 0) -> Prediction:
        """K = ``num_samples`` proposals, best first (see the module docstring). Raises ContactError."""
        import torch

        from contact_net.core.network.model import encode_inputs

        t_start = time.perf_counter()
        timings: dict[str, float] = {}
        if not 1 <= num_samples <= 64:
            raise ContactError("INVALID_INPUT", f"num_samples must be in 1..64, got {num_samples}")
        if not 1 <= max_contacts <= 4:
            raise ContactError("INVALID_INPUT", f"max_contacts must be in 1..4, got {max_contacts}")
        pts, normals, motion, mask, physics = self.validate(query)
        hand_feat = self.hand_feature(query.hand)
        n = len(pts)
        rng = np.random.default_rng(seed)
        idx = _resample(n, self.cfg.num_points, rng)
        hint = None
        if query.contact_hint is not None and len(query.contact_hint):
            hint = np.asarray(query.contact_hint, dtype=np.float32)[idx]
        sub = _Sub(pts[idx], normals[idx], mask[idx].astype(np.uint8), motion[idx], physics)
        enc = encode_inputs(sub, self.cfg, hint=hint)
        timings["prepare_s"] = time.perf_counter() - t_start

        t0 = time.perf_counter()
        with torch.inference_mode():
            obj = torch.from_numpy(enc.channels).unsqueeze(0).to(self.device)
            cond = self.model.encode(obj, hand_feat)
            gen = torch.Generator().manual_seed(int(seed))
            z = self.model.sample_latents(1, num_samples, gen, self.device)
            heat_t, force_t = self.model.decode(cond, z)
        heat = heat_t[0].float().cpu().numpy().clip(0.0, 1.0)  # (K, 2048)
        force = force_t[0].float().cpu().numpy()  # (K, 2048, 3)
        timings["network_s"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        back = _back_map(pts, sub.points, idx)
        rigid = query.object_type in RIGID_TYPES
        allowed = mask[idx]
        target = None
        if rigid:
            centre, inertia, moving = rigid_reference(pts, motion, query.object_type)
            allowed = allowed & moving[idx]
            wrench, _ = wrench_from_motion(pts[moving] - centre, motion[moving], inertia)
            friction = physics[0] if np.isfinite(physics[0]) and physics[0] > 0 else DEFAULT_FRICTION
            target = _scaled_wrench(wrench, enc.scale, centre)
            unit_w, _ = unit_wrench(wrench, enc.scale)
        radius = self.nms.radius * enc.scale
        proposals = []
        solved: dict[tuple[int, ...], ForceSolution] = {}  # samples often agree on their contacts
        for s in range(num_samples):
            chosen_gens = None
            if rigid and self.selection != "nms":
                cand = self._candidates(sub.points, heat[s], allowed, max_contacts, rng)
                gens = pyramid_generators(sub.points[cand] - centre, -sub.normals[cand], friction, enc.scale,
                                          self.forces.facets)
                chosen, _ = greedy_contacts(gens, unit_w, max_contacts, self.nms.selection_tolerance)
                peaks, chosen_gens = cand[chosen], gens[chosen]  # the candidates are hottest first, so are these
            else:
                peaks = select_contacts(sub.points, heat[s], radius, max_contacts, self.nms, allowed)
            contact_idx = idx[peaks]
            if rigid:
                key = tuple(int(i) for i in contact_idx)
                if key not in solved:
                    # The screen's own solution is the program's optimum whenever it keeps the normal-force bounds
                    # (the program's feasible set is the screen's, cut by them): only otherwise is it solved.
                    sol = None if chosen_gens is None else pyramid_solution(chosen_gens, unit_w, self.forces)
                    solved[key] = sol or self.forces.solve(pts[contact_idx] - centre, -normals[contact_idx], wrench,
                                                           friction, enc.scale)
                sol = solved[key]
                forces, residual, score = sol.forces, sol.residual, 1.0 - sol.residual
            else:
                forces = _deformable_forces(sub.points, sub.motion, force[s], peaks, radius)
                residual, score = math.nan, float(heat[s, peaks].mean()) if len(peaks) else 0.0
            proposals.append(ContactProposal(
                contact=heat[s][back].astype(np.float32), force=force[s][back].astype(np.float32),
                contact_indices=contact_idx.astype(np.int64), contact_points=pts[contact_idx],
                contact_forces=np.asarray(forces, dtype=np.float64).reshape(-1, 3), wrench_residual=residual,
                score=float(score)))
        proposals.sort(key=lambda p: -p.score)  # stable: equal scores keep the sample order
        timings["contacts_s"] = time.perf_counter() - t0
        total = time.perf_counter() - t_start
        return Prediction(proposals, target, enc.scale, idx, timings, total)

    def _candidates(self, points: np.ndarray, heat: np.ndarray, allowed: np.ndarray, max_contacts: int,
                    rng: np.random.Generator) -> np.ndarray:
        """Indices into the network's points that the wrench-aware selection chooses from, hottest first: points
        spread over the hot region (``selection="wrench"``, :func:`select_candidates`) or as many uniformly
        random allowed points (``"random"``, drawn from ``rng``)."""
        if self.selection == "wrench":
            return select_candidates(points, heat, self.nms, allowed, max_contacts)
        region = np.flatnonzero(allowed)
        cand = rng.choice(region, size=min(max(self.nms.candidates, max_contacts), len(region)), replace=False)
        return cand[np.argsort(-heat[cand], kind="stable")]


@dataclass
class _Sub:
    points: np.ndarray
    normals: np.ndarray
    region_mask: np.ndarray
    motion: np.ndarray
    physics: np.ndarray


def _resample(n: int, target: int, rng: np.random.Generator) -> np.ndarray:
    """Indices (target,) into n input points: a random subset, or every point plus random repeats."""
    if n > target:
        return np.sort(rng.choice(n, size=target, replace=False))
    if n == target:
        return np.arange(n)
    return np.concatenate([np.arange(n), rng.choice(n, size=target - n, replace=True)])


def _back_map(points: np.ndarray, sampled: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """For each input point, the network point that carries its value (itself when sampled, else the nearest)."""
    n = len(points)
    back = np.full(n, -1, np.int64)
    back[idx[::-1]] = np.arange(len(idx))[::-1]  # first occurrence of each sampled input point
    missing = back < 0
    if missing.any():
        from scipy.spatial import cKDTree

        back[missing] = cKDTree(sampled).query(points[missing])[1]
    return back


def rigid_reference(points: np.ndarray, motion: np.ndarray,
                    object_type: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(hull centroid [m], inertia (3, 3) about it [kg m², the module's unit mass], moving-point mask) of the body
    the motion moves. Rigid: every point moves. Articulated: the part whose displacement exceeds 5 % of the
    largest (the network's contacts are restricted to it)."""
    norms = np.linalg.norm(motion, axis=1)
    moving = np.ones(len(points), bool) if object_type == "rigid" else norms > 0.05 * norms.max()
    if moving.sum() < 4:
        moving = np.ones(len(points), bool)
    centre, inertia = hull_centroid_inertia(points[moving], MASS)
    return centre, inertia, moving


def _scaled_wrench(wrench_c: np.ndarray, scale: float, centre: np.ndarray) -> np.ndarray:
    """The unit wrench about the centroid → |[F, τ_c / L]| = 1, torque moved to the query frame's origin."""
    w = np.asarray(wrench_c, dtype=np.float64).copy()
    norm = float(np.linalg.norm(np.concatenate([w[:3], w[3:] / scale])))
    w = w / norm if norm > 0 else w
    return np.concatenate([w[:3], w[3:] + np.cross(centre, w[:3])])


def _deformable_forces(points: np.ndarray, motion: np.ndarray, force: np.ndarray, peaks: np.ndarray,
                       radius: float) -> np.ndarray:
    """Per contact: the force map's direction at the peak, with the length of the mean target displacement of
    the points within ``radius`` (metres): how far the gripper should move the contact."""
    out = np.zeros((len(peaks), 3))
    for i, p in enumerate(peaks):
        near = np.linalg.norm(points - points[p], axis=1) <= radius
        local = motion[near].mean(axis=0)
        direction = force[p]
        norm = float(np.linalg.norm(direction))
        if norm < 1e-6:
            out[i] = local
        else:
            out[i] = direction / norm * float(np.linalg.norm(local))
    return out
