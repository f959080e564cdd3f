"""The contact-point and contact-force heatmap network (docs/REFERENCE.md §1), re-implemented in plain PyTorch.

Given an object cloud with its per-point target motion, region mask and physical properties (25 channels,
:func:`encode_inputs`) and a hand cloud (metres, normals), predict for each object point a contact heat and
a force vector. A conditional VAE makes the prediction multi-modal: training encodes the ground-truth heatmap
into a 64-d latent (posterior φ_q), inference draws the latent from the standard-normal prior, one draw per
proposal.

Modules (sizes from :class:`~contact_net.core.network.config.NetConfig`):

- Γ, the physical-property encoder: one small MLP per property slot, registered in an ``nn.ModuleList``
  (the original kept them in a Python list, so they were never trained or saved), averaged over the present
  properties, with a learned "absent" embedding when none is present (the original divided by zero);
- φ_o, PointNet++ (segmentation) over the object channels + Γ → a non-negative per-point feature;
- φ_h, PointNet over the hand cloud → one global vector (a hand is described by its cloud alone);
- the condition ``c = [xyz | φ_o | φ_h]`` per point;
- φ_q, PointNet++ (classification) over ``[c | gt heatmap]`` → μ, log σ of the latent (training only);
- φ_c, the contact decoder, PointNet over ``[c | z]`` → heatmap (linear);
- φ_f, the force decoder, PointNet over ``[c | z | heatmap]`` → force map (linear, normalised object frame).

The encoder runs once per object; only the decoders run once per latent sample (their first layer adds the
sample's term to a per-point term shared by all samples).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from contact_net.core.example import PHYSICS_SLOTS
from contact_net.core.network.config import NetConfig, TrainConfig
from contact_net.core.network.pointnet import (
    Dense,
    FeaturePropagation,
    Level,
    PointNet,
    SetAbstraction,
    compute_geometry,
    fold_batchnorm,
    mlp,
    run,
)

NUM_CHANNELS = 25
GEOMETRY_CHANNELS = 13  # channels 0-12 go to the object encoder directly; 13-24 go through Γ
CH_XYZ, CH_NORMAL, CH_MASK, CH_MOTION, CH_HINT, CH_HINT_MASK, CH_SCALE = (
    slice(0, 3), slice(3, 6), 6, slice(7, 10), 10, 11, 12)
CH_PHYSICS, CH_PRESENT = slice(13, 19), slice(19, 25)

# ---------------------------------------------------------------------------------------------------------------
# inputs
# ---------------------------------------------------------------------------------------------------------------


def physics_features(physics: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Raw SI physical properties (6,) in PHYSICS_SLOTS order, NaN = absent → (values, presence), both (6,).

    Values are brought to O(1) before Γ (the original fed them raw: μ ~ 0.5 next to a stretch stiffness of 500):
    friction as is; Young's modulus (stored as 1/E, Pa⁻¹) as (log10 E − 5) / 2; Poisson's ratio / 0.5; the cloth
    stretch (N/m) and bend (N·m) stiffnesses as (log10 k − 2) / 2 and (log10 k + 2) / 2. A log slot that is not
    positive counts as absent (callers validate before this).
    """
    p = np.asarray(physics, dtype=np.float64).reshape(len(PHYSICS_SLOTS))
    present = np.isfinite(p)
    v = np.where(present, p, 0.0)
    logs = {1: (-1.0, -5.0, 2.0), 3: (1.0, -2.0, 2.0), 4: (1.0, 2.0, 2.0)}  # slot: (sign of log, offset, divisor)
    for slot, (sign, offset, div) in logs.items():
        if present[slot] and v[slot] > 0:
            v[slot] = (sign * math.log10(v[slot]) + offset) / div
        else:
            present[slot], v[slot] = False, 0.0
    v[2] = v[2] / 0.5
    return v.astype(np.float32), present.astype(np.float32)


@dataclass
class EncodedObject:
    """An object cloud as the network sees it (docs/REFERENCE.md §1.1), plus what maps it back to metres."""

    channels: np.ndarray  # (N, 25) float32
    center: np.ndarray  # (3,) float64, metres: the cloud mean (subtracted)
    scale: float  # metres: the divisor (largest absolute centred coordinate); normalised = (p - center) / scale


def encode_inputs(sample: Any, cfg: NetConfig, hint: np.ndarray | None = None) -> EncodedObject:
    """The 25 object channels of an :class:`~contact_net.core.example.Example` or a predictor query.

    ``sample`` needs ``points`` (N, 3) metres, ``normals`` (N, 3) outward, ``region_mask`` (N,), ``motion``
    (N, 3) metres and ``physics`` (6,) raw SI with NaN = absent. ``hint`` (N,) in [0, 1], when given, fills the
    contact-hint channels (10, 11). Channels: 0-2 xyz centred on the mean and divided by the largest absolute
    coordinate (→ [-1, 1]^3, axes kept); 3-5 unit normals; 6 region mask; 7-9 motion divided by the same
    divisor (and rescaled to a largest norm of 1 with ``motion_normalisation='max_norm'``); 10 hint; 11 hint
    mask; 12 the divisor in metres; 13-18 :func:`physics_features` values; 19-24 their presence.
    """
    pts = np.asarray(sample.points, dtype=np.float64)
    n = len(pts)
    center = pts.mean(axis=0)
    centred = pts - center
    scale = float(np.abs(centred).max()) if n else 0.0
    scale = scale if scale > 1e-9 else 1.0
    out = np.zeros((n, NUM_CHANNELS), dtype=np.float32)
    out[:, CH_XYZ] = centred / scale
    normals = np.asarray(sample.normals, dtype=np.float64)
    out[:, CH_NORMAL] = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    mask = np.asarray(sample.region_mask)
    out[:, CH_MASK] = (mask > 0) if mask.size else 1.0
    motion = np.asarray(sample.motion, dtype=np.float64) / scale
    if cfg.motion_normalisation == "max_norm":
        peak = float(np.linalg.norm(motion, axis=1).max()) if n else 0.0
        motion = motion / peak if peak > 1e-12 else motion
    out[:, CH_MOTION] = motion
    if hint is not None:
        out[:, CH_HINT] = np.clip(np.asarray(hint, dtype=np.float32), 0.0, 1.0)
        out[:, CH_HINT_MASK] = 1.0
    out[:, CH_SCALE] = scale
    values, present = physics_features(sample.physics)
    out[:, CH_PHYSICS] = values
    out[:, CH_PRESENT] = present
    return EncodedObject(out, center, scale)


# ---------------------------------------------------------------------------------------------------------------
# modules
# ---------------------------------------------------------------------------------------------------------------


class PhysicalEncoder(nn.Module):
    """Γ: per-slot MLPs (1 → hidden → out), averaged over present slots; a learned embedding when none is."""

    def __init__(self, num_slots: int, hidden: int, out: int):
        super().__init__()
        self.mlps = nn.ModuleList(
            nn.Sequential(nn.Linear(1, hidden), nn.ReLU(), nn.Linear(hidden, out)) for _ in range(num_slots))
        self.absent = nn.Parameter(torch.zeros(out))

    def forward(self, values: Tensor, present: Tensor) -> Tensor:
        """``values``, ``present`` ``(B, slots)`` → ``(B, out)``."""
        outs = torch.stack([m(values[:, i:i + 1]) for i, m in enumerate(self.mlps)], dim=1)  # (B, slots, out)
        weights = present.unsqueeze(-1)
        count = weights.sum(1)
        mean = (outs * weights).sum(1) / count.clamp_min(1.0)
        return torch.where(count > 0, mean, self.absent.expand_as(mean))


class ObjectEncoder(nn.Module):
    """φ_o: PointNet++ segmentation network → per-point features (B, N, object_dim), non-negative."""

    def __init__(self, cfg: NetConfig, c_in: int):
        super().__init__()
        self.levels = cfg.object_sa
        dims = [c_in]
        self.sa = nn.ModuleList()
        for lv in cfg.object_sa:
            self.sa.append(SetAbstraction(dims[-1], lv.mlp))
            dims.append(lv.mlp[-1])
        self.fp = nn.ModuleList()
        coarse = dims[-1]
        for i, widths in enumerate(cfg.object_fp):
            skip = dims[len(dims) - 2 - i]
            self.fp.append(FeaturePropagation(coarse, skip, widths))
            coarse = widths[-1]
        self.head = Dense(coarse, cfg.object_dim)

    def forward(self, xyz: Tensor, feats: Tensor, geometry: list[Level]) -> Tensor:
        xyzs, featss = [xyz], [feats]
        for sa, level in zip(self.sa, geometry):
            featss.append(sa(xyzs[-1], featss[-1], level))
            xyzs.append(level.xyz)
        h = featss[-1]
        for i, fp in enumerate(self.fp):
            fine = len(xyzs) - 2 - i
            h = fp(xyzs[fine], xyzs[fine + 1], h, featss[fine])
        return self.head(h)


class LatentEncoder(nn.Module):
    """Residual FC block (pre-activation, zero-initialised second layer, bias-free shortcut) → μ, log σ."""

    def __init__(self, c_in: int, hidden: int, latent: int):
        super().__init__()
        self.fc1 = nn.Linear(c_in, hidden)
        self.fc2 = nn.Linear(hidden, hidden)
        nn.init.zeros_(self.fc2.weight)
        nn.init.zeros_(self.fc2.bias)
        self.shortcut = nn.Linear(c_in, hidden, bias=False)
        self.mu = nn.Linear(hidden, latent)
        self.log_sigma = nn.Linear(hidden, latent)

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        h = self.fc2(torch.relu(self.fc1(torch.relu(x))))
        h = nn.functional.leaky_relu(self.shortcut(x) + h, 0.2)
        return self.mu(h), self.log_sigma(h).clamp(-10.0, 5.0)


class PosteriorEncoder(nn.Module):
    """φ_q: PointNet++ classification network over [condition | gt heatmap] → μ, log σ (training only)."""

    def __init__(self, cfg: NetConfig, c_in: int):
        super().__init__()
        self.levels = cfg.posterior_sa
        self.sa = nn.ModuleList()
        c = c_in
        for lv in cfg.posterior_sa:
            self.sa.append(SetAbstraction(c, lv.mlp))
            c = lv.mlp[-1]
        head: list[nn.Module] = []
        for w in cfg.posterior_fc:
            head += [Dense(c, w), nn.Dropout(cfg.posterior_dropout)]
            c = w
        head.append(nn.Linear(c, cfg.posterior_dim))
        self.head = nn.Sequential(*head)
        self.latent = LatentEncoder(cfg.posterior_dim, cfg.latent_hidden, cfg.latent_dim)

    def forward(self, xyz: Tensor, feats: Tensor, geometry: list[Level]) -> tuple[Tensor, Tensor]:
        for sa, level in zip(self.sa, geometry):
            feats = sa(xyz, feats, level)
            xyz = level.xyz
        return self.latent(self.head(feats.amax(dim=1)))


@dataclass
class Condition:
    """The per-point condition of one batch of objects, shared by every latent sample."""

    c: Tensor  # (B, N, condition_dim) = [xyz | φ_o | φ_h]
    xyz: Tensor  # (B, N, 3) normalised object points
    cache: dict = field(default_factory=dict)  # FPS / ball-query indices of this batch (see compute_geometry)


@dataclass
class NetOutput:
    heatmap: Tensor  # (B, K, N) raw contact heat (trained towards [0, 1])
    force: Tensor  # (B, K, N, 3) force map in the normalised (= metric-aligned) object frame, max norm ≈ 1
    mu: Tensor | None = None  # (B, latent) posterior mean (training)
    log_sigma: Tensor | None = None


class ContactNet(nn.Module):
    """The whole network; see the module docstring."""

    def __init__(self, cfg: NetConfig):
        super().__init__()
        self.cfg = cfg
        self.physics = PhysicalEncoder(len(PHYSICS_SLOTS), cfg.physics_hidden, cfg.physics_dim)
        self.object_encoder = ObjectEncoder(cfg, GEOMETRY_CHANNELS + cfg.physics_dim)
        self.hand_encoder = PointNet(6, cfg.hand_hidden, cfg.hand_dim)
        self.posterior = PosteriorEncoder(cfg, cfg.condition_dim + 1)
        self.contact_decoder = PointNet(cfg.condition_dim + cfg.latent_dim, cfg.decoder_hidden, 1)
        self.force_decoder = PointNet(cfg.condition_dim + cfg.latent_dim + 1, cfg.decoder_hidden, 3)

    # ---- the stages -----------------------------------------------------------------------------------
    def encode_hand(self, hand: Tensor) -> Tensor:
        """Hand clouds ``(B, Nh, 6)`` (metres, normals) → global features ``(B, hand_dim)``."""
        return self.hand_encoder(hand)[1]

    def encode(self, obj: Tensor, hand_feat: Tensor, cache: dict | None = None) -> Condition:
        """Object channels ``(B, N, 25)`` and hand features ``(B, hand_dim)`` → the :class:`Condition`."""
        xyz = obj[..., CH_XYZ].contiguous()
        gamma = self.physics(obj[:, 0, CH_PHYSICS], obj[:, 0, CH_PRESENT])  # constant over points
        feats = torch.cat([obj[..., :GEOMETRY_CHANNELS], gamma.unsqueeze(1).expand(-1, obj.shape[1], -1)], -1)
        cache = {} if cache is None else cache
        geometry = compute_geometry(xyz, self.object_encoder.levels, cache)
        phi_o = self.object_encoder(xyz, feats, geometry)
        c = torch.cat([xyz, phi_o, hand_feat.unsqueeze(1).expand(-1, obj.shape[1], -1)], -1)
        return Condition(c, xyz, cache)

    def encode_posterior(self, cond: Condition, heatmap: Tensor) -> tuple[Tensor, Tensor]:
        """μ, log σ ``(B, latent)`` of q(z | condition, gt heatmap ``(B, N)``)."""
        geometry = compute_geometry(cond.xyz, self.posterior.levels, cond.cache)
        return self.posterior(cond.xyz, torch.cat([cond.c, heatmap.unsqueeze(-1)], -1), geometry)

    def decode(self, cond: Condition, z: Tensor) -> tuple[Tensor, Tensor]:
        """Latents ``z (B, K, latent)`` → heatmap ``(B, K, N)`` and force map ``(B, K, N, 3)``."""
        c = cond.c.unsqueeze(1)
        zz = z.unsqueeze(2)
        heat = self.contact_decoder.forward_parts([c, zz])[0]
        force = self.force_decoder.forward_parts([c, zz, heat])[0]
        return heat.squeeze(-1), force

    def sample_latents(self, batch: int, k: int, generator: torch.Generator | None = None,
                       device: torch.device | str = "cpu") -> Tensor:
        """``(batch, k, latent)`` draws from the standard-normal prior (on the CPU generator, then moved)."""
        z = torch.randn(batch, k, self.cfg.latent_dim, generator=generator)
        return z.to(device)

    # ---- training / inference entry points ---------------------------------------------------------------
    def forward(self, obj: Tensor, hand: Tensor, heatmap: Tensor | None = None, z: Tensor | None = None,
                num_samples: int = 1, generator: torch.Generator | None = None,
                hand_index: Tensor | None = None) -> NetOutput:
        """With ``heatmap`` (training): z from the posterior (reparameterised), K = 1. Without: prior samples.

        ``hand`` is ``(B, Nh, 6)``, or ``(H, Nh, 6)`` distinct hands with ``hand_index (B,)`` saying which
        hand each object uses (a batch holds few hands: each is encoded once).
        """
        hand_feat = self.encode_hand(hand)
        if hand_index is not None:
            hand_feat = hand_feat[hand_index]
        cond = self.encode(obj, hand_feat)
        if heatmap is not None:
            mu, log_sigma = self.encode_posterior(cond, heatmap)
            eps = torch.randn(mu.shape, generator=generator).to(mu.device)
            z = (mu + log_sigma.exp() * eps).unsqueeze(1)
            heat, force = self.decode(cond, z)
            return NetOutput(heat, force, mu, log_sigma)
        if z is None:
            z = self.sample_latents(obj.shape[0], num_samples, generator, obj.device)
        heat, force = self.decode(cond, z)
        return NetOutput(heat, force)

    def for_inference(self) -> ContactNet:
        """Eval mode with batch norm folded into the linear layers (faster; not for further training)."""
        return fold_batchnorm(self)


# ---------------------------------------------------------------------------------------------------------------
# loss
# ---------------------------------------------------------------------------------------------------------------


def kl_to_standard_normal(mu: Tensor, log_sigma: Tensor, free_bits: float = 0.0) -> Tensor:
    """KL(N(μ, σ) ‖ N(0, I)) summed over latent dimensions, averaged over the batch.

    With ``free_bits`` λ > 0 (nats), each dimension's batch-mean KL counts as max(KL_d, λ): below λ it has no
    gradient (the free-bits objective of Kingma et al. 2016).
    """
    kl_d = 0.5 * (mu.pow(2) + torch.exp(2.0 * log_sigma) - 1.0 - 2.0 * log_sigma).mean(0)
    if free_bits > 0:
        kl_d = kl_d.clamp_min(free_bits)
    return kl_d.sum()


def contact_loss(out: NetOutput, heatmap: Tensor, forcemap: Tensor, kl_weight: float,
                 train: TrainConfig) -> dict[str, Tensor]:
    """docs/REFERENCE.md §1.3: ``w_kl · (√(1 + KL²) − 1) + w_h · MSE(heatmap) + w_f · MSE(force map)``.

    With ``train.kl_free_bits`` the KL in the penalty is the free-bits one (:func:`kl_to_standard_normal`); the
    reported ``kl`` is always the plain KL.

    ``heatmap (B, N)`` in [0, 1], ``forcemap (B, N, 3)`` with largest norm 1. With ``train.heatmap_pos_weight``
    p > 0 both squared errors are weighted per point by ``1 + p · heatmap`` (normalised to a mean weight of 1
    per example): contacts cover a few percent of the points, and the unweighted loss is nearly minimised by
    predicting no contact anywhere. The reported ``heat_mse``/``force_mse`` are always the unweighted MSEs.
    """
    kl = kl_to_standard_normal(out.mu, out.log_sigma) if out.mu is not None else heatmap.new_zeros(())
    kl_term = (kl_to_standard_normal(out.mu, out.log_sigma, train.kl_free_bits)
               if out.mu is not None and train.kl_free_bits > 0 else kl)
    kl_robust = torch.sqrt(1.0 + kl_term * kl_term) - 1.0
    heat_err = (out.heatmap[:, 0] - heatmap).pow(2)
    force_err = (out.force[:, 0] - forcemap).pow(2).mean(-1)
    if train.heatmap_pos_weight > 0:
        w = 1.0 + train.heatmap_pos_weight * heatmap
        w = w / w.mean(-1, keepdim=True)
        heat_term, force_term = (w * heat_err).mean(), (w * force_err).mean()
    else:
        heat_term, force_term = heat_err.mean(), force_err.mean()
    total = kl_weight * kl_robust + train.heatmap_weight * heat_term + train.force_weight * force_term
    return {"loss": total, "kl": kl, "heat_mse": heat_err.mean().detach(), "force_mse": force_err.mean().detach()}


def parameter_count(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


__all__ = [
    "NUM_CHANNELS",
    "Condition",
    "ContactNet",
    "EncodedObject",
    "NetOutput",
    "PhysicalEncoder",
    "contact_loss",
    "encode_inputs",
    "kl_to_standard_normal",
    "mlp",
    "parameter_count",
    "physics_features",
    "run",
]
