"""``contact_net dataset``: inspect a generated set — counts, checksums, the dataset card, rendered examples.

    contact_net dataset DIR                 counts per kind and hand, rejection rates, size on disk
    contact_net dataset DIR --verify        also check every shard against its manifest sha256
    contact_net dataset DIR --card          (re)write card.md, card.json and card/*.png
    contact_net dataset DIR --render 8      with 8 example images (object cloud coloured by contact heat,
                                            contact force arrows, motion arrows)
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from contact_net.core.synthesis import dataset_format, generators

# Numeric meta fields that are identifiers or bookkeeping, not parameters worth a range in the card.
_NOT_PARAMETERS = {"seed", "cloud_seed", "task_seed", "attempt", "sim_steps", "group", "group_set", "group_size"}


def _is_group_counter(key: str) -> bool:
    """The rigid generator's query-group counters (groups made, their sizes, why pool sets were not used)."""
    return key.startswith("group") or key == "force_closure_groups"


def _numeric_leaves(d: dict[str, Any], prefix: str = "") -> dict[str, float]:
    out: dict[str, float] = {}
    for key, value in d.items():
        name = f"{prefix}{key}"
        if isinstance(value, bool):
            continue
        if isinstance(value, int | float):
            out[name] = float(value)
        elif isinstance(value, dict):
            out.update(_numeric_leaves(value, name + "."))
    return out


def card_data(directory: Path) -> dict[str, Any]:
    """Everything the card reports, as JSON-able data (reads the manifest and the shards' meta lines only)."""
    ds = dataset_format.Dataset(directory)
    manifest = ds.manifest
    kinds: dict[str, dict[str, Any]] = {}
    for entry in ds.shard_entries():
        k = kinds.setdefault(entry["kind"], {"examples": 0, "shards": 0, "bytes": 0, "hands": Counter(),
                                             "actions": Counter(), "objects": set(), "ranges": {}})
        k["examples"] += int(entry["count"])
        k["shards"] += 1
        k["bytes"] += sum(int(f["bytes"]) for f in entry["files"].values())
        for meta in ds.shard(entry).metas():
            k["hands"][str(meta.get("hand", "?"))] += 1
            action = meta.get("action")
            if isinstance(action, dict) and "type" in action:
                k["actions"][str(action["type"])] += 1
            k["objects"].add(str(meta.get("object_id") or json.dumps(meta.get("recipe"), sort_keys=True)))
            physics = meta.get("physics")
            values = _numeric_leaves(physics if isinstance(physics, dict) else {}, "physics.")
            values.update({name: v for name, v in _numeric_leaves(meta).items()
                           if "." not in name and name not in _NOT_PARAMETERS})
            for name, value in values.items():
                lo, hi = k["ranges"].get(name, (value, value))
                k["ranges"][name] = (min(lo, value), max(hi, value))
    stats = manifest.get("stats", {})
    out_kinds = {}
    for kind, k in kinds.items():
        s = stats.get(kind, {})
        attempted = int(s.get("attempted", 0))
        rejections = {key: int(v) for key, v in sorted(s.items())
                      if key not in ("attempted", "kept") and not _is_group_counter(key)}
        groups = {key: int(v) for key, v in sorted(s.items()) if _is_group_counter(key)}
        made = int(s.get("groups", s.get("kept", 0)))  # a query group is one kept attempt
        validation = validation_agreement(s) if kind in ("rigid", "articulated") else None
        out_kinds[kind] = {
            "examples": k["examples"], "shards": k["shards"], "objects": len(k["objects"]),
            "bytes": k["bytes"], "bytes_per_example": round(k["bytes"] / max(1, k["examples"]), 1),
            "hands": dict(k["hands"]), "actions": dict(k["actions"]),
            "attempted": attempted, "kept": int(s.get("kept", 0)),
            "rejections": rejections, "query_groups": groups,
            "rejection_rate": round(1.0 - made / attempted, 4) if attempted else None,
            "validation": validation,
            "ranges": {name: [round(lo, 6), round(hi, 6)] for name, (lo, hi) in sorted(k["ranges"].items())},
        }
    pending = [e["name"] for e in manifest.get("shards", []) if e.get("status") != "done"]
    return {
        "directory": str(directory),
        "format": manifest.get("format"), "format_version": manifest.get("format_version"),
        "generator": manifest.get("generator"), "seed": manifest.get("seed"), "config": manifest.get("config"),
        "examples": sum(k["examples"] for k in out_kinds.values()),
        "bytes": sum(k["bytes"] for k in out_kinds.values()),
        "kinds": out_kinds,
        "shards_done": sum(k["shards"] for k in out_kinds.values()), "shards_pending": pending,
    }


def validation_agreement(stats: dict[str, int]) -> dict[str, Any]:
    """Physical validation of rigid candidates (``contact_net.core.synthesis.validate``): of the candidates that reached
    the pybullet check, the fraction whose labelled forces reproduce the labelled motion (the rest are
    dropped as ``validation_failed``)."""
    kept, failed = int(stats.get("kept", 0)), int(stats.get("validation_failed", 0))
    checked = kept + failed
    return {"checked": checked, "agreed": kept, "agreement": round(kept / checked, 4) if checked else None}


def _validation_line(v: dict[str, Any] | None) -> str:
    if not v or v["agreement"] is None:
        return "–"
    return f"{100 * v['agreement']:.1f} % of {v['checked']}"


def card_markdown(data: dict[str, Any], images: list[str]) -> str:
    lines = [f"# Dataset card: `{Path(data['directory']).name}`", ""]
    gen = data.get("generator") or {}
    lines += [f"Format `{data['format']}` v{data['format_version']} (src/contact_net/DATASET.md); seed "
              f"{data['seed']}; generator {gen.get('package')} at {gen.get('git') or 'unknown commit'}; "
              f"derive versions {gen.get('derive_versions')}.", ""]
    lines += [f"**{data['examples']} examples**, {data['bytes'] / 1e6:.2f} MB of records in "
              f"{data['shards_done']} shards" + (f"; {len(data['shards_pending'])} shards pending" if
                                                 data["shards_pending"] else "") + ".", ""]
    lines += ["| kind | examples | objects | shards | MB | bytes/example | attempted | rejection rate | "
              "rejections | physical validation agreement | hands | actions |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for kind, k in data["kinds"].items():
        rate = "–" if k["rejection_rate"] is None else f"{100 * k['rejection_rate']:.1f} %"
        rej = ", ".join(f"{r} {n}" for r, n in k["rejections"].items()) or "–"
        hands = ", ".join(f"{h} {n}" for h, n in k["hands"].items())
        actions = ", ".join(f"{a} {n}" for a, n in k["actions"].items()) or "–"
        lines.append(f"| {kind} | {k['examples']} | {k['objects']} | {k['shards']} | {k['bytes'] / 1e6:.2f} | "
                     f"{k['bytes_per_example']:.0f} | {k['attempted']} | {rate} | {rej} | "
                     f"{_validation_line(k['validation'])} | {hands} | {actions} |")
    for kind, k in data["kinds"].items():
        if k.get("query_groups"):
            g = k["query_groups"]
            sizes = ", ".join(f"{n} of {key.removeprefix('groups_of_')}" for key, n in g.items()
                              if key.startswith("groups_of_"))
            pool = ", ".join(f"{key.removeprefix('group_')} {n}" for key, n in g.items()
                             if key.startswith("group_") and key != "group_attempted")
            lines += ["", f"**{kind} query groups** (several contact sets per query): {g.get('groups', 0)} groups, "
                      f"{k['kept'] / max(1, g.get('groups', 0)):.2f} sets per group (groups of n sets: {sizes}); "
                      f"{g.get('force_closure_groups', 0)} from force-closure sets; "
                      f"{g.get('group_attempted', 0)} pool sets sampled ({pool or 'all used'})."]
    lines += ["", "## Parameter ranges", ""]
    for kind, k in data["kinds"].items():
        if not k["ranges"]:
            continue
        lines += [f"**{kind}**", "", "| parameter | min | max |", "|---|---|---|"]
        lines += [f"| {name} | {lo:.6g} | {hi:.6g} |" for name, (lo, hi) in k["ranges"].items()]
        lines.append("")
    if images:
        lines += ["## Examples", "", "Object cloud coloured by the contact heatmap; green: contacts with their "
                  "force (rigid, N, scaled) or gripper displacement (deformable, m) as red arrows; blue: the "
                  "target motion of a subset of points.", ""]
        lines += [f"![{Path(p).stem}]({p})" for p in images]
    return "\n".join(lines) + "\n"


def render_example(example, path: Path, title: str = "") -> None:
    """A PNG of one example: the cloud coloured by contact heat, contact force and motion arrows."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts, heat = example.points, example.heatmap
    extent = float(np.ptp(pts, axis=0).max()) or 1.0
    fig = plt.figure(figsize=(6.4, 5.2))
    ax = fig.add_subplot(projection="3d")
    sc = ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], c=heat, cmap="inferno", vmin=0.0, vmax=1.0, s=2, depthshade=False)
    stride = max(1, len(pts) // 96)
    sub = np.arange(0, len(pts), stride)
    m = example.motion[sub]
    ax.quiver(pts[sub, 0], pts[sub, 1], pts[sub, 2], m[:, 0], m[:, 1], m[:, 2], color="tab:blue", linewidth=0.6,
              arrow_length_ratio=0.2)
    c = example.contacts
    if len(c):
        f = example.contact_forces[: len(c)].astype(np.float64)
        if example.object_type in ("rigid", "articulated"):  # newtons: scale the largest to 30 % of the object
            f = f * (0.3 * extent / max(float(np.linalg.norm(f, axis=1).max()), 1e-9))
        p = pts[c]
        ax.scatter(p[:, 0], p[:, 1], p[:, 2], c="lime", s=40, edgecolors="k", depthshade=False)
        ax.quiver(p[:, 0], p[:, 1], p[:, 2], f[:, 0], f[:, 1], f[:, 2], color="red", linewidth=1.5,
                  arrow_length_ratio=0.2)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 1e-3)
    for setter, c0 in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
        setter(c0 - half, c0 + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(title or f"{example.object_type} · {example.hand}", fontsize=9)
    fig.colorbar(sc, ax=ax, shrink=0.6, label="contact heat")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def render_examples(directory: Path, n: int, out_dir: Path) -> list[Path]:
    """``n`` example images, spread over kinds (round-robin) and over each kind's first shard."""
    ds = dataset_format.Dataset(directory)
    by_kind: dict[str, list[dict[str, Any]]] = {}
    for entry in ds.shard_entries():
        by_kind.setdefault(entry["kind"], []).append(entry)
    picks: list[tuple[str, int]] = []
    kinds = sorted(by_kind)
    per_kind = {kind: 0 for kind in kinds}
    while len(picks) < n and kinds:
        for kind in list(kinds):
            if len(picks) == n:
                break
            per_kind[kind] += 1
            picks.append((kind, per_kind[kind] - 1))
    paths = []
    for kind, j in picks:
        shard = ds.shard(by_kind[kind][0])
        count = per_kind[kind]
        index = min(len(shard) - 1, (j * len(shard)) // max(1, count))
        record = shard[index]
        try:
            example = generators.derive_record(record)
        except ImportError as exc:  # e.g. the rigid generator is not installed here
            print(f"contact_net dataset: cannot render {kind} examples: {exc}", file=sys.stderr)
            continue
        path = out_dir / f"example-{len(paths):02d}-{kind}.png"
        render_example(example, path, title=f"{example.object_type} · {example.hand}\n{example.source}")
        paths.append(path)
    return paths


def write_card(directory: Path, render: int = 4) -> dict[str, Any]:
    """Write ``card.json``, ``card.md`` and ``card/example-*.png`` into the dataset directory."""
    directory = Path(directory)
    data = card_data(directory)
    images: list[str] = []
    if render > 0:
        images = [str(p.relative_to(directory)) for p in render_examples(directory, render, directory / "card")]
    data["images"] = images
    (directory / "card.json").write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    (directory / "card.md").write_text(card_markdown(data, images))
    return data


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="contact_net dataset",
                                description="Inspect a generated set: counts, checksums, the dataset card, "
                                            "rendered examples.")
    p.add_argument("directory", help="a directory written by `contact_net generate`")
    p.add_argument("--verify", action="store_true", help="check every done shard against its sha256")
    p.add_argument("--card", action="store_true", help="(re)write card.md, card.json and the example images")
    p.add_argument("--render", type=int, default=None, help="example images to render (implies --card; default 4)")
    p.add_argument("--json", action="store_true", help="print the card data as JSON")
    args = p.parse_args(argv)
    directory = Path(args.directory)
    try:
        if args.card or args.render is not None:
            data = write_card(directory, render=4 if args.render is None else args.render)
        else:
            data = card_data(directory)
    except dataset_format.FormatError as exc:
        print(f"contact_net dataset: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(data, indent=1, sort_keys=True))
    else:
        print(f"{directory}: {data['examples']} examples, {data['bytes'] / 1e6:.2f} MB, "
              f"{data['shards_done']} shards done, {len(data['shards_pending'])} pending")
        for kind, k in data["kinds"].items():
            rate = "–" if k["rejection_rate"] is None else f"{100 * k['rejection_rate']:.1f} %"
            print(f"  {kind:<11} {k['examples']:>7} examples  {k['objects']:>5} objects  "
                  f"{k['bytes_per_example']:>7.0f} B/example  rejected {rate}  hands "
                  + ", ".join(f"{h} {n}" for h, n in k["hands"].items()))
    if args.verify:
        bad = dataset_format.Dataset(directory).verify()
        if bad:
            print(f"checksum mismatch or missing files: {', '.join(bad)}", file=sys.stderr)
            return 1
        print("all shards match their checksums")
    return 0


if __name__ == "__main__":
    sys.exit(main())
