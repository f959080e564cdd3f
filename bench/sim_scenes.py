#!/usr/bin/env python3
"""Build time and simulation speed of each scene of ``config/scenes/``.

For every scene: the time :func:`~sim_bridge.core.scene.build_scene` takes (procedural assets
already cached — a first build also writes them — and the settling steps included), then
steps per second of the physics alone over ``--seconds`` of simulated time, and the real-time factor
(simulated seconds per wall-clock second).  One pybullet client in DIRECT mode, one thread.

    python bench/sim_scenes.py [--scenes kitchen,tabletop,...] [--seconds 2] [--seed 0]

Prints a table, then one JSON line (the figures) last.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path


def main() -> int:
    import pybullet as p

    from sim_bridge.core.scene import build_scene
    from sim_bridge.core.scene_library import available_scenes, load_scene_config

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--scenes",
        default="kitchen,tabletop,cloth,rope,plasticine",
        help="comma-separated scene names (default: %(default)s)",
    )
    parser.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per scene (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    names = [n for n in args.scenes.split(",") if n]
    unknown = set(names) - set(available_scenes())
    if unknown:
        parser.error(f"unknown scenes: {', '.join(sorted(unknown))}")
    figures: dict[str, dict[str, float | int]] = {}
    client = p.connect(p.DIRECT)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            cache = Path(tmp)
            for name in names:
                config = load_scene_config(name)
                build_scene(client, config, seed=args.seed, cache_dir=cache)  # writes the assets once
                t0 = time.perf_counter()
                scene = build_scene(client, config, seed=args.seed, cache_dir=cache)
                build_s = time.perf_counter() - t0
                steps = max(1, round(args.seconds / scene.timestep_s))
                t0 = time.perf_counter()
                scene.step(steps)
                wall = time.perf_counter() - t0
                figures[name] = {
                    "build_s": round(build_s, 4),
                    "steps_per_s": round(steps / wall, 1),
                    "realtime_factor": round(steps * scene.timestep_s / wall, 2),
                    "timestep_s": scene.timestep_s,
                    "bodies": p.getNumBodies(physicsClientId=client),
                    "objects": len(scene.names),
                }
    finally:
        p.disconnect(client)

    print(f"{'scene':<12} {'build s':>8} {'steps/s':>9} {'x realtime':>10} {'bodies':>7}")
    for name, f in figures.items():
        print(
            f"{name:<12} {f['build_s']:>8.3f} {f['steps_per_s']:>9.1f} {f['realtime_factor']:>10.2f} {f['bodies']:>7}"
        )
    print(json.dumps({"bench": "sim_scenes", "seconds": args.seconds, "seed": args.seed, "scenes": figures}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
