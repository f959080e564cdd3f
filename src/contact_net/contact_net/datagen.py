"""``contact_net generate``: synthesise a training set on Ray, sharded and resumable.

    contact_net generate OUT --rigid 22500 --cloth 800 --plasticine 800 --rope 400 --seed 0

The request becomes a *plan*: an ordered list of generator tasks (one object instance each, see
``contact_net.core.synthesis.rigid`` / ``contact_net.core.synthesis.deformable``), each deterministic given
itself, grouped into shards of about ``--shard-size`` examples of one kind. Tasks run as Ray remote functions — the same
code path on this machine (``ray.init(num_cpus=workers)``, the default) and on a cluster (``--address``) —
batched into jobs of a few seconds each; the driver collects jobs as they finish and writes a shard as soon
as all its jobs are in (:mod:`contact_net.core.synthesis.dataset_format`). A re-run with the same request skips
the shards the manifest lists as done (checksums verified) and finishes the rest, so an interrupted run resumes, and
the result is byte-identical to an uninterrupted one. ``--no-ray`` runs the same jobs in this process.

Afterwards the dataset card (``card.md``, ``card.json``, ``card/*.png``) is written (``contact_net dataset``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from contact_net.core.synthesis import dataset_format, deformable, generators, objects
from contact_net.dataset_cli import write_card

KINDS = ("rigid", "cloth", "plasticine", "rope")
DEFAULT_HANDS = ("leap_hand", "kg3_gripper", "parallel_gripper")
EVALUATION_ONLY_HANDS = ("allegro_hand",)
_KIND_CODE = {"rigid": 0, "cloth": 1, "plasticine": 2, "rope": 3}


class PlanMismatch(RuntimeError):
    """The output directory holds a dataset generated from a different request."""


@dataclass(frozen=True)
class GenerateConfig:
    """A generation request: counts per kind (examples asked for), hands, seed, and how the work is cut."""

    rigid: int = 0
    cloth: int = 0
    plasticine: int = 0
    rope: int = 0
    hands: tuple[str, ...] = DEFAULT_HANDS
    seed: int = 0
    shard_size: int = 1000  # examples per shard (about; a shard holds whole tasks of one kind)
    examples_per_object: int = 8  # rigid: per (object, scale, hand) instance
    cloth_per_object: int = 20
    plasticine_per_object: int = 100  # seed paper, section II.C (deformable.plasticine.PLASTICINE_EXAMPLES_PER_OBJECT)
    rope_per_object: int = 20
    deformable_task_size: int = 5  # deformable examples per generator task
    sets_per_query: int = 1  # rigid: contact sets sought per query (> 1: query groups, rigid.RigidConfig.group_sets)
    force_closure: float = 0.0  # rigid: share of queries from force-closure sets (RigidConfig.force_closure_fraction)
    job_seconds: float = 1.0  # the work a Ray job should hold (several tasks per job for fast kinds)

    def __post_init__(self) -> None:
        for kind in KINDS:
            if getattr(self, kind) < 0:
                raise ValueError(f"--{kind} must be >= 0")
        if self.seed < 0:
            raise ValueError("--seed must be >= 0")
        for name in ("shard_size", "examples_per_object", "cloth_per_object", "plasticine_per_object",
                     "rope_per_object", "deformable_task_size", "sets_per_query"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1")
        refused = [h for h in self.hands if h in EVALUATION_ONLY_HANDS]
        if refused:
            raise ValueError(f"hand(s) {', '.join(refused)} are reserved for evaluation (the paper's unseen hand) "
                             f"and never enter training data")
        if not 0.0 <= self.force_closure <= 1.0:
            raise ValueError("--force-closure must be in [0, 1]")
        if self.rigid and not self.hands:
            raise ValueError("rigid examples need at least one hand")

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["hands"] = list(self.hands)
        return d


# Fields that change how work is scheduled, never what is written (not part of the plan's identity).
_SCHEDULING_ONLY = ("job_seconds",)
# Fields added later, left out of the plan's identity at their default, so that the plans of earlier requests
# (the reference set's manifest) keep their hash.
_LATER_DEFAULTS = {"sets_per_query": 1, "force_closure": 0.0}
# Rough single-core costs (s per example, measured here) that size jobs; they only affect scheduling.
_SECONDS_PER_EXAMPLE = {"rigid": 0.05, "cloth": 2.0, "plasticine": 1.0, "rope": 0.2}


# ---------------------------------------------------------------------------------------------------------------
# The plan
# ---------------------------------------------------------------------------------------------------------------


@dataclass
class ShardPlan:
    name: str
    kind: str
    first: int  # task range [first, stop)
    stop: int
    requested: int


@dataclass
class Plan:
    config: GenerateConfig
    tasks: list[dict[str, Any]]
    shards: list[ShardPlan]
    sha256: str = ""

    def __post_init__(self) -> None:
        import hashlib

        config = {k: v for k, v in self.config.to_json().items()
                  if k not in _SCHEDULING_ONLY and not (k in _LATER_DEFAULTS and v == _LATER_DEFAULTS[k])}
        text = json.dumps({"config": config, "tasks": self.tasks}, sort_keys=True)
        self.sha256 = hashlib.sha256(text.encode()).hexdigest()

    def jobs(self, shard: ShardPlan) -> list[list[dict[str, Any]]]:
        """The shard's tasks cut into jobs of about ``job_seconds`` of work."""
        budget = max(1, round(self.config.job_seconds / _SECONDS_PER_EXAMPLE[shard.kind]))
        jobs: list[list[dict[str, Any]]] = []
        current: list[dict[str, Any]] = []
        size = 0
        for task in self.tasks[shard.first:shard.stop]:
            current.append(task)
            size += int(task["count"])
            if size >= budget:
                jobs.append(current)
                current, size = [], 0
        if current:
            jobs.append(current)
        return jobs


def _task_seed(seed: int, kind: str, index: int) -> int:
    return int(np.random.SeedSequence([seed, _KIND_CODE[kind], index]).generate_state(1)[0])


def _rng(seed: int, kind: str, purpose: int) -> np.random.Generator:
    return np.random.default_rng([seed, _KIND_CODE[kind], 1000 + purpose])


def _rigid_tasks(cfg: GenerateConfig) -> list[dict[str, Any]]:
    """Rigid instances (recipe, scale, hand): every recipe at the 4 scales (seed paper, II.A), hands in turn."""
    if cfg.rigid == 0:
        return []
    per = cfg.examples_per_object
    instances = math.ceil(cfg.rigid / per)
    n_scales = int(getattr(objects, "N_SCALES", 4))
    recipes = objects.sample_recipes(_rng(cfg.seed, "rigid", 0), math.ceil(instances / n_scales))
    scale_rng = _rng(cfg.seed, "rigid", 1)
    groups = ({"group_sets": cfg.sets_per_query, "force_closure_fraction": cfg.force_closure}
              if cfg.sets_per_query > 1 or cfg.force_closure > 0 else None)
    tasks = []
    for j, recipe in enumerate(recipes):
        for s, scale in enumerate(objects.sample_scales(scale_rng, n_scales)):
            k = j * n_scales + s
            if k >= instances:
                break
            count = min(per, cfg.rigid - k * per)
            task = {"kind": "rigid", "recipe": recipe, "scale": float(scale),
                    "hand": cfg.hands[k % len(cfg.hands)], "seed": _task_seed(cfg.seed, "rigid", k),
                    "count": int(count)}
            if groups is not None:
                task["config"] = dict(groups)
            tasks.append(task)
    return tasks


def _deformable_tasks(cfg: GenerateConfig, kind: str) -> list[dict[str, Any]]:
    total = int(getattr(cfg, kind))
    if total == 0:
        return []
    per_object = int(getattr(cfg, f"{kind}_per_object"))
    recipes = deformable.sample_recipes(kind, _rng(cfg.seed, kind, 0), math.ceil(total / per_object))
    tasks = []
    left = total
    for recipe in recipes:
        todo = min(per_object, left)
        left -= todo
        while todo > 0:
            count = min(cfg.deformable_task_size, todo)
            todo -= count
            tasks.append({"kind": kind, "recipe": recipe, "seed": _task_seed(cfg.seed, kind, len(tasks)),
                          "count": int(count)})
    return tasks


def make_plan(cfg: GenerateConfig) -> Plan:
    """The ordered tasks of a request and their shards (deterministic given the request)."""
    tasks: list[dict[str, Any]] = []
    shard_plans: list[ShardPlan] = []
    for kind in KINDS:
        kind_tasks = _rigid_tasks(cfg) if kind == "rigid" else _deformable_tasks(cfg, kind)
        base = len(tasks)
        tasks += kind_tasks
        first, requested = base, 0
        for i, task in enumerate(kind_tasks):
            requested += int(task["count"])
            last = i == len(kind_tasks) - 1
            if requested >= cfg.shard_size or last:
                index = sum(1 for s in shard_plans if s.kind == kind)
                shard_plans.append(ShardPlan(f"{kind}-{index:05d}", kind, first, base + i + 1, requested))
                first, requested = base + i + 1, 0
    return Plan(cfg, tasks, shard_plans)


# ---------------------------------------------------------------------------------------------------------------
# Running jobs
# ---------------------------------------------------------------------------------------------------------------


def run_job(tasks: Sequence[dict[str, Any]]) -> tuple[list[Any], float, float]:
    """Run generator tasks in order (the Ray task body); returns their GenResults and the wall and CPU seconds
    spent (on a shared machine the two differ by what other processes took)."""
    t0, c0 = time.perf_counter(), time.process_time()
    results = []
    for task in tasks:
        results.append(generators.generator_module(task["kind"]).generate(task))
    return results, time.perf_counter() - t0, time.process_time() - c0


class SerialExecutor:
    """Runs jobs in this process, one at a time (``--no-ray``)."""

    workers = 1
    startup_s = 0.0

    def run(self, jobs: Sequence[tuple[Any, list[dict[str, Any]]]]) -> Iterator[tuple[Any, Any]]:
        for key, tasks in jobs:
            yield key, run_job(tasks)

    def close(self) -> None:
        pass


class RayExecutor:
    """Jobs as Ray remote functions, collected as they complete; ``address=None`` starts a local Ray."""

    def __init__(self, workers: int | None = None, address: str | None = None):
        # No usage statistics upload, no dashboard, nothing from workers on the driver's terminal.
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        os.environ.setdefault("RAY_DISABLE_IMPORT_WARNING", "1")
        import logging

        import ray

        self.ray = ray
        t0 = time.perf_counter()
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                                  "logging_level": logging.ERROR, "configure_logging": True}
        if address is None:
            ray.init(num_cpus=int(workers or os.cpu_count() or 1), **kwargs)
        else:
            ray.init(address=address, **kwargs)
        self.workers = int(ray.cluster_resources().get("CPU", 1))
        if address is not None and workers:
            self.workers = min(self.workers, int(workers))
        self._remote = ray.remote(num_cpus=1, max_retries=2)(run_job)
        self.startup_s = time.perf_counter() - t0

    def run(self, jobs: Sequence[tuple[Any, list[dict[str, Any]]]]) -> Iterator[tuple[Any, Any]]:
        ray = self.ray
        pending = list(jobs)[::-1]
        in_flight: dict[Any, Any] = {}
        window = 2 * self.workers + 2  # keeps every worker busy without queueing the whole plan
        while pending or in_flight:
            while pending and len(in_flight) < window:
                key, tasks = pending.pop()
                in_flight[self._remote.remote(tasks)] = key
            done, _ = ray.wait(list(in_flight), num_returns=1)
            for ref in done:
                key = in_flight.pop(ref)
                yield key, ray.get(ref)

    def close(self) -> None:
        self.ray.shutdown()


# ---------------------------------------------------------------------------------------------------------------
# Generating a dataset
# ---------------------------------------------------------------------------------------------------------------


@dataclass
class RunSummary:
    """What a run did: shards written/skipped, counters per kind, timings (seconds)."""

    directory: str
    shards_written: int = 0
    shards_skipped: int = 0
    stats: dict[str, dict[str, int]] = field(default_factory=dict)
    kept: dict[str, int] = field(default_factory=dict)
    startup_s: float = 0.0
    wall_s: float = 0.0  # first submit to last result
    worker_s: dict[str, float] = field(default_factory=dict)  # summed job wall time per kind
    worker_cpu_s: dict[str, float] = field(default_factory=dict)  # summed job CPU time per kind
    workers: int = 1


def _source_version() -> dict[str, Any]:
    """Package version and the checkout's commit (read from .git, without running git)."""
    from importlib import metadata

    out: dict[str, Any] = {}
    try:
        out["package"] = metadata.version("contact_net")
    except metadata.PackageNotFoundError:
        out["package"] = None
    out["git"] = None
    here = Path(__file__).resolve()
    for parent in here.parents:
        head = parent / ".git" / "HEAD"
        if head.is_file():
            ref = head.read_text().strip()
            if ref.startswith("ref: "):
                name = ref[5:]
                ref_file = parent / ".git" / name
                if ref_file.is_file():
                    out["git"] = ref_file.read_text().strip()
                else:
                    packed = parent / ".git" / "packed-refs"
                    if packed.is_file():
                        for line in packed.read_text().splitlines():
                            if line.endswith(" " + name):
                                out["git"] = line.split()[0]
            else:
                out["git"] = ref
            break
    return out


def _versions(kinds: Sequence[str]) -> dict[str, str]:
    out = {}
    for kind in kinds:
        try:
            out[kind] = generators.derive_version(kind)
        except ImportError:
            out[kind] = "unavailable"
    return out


def _add_stats(total: dict[str, int], stats: dict[str, int]) -> None:
    for key, value in stats.items():
        total[key] = total.get(key, 0) + int(value)


def _new_manifest(plan: Plan) -> dict[str, Any]:
    kinds = sorted({s.kind for s in plan.shards})
    return {
        "format": dataset_format.FORMAT,
        "format_version": dataset_format.FORMAT_VERSION,
        "generator": {**_source_version(), "derive_versions": _versions(kinds)},
        "seed": plan.config.seed,
        "config": plan.config.to_json(),
        "plan_sha256": plan.sha256,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "tasks": plan.tasks,
        "shards": [{"name": s.name, "kind": s.kind, "tasks": [s.first, s.stop], "requested": s.requested,
                    "status": "pending"} for s in plan.shards],
        "stats": {},
    }


def _manifest_stats(manifest: dict[str, Any]) -> dict[str, dict[str, int]]:
    out: dict[str, dict[str, int]] = {}
    for entry in manifest["shards"]:
        if entry.get("status") == "done":
            _add_stats(out.setdefault(entry["kind"], {}), entry.get("stats", {}))
    return out


def generate_dataset(cfg: GenerateConfig, out_dir: str | os.PathLike, *, executor: Any = None,
                     progress: bool = True, overwrite: bool = False, stop_after_shards: int | None = None,
                     on_progress: Callable[[int, dict[str, int]], None] | None = None) -> RunSummary:
    """Generate (or resume) the dataset of ``cfg`` in ``out_dir`` with ``executor`` (default: local Ray).

    A directory holding another request raises :class:`PlanMismatch` unless ``overwrite`` (which deletes that
    set's shard files). ``stop_after_shards`` stops once that many shards were written in this run (tests of
    resumption).
    """
    out = Path(out_dir)
    plan = make_plan(cfg)
    manifest = dataset_format.load_manifest(out) if (out / dataset_format.MANIFEST).exists() else None
    if manifest is not None and manifest.get("plan_sha256") != plan.sha256:
        if not overwrite:
            raise PlanMismatch(f"{out} holds a dataset of a different request (plan {manifest.get('plan_sha256')}, "
                               f"this one {plan.sha256}): use another directory or --overwrite")
        for entry in manifest.get("shards", []):  # the old set's files, and nothing else
            for name in entry.get("files", {}):
                (out / dataset_format.SHARD_DIR / name).unlink(missing_ok=True)
        manifest = None
    if manifest is None:
        manifest = _new_manifest(plan)
    entries = {e["name"]: e for e in manifest["shards"]}
    summary = RunSummary(directory=str(out))
    todo: list[ShardPlan] = []
    for shard in plan.shards:
        if dataset_format.verify_shard(out, entries[shard.name]):
            summary.shards_skipped += 1
        else:
            entries[shard.name].update(status="pending")
            entries[shard.name].pop("files", None)
            todo.append(shard)
    out.mkdir(parents=True, exist_ok=True)
    dataset_format.write_manifest(out, manifest)

    own_executor = executor is None
    if own_executor:
        executor = RayExecutor()
    summary.startup_s, summary.workers = executor.startup_s, executor.workers
    jobs: list[tuple[Any, list[dict[str, Any]]]] = []
    waiting: dict[str, int] = {}
    for shard in todo:
        shard_jobs = plan.jobs(shard)
        waiting[shard.name] = len(shard_jobs)
        jobs += [((shard.name, i), tasks) for i, tasks in enumerate(shard_jobs)]
    job_examples = {key: sum(int(t["count"]) for t in tasks) for key, tasks in jobs}
    by_name = {s.name: s for s in plan.shards}
    results: dict[str, dict[int, Any]] = {name: {} for name in waiting}
    seconds: dict[str, float] = {name: 0.0 for name in waiting}
    bar = _progress_bar(sum(s.requested for s in todo), enabled=progress)
    running = {"attempted": 0, "kept": 0}
    t0 = time.perf_counter()
    try:
        for (name, i), (gen_results, job_s, job_cpu_s) in executor.run(jobs):
            results[name][i] = gen_results
            seconds[name] += job_s
            kind = by_name[name].kind
            summary.worker_s[kind] = summary.worker_s.get(kind, 0.0) + job_s
            summary.worker_cpu_s[kind] = summary.worker_cpu_s.get(kind, 0.0) + job_cpu_s
            for r in gen_results:
                running["attempted"] += int(r.stats.get("attempted", 0))
                running["kept"] += int(r.stats.get("kept", 0))
            if bar is not None:
                bar.set_postfix(kept=running["kept"], attempted=running["attempted"], refresh=False)
                bar.update(job_examples[(name, i)])
            if on_progress is not None:
                on_progress(running["kept"], dict(running))
            if len(results[name]) < waiting[name]:
                continue
            _finish_shard(out, manifest, entries[name], [results[name][j] for j in range(waiting[name])],
                          seconds[name])
            del results[name]
            summary.shards_written += 1
            if stop_after_shards is not None and summary.shards_written >= stop_after_shards:
                break
    finally:
        summary.wall_s = time.perf_counter() - t0
        if bar is not None:
            bar.close()
        if own_executor:
            executor.close()
    manifest["stats"] = _manifest_stats(manifest)
    manifest["updated"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    dataset_format.write_manifest(out, manifest)
    summary.stats = manifest["stats"]
    summary.kept = {kind: int(s.get("kept", 0)) for kind, s in summary.stats.items()}
    return summary


def _finish_shard(out: Path, manifest: dict[str, Any], entry: dict[str, Any], job_results: list[list[Any]],
                  seconds: float) -> None:
    records, stats = [], {}
    for gen_results in job_results:
        for result in gen_results:
            records += result.records
            _add_stats(stats, result.stats)
    files = dataset_format.write_shard(out / dataset_format.SHARD_DIR, entry["name"], records)
    entry.update(status="done", count=len(records), files=files, stats=stats, elapsed_s=round(seconds, 3))
    manifest["stats"] = _manifest_stats(manifest)
    dataset_format.write_manifest(out, manifest)


def _progress_bar(total: int, enabled: bool):
    if not enabled or total == 0:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="ex", desc="generate", file=sys.stderr, dynamic_ncols=True, smoothing=0.05)


# ---------------------------------------------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="contact_net generate",
        description="Synthesise contact examples (rigid + deformable) on Ray into a sharded, resumable dataset "
                    "directory (format: src/contact_net/DATASET.md).",
    )
    p.add_argument("out", help="dataset directory (created; an existing one of the same request is resumed)")
    p.add_argument("--rigid", type=int, default=0, help="rigid examples (default 0)")
    p.add_argument("--cloth", type=int, default=0, help="cloth examples (default 0)")
    p.add_argument("--plasticine", type=int, default=0, help="plasticine examples (default 0)")
    p.add_argument("--rope", type=int, default=0, help="rope examples (default 0)")
    p.add_argument("--hands", default=",".join(DEFAULT_HANDS),
                   help="comma-separated hands for rigid examples (default %(default)s; allegro_hand is refused: "
                        "it is evaluation-only)")
    p.add_argument("--seed", type=int, default=0, help="dataset seed (default 0)")
    p.add_argument("--workers", type=int, default=None, help="Ray workers (default: the CPU cores)")
    p.add_argument("--address", default=None,
                   help="join this Ray cluster (e.g. auto or HOST:PORT) instead of starting a local Ray")
    p.add_argument("--no-ray", action="store_true", help="run every job in this process (debugging)")
    p.add_argument("--shard-size", type=int, default=1000, help="examples per shard (default %(default)s)")
    p.add_argument("--examples-per-object", type=int, default=8,
                   help="rigid examples per (object, scale, hand) instance (default %(default)s)")
    p.add_argument("--sets-per-query", type=int, default=1,
                   help="rigid: distinct contact sets sought per query (object, hand, wrench); > 1 stores query "
                        "groups, every set a record of its group (default %(default)s: one set per query)")
    p.add_argument("--force-closure", type=float, default=0.0,
                   help="rigid: share of queries whose wrench is drawn for a force-closure set of the hand's "
                        "largest contact count (hands with >= 3 contacts; default %(default)s)")
    p.add_argument("--cloth-per-object", type=int, default=20, help="examples per cloth (default %(default)s)")
    p.add_argument("--plasticine-per-object", type=int, default=100,
                   help="examples per plasticine object (default %(default)s, as in the seed paper)")
    p.add_argument("--rope-per-object", type=int, default=20, help="examples per rope (default %(default)s)")
    p.add_argument("--render", type=int, default=4, help="example images in the dataset card (default %(default)s)")
    p.add_argument("--no-card", action="store_true", help="do not write the dataset card")
    p.add_argument("--overwrite", action="store_true", help="start over in a directory of a different request")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def config_from_args(args: argparse.Namespace) -> GenerateConfig:
    hands = tuple(h.strip() for h in args.hands.split(",") if h.strip())
    cfg = GenerateConfig(rigid=args.rigid, cloth=args.cloth, plasticine=args.plasticine, rope=args.rope,
                         hands=hands, seed=args.seed, shard_size=args.shard_size,
                         examples_per_object=args.examples_per_object, cloth_per_object=args.cloth_per_object,
                         sets_per_query=args.sets_per_query, force_closure=args.force_closure,
                         plasticine_per_object=args.plasticine_per_object, rope_per_object=args.rope_per_object)
    if cfg.rigid:
        try:
            from contact_description import hands as hand_models
        except ImportError:
            return cfg
        for hand in cfg.hands:
            hand_models.require_trainable(hand)
    return cfg


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        cfg = config_from_args(args)
    except (ValueError, KeyError) as exc:
        print(f"contact_net generate: {exc.args[0] if exc.args else exc}", file=sys.stderr)
        return 2
    if sum(getattr(cfg, k) for k in KINDS) == 0:
        print("contact_net generate: nothing to do (give --rigid, --cloth, --plasticine or --rope)", file=sys.stderr)
        return 2
    executor = SerialExecutor() if args.no_ray else RayExecutor(args.workers, args.address)
    if not args.no_ray and not args.quiet:
        print(f"ray: {executor.workers} workers, started in {executor.startup_s:.1f} s", file=sys.stderr)
    try:
        summary = generate_dataset(cfg, args.out, executor=executor, progress=not args.quiet,
                                   overwrite=args.overwrite)
    except PlanMismatch as exc:
        print(f"contact_net generate: {exc}", file=sys.stderr)
        return 2
    finally:
        executor.close()
    if not args.no_card:
        write_card(Path(args.out), render=args.render)
    kept = ", ".join(f"{kind} {n}" for kind, n in summary.kept.items())
    print(f"{args.out}: {summary.shards_written} shards written, {summary.shards_skipped} already done; "
          f"kept {kept}; {summary.wall_s:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
