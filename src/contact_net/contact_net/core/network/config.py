"""Configuration of the heatmap network and of its training, as typed dataclasses.

Two network presets share one code path (docs/REFERENCE.md §1.2 for the original's sizes):

- ``paper``: the ManiFoundation sizes (PointNet++ 512/128/all centroids, 128-d object features, 16-d hand
  feature, 64-d latent, decoders PointNet(·, 128, ·)), about 5 M parameters;
- ``compact``: the same architecture with fewer centroids, neighbours and channels, sized for training and
  inference on a CPU (one query in a few milliseconds).

A :class:`NetConfig` is embedded in every checkpoint (``checkpoint.py``), so a checkpoint alone rebuilds its
network. Both presets are also written as YAML under ``config/contact_net/`` (``net:`` and ``train:``
sections); ``contact_net train --config`` takes a preset name or such a file.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from contact_geometry.config import ConfigError, from_dict, load_yaml

PRESETS = ("paper", "compact")


@dataclass(frozen=True)
class SetAbstractionConfig:
    """One PointNet++ set-abstraction level.

    ``npoint`` centroids by farthest-point sampling (0 = group all points into one), ``nsample`` neighbours
    within ``radius`` (normalised units: the object cloud lies inside [-1, 1]^3), shared MLP widths ``mlp``.
    """

    npoint: int
    radius: float
    nsample: int
    mlp: tuple[int, ...]

    @property
    def group_all(self) -> bool:
        return self.npoint <= 0


@dataclass(frozen=True)
class NetConfig:
    """Sizes of every module of the network (docs/REFERENCE.md §1.2). All lengths in normalised object units."""

    name: str = "paper"
    num_points: int = 2048  # object and hand points per query (inputs are resampled to this)
    # Physical-property encoder Γ: one MLP 1 → hidden → out per property slot, averaged over present slots.
    physics_hidden: int = 16
    physics_dim: int = 10
    # Object encoder φ_o: PointNet++ (segmentation variant), input = 13 object channels + Γ.
    object_sa: tuple[SetAbstractionConfig, ...] = (
        SetAbstractionConfig(512, 0.2, 32, (128, 256)),
        SetAbstractionConfig(128, 0.4, 64, (256, 512)),
        SetAbstractionConfig(0, 0.0, 0, (512, 1024)),
    )
    object_fp: tuple[tuple[int, ...], ...] = ((1024, 512), (512, 256), (256, 128))  # FP3, FP2, FP1
    object_dim: int = 128  # the head's width: per-point object feature size
    # Hand encoder φ_h: PointNet(6, hand_hidden, hand_dim), max-pooled.
    hand_hidden: int = 128
    hand_dim: int = 16
    # CVAE posterior φ_q: PointNet++ classification variant over [condition | gt heatmap].
    posterior_sa: tuple[SetAbstractionConfig, ...] = (
        SetAbstractionConfig(512, 0.08, 32, (64, 64, 128)),
        SetAbstractionConfig(128, 0.16, 64, (128, 128, 256)),
        SetAbstractionConfig(0, 0.0, 0, (256, 256, 512)),
    )
    posterior_fc: tuple[int, ...] = (256, 128)
    posterior_dim: int = 128
    posterior_dropout: float = 0.2
    latent_hidden: int = 256
    latent_dim: int = 64
    # Contact decoder φ_c = PointNet(cond + z, decoder_hidden, 1); force decoder φ_f = PointNet(cond + z + 1, ·, 3).
    decoder_hidden: int = 128
    # How the per-point motion (channels 7-9) is scaled: "divisor" = metres / the normalisation divisor (the
    # original); "max_norm" = that, then rescaled so the largest point displacement is 1 (the network sees the
    # motion's shape, not its size; rigid wrenches are directions anyway).
    motion_normalisation: str = "max_norm"

    def __post_init__(self) -> None:
        if self.motion_normalisation not in ("divisor", "max_norm"):
            raise ValueError(f"motion_normalisation must be 'divisor' or 'max_norm', got {self.motion_normalisation!r}")
        if len(self.object_fp) != len(self.object_sa):
            raise ValueError("object_fp needs one feature-propagation level per set-abstraction level")
        for level in (*self.object_sa, *self.posterior_sa):
            if not level.group_all and (level.nsample < 1 or level.radius <= 0 or level.npoint > self.num_points):
                raise ValueError(f"unusable set-abstraction level {level}")
        if self.latent_dim < 1 or self.num_points < 16:
            raise ValueError("latent_dim must be >= 1 and num_points >= 16")

    @property
    def condition_dim(self) -> int:
        """Per-point condition c = [xyz | φ_o | φ_h]."""
        return 3 + self.object_dim + self.hand_dim

    # ---- (de)serialisation -----------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return _plain(asdict(self))

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "NetConfig") -> NetConfig:
        return from_dict(cls, data, where)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> NetConfig:
        return cls.from_dict(json.loads(text))

    @classmethod
    def preset(cls, name: str) -> NetConfig:
        if name == "paper":
            return cls()
        if name == "compact":
            return COMPACT
        raise KeyError(f"unknown network preset {name!r}; presets are {PRESETS}")


COMPACT = NetConfig(
    name="compact",
    object_sa=(
        SetAbstractionConfig(256, 0.2, 16, (64, 128)),
        SetAbstractionConfig(64, 0.4, 32, (128, 256)),
        SetAbstractionConfig(0, 0.0, 0, (256, 512)),
    ),
    object_fp=((256, 256), (256, 128), (128, 64)),
    object_dim=64,
    hand_hidden=32,
    hand_dim=16,
    # The first two levels repeat the object encoder's (npoint, radius, nsample): their sampling and grouping
    # is computed once and shared. The posterior only has to encode the gt heatmap into z: it is kept narrow
    # (it runs in training only, where it was 40 % of the CPU time at the object encoder's widths).
    posterior_sa=(
        SetAbstractionConfig(256, 0.2, 16, (32, 32, 64)),
        SetAbstractionConfig(64, 0.4, 32, (64, 64, 128)),
        SetAbstractionConfig(0, 0.0, 0, (128, 128, 256)),
    ),
    posterior_fc=(256, 128),
    posterior_dim=64,
    latent_hidden=128,
    latent_dim=64,
    decoder_hidden=32,
)


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation and bookkeeping of ``contact_net train`` (docs/REFERENCE.md §1.3-1.4 for the original's values)."""

    steps: int = 20_000
    batch_size: int = 32
    lr: float = 1e-3
    lr_final_fraction: float = 0.1  # cosine decay to lr * this at the last step (the original never decayed)
    warmup_steps: int = 200  # linear learning-rate warm-up
    weight_decay: float = 0.0
    grad_clip: float = 5.0  # max gradient norm (0 = off)
    seed: int = 666
    # Loss: w_kl(t) * robust KL + heatmap_weight * MSE(heatmap) + force_weight * MSE(force map). Our heatmap
    # targets are in [0, 1]; the original's were in [0, 10] with weight 1, i.e. weight 100 on this scale.
    heatmap_weight: float = 100.0
    force_weight: float = 100.0
    heatmap_pos_weight: float = 0.0  # > 0: weight each point's errors by 1 + this × its gt heat (see contact_loss)
    kl_coef: float = 0.05
    kl_start: float = 1e-7
    kl_warmup_steps: int = 5_000  # the KL weight rises linearly from kl_start to kl_coef over these steps
    # Free bits (Kingma et al. 2016, "Improved variational inference with inverse autoregressive flow"), against
    # posterior collapse: each latent dimension's batch-mean KL below this many nats is not penalised, so the
    # posterior may carry up to latent_dim × this without cost and the decoder has a reason to read z (0 = off).
    kl_free_bits: float = 0.0
    hint_prob: float = 0.3  # share of training samples whose channels 10-11 carry the gt heatmap as a hint
    region_all_ones_prob: float = 0.0  # rigid: replace the region mask by all ones (when the loader does not)
    physics_dropout: float = 0.1  # share of samples fed with every property absent (trains Γ's "absent" input)
    # Single-view augmentation (what a robot's one camera sees): in this share of the rigid samples only the
    # points visible from a random viewpoint are kept (contacts out of view dropped; the view is re-drawn
    # until one contact is visible), then resampled to num_points as the predictor does (training.data).
    partial_view_prob: float = 0.0
    partial_view_distance: tuple[float, float] = (2.0, 4.0)  # camera distance range, × the cloud's radius
    # Bookkeeping.
    log_every: int = 20
    eval_every: int = 1_000
    save_every: int = 1_000
    eval_examples: int = 256  # held-out examples per evaluation
    val_fraction: float = 0.1  # share of *objects* held out when the data has no split of its own
    optimizer_dtype: str = "float32"  # dtype of Adam's moments in resumable checkpoints (bfloat16 halves them)
    device: str = "auto"  # auto = cuda when available, else cpu
    num_threads: int = 0  # torch intra-op threads on CPU (0 = torch's default)

    def __post_init__(self) -> None:
        if self.steps < 0 or self.batch_size < 1 or self.lr <= 0:
            raise ValueError("steps must be >= 0, batch_size >= 1 and lr > 0")
        if self.kl_free_bits < 0 or not 0.0 <= self.partial_view_prob <= 1.0:
            raise ValueError("kl_free_bits must be >= 0 and partial_view_prob in [0, 1]")
        lo, hi = self.partial_view_distance
        if not 1.0 < lo <= hi:
            raise ValueError(f"partial_view_distance must be (lo, hi) with 1 < lo <= hi, got {(lo, hi)}")
        if self.optimizer_dtype not in ("float32", "bfloat16", "float16"):
            raise ValueError(f"optimizer_dtype must be float32, bfloat16 or float16, got {self.optimizer_dtype!r}")

    def kl_weight(self, step: int) -> float:
        """The KL weight at ``step`` (0-based): a linear ramp, then constant."""
        if self.kl_warmup_steps <= 0:
            return self.kl_coef
        u = min(1.0, step / self.kl_warmup_steps)
        return self.kl_start + u * (self.kl_coef - self.kl_start)

    def learning_rate(self, step: int) -> float:
        """Warm-up, then cosine decay from ``lr`` to ``lr * lr_final_fraction`` at ``steps``."""
        import math

        if self.warmup_steps > 0 and step < self.warmup_steps:
            return self.lr * (step + 1) / self.warmup_steps
        span = max(1, self.steps - self.warmup_steps)
        u = min(1.0, (step - self.warmup_steps) / span)
        low = self.lr * self.lr_final_fraction
        return low + 0.5 * (self.lr - low) * (1.0 + math.cos(math.pi * u))

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "TrainConfig") -> TrainConfig:
        return from_dict(cls, data, where)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> TrainConfig:
        return cls.from_dict(json.loads(text))

    def replace(self, **changes: Any) -> TrainConfig:
        return replace(self, **changes)


TRAIN_PRESETS: dict[str, TrainConfig] = {
    "paper": TrainConfig(batch_size=64, lr=1e-4, warmup_steps=0, lr_final_fraction=1.0, kl_warmup_steps=20_000),
    "compact": TrainConfig(),
}


@dataclass(frozen=True)
class ExperimentConfig:
    """What a YAML config file holds: the network and its training."""

    net: NetConfig = field(default_factory=NetConfig)
    train: TrainConfig = field(default_factory=TrainConfig)

    @classmethod
    def preset(cls, name: str) -> ExperimentConfig:
        return cls(NetConfig.preset(name), TRAIN_PRESETS[name])

    def to_dict(self) -> dict[str, Any]:
        return {"net": self.net.to_dict(), "train": self.train.to_dict()}

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "config") -> ExperimentConfig:
        """``net:`` and ``train:`` sections; keys left out take the dataclass defaults."""
        return from_dict(cls, data, where)


def load_config(name_or_path: str | Path) -> ExperimentConfig:
    """A preset name (``paper``, ``compact``) or a YAML file with ``net:`` / ``train:`` sections.

    Keys left out of a file take the dataclass defaults (for ``net:``, the paper's sizes).
    """
    if str(name_or_path) in PRESETS:
        return ExperimentConfig.preset(str(name_or_path))
    path = Path(name_or_path)
    if not path.is_file():
        raise FileNotFoundError(f"config {str(path)!r} is neither a preset ({', '.join(PRESETS)}) nor a file")
    data = load_yaml(path, "contact_net config") or {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping with net: and train: sections")
    return ExperimentConfig.from_dict(data, str(path))


def save_config(config: ExperimentConfig, path: str | Path) -> None:
    import yaml

    header = (f"# contact_net experiment config '{config.net.name}' (contact_net.core.network.config); lengths in\n"
              "# normalised object units (the cloud inside [-1, 1]^3). Written by save_config.\n")
    class _Dumper(yaml.SafeDumper):  # mappings in block style, lists of numbers in flow style
        pass

    _Dumper.add_representer(list, lambda d, v: d.represent_sequence(
        "tag:yaml.org,2002:seq", v, flow_style=not any(isinstance(x, dict) for x in v)))
    body = yaml.dump(config.to_dict(), Dumper=_Dumper, sort_keys=False, default_flow_style=False, width=100)
    Path(path).write_text(header + body)


def _plain(value: Any) -> Any:
    """Tuples → lists, recursively (for JSON/YAML)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value
