#!/usr/bin/env python3
"""Accuracy of contact_perception's object clouds on the simulated kitchen and tabletop scenes.

For each scene (seeded, rendered at 640x480 from the view in ``sim_bridge.testing.simdata.VIEWS``), each backend
(``ground_truth``, ``geometric``) and depth noise off and on (``--noise``, std at 1 m, growing with depth squared
as ``sim_node``'s ``depth_noise_std_m``), every *visible object of at least 4 cm* is asked for by a prompt and
its cloud compared with the simulator's ground truth:

- centroid error: the cloud's centroid (its pose) against the centroid of the object's visible surface — its
  pixels in the simulator's segmentation, back-projected with the noise-free depth;
- label: the cloud answering the prompt is that object (ground truth: its id is the object; geometric: its mask
  overlaps the object's more than any other's, and by at least half);
- 3-D box IoU: the cloud's box (object frame, size, box centre) against the object's true box (gravity-aligned,
  the smallest footprint rectangle, from points rendered all around the object alone).

Visible = at least half of the object's pixels are seen (against the object rendered alone from the same camera)
and none of it lies outside the image.  Prompts: ground truth asks by the object's name; geometric by what a
person would say — the dominant colour name of the object's pixels and its kind ("blue cup", "white milk box",
"green object"), with "left"/"right" added where another object has the same colour.  Object parts (ground
truth only: "microwave door", "door handle", "the handle of the cup") are reported in a table of their own.

Targets (issue 4): centroid error <= 1 cm, label correct, IoU >= 0.5.

    python bench/perception_accuracy.py [--scenes kitchen tabletop] [--noise 0.002] [--seeds 0 1 2]

Prints one table per scene, backend and noise level, a summary, then one JSON line last.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

KINDS = {
    "microwave": "microwave",
    "toaster": "toaster",
    "plate": "plate",
    "bread": "bread",
    "cup": "cup",
    "milk": "milk box",
    "mug": "mug",
    "duck": "duck",
    "teddy": "teddy",
    "fridge": "fridge",
}
PARTS = {  # prompt -> (object, link) it must find
    "microwave door": ("microwave", "door"),
    "door handle": (None, "handle"),  # the microwave's or the fridge's: the more visible one
    "the handle of the cup": ("cup", "handle"),
}
CENTROID_TOL_M = 0.01
IOU_MIN = 0.5
MIN_SIZE_M = 0.04
MIN_VISIBLE = 0.5


def geometric_prompts(truths, rgb) -> dict[str, str]:
    """name -> prompt: colour + kind, and a position word where another object has the same colour."""
    from contact_perception.core.prompts import colour_shares, dominant_colour

    colour = {t.name: dominant_colour(colour_shares(rgb[t.mask])) for t in truths}
    u = {t.name: float(np.nonzero(t.mask)[1].mean()) for t in truths}
    prompts = {}
    for t in truths:
        kind = KINDS.get(t.name, "object")
        same = sorted((n for n in colour if colour[n] == colour[t.name]), key=u.get)
        where = ""
        if len(same) > 1:
            where = " on the left" if same[0] == t.name else " on the right" if same[-1] == t.name else " in the middle"
        prompts[t.name] = f"{colour[t.name]} {kind}{where}"
    return prompts


def evaluate(sim, frame_gt, frame, truths, backend_name: str, perception) -> list[dict]:
    from sim_bridge.testing.simdata import Box, box_iou

    rows = []
    if backend_name == "ground_truth":
        prompts = {t.name: t.name for t in truths}
    else:
        prompts = geometric_prompts(truths, frame.rgb)
    t0 = time.perf_counter()
    result = perception.run(frame, list(prompts.values()))
    elapsed_ms = (time.perf_counter() - t0) * 1e3
    by_prompt = {o.prompt: o for o in result.objects}
    masks = {n: np.isin(frame_gt.segmentation, sim.segment_ids(n)) for n in sim.world.scene.names}
    for t in truths:
        prompt = prompts[t.name]
        obj = by_prompt.get(prompt)
        row = {"object": t.name, "prompt": prompt, "pixels": t.pixels, "found": obj is not None}
        if obj is not None:
            c = obj.cloud
            if backend_name == "ground_truth":
                label_ok = obj.id == t.name
            else:
                full = obj.region.full(frame.shape)
                overlaps = {n: (full & m).sum() / max((full | m).sum(), 1) for n, m in masks.items()}
                best = max(overlaps, key=overlaps.get)
                label_ok = best == t.name and overlaps[best] >= 0.5
            row.update(
                centroid_err_cm=float(np.linalg.norm(c.centroid - t.visible_centroid) * 100),
                label_ok=bool(label_ok),
                iou=float(box_iou(Box(c.box_center, c.rotation, c.size), t.box)),
                size_cm=[round(float(v) * 100, 1) for v in c.size],
                true_cm=[round(float(v) * 100, 1) for v in t.box.size],
                score=round(float(obj.score), 2),
            )
        else:
            row.update(centroid_err_cm=None, label_ok=False, iou=0.0, why=result.unmatched.get(prompt, ""))
        row["ok"] = bool(
            row["found"] and row["label_ok"] and row["centroid_err_cm"] <= CENTROID_TOL_M * 100
            and row["iou"] >= IOU_MIN
        )
        rows.append(row)
    for row in rows:
        row["run_ms"] = round(elapsed_ms, 1)
    return rows


def evaluate_parts(sim, frame_gt, frame, perception) -> list[dict]:
    from sim_bridge.testing.simdata import Box, box_iou, object_truth

    result = perception.run(frame, list(PARTS))
    by_prompt = {o.prompt: o for o in result.objects}
    rows = []
    for prompt, (obj_name, link) in PARTS.items():
        obj = by_prompt.get(prompt)
        if obj is None:
            rows.append({"part": prompt, "found": False, "ok": False, "why": result.unmatched.get(prompt, "")})
            continue
        got_obj, _, got_link = obj.id.partition("/")
        label_ok = got_link == link and (obj_name is None or got_obj == obj_name)
        truth = object_truth(sim, frame_gt, got_obj, got_link)
        c = obj.cloud
        err = float(np.linalg.norm(c.centroid - truth.visible_centroid) * 100)
        iou = float(box_iou(Box(c.box_center, c.rotation, c.size), truth.box))
        rows.append({
            "part": prompt, "id": obj.id, "found": True, "label_ok": bool(label_ok), "pixels": truth.pixels,
            "centroid_err_cm": err, "iou": iou, "size_cm": [round(float(v) * 100, 1) for v in c.size],
            "true_cm": [round(float(v) * 100, 1) for v in truth.box.size],
            "ok": bool(label_ok and err <= CENTROID_TOL_M * 100),
        })
    return rows


def print_table(title: str, rows: list[dict], key: str = "object") -> None:
    print(f"\n{title}")
    print(f"  {key:<24} {'prompt / id':<28} {'px':>6} {'label':>5} {'c.err cm':>8} {'IoU':>5} "
          f"{'size cm':>18} {'true cm':>18}  ok")
    for r in rows:
        prompt = r.get("prompt", r.get("id", ""))
        if not r["found"]:
            print(f"  {r[key]:<24} {prompt:<28} {r.get('pixels', 0):>6} {'-':>5} {'-':>8} {'-':>5} "
                  f"{'':>18} {'':>18}  NO  (not found: {r.get('why', '')[:80]})")
            continue
        size = "x".join(f"{v:.1f}" for v in r["size_cm"])
        true = "x".join(f"{v:.1f}" for v in r["true_cm"])
        print(f"  {r[key]:<24} {prompt:<28} {r['pixels']:>6} {'yes' if r['label_ok'] else 'NO':>5} "
              f"{r['centroid_err_cm']:>8.2f} {r['iou']:>5.2f} {size:>18} {true:>18}  {'ok' if r['ok'] else 'NO'}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", nargs="+", default=["kitchen", "tabletop"])
    parser.add_argument("--noise", type=float, default=0.002, help="depth noise std at 1 m for the noisy runs [m]")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="scene seeds (the tabletop draws its "
                        "objects by seed; the kitchen jitters positions)")
    args = parser.parse_args()

    from contact_perception.core.cloud import CloudParams, RgbdFrame
    from contact_perception.core.geometric import GeometricBackend
    from contact_perception.core.ground_truth import GroundTruthBackend
    from contact_perception.core.pipeline import Perception
    from sim_bridge.testing.simdata import SimCamera, object_truth

    summary: dict = {"bench": "perception_accuracy", "targets": {"centroid_err_cm": 1.0, "iou": IOU_MIN},
                     "runs": []}
    excluded_all = {}
    for scene, seed in ((sc, sd) for sd in args.seeds for sc in args.scenes):
        sim = SimCamera(scene, seed=seed)
        clean = sim.render(0.0)
        truths, excluded = [], []
        for name in sim.scene_objects():
            t = object_truth(sim, clean, name)
            if t.box.size.max() < MIN_SIZE_M or t.visible_fraction < MIN_VISIBLE or not t.in_frame:
                excluded.append(f"{name} (visible {t.visible_fraction:.0%}, {'in' if t.in_frame else 'out of'} "
                                f"frame, {t.box.size.max() * 100:.0f} cm)")
            else:
                truths.append(t)
        excluded_all[f"{scene}/{seed}"] = excluded
        print(f"\n=== {scene} (seed {seed}): {len(truths)} visible objects; not evaluated: "
              f"{', '.join(excluded) or 'none'}")
        for noise in (0.0, args.noise):
            frame_gt = clean if noise == 0 else sim.render(noise, np.random.default_rng(seed + 1))
            for backend_name in ("ground_truth", "geometric"):
                backend = GroundTruthBackend() if backend_name == "ground_truth" else GeometricBackend()
                if backend_name == "ground_truth":
                    backend.set_table([(k, o, ln) for k, (o, ln) in sim.table.items()])
                perception = Perception(backend, CloudParams())
                frame = RgbdFrame(frame_gt.rgb, frame_gt.depth_m, sim.intrinsics, sim.T_base_optical,
                                  segmentation=frame_gt.segmentation if backend_name == "ground_truth" else None)
                rows = evaluate(sim, frame_gt, frame, truths, backend_name, perception)
                print_table(f"{scene} (seed {seed}) / {backend_name} / depth noise {noise * 1000:.1f} mm at 1 m", rows)
                run = {"scene": scene, "seed": seed, "backend": backend_name, "noise_m": noise, "objects": rows}
                if backend_name == "ground_truth" and scene == "kitchen":
                    parts = evaluate_parts(sim, frame_gt, frame, perception)
                    print_table(f"{scene} / ground_truth parts / noise {noise * 1000:.1f} mm", parts, key="part")
                    run["parts"] = parts
                summary["runs"].append(run)
        sim.close()

    print("\nsummary (objects passing all three targets)")
    print(f"  {'scene':<10} {'seed':>4} {'backend':<13} {'noise mm':>8} {'pass':>6} {'c.err max cm':>12} "
          f"{'IoU min':>8}")
    all_ok = True
    for run in summary["runs"]:
        rows = run["objects"]
        n_ok = sum(r["ok"] for r in rows)
        errs = [r["centroid_err_cm"] for r in rows if r["centroid_err_cm"] is not None]
        ious = [r["iou"] for r in rows]
        run["passed"] = n_ok
        run["total"] = len(rows)
        all_ok &= n_ok == len(rows)
        print(f"  {run['scene']:<10} {run['seed']:>4} {run['backend']:<13} {run['noise_m'] * 1000:>8.1f} "
              f"{n_ok:>3}/{len(rows):<2} "
              f"{max(errs, default=float('nan')):>12.2f} {min(ious, default=float('nan')):>8.2f}")
    summary["excluded"] = excluded_all
    summary["all_pass"] = bool(all_ok)
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
