"""Heatmap quality metrics on held-out examples (ROS-free numpy): what ``bench/contact_net.py --quality`` and the
model card report, defined so that a perfect heatmap scores 1, a uniform one scores at chance, and identical
proposals score diversity 1 (``test/contact_net/test_quality.py`` checks all three on constructed cases).

Lengths are in the units of the points given (the bench passes the network's normalised object frame, where the
cloud lies inside [-1, 1]^3, so a radius of 0.1 is a tenth of the object's half-size, whatever its size in
metres). A point is *in the contact region* when it lies within ``radius`` of a ground-truth contact point.

- :func:`top_hits`: top-1 hit (the hottest point is in the contact region; ties count as their share of region
  points, so a uniform heatmap scores the region's share of the points, the chance level) and top-k hit (the
  share of the ``k`` hottest non-maximum-suppressed peaks, ``radius`` apart, that are in the region);
- :func:`average_precision`: the area under the precision-recall curve of the heat as a score for "in the
  contact region" (thresholds at the distinct heat values, as scikit-learn's ``average_precision_score``;
  a uniform heatmap scores the region's share, a perfect one 1);
- :func:`force_cosine`: the mean cosine between the predicted and the ground-truth force-map vectors at the true
  contacts (1 = every direction right; 0 for a zero prediction);
- :func:`distinct_sets`: how many different contact sets K proposals hold (two sets are the same when every
  contact of each lies within ``radius`` of a contact of the other), from 1 (all identical) to K;
- :func:`heat_correlation`: the mean pairwise Pearson correlation of K heatmaps (1 = the latent is ignored);
- :func:`mode_coverage`: for a query with several ground-truth contact sets (modes; the rigid synthesis' query
  groups), the share of them that at least one of K proposals hits: ``match="same"`` (the proposal is the same
  set, :func:`same_set`) or ``match="cover"`` (every contact of the mode lies within ``radius`` of one of the
  proposal's, which may hold more). One proposal hits one mode only where the modes differ, so K proposals that
  are all alike cover about 1 / (number of modes), distinct ones up to 1.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def _region(points: np.ndarray, contacts: np.ndarray, radius: float) -> np.ndarray:
    """(N,) bool: points within ``radius`` of a contact point ``contacts (k, 3)``."""
    pts = np.asarray(points, dtype=np.float64)
    c = np.asarray(contacts, dtype=np.float64).reshape(-1, 3)
    if len(c) == 0:
        return np.zeros(len(pts), bool)
    d = np.linalg.norm(pts[:, None, :] - c[None, :, :], axis=-1).min(axis=1)
    return d <= radius


def contact_region(points: np.ndarray, contact_indices: np.ndarray, radius: float) -> np.ndarray:
    """(N,) bool: the contact region of contacts given as point indices (negative = padding)."""
    idx = np.asarray(contact_indices, dtype=np.int64)
    idx = idx[idx >= 0]
    return _region(points, np.asarray(points)[idx], radius)


def nms_peaks(points: np.ndarray, heat: np.ndarray, k: int, radius: float,
              allowed: np.ndarray | None = None) -> np.ndarray:
    """Indices of up to ``k`` peaks, hottest first, each at least ``radius`` from the ones before (ties broken by
    index)."""
    pts = np.asarray(points, dtype=np.float64)
    heat = np.asarray(heat, dtype=np.float64)
    order = np.argsort(-heat, kind="stable")
    if allowed is not None:
        order = order[np.asarray(allowed, bool)[order]]
    chosen: list[int] = []
    for i in order:
        if len(chosen) >= k:
            break
        if not chosen or np.linalg.norm(pts[chosen] - pts[i], axis=1).min() >= radius:
            chosen.append(int(i))
    return np.asarray(chosen, dtype=np.int64)


def top_hits(points: np.ndarray, heat: np.ndarray, region: np.ndarray, k: int, radius: float,
             allowed: np.ndarray | None = None) -> tuple[float, float]:
    """(top-1 hit, top-k hit) of one heatmap against its contact ``region`` (N,) bool (module docstring).

    Top-1 counts the points tied at the maximum heat as their share in the region (the expected hit of a
    random tie-break); top-k is the share of the ``k`` NMS peaks in the region.
    """
    heat = np.asarray(heat, dtype=np.float64)
    region = np.asarray(region, bool)
    ok = np.ones(len(heat), bool) if allowed is None else np.asarray(allowed, bool)
    if not ok.any():
        raise ValueError("top_hits: no allowed point")
    top = ok & (heat >= heat[ok].max())
    top1 = float(region[top].mean())
    peaks = nms_peaks(points, heat, k, radius, ok)
    return top1, float(region[peaks].mean())


def average_precision(scores: np.ndarray, positive: np.ndarray) -> float:
    """Average precision of ``scores`` (N,) ranking the ``positive`` (N,) bool points; NaN without positives."""
    s = np.asarray(scores, dtype=np.float64)
    y = np.asarray(positive, bool)
    total = int(y.sum())
    if total == 0:
        return float("nan")
    order = np.argsort(-s, kind="stable")
    s, y = s[order], y[order]
    last = np.r_[np.flatnonzero(np.diff(s)), len(s) - 1]  # the last index of each distinct score
    tp = np.cumsum(y)[last]
    precision = tp / (last + 1)
    recall = tp / total
    return float(np.sum(np.diff(np.r_[0.0, recall]) * precision))


def force_cosine(pred: np.ndarray, truth: np.ndarray, contact_indices: np.ndarray) -> float:
    """Mean cosine between predicted and true force vectors ``(N, 3)`` at the contacts (NaN without any)."""
    idx = np.asarray(contact_indices, dtype=np.int64)
    idx = idx[idx >= 0]
    if len(idx) == 0:
        return float("nan")
    p = np.asarray(pred, dtype=np.float64)[idx]
    t = np.asarray(truth, dtype=np.float64)[idx]
    denom = np.linalg.norm(p, axis=1) * np.linalg.norm(t, axis=1)
    cos = np.where(denom > 1e-12, (p * t).sum(1) / np.maximum(denom, 1e-12), 0.0)
    return float(cos.mean())


def same_set(a: np.ndarray, b: np.ndarray, radius: float) -> bool:
    """Whether two contact sets ``(k, 3)`` are the same: every contact of each within ``radius`` of the other."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 3)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 3)
    if len(a) == 0 or len(b) == 0:
        return len(a) == len(b)
    d = np.linalg.norm(a[:, None] - b[None], axis=-1)
    return bool(d.min(1).max() <= radius and d.min(0).max() <= radius)


def distinct_sets(sets: Sequence[np.ndarray], radius: float) -> int:
    """How many different contact sets (:func:`same_set`) the proposals hold: greedy, in order."""
    reps: list[np.ndarray] = []
    for s in sets:
        if not any(same_set(s, r, radius) for r in reps):
            reps.append(np.asarray(s))
    return len(reps)


def heat_correlation(heats: np.ndarray) -> float:
    """Mean pairwise Pearson correlation of K heatmaps ``(K, N)`` (a constant heatmap correlates 1 with itself
    and with any other constant one, 0 with the rest)."""
    h = np.asarray(heats, dtype=np.float64)
    k = len(h)
    if k < 2:
        return 1.0
    c = h - h.mean(1, keepdims=True)
    norm = np.linalg.norm(c, axis=1)
    flat = norm < 1e-12
    unit = c / np.where(flat, 1.0, norm)[:, None]
    corr = unit @ unit.T
    corr[np.ix_(flat, flat)] = 1.0
    iu = np.triu_indices(k, 1)
    return float(corr[iu].mean())


def covers(mode: np.ndarray, proposal: np.ndarray, radius: float) -> bool:
    """Whether every contact of ``mode (k, 3)`` lies within ``radius`` of a contact of ``proposal (m, 3)``."""
    a = np.asarray(mode, dtype=np.float64).reshape(-1, 3)
    b = np.asarray(proposal, dtype=np.float64).reshape(-1, 3)
    if len(a) == 0:
        return True
    if len(b) == 0:
        return False
    return bool(np.linalg.norm(a[:, None] - b[None], axis=-1).min(1).max() <= radius)


def mode_coverage(modes: Sequence[np.ndarray], proposals: Sequence[np.ndarray], radius: float,
                  match: str = "same") -> float:
    """Share of the ground-truth contact sets ``modes`` (each ``(k, 3)``) hit by at least one of ``proposals``
    (module docstring; ``match`` ``"same"`` or ``"cover"``); NaN without modes."""
    if match not in ("same", "cover"):
        raise ValueError(f"mode_coverage: match must be 'same' or 'cover', got {match!r}")
    if len(modes) == 0:
        return float("nan")
    hit = same_set if match == "same" else covers
    return float(np.mean([any(hit(m, p, radius) for p in proposals) for m in modes]))


__all__ = ["average_precision", "contact_region", "covers", "distinct_sets", "force_cosine", "heat_correlation",
           "mode_coverage", "nms_peaks", "same_set", "top_hits"]
