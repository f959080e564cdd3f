"""Checkpoints as safetensors files with their configuration embedded.

Every checkpoint holds the network's ``state_dict`` (tensors ``model.<name>``, Γ and batch-norm statistics
included) and, in its string metadata, the :class:`~contact_net.core.network.config.NetConfig` as JSON, so a file alone
rebuilds its network. Two kinds:

- ``inference``: weights only, optionally stored as float16 (half the size; loaded back as float32);
- ``resumable``: also Adam's moments (``optim.<i>.<name>``, optionally bfloat16 to halve them), the optimiser's
  param groups, the :class:`~contact_net.core.network.config.TrainConfig`, the step, and the trainer's own state (the
  position in the data stream). Training draws every random number of step ``s`` from generators seeded by
  ``(seed, s)``, so no RNG state needs saving for a resumed run to continue exactly as an uninterrupted one.

The metadata also records the training metrics at save time (``metrics``), which the model card reports.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from contact_net.core.network.config import NetConfig, TrainConfig

FORMAT = "contact_net.checkpoint/1"
_DTYPES = {"float32": torch.float32, "float16": torch.float16, "bfloat16": torch.bfloat16}


@dataclass
class Checkpoint:
    """What a checkpoint file holds, loaded."""

    net_config: NetConfig
    model_state: dict[str, torch.Tensor]
    kind: str = "inference"
    step: int = 0
    train_config: TrainConfig | None = None
    optimizer_state: dict[str, Any] | None = None  # a torch optimiser state_dict (float32 moments)
    trainer_state: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, Any] = field(default_factory=dict)
    metadata: dict[str, str] = field(default_factory=dict)

    def build_model(self, device: str | torch.device = "cpu"):
        """A :class:`~contact_net.core.network.model.ContactNet` with these weights (in eval mode)."""
        from contact_net.core.network.model import ContactNet

        model = ContactNet(self.net_config)
        model.load_state_dict(self.model_state, strict=True)
        return model.to(device).eval()


def save_checkpoint(path: str | Path, model: torch.nn.Module, net_config: NetConfig, *,
                    kind: str = "inference", weights_dtype: str = "float32", step: int = 0,
                    train_config: TrainConfig | None = None, optimizer: torch.optim.Optimizer | None = None,
                    optimizer_dtype: str = "float32", trainer_state: dict[str, Any] | None = None,
                    metrics: dict[str, Any] | None = None) -> Path:
    """Write ``model`` (and for ``kind='resumable'`` the optimiser) to ``path`` atomically; returns the path.

    ``weights_dtype`` float16 is for shipped inference checkpoints only (resumable ones keep float32 weights).
    """
    from safetensors.torch import save_file

    if kind not in ("inference", "resumable"):
        raise ValueError(f"checkpoint kind must be inference or resumable, got {kind!r}")
    if kind == "resumable" and (optimizer is None or train_config is None):
        raise ValueError("a resumable checkpoint needs the optimizer and the train config")
    wdtype = _DTYPES[weights_dtype if kind == "inference" else "float32"]
    tensors: dict[str, torch.Tensor] = {}
    for name, t in model.state_dict().items():
        t = t.detach().cpu()
        tensors[f"model.{name}"] = (t.to(wdtype) if t.is_floating_point() else t).contiguous().clone()
    meta: dict[str, str] = {
        "format": FORMAT,
        "kind": kind,
        "net_config": net_config.to_json(),
        "weights_dtype": weights_dtype if kind == "inference" else "float32",
        "step": str(int(step)),
        "created_unix": f"{time.time():.0f}",
        "torch": torch.__version__,
        "metrics": json.dumps(metrics or {}, sort_keys=True),
        "trainer_state": json.dumps(trainer_state or {}, sort_keys=True),
    }
    if train_config is not None:
        meta["train_config"] = train_config.to_json()
    if kind == "resumable":
        odtype = _DTYPES[optimizer_dtype]
        state = optimizer.state_dict()
        scalars: dict[str, dict[str, Any]] = {}
        for idx, per_param in state["state"].items():
            for key, value in per_param.items():
                if torch.is_tensor(value) and key != "step":
                    v = value.detach().cpu()
                    tensors[f"optim.{idx}.{key}"] = (v.to(odtype) if v.is_floating_point() else v).contiguous()
                else:
                    scalars.setdefault(str(idx), {})[key] = float(value.item() if torch.is_tensor(value) else value)
        meta["optimizer_scalars"] = json.dumps(scalars, sort_keys=True)
        meta["optimizer_param_groups"] = json.dumps(state["param_groups"], sort_keys=True)
        meta["optimizer_dtype"] = optimizer_dtype
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    save_file(tensors, str(tmp), metadata=meta)
    tmp.replace(path)
    return path


def read_metadata(path: str | Path) -> dict[str, str]:
    """The string metadata of a checkpoint file (cheap: the tensors are not read)."""
    from safetensors import safe_open

    with safe_open(str(path), framework="pt") as f:
        return dict(f.metadata() or {})


def load_checkpoint(path: str | Path) -> Checkpoint:
    """Read a checkpoint written by :func:`save_checkpoint` (tensors on the CPU, weights as float32)."""
    from safetensors.torch import load_file

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    meta = read_metadata(path)
    if meta.get("format") != FORMAT:
        raise ValueError(f"{path} is not a contact_net checkpoint (format {meta.get('format')!r}, want {FORMAT!r})")
    tensors = load_file(str(path))
    model_state = {k[len("model."):]: (v.float() if v.is_floating_point() else v)
                   for k, v in tensors.items() if k.startswith("model.")}
    ckpt = Checkpoint(
        net_config=NetConfig.from_json(meta["net_config"]),
        model_state=model_state,
        kind=meta.get("kind", "inference"),
        step=int(meta.get("step", 0)),
        train_config=TrainConfig.from_json(meta["train_config"]) if "train_config" in meta else None,
        trainer_state=json.loads(meta.get("trainer_state", "{}")),
        metrics=json.loads(meta.get("metrics", "{}")),
        metadata=meta,
    )
    if ckpt.kind == "resumable":
        scalars = json.loads(meta.get("optimizer_scalars", "{}"))
        state: dict[int, dict[str, Any]] = {}
        for key, value in tensors.items():
            if key.startswith("optim."):
                _, idx, name = key.split(".", 2)
                state.setdefault(int(idx), {})[name] = value.float() if value.is_floating_point() else value
        for idx, values in scalars.items():
            for name, value in values.items():
                state.setdefault(int(idx), {})[name] = torch.tensor(value, dtype=torch.float32)
        ckpt.optimizer_state = {"state": state, "param_groups": json.loads(meta["optimizer_param_groups"])}
    return ckpt


def load_model(path: str | Path, device: str | torch.device = "cpu"):
    """``(model in eval mode, NetConfig)`` from a checkpoint of either kind."""
    ckpt = load_checkpoint(path)
    return ckpt.build_model(device), ckpt.net_config
