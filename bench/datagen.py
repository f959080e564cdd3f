#!/usr/bin/env python3
"""Data-synthesis rates: rigid examples/s per core on Ray, the 1 → 2 worker speed-up, deformable examples/s
per kind, the physical-validation agreement, stored bytes per example, and the projected time and size of
the reference set (22.5k rigid requested for ≥ 20k kept, + 2k deformable, by default).

Rigid: the same plan (``--rigid`` examples, ``--examples-per-object`` per object instance, the default
hands) is generated through ``contact_net.datagen`` — Ray jobs, shards written by the driver, exactly the
``contact_net generate`` code path — on a local Ray with 1 worker, then with 2. Each Ray instance first runs
a small warm-up plan (imports, hand models) so that the timed plan measures steady state; Ray's start-up
is reported apart. Rate = kept examples / wall time from the first submit to the last result.

Deformable: ``contact_net.core.synthesis.deformable.generate`` in this process (one core), ``--cloth``,
``--plasticine`` and ``--rope`` examples from seeded recipes; stored bytes from the shard files.

Projection: the one-core time of each kind's count (rigid: requested × measured yield) at its measured rate,
divided by the measured 1 → 2 speed-up; size: kept count × measured bytes per example (shard files with their
meta) plus the manifest.

    python bench/datagen.py [--rigid 400] [--cloth 4] [--plasticine 4] [--rope 16] [--workers 2]
        [--sets-per-query 4 --force-closure 0.25]     # the grouped rigid generator (query groups)

Prints a table, then one JSON line last. The machine is shared: read the rates with the load average.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

# bench/contact_net.py would shadow the contact_net package for a script run from bench/: drop bench/ itself.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]


def rigid_run(workers: int, cfg, warm_cfg, root: Path) -> dict:
    from contact_net import datagen

    t0 = time.perf_counter()
    executor = datagen.RayExecutor(workers=workers)
    startup_s = time.perf_counter() - t0
    try:
        datagen.generate_dataset(warm_cfg, root / f"warm{workers}", executor=executor, progress=False)
        summary = datagen.generate_dataset(cfg, root / f"rigid{workers}", executor=executor, progress=False)
    finally:
        executor.close()
    stats = summary.stats.get("rigid", {})
    kept = int(stats.get("kept", 0))
    shard_bytes = sum(p.stat().st_size for p in (root / f"rigid{workers}" / "shards").iterdir())
    job_s, cpu_s = summary.worker_s.get("rigid", 0.0), summary.worker_cpu_s.get("rigid", 0.0)
    return {"workers": workers, "ray_startup_s": round(startup_s, 2), "wall_s": summary.wall_s,
            "kept": kept, "requested": cfg.rigid, "examples_per_s": kept / summary.wall_s, "stats": stats,
            "bytes_per_example": shard_bytes / max(1, kept),
            # Busy: the fraction of workers x wall spent inside jobs (1 = Ray keeps every worker fed);
            # CPU share: CPU seconds / wall seconds inside jobs (< 1: other processes took the core).
            "busy_fraction": job_s / (workers * summary.wall_s), "cpu_share": cpu_s / max(job_s, 1e-9),
            "job_cpu_s": cpu_s}


def derive_costs(directory: Path, cache: Path) -> dict:
    """ms per example to derive a set in a fresh process state (first epoch) and to read it from the cache."""
    from contact_net.core.synthesis import dataset_format, derive_cache, rigid

    rigid._object_model.cache_clear()  # as in a new process: object models are rebuilt
    ds = dataset_format.Dataset(directory)
    n = len(ds)
    t0 = time.perf_counter()
    for entry in ds.shard_entries():
        derive_cache.DeriveCache(cache).load(ds.shard(entry))
    first = time.perf_counter() - t0
    t1 = time.perf_counter()
    for entry in ds.shard_entries():
        for _ in derive_cache.DeriveCache(cache).load(ds.shard(entry)):
            pass
    cached = time.perf_counter() - t1
    return {"examples": n, "first_epoch_ms": 1000 * first / n, "cached_ms": 1000 * cached / n}


def deformable_rate(kind: str, n: int, seed: int, root: Path) -> dict:
    from contact_net.core.synthesis import dataset_format, deformable

    per_task = min(n, 4)
    recipes = deformable.sample_recipes(kind, np.random.default_rng(seed), max(1, -(-n // per_task)))
    records, stats = [], {}
    t0 = time.perf_counter()
    left = n
    for i, recipe in enumerate(recipes):
        count = min(per_task, left)
        left -= count
        result = deformable.generate({"kind": kind, "recipe": recipe, "seed": seed + i, "count": count})
        records += result.records
        for key, value in result.stats.items():
            stats[key] = stats.get(key, 0) + value
    wall = time.perf_counter() - t0
    files = dataset_format.write_shard(root / kind, f"{kind}-00000", records)
    t1 = time.perf_counter()
    for record in records:
        deformable.derive(record)
    derive_s = (time.perf_counter() - t1) / max(1, len(records))
    return {"kind": kind, "kept": len(records), "wall_s": round(wall, 2), "examples_per_s": len(records) / wall,
            "stats": stats, "bytes_per_example": sum(f["bytes"] for f in files.values()) / max(1, len(records)),
            "array_bytes_per_example": float(np.mean([sum(a.nbytes for a in r.arrays.values()) for r in records])),
            "derive_ms": 1000 * derive_s}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rigid", type=int, default=400, help="rigid examples per timed run")
    parser.add_argument("--examples-per-object", type=int, default=8)
    parser.add_argument("--cloth", type=int, default=4)
    parser.add_argument("--plasticine", type=int, default=4)
    parser.add_argument("--rope", type=int, default=16)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--workers", type=int, default=2, help="the second Ray run's workers")
    parser.add_argument("--sets-per-query", type=int, default=1,
                        help="rigid: contact sets per query (> 1: the grouped generator, contact_net generate "
                             "--sets-per-query) [1]")
    parser.add_argument("--force-closure", type=float, default=0.0,
                        help="rigid: share of force-closure queries (contact_net generate --force-closure) [0]")
    parser.add_argument("--target", default="rigid=22500,cloth=800,plasticine=800,rope=400",
                        help="the set to project (default %(default)s)")
    args = parser.parse_args()
    os.environ.setdefault("CONTACT_NET_CACHE", tempfile.mkdtemp(prefix="contact_net_bench_cache_"))

    from contact_net import datagen

    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="contact_net_bench_") as tmp:
        root = Path(tmp)
        groups = {"sets_per_query": args.sets_per_query, "force_closure": args.force_closure}
        cfg = datagen.GenerateConfig(rigid=args.rigid, examples_per_object=args.examples_per_object,
                                     seed=args.seed, shard_size=max(1, args.rigid // 4), **groups)
        # One job per task, at least one per worker: every worker process imports and loads its hands.
        warm = datagen.GenerateConfig(rigid=2 * args.examples_per_object * args.workers,
                                      examples_per_object=args.examples_per_object, seed=args.seed + 1000,
                                      job_seconds=0.01, **groups)
        runs = [rigid_run(1, cfg, warm, root), rigid_run(args.workers, cfg, warm, root)]
        one, many = runs
        speedup = many["examples_per_s"] / one["examples_per_s"]
        stats = one["stats"]
        checked = int(stats.get("kept", 0)) + int(stats.get("validation_failed", 0))
        agreement = int(stats.get("kept", 0)) / checked if checked else float("nan")
        derive = derive_costs(root / "rigid1", root / "derived")
        deform = [deformable_rate(kind, n, args.seed, root) for kind, n in
                  (("cloth", args.cloth), ("plasticine", args.plasticine), ("rope", args.rope)) if n > 0]
    load_after = os.getloadavg()

    target = {k: int(v) for k, v in (item.split("=") for item in args.target.split(","))}
    rates = {"rigid": one["examples_per_s"], **{d["kind"]: d["examples_per_s"] for d in deform}}
    sizes = {"rigid": one["bytes_per_example"], **{d["kind"]: d["bytes_per_example"] for d in deform}}
    yield_rigid = one["kept"] / max(1, one["requested"])
    kept = {k: n * yield_rigid if k == "rigid" else float(n) for k, n in target.items() if k in rates}
    serial_s = sum(n / rates[k] for k, n in kept.items())  # one core
    projected_s = serial_s / speedup  # at the measured 1 -> workers speed-up
    manifest_bytes = 200 * (target.get("rigid", 0) / args.examples_per_object + sum(
        v for k, v in target.items() if k != "rigid") / 5)  # one ~200-byte task line per task
    projected_bytes = sum(n * sizes[k] for k, n in kept.items()) + manifest_bytes

    print(f"load average {load_before[0]:.2f} before, {load_after[0]:.2f} after (cores: {os.cpu_count()})")
    for r in runs:
        print(f"rigid  {r['workers']} Ray worker(s): {r['examples_per_s']:6.1f} examples/s  ({r['kept']} kept of "
              f"{r['requested']} requested in {r['wall_s']:.1f} s; Ray start-up {r['ray_startup_s']:.1f} s)")
    for r in runs:
        r["examples_per_s_per_worker"] = r["examples_per_s"] / r["workers"]
        groups = int(r["stats"].get("groups", 0))
        extra = (f"; {groups} query groups, {r['kept'] / groups:.2f} sets per group, "
                 f"{groups / r['wall_s'] / r['workers']:.2f} groups/s per worker") if groups else ""
        print(f"rigid  {r['workers']} worker(s): {r['examples_per_s_per_worker']:6.2f} examples/s per worker{extra}")
    for r in runs:
        print(f"       {r['workers']} worker(s): workers busy {100 * r['busy_fraction']:.0f} % of the wall time, "
              f"jobs got {100 * r['cpu_share']:.0f} % of a core each, {r['job_cpu_s']:.1f} CPU s in jobs")
    # Contention-corrected: each run's wall time scaled by the CPU share its jobs got (idle workers and Ray's
    # own overhead stay in; only the CPU other processes took is removed).
    cpu_bound = (one["wall_s"] * one["cpu_share"]) / (many["wall_s"] * many["cpu_share"])
    print(f"rigid  speed-up 1 -> {args.workers} workers corrected for CPU taken by other processes: {cpu_bound:.2f}x")
    print(f"rigid  per core: {one['examples_per_s']:.1f} examples/s (target >= 20); speed-up 1 -> {args.workers} "
          f"workers: {speedup:.2f}x (target >= 1.8)")
    print(f"rigid  physical-validation agreement: {100 * agreement:.1f} % of {checked} checked "
          f"(target >= 95 %); yield {100 * yield_rigid:.0f} % of requested; {one['bytes_per_example']:.0f} B/example")
    print("rigid  rejections: " + ", ".join(f"{k} {v}" for k, v in sorted(stats.items())
                                            if k not in ("attempted", "kept")))
    print(f"rigid  derive: {derive['first_epoch_ms']:.0f} ms/example in the first epoch (object models rebuilt), "
          f"{derive['cached_ms']:.2f} ms/example from the cache")
    for d in deform:
        rej = ", ".join(f"{k} {v}" for k, v in sorted(d["stats"].items()) if k not in ("attempted", "kept")) or "none"
        print(f"{d['kind']:<10} 1 core: {d['examples_per_s']:5.2f} examples/s ({d['kept']} in {d['wall_s']:.1f} s; "
              f"rejections: {rej}); stored {d['bytes_per_example']:.0f} B/example "
              f"({d['array_bytes_per_example']:.0f} B arrays); derive {d['derive_ms']:.0f} ms")
    print(f"projected for {args.target} (rigid requested; {kept.get('rigid', 0):.0f} kept at the measured yield): "
          f"{projected_s / 3600:.2f} h on {args.workers} workers at the measured speed-up "
          f"({serial_s / 3600:.2f} h on one core), {projected_bytes / 1e6:.1f} MB")
    print(json.dumps({
        "bench": "datagen", "cpu_cores": os.cpu_count(), "sets_per_query": args.sets_per_query,
        "force_closure": args.force_closure, "load_average": [load_before[0], load_after[0]],
        "rigid_examples_per_s_per_core": one["examples_per_s"], "ray_speedup": speedup,
        "ray_workers": args.workers, "ray_speedup_contention_corrected": cpu_bound,
        "ray_startup_s": one["ray_startup_s"], "rigid_runs": runs,
        "validation_agreement": agreement, "rigid_yield": yield_rigid, "rigid_derive": derive,
        "deformable": deform, "projected": {"target": target, "kept": kept, "hours": projected_s / 3600,
                                             "hours_one_core": serial_s / 3600, "megabytes": projected_bytes / 1e6},
    }, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
