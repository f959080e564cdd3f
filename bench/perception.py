#!/usr/bin/env python3
"""Speed of segmentation_node's work: 640x480 RGB-D messages → labelled object clouds, geometric backend.

The simulated tabletop (5 objects, seeded) is rendered at 640x480 (16UC1 depth with noise, so that no two frames
are alike) into the messages a RealSense publishes; each iteration then does exactly what the node does for one
synchronised frame and its prompts: messages → arrays (``decode``), the geometric backend (table plane,
clustering, attributes, prompt scores), one cloud per object (cleaning, object frame, farthest-point sampling to
2048 points, normals) and the ``ObjectCloudArray`` message (``encode``).  One prompt per object, as a person
would say it ("red mug on the left", "yellow duck", ...).

By default everything runs on one core: the process pins itself to CPU ``--core`` and every thread pool (OpenMP
for Open3D, OpenCV, BLAS, torch) is limited to one thread before anything is imported.

    python bench/perception.py [--frames 200] [--core 0] [--all-cores]

Prints frames/s and per-stage milliseconds (mean, median, p95), then one JSON line last.  Target (issue 4):
>= 30 frames/s on one core.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=200, help="timed iterations")
    parser.add_argument("--distinct", type=int, default=8, help="distinct noisy frames cycled through")
    parser.add_argument("--core", type=int, default=0, help="CPU to pin to")
    parser.add_argument("--all-cores", action="store_true", help="do not pin, default thread pools")
    parser.add_argument("--noise", type=float, default=0.002, help="depth noise std at 1 m [m]")
    parser.add_argument("--seed", type=int, default=0, help="tabletop seed")
    args = parser.parse_args()

    if not args.all_cores:
        for var in THREAD_VARS:
            os.environ[var] = "1"
        os.sched_setaffinity(0, {args.core})

    import cv2
    import numpy as np

    if not args.all_cores:
        cv2.setNumThreads(1)
        if "torch" in sys.modules:
            sys.modules["torch"].set_num_threads(1)

    from contact_common.conversions import array_to_image, intrinsics_to_camera_info, to_stamp
    from contact_perception.core.cloud import CloudParams, StageTimer
    from contact_perception.core.geometric import GeometricBackend
    from contact_perception.core.pipeline import Perception
    from contact_perception.messages import frame_from_messages, object_cloud_array
    from sim_bridge.core.camera import depth_to_millimetres
    from sim_bridge.testing.simdata import OPTICAL_FRAME, SimCamera, object_truth

    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from perception_accuracy import geometric_prompts

    sim = SimCamera("tabletop", seed=args.seed, width=640, height=480)
    rng = np.random.default_rng(args.seed)
    rendered = [sim.render(args.noise, rng, stamp_ns=1_700_000_000 * 10**9 + i * 33_000_000)
                for i in range(args.distinct)]
    clean = sim.render(0.0)
    truths = [object_truth(sim, clean, n) for n in sim.scene_objects()]
    prompts = list(geometric_prompts(truths, clean.rgb).values())
    messages = []
    for f in rendered:
        stamp = to_stamp(f.stamp_ns)
        messages.append((
            array_to_image(f.rgb, "rgb8", OPTICAL_FRAME, stamp),
            array_to_image(depth_to_millimetres(f.depth_m), "16UC1", OPTICAL_FRAME, stamp),
            intrinsics_to_camera_info(sim.intrinsics, stamp),
        ))
    T = sim.T_base_optical
    sim.close()

    perception = Perception(GeometricBackend(), CloudParams())

    def one(k: int) -> tuple[StageTimer, int]:
        timer = StageTimer()
        color, depth, info = messages[k % len(messages)]
        with timer("decode"):
            frame = frame_from_messages(color, depth, info, T, "base_link", (0.1, 4.0))
        result = perception.run(frame, prompts)
        with timer("encode"):
            object_cloud_array(result.objects, "base_link", color.header.stamp)
        timer.merge(result.timer)
        return timer, len(result.objects)

    for k in range(10):  # warm-up: Open3D's first calls, numpy caches
        one(k)
    stages: dict[str, list[float]] = {}
    counts = []
    wall = []
    t_start = time.perf_counter()
    for k in range(args.frames):
        t0 = time.perf_counter()
        timer, n = one(k)
        wall.append((time.perf_counter() - t0) * 1e3)
        counts.append(n)
        for name, ms in timer.ms.items():
            stages.setdefault(name, []).append(ms)
    elapsed = time.perf_counter() - t_start
    fps = args.frames / elapsed

    order = ["decode", "plane", "cluster", "label", "clean", "frame", "fps", "normals", "encode"]
    names = [n for n in order if n in stages] + [n for n in stages if n not in order and n != "total"]
    print(f"segmentation, geometric backend: 640x480 16UC1 + rgb8 -> {len(prompts)} labelled clouds of 2048 points")
    print(f"prompts: {prompts}")
    print(f"{'one core (CPU ' + str(args.core) + ')' if not args.all_cores else 'all cores'}, {args.frames} frames, "
          f"depth noise {args.noise * 1000:.1f} mm at 1 m")
    print(f"\n  {'stage':<10} {'mean ms':>8} {'median':>8} {'p95':>8}")
    for n in names:
        v = np.asarray(stages[n])
        print(f"  {n:<10} {v.mean():>8.2f} {np.median(v):>8.2f} {np.percentile(v, 95):>8.2f}")
    w = np.asarray(wall)
    print(f"  {'frame':<10} {w.mean():>8.2f} {np.median(w):>8.2f} {np.percentile(w, 95):>8.2f}")
    print(f"\n  frames/s: {fps:.1f}  (objects per frame: min {min(counts)}, max {max(counts)})")
    figures = {
        "bench": "perception",
        "backend": "geometric",
        "resolution": [640, 480],
        "one_core": not args.all_cores,
        "frames": args.frames,
        "fps": round(fps, 2),
        "frame_ms_median": round(float(np.median(w)), 2),
        "frame_ms_p95": round(float(np.percentile(w, 95)), 2),
        "objects_per_frame_min": int(min(counts)),
        "stage_ms_mean": {n: round(float(np.mean(stages[n])), 3) for n in names},
        "target_fps": 30.0,
    }
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
