"""What a training run leaves besides its checkpoints: the loss plot, the model card, and the export of its model
as the shipped checkpoint."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

from contact_net.core.network.checkpoint import load_checkpoint, save_checkpoint
from contact_net.core.network.model import ContactNet, parameter_count
from contact_net.core.network.predictor import shipped_checkpoint
from contact_net.training.metrics_log import read_log

QUALITY_BEGIN, QUALITY_END = "<!-- quality:begin -->", "<!-- quality:end -->"


def plot_losses(log_path: str | Path, png_path: str | Path) -> None:
    """Loss curves (total, heatmap MSE, force MSE, KL; train and held-out) from ``metrics.jsonl`` to a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    records = read_log(log_path)
    if not records:
        return
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.6))
    for ax, key in zip(axes, ("loss", "heat_mse", "force_mse", "kl")):
        for split, style in (("train", "-"), ("val", "o-")):
            pts = [(r["step"], r[key]) for r in records if r.get("split") == split and key in r]
            if pts:
                xs, ys = zip(*pts)
                ax.plot(xs, ys, style, label=split, markersize=3)
        ax.set_title(key)
        ax.set_xlabel("step")
        if key != "kl":
            ax.set_yscale("log")
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(png_path, dpi=90)
    plt.close(fig)


def generate_command(manifest: dict[str, Any], out: str = "DATA_DIR") -> str:
    """The ``contact_net generate`` command that recreates a dataset, from its manifest's request."""
    c = manifest.get("config", {})
    parts = ["contact_net generate", out]
    for kind in ("rigid", "cloth", "plasticine", "rope"):
        if c.get(kind):
            parts += [f"--{kind}", str(c[kind])]
    per_object = {"examples_per_object": "rigid", "cloth_per_object": "cloth",
                  "plasticine_per_object": "plasticine", "rope_per_object": "rope"}
    for key in (*per_object, "shard_size", "seed"):
        if key in c and (key not in per_object or c.get(per_object[key])):
            parts += [f"--{key.replace('_', '-')}", str(c[key])]
    if c.get("hands"):
        parts += ["--hands", ",".join(c["hands"])]
    return " ".join(parts)


def write_model_card(run_dir: str | Path, data_dir: str | Path | None = None) -> Path:
    """``MODEL_CARD.md`` of a run: what the checkpoint is, how to rebuild it, what it scores on held-out objects.

    Rewritten after every run from the run's checkpoint; a quality block written by ``bench/contact_net.py
    --quality --card`` (between the quality markers) is kept.
    """
    run = Path(run_dir)
    ckpt = load_checkpoint(run / "model.safetensors")
    net, cfg, state = ckpt.net_config, ckpt.train_config, ckpt.trainer_state
    val = ckpt.metrics.get("val", {})
    manifest = {}
    if data_dir is not None and (Path(data_dir) / "manifest.json").is_file():
        manifest = json.loads((Path(data_dir) / "manifest.json").read_text())
    size_mb = (run / "model.safetensors").stat().st_size / 1e6
    hours = float(state.get("train_time_s", 0.0)) / 3600.0
    lines = [
        f"# contact_net `{net.name}` checkpoint",
        "",
        f"The contact/force heatmap network (docs/REFERENCE.md §1) in its `{net.name}` configuration: "
        f"{parameter_count(ContactNet(net)):,} parameters, `model.safetensors` {size_mb:.1f} MB (weights + "
        "config; `contact_net.core.network.checkpoint`). Trained on the data-synthesis shards only; the evaluation "
        "objects (pybullet_data `random_urdfs`) and the Allegro hand are never trained on.",
        "",
        "## Training",
        "",
        f"- steps: {ckpt.step} × batch {cfg.batch_size if cfg else '?'} "
        f"(Adam, lr {cfg.lr if cfg else '?'}, seed {cfg.seed if cfg else '?'})",
        f"- training time: {hours:.2f} h wall clock over {len(state.get('commands', [])) or 1} run(s)"
        f" ({cfg.device if cfg else '?'}, {cfg.num_threads if cfg else '?'} threads; 0 = torch default)",
        f"- held-out split: {100 * (cfg.val_fraction if cfg else 0):.0f} % of the *objects*",
        "",
        "Reproduce (from the repository alone):",
        "",
        "```bash",
    ]
    if manifest:
        lines.append(generate_command(manifest))
    lines += [*state.get("commands", ["contact_net train ..."]), "```", "", "## Held-out metrics (last evaluation)", ""]
    if val:
        lines += ["| metric | value |", "|---|---|"]
        lines += [f"| {k} | {v:.4g} |" if isinstance(v, float) else f"| {k} | {v} |" for k, v in sorted(val.items())]
    else:
        lines.append("(no evaluation yet)")
    if manifest:
        kept = {k: v.get("kept") for k, v in manifest.get("stats", {}).items()}
        lines += ["", f"Data: {kept} examples kept (generator {manifest.get('generator', {}).get('package')}, "
                  f"derive versions {manifest.get('generator', {}).get('derive_versions')})."]
    card = run / "MODEL_CARD.md"
    quality = ""
    if card.exists():
        old = card.read_text()
        if QUALITY_BEGIN in old and QUALITY_END in old:
            quality = old[old.index(QUALITY_BEGIN):old.index(QUALITY_END) + len(QUALITY_END)]
    lines += ["", "## Unseen objects, unseen hand (`bench/contact_net.py --quality`)", "",
              quality or f"{QUALITY_BEGIN}\n(not measured yet)\n{QUALITY_END}", ""]
    card.write_text("\n".join(lines))
    return card


def export_checkpoint(run_dir: str | Path, dest: str | Path | None = None, half: bool = False) -> Path:
    """Copy a run's inference checkpoint and model card to where the predictor looks by default (or ``dest``)."""
    run = Path(run_dir)
    target = Path(dest) if dest else shipped_checkpoint()
    ckpt = load_checkpoint(run / "model.safetensors")
    save_checkpoint(target, ckpt.build_model(), ckpt.net_config, weights_dtype="float16" if half else "float32",
                    step=ckpt.step, train_config=ckpt.train_config, trainer_state=ckpt.trainer_state,
                    metrics=ckpt.metrics)
    if (run / "MODEL_CARD.md").exists():
        shutil.copyfile(run / "MODEL_CARD.md", target.with_name("MODEL_CARD.md"))
    return target
