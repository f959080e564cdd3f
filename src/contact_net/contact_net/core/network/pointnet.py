"""PointNet and PointNet++ building blocks in plain PyTorch, channel-last, fast on a CPU.

Tensors are ``(B, N, C)`` (points last-but-one, channels last) throughout, so every shared MLP is an
``nn.Linear`` over the last axis; batch norm normalises over all leading axes, as the original's
``Conv1d``/``Conv2d`` + ``BatchNorm`` did. Neighbourhood geometry (farthest-point sampling, ball query) is
computed once per cloud by :func:`compute_geometry` and can be shared between encoders and across latent
samples: it does not depend on features.

Two exact rewrites keep the CPU cost down:

- a set-abstraction level's first layer is linear in ``[p_j - c, f_j]``, so it is applied once per *point*
  (``W_p p_j + W_f f_j``) and gathered per group, minus ``W_p c`` per centroid, instead of once per
  (centroid, neighbour) pair;
- a :class:`Dense` layer whose input is a concatenation can take the parts separately
  (:meth:`Dense.forward_parts`), which lets the decoders add the latent sample's contribution to a per-point
  term computed once for all samples.

Conventions follow docs/REFERENCE.md §1.2: FPS starts at index 0 (deterministic; the original drew a random start),
ball query keeps the first ``nsample`` indices in index order and pads with the first, feature propagation
interpolates the three nearest neighbours with weights ``1 / d²``.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor, nn

from contact_geometry.sampling import farthest_point_indices

# ---------------------------------------------------------------------------------------------------------------
# geometry
# ---------------------------------------------------------------------------------------------------------------


_COMPILED_CPU = True  # the compiled (numba) FPS and three-NN on the CPU; off: the plain torch paths everywhere


@contextlib.contextmanager
def plain_torch_geometry() -> Iterator[None]:
    """Within this block farthest-point sampling and the three nearest neighbours run in plain torch on the CPU
    too (:func:`_fps_torch`, :func:`square_distance` + ``topk``), as on other devices: the straightforward
    reference that ``bench/contact_net.py`` times the compiled paths against. Not thread-safe (a module flag)."""
    global _COMPILED_CPU
    before, _COMPILED_CPU = _COMPILED_CPU, False
    try:
        yield
    finally:
        _COMPILED_CPU = before


def square_distance(a: Tensor, b: Tensor) -> Tensor:
    """Pairwise squared distances ``(B, M, N)`` between ``a (B, M, 3)`` and ``b (B, N, 3)``."""
    d = (a * a).sum(-1, keepdim=True) + (b * b).sum(-1).unsqueeze(-2) - 2.0 * a @ b.transpose(-1, -2)
    return d.clamp_min_(0.0)


def farthest_point_sample(xyz: Tensor, npoint: int) -> Tensor:
    """Indices ``(B, npoint)`` of farthest-point samples of ``xyz (B, N, 3)``, starting at point 0.

    On the CPU the loop is compiled (:func:`contact_geometry.sampling.farthest_point_indices`, float32, about
    1.4 ms for 512 of 2048 points); on other devices it runs in torch on the device (:func:`_fps_torch`, the same
    samples).
    """
    n = xyz.shape[1]
    if npoint > n:
        raise ValueError(f"farthest_point_sample: {npoint} samples from {n} points")
    if xyz.device.type == "cpu" and _COMPILED_CPU:
        pts = np.ascontiguousarray(xyz.detach().float().numpy())
        return torch.from_numpy(farthest_point_indices(pts, npoint))
    return _fps_torch(xyz, npoint)


def _fps_torch(xyz: Tensor, npoint: int) -> Tensor:
    b, n, _ = xyz.shape
    idx = torch.zeros(b, npoint, dtype=torch.long, device=xyz.device)
    dist = torch.full((b, n), float("inf"), device=xyz.device)
    far = torch.zeros(b, dtype=torch.long, device=xyz.device)
    rows = torch.arange(b, device=xyz.device)
    for i in range(npoint):
        idx[:, i] = far
        centre = xyz[rows, far].unsqueeze(1)
        dist = torch.minimum(dist, ((xyz - centre) ** 2).sum(-1))
        far = dist.argmax(-1)
    return idx


def ball_query(xyz: Tensor, centroids: Tensor, radius: float, nsample: int) -> Tensor:
    """Neighbour indices ``(B, M, nsample)`` into ``xyz (B, N, 3)`` for each of ``centroids (B, M, 3)``.

    The first ``nsample`` points within ``radius`` in index order; short groups are padded with their first
    index (every centroid is one of the points, so no group is empty). The k-th neighbour is found by binary
    search in the running count of in-radius points (2-3x faster here than top-k or scatter over the mask).
    """
    n = xyz.shape[1]
    # |p - c|² <= r²  ⇔  2 c·p - |p|² >= |c|² - r²: one matmul of augmented vectors and one comparison.
    lhs = torch.cat([2.0 * centroids, -centroids.new_ones(*centroids.shape[:-1], 1)], -1)
    rhs = torch.cat([xyz, (xyz * xyz).sum(-1, keepdim=True)], -1)
    within = lhs @ rhs.transpose(-1, -2) >= ((centroids * centroids).sum(-1, keepdim=True) - radius * radius)
    rank = within.cumsum(-1, dtype=torch.int32)
    wanted = torch.arange(1, nsample + 1, dtype=torch.int32, device=xyz.device)
    idx = torch.searchsorted(rank, wanted.expand(*rank.shape[:-1], nsample).contiguous())
    return torch.where(idx >= n, idx[..., :1], idx)


def gather(values: Tensor, idx: Tensor) -> Tensor:
    """``values (B, N, C)`` at ``idx (B, *S)`` → ``(B, *S, C)``."""
    b, n, c = values.shape
    flat = idx.reshape(b, -1) + (torch.arange(b, device=idx.device) * n).unsqueeze(1)
    return values.reshape(b * n, c).index_select(0, flat.reshape(-1)).reshape(*idx.shape, c)


def three_nn_interpolate(xyz: Tensor, known_xyz: Tensor, known: Tensor) -> Tensor:
    """Features ``known (B, M, C)`` at ``known_xyz`` interpolated onto ``xyz (B, N, 3)``: 3 nearest, weights 1/d²."""
    m = known_xyz.shape[1]
    if m == 1:
        return known.expand(-1, xyz.shape[1], -1)
    k = min(3, m)
    # the geometry carries no gradient: compiled, on plain arrays
    if xyz.device.type == "cpu" and k == 3 and _COMPILED_CPU:
        from contact_net.core.network.kernels import three_nearest

        idx_np, d2_np = three_nearest(np.ascontiguousarray(xyz.detach().float().numpy()),
                                      np.ascontiguousarray(known_xyz.detach().float().numpy()))
        idx, d2 = torch.from_numpy(idx_np), torch.from_numpy(d2_np)
    else:
        d2, idx = square_distance(xyz, known_xyz).topk(k, dim=-1, largest=False)
    w = 1.0 / (d2 + 1e-8)
    w = w / w.sum(-1, keepdim=True)
    return (gather(known, idx) * w.unsqueeze(-1)).sum(-2)


@dataclass
class Level:
    """The sampling and grouping of one set-abstraction level: centroids and their neighbourhoods."""

    xyz: Tensor  # (B, M, 3) centroid positions
    centroid_idx: Tensor | None  # (B, M) into the previous level's points (None for group-all)
    group_idx: Tensor | None  # (B, M, nsample) into the previous level's points (None for group-all)


def compute_geometry(xyz: Tensor, levels: Sequence, cache: dict | None = None) -> list[Level]:
    """The :class:`Level` of each set-abstraction config in ``levels`` (``npoint``, ``radius``, ``nsample``).

    ``cache`` (a dict kept by the caller for one cloud) shares farthest-point samples and ball queries with
    any other encoder whose levels start with the same (npoint, radius, nsample) chain.
    """
    cache = {} if cache is None else cache
    out: list[Level] = []
    points, key = xyz, ()
    for lv in levels:
        if lv.npoint <= 0:
            out.append(Level(points.new_zeros(points.shape[0], 1, 3), None, None))
            break
        fps_key = (*key, ("fps", lv.npoint))
        if fps_key not in cache:
            cache[fps_key] = farthest_point_sample(points, lv.npoint).to(points.device)
        centroid_idx = cache[fps_key]
        centroids = gather(points, centroid_idx)
        group_key = (*fps_key, ("ball", float(lv.radius), lv.nsample))
        if group_key not in cache:
            cache[group_key] = ball_query(points, centroids, lv.radius, lv.nsample)
        out.append(Level(centroids, centroid_idx, cache[group_key]))
        points, key = centroids, group_key
    return out


# ---------------------------------------------------------------------------------------------------------------
# layers
# ---------------------------------------------------------------------------------------------------------------


class Dense(nn.Module):
    """Linear → BatchNorm (over every leading axis) → ReLU, each optional; channel-last."""

    def __init__(self, c_in: int, c_out: int, *, bn: bool = True, relu: bool = True):
        super().__init__()
        self.linear = nn.Linear(c_in, c_out)
        self.bn = nn.BatchNorm1d(c_out) if bn else None
        self.relu = relu

    def forward(self, x: Tensor) -> Tensor:
        return self._post(self.linear(x))

    def forward_parts(self, parts: Sequence[Tensor]) -> Tensor:
        """Same as ``forward(cat(parts, -1))`` with the parts broadcast against each other, without the cat."""
        w, y, start = self.linear.weight, None, 0
        for p in parts:
            c = p.shape[-1]
            term = p @ w[:, start:start + c].T
            y = term if y is None else y + term
            start += c
        if start != w.shape[1]:
            raise ValueError(f"Dense.forward_parts: parts have {start} channels, the layer takes {w.shape[1]}")
        return self._post(y + self.linear.bias)

    def _post(self, y: Tensor) -> Tensor:
        if self.bn is not None:
            shape = y.shape
            y = self.bn(y.reshape(-1, shape[-1])).reshape(shape)
        return torch.relu_(y) if self.relu else y  # in place: every caller owns y (BN and addmm keep no output)

    @torch.no_grad()
    def fold_batchnorm(self) -> None:
        """Fold an eval-mode batch norm into the linear layer (inference only; training must not follow)."""
        if self.bn is None:
            return
        bn = self.bn
        scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
        self.linear.weight.mul_(scale[:, None])
        self.linear.bias.copy_((self.linear.bias - bn.running_mean) * scale + bn.bias)
        self.bn = None


def mlp(c_in: int, widths: Sequence[int], *, last_act: bool = True, bn: bool = True) -> nn.ModuleList:
    """Dense layers ``c_in → widths[0] → …``; the last without BN/ReLU when ``last_act`` is False."""
    layers, c = [], c_in
    for i, w in enumerate(widths):
        act = last_act or i < len(widths) - 1
        layers.append(Dense(c, w, bn=bn and act, relu=act))
        c = w
    return nn.ModuleList(layers)


def run(layers: nn.ModuleList, x: Tensor) -> Tensor:
    for layer in layers:
        x = layer(x)
    return x


class SetAbstraction(nn.Module):
    """One PointNet++ level: group neighbours of each centroid, shared MLP on ``[p - c, f]``, max over the group."""

    def __init__(self, c_in: int, widths: Sequence[int]):
        super().__init__()
        self.layers = mlp(3 + c_in, widths)

    def forward(self, xyz: Tensor, feats: Tensor, level: Level) -> Tensor:
        """``xyz (B, N, 3)``, ``feats (B, N, C)`` → ``(B, M, widths[-1])`` at ``level``'s centroids."""
        first, rest = self.layers[0], self.layers[1:]
        if level.group_idx is None:  # group all: the original keeps absolute xyz here
            h = first.forward_parts([xyz, feats])
            return run(rest, h).max(dim=1, keepdim=True).values
        w_xyz = first.linear.weight[:, :3]
        per_point = xyz @ w_xyz.T + feats @ first.linear.weight[:, 3:].T + first.linear.bias
        h = gather(per_point, level.group_idx) - (level.xyz @ w_xyz.T).unsqueeze(2)
        return run(rest, first._post(h)).max(dim=2).values


class FeaturePropagation(nn.Module):
    """Interpolate coarse features onto the finer level (3-NN, 1/d²), concatenate its skip features, shared MLP."""

    def __init__(self, c_coarse: int, c_skip: int, widths: Sequence[int]):
        super().__init__()
        self.layers = mlp(c_coarse + c_skip, widths)

    def forward(self, xyz: Tensor, coarse_xyz: Tensor, coarse: Tensor, skip: Tensor | None) -> Tensor:
        up = three_nn_interpolate(xyz, coarse_xyz, coarse)
        parts = [up] if skip is None else [up, skip]
        h = self.layers[0].forward_parts(parts)
        return run(self.layers[1:], h)


class PointNet(nn.Module):
    """PointNet(i, h, o) of docs/REFERENCE.md §1.2: i → h → 2h → 4h (each BN + ReLU) → o (linear).

    :meth:`forward_parts` takes the input as broadcastable parts (e.g. a per-point condition ``(B, 1, N, ·)``
    and per-sample latents ``(B, K, 1, ·)``) and returns the per-point output and its max over points.
    """

    def __init__(self, c_in: int, hidden: int, c_out: int):
        super().__init__()
        self.layers = mlp(c_in, (hidden, 2 * hidden, 4 * hidden, c_out), last_act=False)

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        return self.forward_parts([x])

    def forward_parts(self, parts: Sequence[Tensor]) -> tuple[Tensor, Tensor]:
        h = run(self.layers[1:], self.layers[0].forward_parts(parts))
        return h, h.amax(dim=-2)


def fold_batchnorm(module: nn.Module) -> nn.Module:
    """Fold every :class:`Dense` layer's batch norm into its linear layer (eval-only, in place)."""
    module.eval()
    for m in module.modules():
        if isinstance(m, Dense):
            m.fold_batchnorm()
    return module
