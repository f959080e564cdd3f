"""Contact network benchmark: latency of both configurations, and (``--quality``) the shipped checkpoint against
the geometric baseline on unseen objects with the unseen hand. Prints a table, then one JSON line.

Latency (default): one query = 2048 object points + 2048 hand points; per configuration (compact, paper) and
thread count (1, 2; ``torch.set_num_threads``), the median over ``--repeats`` of

- ``network``: hand encoder + object encoder (FPS, ball query, PointNet++) + both decoders, K = 1 and K = 10
  latent samples in one batch (untrained weights: latency does not depend on them; batch norm folded as in
  the predictor);
- ``query``: ``ContactPredictor.predict`` end to end for K = 1 and 10 (validation, resampling, the network
  with the hand feature cached per hand name, and per sample the wrench-aware contact selection — NMS
  candidates, greedy non-negative least squares — and the friction-cone program).

- ``reference``: a straightforward forward pass measured in the same run, per thread count: the paper
  configuration (untrained, K = 1, no cache), batch norm as trained (not folded), and plain-torch sampling and
  grouping — farthest-point sampling as a torch loop, the torch ball query, the three nearest neighbours by a full
  distance matrix and ``topk`` (``contact_net.core.network.pointnet.plain_torch_geometry``: no compiled kernels).
  Each row also prints its K = 1 network and query times as a ratio to it (``*_ratio``: the median over rounds
  that time the reference and then the row's two passes back to back, at the row's thread count, so that load
  drifting on a shared machine cancels): machines of one kind differ by 2.5-3x in absolute times, a ratio
  compares across them.

Targets on the 2-core development machine: compact ≤ 25 ms per query on 1 thread, paper ≤ 150 ms on 2.

Quality (``--quality``): ``--objects`` meshes of pybullet_data's ``random_urdfs`` (never trained on:
``contact_net.core.synthesis.objects`` reserves them), sampled by the data generator's virtual sensor
(``contact_net.core.surface``), each with ``--motions`` random rigid target motions (translation 1-3 cm along a
random direction plus a rotation of up to 0.3 rad about a random axis through the centroid), with the unseen
Allegro hand. A query succeeds when the contacts of the best of K = 10 proposals realise the wrench implied by
the motion with a friction-cone residual ‖G f − w‖ / ‖w‖ ≤ ``--threshold`` (default 0.05, i.e. 5 %; μ = 0.5,
normal forces ≤ 10 × the wrench size). Scored on the same queries (same resampling, same latent samples), all
with up to 4 contacts and the same program:

- ``network``: the predictor as shipped (``selection="wrench"``): per proposal, the greedy wrench-aware choice
  among ``NMSConfig.candidates`` (24) points spread over the hottest decile of its heatmap
  (``contact_net.core.network.predictor.select_candidates`` and ``contact_geometry.wrench.greedy_contacts``);
- ``network_nms``: the network's 4 hottest NMS peaks (``selection="nms"``, the original's selection);
- ``random_candidates``: the greedy choice among as many uniformly random points of the same region
  (``selection="random"``; the heatmap only orders them): what the heatmap contributes to the choice;
- the geometric baseline (``contact_net.core.network.baseline``: the pusher where the surface moves into itself and
  its antipodal point) with one antipodal pair (2 contacts, the issue's baseline) and with two pairs (4
  contacts, as many as the network may use).

Held-out heatmap quality (``--quality``, first; ``--heldout 0`` skips it): rigid examples of the training set's
*held-out objects* (``--data``, split by object exactly as ``contact_net train`` split it: the checkpoint's
seed and ``val_fraction``; at most 2 examples per object), each answered by the predictor with K = ``--samples``
latent samples (the example's own hand, motion, region mask and friction; ``--view single``: only the points
one camera sees from a random viewpoint, ``contact_net.training.data.partial_view``). Metrics
(``contact_net.core.network.quality``), in the normalised object frame with ``--radius`` (default 0.1 = a tenth
of the object's half-size) as the hit radius:

- ``top1_hit``: the hottest point of one latent sample's heatmap (within the region mask) lies within the radius
  of a true contact, averaged over samples and examples; ``top1_hit_any``: some of the K samples' does (how
  well K proposals cover the one recorded contact set); ``topk_hit``: share of the k = 4 NMS peaks that do;
  ``chance``: the share of region points within the radius (what a uniform heatmap scores on top1 and AP);
- ``ap``: average precision of the heat as a score for "within the radius of a true contact";
- ``force_cos``: cosine of the predicted and true force-map vectors at the true contacts;
- ``posterior_top1_hit``: top-1 hit with z = the posterior mean given the true heatmap (full views only): far
  above ``top1_hit`` when the network uses its latent, equal when the posterior has collapsed;
- ``distinct_sets`` (mean, of K) and ``heat_corr`` (mean pairwise correlation of the K heatmaps): proposal
  diversity (1 and 1.0 = every sample the same);
- ``selected_hit`` / ``success``: share of the best proposal's selected contacts within the radius of a true
  contact, and share of queries whose best residual is at most ``--threshold``, for the network's heatmap and
  for the random-candidates ablation (the same wrench-aware selection among random points of the region): the
  figure the heatmap must win, since the selection alone realises most wrenches.

Mode coverage (``--quality``; ``--groups 0`` skips it): ``--groups`` queries with several ground-truth contact
sets each (up to ``--sets``, at least 2), generated here, seeded, by the rigid synthesis' query groups: per query
an object recipe sampled afresh (not from the training set), a training hand in turn, a wrench (a quarter of them
from force-closure sets) and the distinct contact sets of that hand that each realise it, every one validated in
pybullet (``contact_net.core.synthesis.rigid``). The predictor answers each query with K = ``--samples`` latent
samples; per query, the share of its ground-truth sets that at least one proposal hits
(``contact_net.core.network.quality.mode_coverage``, radius ``--radius``):

- ``modes_network_same``: a proposal's selected contacts are the same set; ``modes_network_cover``: they include
  every contact of the set (within the radius); ``_k1``: the first proposal alone (what K adds over one);
- ``modes_network_heat_cover``: the 4 NMS peaks of a proposal's heatmap cover the set (the network's diversity
  without the selection);
- ``modes_random_candidates_*``: the same figures for the random-candidates ablation; ``modes_modes``: ground-truth
  sets per query; ``*_distinct_sets``: distinct contact sets among the K proposals.

    python bench/contact_net.py [--repeats 20] [--configs compact,paper] [--threads 1,2]
    python bench/contact_net.py --quality [--checkpoint CKPT] [--heldout 200] [--view full|single]
        [--groups 24] [--sets 4] [--objects 50] [--motions 2] [--threshold 0.05]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from functools import partial
from pathlib import Path

import numpy as np

# OpenMP threads that spin while waiting stall for whole scheduler slices when another process holds a core
# (measured here: paper, 2 threads, 120 ms passive vs 860 ms active under load); an explicit setting wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

# This file is named like the package it measures: keep its folder off the import path so that
# ``import contact_net`` finds the package, not this script.
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]


def median_ms(fn, repeats: int, warmup: int = 3) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def hand_cloud_or_standin(name: str) -> tuple[np.ndarray, str]:
    try:
        from contact_net.core.hand_clouds import hand_cloud

        return np.asarray(hand_cloud(name), np.float32), name
    except Exception:  # noqa: BLE001 - any failure: fall back to the stand-in (latency does not depend on it)
        from contact_net.core.synthesis.synthetic import palm_hand_cloud

        return palm_hand_cloud(), "stand-in palm"


# ------------------------------------------------------------------------------------------------- latency


def _network(model, obj, hand, z) -> None:
    """One forward pass without caching: hand encoder, object encoder, both decoders for the latents z."""
    import torch

    with torch.inference_mode():
        model.decode(model.encode(obj, model.encode_hand(hand)), z)


def reference_pass(hand):
    """The straightforward reference forward pass (module docstring) as a no-argument callable."""
    import torch

    from contact_net.core.network.config import NetConfig
    from contact_net.core.network.model import ContactNet, encode_inputs
    from contact_net.core.network.pointnet import plain_torch_geometry
    from contact_net.core.synthesis.synthetic import box_example

    cfg = NetConfig.preset("paper")
    torch.manual_seed(0)
    model = ContactNet(cfg).eval()  # batch norm as trained, not folded
    obj = torch.from_numpy(encode_inputs(box_example(0), cfg).channels).unsqueeze(0)
    z = torch.randn(1, 1, cfg.latent_dim, generator=torch.Generator().manual_seed(0))

    def run() -> None:
        with plain_torch_geometry():
            _network(model, obj, hand, z)

    return run


def paired_ratios(reference, fns: dict, pairs: int) -> tuple[float, dict[str, float]]:
    """(median reference ms, per name the median over ``pairs`` rounds of fn time / reference time), each round
    timing the reference and then every fn back to back: on a shared machine the load drifts between rows, much
    less within one round."""
    for fn in (reference, *fns.values()):
        fn()
    ref_times, ratios = [], {name: [] for name in fns}
    for _ in range(pairs):
        t0 = time.perf_counter()
        reference()
        ref = time.perf_counter() - t0
        ref_times.append(ref)
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            ratios[name].append((time.perf_counter() - t0) / ref)
    return 1e3 * statistics.median(ref_times), {name: statistics.median(r) for name, r in ratios.items()}


def latency(configs: list[str], threads: list[int], repeats: int, tmp: Path) -> list[dict]:
    import torch

    from contact_net.core.network.checkpoint import save_checkpoint
    from contact_net.core.network.config import NetConfig
    from contact_net.core.network.model import ContactNet, encode_inputs
    from contact_net.core.network.predictor import ContactPredictor, ContactQuery
    from contact_net.core.synthesis.synthetic import box_example

    example = box_example(0)
    hand, hand_name = hand_cloud_or_standin("leap_hand")
    hand_t = torch.from_numpy(hand).unsqueeze(0)
    reference = reference_pass(hand_t)
    rows = []
    for name in configs:
        cfg = NetConfig.preset(name)
        torch.manual_seed(0)
        model = ContactNet(cfg)
        ckpt = save_checkpoint(tmp / f"{name}.safetensors", model, cfg)
        model = model.for_inference()
        predictor = ContactPredictor(ckpt, hand_cloud=lambda _n: hand)
        obj = torch.from_numpy(encode_inputs(example, cfg).channels).unsqueeze(0)
        query = ContactQuery(example.points, example.normals, "bench_hand", motion=example.motion,
                             physics=example.physics)
        for t in threads:
            torch.set_num_threads(t)
            row = {"config": name, "threads": t}
            for k in (1, 10):
                z = torch.randn(1, k, cfg.latent_dim, generator=torch.Generator().manual_seed(0))

                row[f"network_k{k}_ms"] = median_ms(partial(_network, model, obj, hand_t, z), repeats)
                row[f"query_k{k}_ms"] = median_ms(partial(predictor.predict, query, num_samples=k, seed=0),
                                                  max(3, repeats // 2))
            z1 = torch.randn(1, 1, cfg.latent_dim, generator=torch.Generator().manual_seed(0))
            row["reference_ms"], ratios = paired_ratios(reference, {
                "network_k1": partial(_network, model, obj, hand_t, z1),
                "query_k1": partial(predictor.predict, query, num_samples=1, seed=0)}, max(5, repeats // 2))
            row.update({f"{key}_ratio": value for key, value in ratios.items()})
            rows.append(row)
            print(f"{name:8s} threads={t}  network K=1 {row['network_k1_ms']:7.1f} ms  K=10 "
                  f"{row['network_k10_ms']:7.1f} ms   query K=1 {row['query_k1_ms']:7.1f} ms  K=10 "
                  f"{row['query_k10_ms']:7.1f} ms   reference {row['reference_ms']:6.1f} ms; / reference: network K=1 "
                  f"{row['network_k1_ratio']:.3f}  query K=1 {row['query_k1_ratio']:.3f}", flush=True)
    print(f"(hand cloud: {hand_name}; {torch.__version__}, median of {repeats})")
    return rows


# ------------------------------------------------------------------------------------------------- quality


def random_motion(points: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A random rigid displacement (N, 3): 1-3 cm translation, rotation ≤ 0.3 rad about the centroid."""
    from scipy.spatial.transform import Rotation

    t = rng.normal(size=3)
    t *= rng.uniform(0.01, 0.03) / np.linalg.norm(t)
    axis = rng.normal(size=3)
    rot = Rotation.from_rotvec(axis / np.linalg.norm(axis) * rng.uniform(0.0, 0.3))
    c = points.mean(axis=0)
    return rot.apply(points - c) + c + t - points


def evaluation_clouds(count: int, seed: int) -> list[tuple[str, np.ndarray, np.ndarray]]:
    import trimesh

    from contact_net.core.surface import SamplingError, sample_surface
    from contact_net.core.synthesis.objects import evaluation_objects

    objects = evaluation_objects()
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(objects))
    out = []
    for i in order:
        if len(out) >= count:
            break
        obj = objects[int(i)]
        mesh = trimesh.load(obj.mesh, force="mesh")
        mesh.apply_scale(obj.mesh_scale)
        try:
            pts, nrm = sample_surface(mesh, np.random.default_rng([seed, int(i)]))
        except SamplingError:
            continue
        out.append((obj.name, pts.astype(np.float64), nrm.astype(np.float64)))
    return out


# (label, result key) of each contact source in the quality table, the main figure first
SOURCES = (("network, wrench-aware selection", "network"), ("network, NMS only", "network_nms"),
           ("random candidates, same selection", "random_candidates"),
           ("baseline, 1 antipodal pair", "baseline_pair"), ("baseline, 2 antipodal pairs", "baseline_two_pairs"))


def quality(checkpoint: str | None, n_objects: int, n_motions: int, threshold: float, seed: int,
            samples: int) -> dict:
    from contact_net.core.example import physics_vector
    from contact_net.core.network.baseline import baseline_residual
    from contact_net.core.network.predictor import ContactPredictor, ContactQuery, hand_cloud_lookup

    predictor = ContactPredictor(checkpoint, hand_cloud=hand_cloud_lookup())
    variants = {"network": predictor, **{
        key: ContactPredictor(checkpoint, hand_cloud=predictor.hand_cloud, forces=predictor.forces, selection=sel)
        for key, sel in (("network_nms", "nms"), ("random_candidates", "random"))}}
    print(f"checkpoint {predictor.checkpoint_path} ({predictor.cfg.name}); hand allegro_hand (unseen)")
    t0 = time.perf_counter()
    clouds = evaluation_clouds(n_objects, seed)
    print(f"{len(clouds)} random_urdfs objects sampled in {time.perf_counter() - t0:.1f} s")
    rng = np.random.default_rng(seed)
    rows = []
    for name, pts, nrm in clouds:
        for _ in range(n_motions):
            q = ContactQuery(pts, nrm, "allegro_hand", motion=random_motion(pts, rng),
                             physics=physics_vector(friction=0.5))
            query_seed = int(rng.integers(2**31))
            row: dict = {"object": name}
            for key, variant in variants.items():
                pred = variant.predict(q, num_samples=samples, max_contacts=4, seed=query_seed)
                row[key] = (pred.best.wrench_residual, len(pred.best.contact_indices))
                row[f"{key}_ms"] = 1e3 * pred.inference_time_s
            for key, contacts in (("baseline_pair", 2), ("baseline_two_pairs", 4)):
                residual, idx = baseline_residual(q, max_contacts=contacts, program=predictor.forces)
                row[key] = (residual, len(idx))
            rows.append(row)

    summary: dict = {"queries": len(rows), "objects": len(clouds), "threshold": threshold, "samples": samples,
                     "candidates": predictor.nms.candidates}
    for _, key in SOURCES:
        residuals = np.array([r[key][0] for r in rows])
        summary[f"{key}_success"] = float(np.mean(residuals <= threshold)) if rows else float("nan")
        summary[f"{key}_median_residual"] = float(np.median(residuals)) if rows else float("nan")
        summary[f"{key}_mean_contacts"] = float(np.mean([r[key][1] for r in rows])) if rows else float("nan")
    summary["median_query_ms"] = float(np.median([r["network_ms"] for r in rows]))
    summary["network_nms_median_query_ms"] = float(np.median([r["network_nms_ms"] for r in rows]))
    print(f"\n{'':34s} success (residual <= {threshold:g})   median residual   mean contacts")
    for label, key in SOURCES:
        print(f"{label:34s} {100 * summary[key + '_success']:6.1f} %                      "
              f"{summary[key + '_median_residual']:.4f}            {summary[key + '_mean_contacts']:.2f}")
    print(f"median query time {summary['median_query_ms']:.0f} ms (NMS only "
          f"{summary['network_nms_median_query_ms']:.0f} ms), K = {samples}")
    return summary


def heldout_examples(data_dir: str, seed: int, val_fraction: float, count: int, per_object: int = 2) -> list:
    """Up to ``count`` rigid examples of the held-out objects of ``data_dir`` (stored order, ``per_object`` each)."""
    from contact_net.core.synthesis.loader import ExampleStream
    from contact_net.training.data import ObjectSplit, object_key

    split = ObjectSplit(ExampleStream(data_dir, kinds=("rigid",), seed=seed, shuffle=False), True, val_fraction, seed)
    out, per = [], {}
    for ex in split:
        key = object_key(ex)
        if per.get(key, 0) >= per_object or len(ex.contacts) == 0:
            continue
        per[key] = per.get(key, 0) + 1
        out.append(ex)
        if len(out) >= count:
            break
    return out


def _normalised(points: np.ndarray) -> np.ndarray:
    c = points - points.mean(axis=0)
    return c / max(float(np.abs(c).max()), 1e-9)


def heldout_quality(checkpoint: str | None, data_dir: str, count: int, samples: int, radius: float, view: str,
                    threshold: float, seed: int) -> dict:
    """The held-out heatmap metrics of the module docstring, averaged over the examples."""
    import torch

    from contact_net.core.network import quality as q
    from contact_net.core.network.checkpoint import load_checkpoint
    from contact_net.core.network.model import encode_inputs
    from contact_net.core.network.predictor import ContactPredictor, ContactQuery, hand_cloud_lookup
    from contact_net.training.data import partial_view

    net = ContactPredictor(checkpoint, hand_cloud=hand_cloud_lookup())
    rnd = ContactPredictor(checkpoint, hand_cloud=net.hand_cloud, forces=net.forces, selection="random")
    train_cfg = load_checkpoint(net.checkpoint_path).train_config
    split_seed = train_cfg.seed if train_cfg else 666
    val_fraction = train_cfg.val_fraction if train_cfg else 0.1
    t0 = time.perf_counter()
    examples = heldout_examples(data_dir, split_seed, val_fraction, count)
    print(f"{len(examples)} held-out rigid examples (split seed {split_seed}, {val_fraction:g} of the objects) "
          f"in {time.perf_counter() - t0:.1f} s; view {view}")
    rows = []
    for i, ex in enumerate(examples):
        rng = np.random.default_rng([seed, i])
        if view == "single":
            ex = partial_view(ex, rng)
        query = ContactQuery(ex.points, ex.normals, ex.hand, motion=ex.motion, region_mask=ex.region_mask,
                             physics=ex.physics)
        qseed = int(rng.integers(2**31))
        pred = net.predict(query, num_samples=samples, max_contacts=4, seed=qseed)
        ablation = rnd.predict(query, num_samples=samples, max_contacts=4, seed=qseed)
        xyz = _normalised(np.asarray(ex.points, np.float64))
        allowed = np.asarray(ex.region_mask) > 0
        region = q.contact_region(xyz, ex.contact_indices, radius)
        row = {"chance": float(region[allowed].mean())}
        hits = [q.top_hits(xyz, p.contact, region, 4, radius, allowed) for p in pred.proposals]
        row["top1_hit"] = float(np.mean([h[0] for h in hits]))
        row["top1_hit_any"] = float(max(h[0] for h in hits))
        row["topk_hit"] = float(np.mean([h[1] for h in hits]))
        row["ap"] = float(np.mean([q.average_precision(p.contact[allowed], region[allowed]) for p in pred.proposals]))
        row["force_cos"] = float(np.mean([q.force_cosine(p.force, ex.forcemap, ex.contact_indices)
                                          for p in pred.proposals]))
        row["distinct_sets"] = q.distinct_sets([xyz[p.contact_indices] for p in pred.proposals], radius)
        row["heat_corr"] = q.heat_correlation(np.stack([p.contact for p in pred.proposals]))
        for key, res in (("network", pred), ("random_candidates", ablation)):
            best = res.best
            chosen = best.contact_indices
            row[f"{key}_selected_hit"] = float(region[chosen].mean()) if len(chosen) else 0.0
            row[f"{key}_success"] = float(best.wrench_residual <= threshold)
        if view == "full" and ex.num_points == net.cfg.num_points:  # the posterior needs the network's own points
            enc = encode_inputs(ex, net.cfg)
            with torch.inference_mode():
                cond = net.model.encode(torch.from_numpy(enc.channels).unsqueeze(0), net.hand_feature(ex.hand))
                mu, _ = net.model.encode_posterior(cond, torch.from_numpy(ex.heatmap).float().unsqueeze(0))
                heat = net.model.decode(cond, mu.unsqueeze(1))[0][0, 0].numpy()
            row["posterior_top1_hit"] = q.top_hits(xyz, heat, region, 1, radius, allowed)[0]
        rows.append(row)
    keys = sorted({k for r in rows for k in r})
    summary = {f"heldout_{k}": float(np.nanmean([r[k] for r in rows if k in r])) for k in keys}
    summary.update(heldout_examples=len(rows), heldout_radius=radius, heldout_view=view, heldout_samples=samples)
    print(f"held-out ({len(rows)} examples, radius {radius:g}, K = {samples}, view {view}):")
    for k in keys:
        print(f"  {k:34s} {summary['heldout_' + k]:.4f}")
    return summary


TRAINING_HANDS = ("leap_hand", "kg3_gripper", "parallel_gripper")


def grouped_queries(count: int, sets: int, seed: int, force_closure: float = 0.25) -> list[list]:
    """``count`` queries with several ground-truth contact sets each, made here by the rigid synthesis' query
    groups (``contact_net.core.synthesis.rigid``, validated in pybullet) on freshly sampled object recipes
    (seeded by ``seed``, not the training set's), the training hands in turn: a list of groups, each the
    derived examples of one query's sets (at least two)."""
    from contact_net.core.synthesis import objects, rigid

    rng = np.random.default_rng([seed, 0x6D0DE5])
    out: list[list] = []
    tries = 0
    while len(out) < count and tries < 4 * count:
        hand = TRAINING_HANDS[tries % len(TRAINING_HANDS)]
        tries += 1
        task = {"kind": "rigid", "recipe": objects.sample_recipe(rng), "scale": objects.sample_scales(rng, 1)[0],
                "hand": hand, "seed": int(rng.integers(2**31)), "count": 2 * sets,
                "config": {"group_sets": sets, "force_closure_fraction": force_closure, "give_up_after": 60}}
        groups: dict[int, list] = {}
        for record in rigid.generate(task).records:
            groups.setdefault(record.meta["group"], []).append(record)
        for group in groups.values():
            if len(group) >= 2 and len(out) < count:
                out.append([rigid.derive(r) for r in group])
    return out


def mode_quality(checkpoint: str | None, n_groups: int, sets: int, samples: int, radius: float, seed: int) -> dict:
    """Mode coverage on :func:`grouped_queries` (module docstring), averaged over the queries."""
    from contact_net.core.network import quality as q
    from contact_net.core.network.predictor import ContactPredictor, ContactQuery, hand_cloud_lookup

    net = ContactPredictor(checkpoint, hand_cloud=hand_cloud_lookup())
    rnd = ContactPredictor(checkpoint, hand_cloud=net.hand_cloud, forces=net.forces, selection="random")
    t0 = time.perf_counter()
    groups = grouped_queries(n_groups, sets, seed)
    print(f"{len(groups)} grouped queries ({sum(len(g) for g in groups)} ground-truth contact sets, up to {sets} "
          f"per query) generated in {time.perf_counter() - t0:.1f} s")
    rows = []
    for i, group in enumerate(groups):
        ex = group[0]
        query = ContactQuery(ex.points, ex.normals, ex.hand, motion=ex.motion, region_mask=ex.region_mask,
                             physics=ex.physics)
        qseed = int(np.random.default_rng([seed, 0x6D0DE5, i]).integers(2**31))
        pred = net.predict(query, num_samples=samples, max_contacts=4, seed=qseed)
        ablation = rnd.predict(query, num_samples=samples, max_contacts=4, seed=qseed)
        xyz = _normalised(np.asarray(ex.points, np.float64))
        allowed = np.asarray(ex.region_mask) > 0
        modes = [xyz[e.contacts] for e in group]
        row = {"modes": float(len(modes))}
        for key, res in (("network", pred), ("random_candidates", ablation)):
            chosen = [xyz[p.contact_indices] for p in res.proposals]
            row[f"{key}_same"] = q.mode_coverage(modes, chosen, radius, "same")
            row[f"{key}_cover"] = q.mode_coverage(modes, chosen, radius, "cover")
            row[f"{key}_cover_k1"] = q.mode_coverage(modes, chosen[:1], radius, "cover")
            row[f"{key}_distinct_sets"] = float(q.distinct_sets(chosen, radius))
        peaks = [xyz[q.nms_peaks(xyz, p.contact, 4, radius, allowed)] for p in pred.proposals]
        row["network_heat_cover"] = q.mode_coverage(modes, peaks, radius, "cover")
        row["network_heat_cover_k1"] = q.mode_coverage(modes, peaks[:1], radius, "cover")
        rows.append(row)
    keys = sorted({k for r in rows for k in r})
    summary = {f"modes_{k}": float(np.nanmean([r[k] for r in rows])) if rows else float("nan") for k in keys}
    summary.update(modes_queries=len(rows), modes_radius=radius, modes_samples=samples)
    print(f"mode coverage ({len(rows)} queries, {summary.get('modes_modes', float('nan')):.2f} ground-truth sets "
          f"per query, radius {radius:g}, K = {samples}): share of a query's sets hit by at least one proposal")
    print(f"  {'':38s} same set   covered   covered, K = 1   distinct sets")
    for label, key in (("network, wrench-aware selection", "network"),
                       ("random candidates, same selection", "random_candidates")):
        print(f"  {label:38s} {summary.get(f'modes_{key}_same', float('nan')):8.3f}  "
              f"{summary.get(f'modes_{key}_cover', float('nan')):8.3f}  "
              f"{summary.get(f'modes_{key}_cover_k1', float('nan')):13.3f}   "
              f"{summary.get(f'modes_{key}_distinct_sets', float('nan')):.2f}")
    heat, heat_k1 = summary.get("modes_network_heat_cover", float("nan")), summary.get("modes_network_heat_cover_k1",
                                                                                        float("nan"))
    print(f"  {'network heatmap, 4 NMS peaks':38s} {'':8s}  {heat:8.3f}  {heat_k1:13.3f}")
    return summary


def write_card_block(card: Path, result: dict, argv: list[str]) -> None:
    """Replace the quality block of a model card (``contact_net.training.model_card.write_model_card``) with
    ``result``."""
    from contact_net.training.model_card import QUALITY_BEGIN, QUALITY_END

    t = result["threshold"]
    rows = [f"| {label} | {100 * result[key + '_success']:.1f} % | {result[key + '_median_residual']:.4f} | "
            f"{result[key + '_mean_contacts']:.2f} |" for label, key in SOURCES]
    block = "\n".join([
        QUALITY_BEGIN,
        f"`python bench/contact_net.py {' '.join(argv)}`: {result['queries']} rigid queries ({result['objects']} "
        f"random_urdfs objects x random rigid motions), Allegro hand, best of K = {result['samples']} proposals; "
        f"success = friction-cone residual |G f - w| / |w| <= {t:g} (mu 0.5). Wrench-aware selection: greedy "
        f"choice of up to 4 contacts among {result['candidates']} points spread over the hottest decile of the "
        f"heatmap, by their friction pyramids' "
        f"least-squares residual; random candidates: the same choice among {result['candidates']} random points "
        "of the region (the heatmap only orders them).",
        "",
        "| contacts from | success | median residual | mean contacts |",
        "|---|---|---|---|",
        *rows,
        "",
        f"Median query time {result['median_query_ms']:.0f} ms (NMS only {result['network_nms_median_query_ms']:.0f} "
        f"ms; 2 threads, K = {result['samples']}).",
        QUALITY_END,
    ])
    text = card.read_text() if card.exists() else ""
    if QUALITY_BEGIN in text and QUALITY_END in text:
        text = text[:text.index(QUALITY_BEGIN)] + block + text[text.index(QUALITY_END) + len(QUALITY_END):]
    else:
        text = f"{text}\n{block}\n"
    card.write_text(text)


def main(argv: list[str] | None = None) -> int:
    import tempfile

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quality", action="store_true", help="success rates instead of latency")
    p.add_argument("--configs", default="compact,paper")
    p.add_argument("--threads", default="1,2")
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--checkpoint", help="--quality: the checkpoint [the shipped one]")
    p.add_argument("--objects", type=int, default=50)
    p.add_argument("--motions", type=int, default=2)
    p.add_argument("--samples", type=int, default=10)
    p.add_argument("--threshold", type=float, default=0.05)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--card", help="--quality: write the result into this MODEL_CARD.md's quality block")
    p.add_argument("--data", default="data/contact_net/reference", help="--quality: the training set (held-out "
                   "objects) [data/contact_net/reference]")
    p.add_argument("--heldout", type=int, default=200, help="--quality: held-out examples (0 = skip) [200]")
    p.add_argument("--radius", type=float, default=0.1, help="--quality: hit radius, normalised units [0.1]")
    p.add_argument("--groups", type=int, default=24, help="--quality: grouped queries for mode coverage, "
                   "generated here (0 = skip) [24]")
    p.add_argument("--sets", type=int, default=4, help="--quality: contact sets sought per grouped query [4]")
    p.add_argument("--view", choices=("full", "single"), default="full",
                   help="--quality: held-out clouds whole or as one camera sees them [full]")
    args = p.parse_args(argv)
    if args.quality:
        import torch

        torch.set_num_threads(2)
        result: dict = {"mode": "quality"}
        if args.heldout > 0:
            result.update(heldout_quality(args.checkpoint, args.data, args.heldout, args.samples, args.radius,
                                          args.view, args.threshold, args.seed))
        if args.groups > 0:
            result.update(mode_quality(args.checkpoint, args.groups, args.sets, args.samples, args.radius, args.seed))
        if args.objects > 0:
            result.update(quality(args.checkpoint, args.objects, args.motions, args.threshold, args.seed,
                                  args.samples))
        if args.card and args.objects > 0:
            write_card_block(Path(args.card), result, argv if argv is not None else sys.argv[1:])
    else:
        with tempfile.TemporaryDirectory() as tmp:
            rows = latency(args.configs.split(","), [int(t) for t in args.threads.split(",")], args.repeats,
                           Path(tmp))
        targets = {"compact": (1, 25.0), "paper": (2, 150.0)}
        checks = {}
        for name, (t, limit) in targets.items():
            row = next((r for r in rows if r["config"] == name and r["threads"] == t), None)
            if row is not None:
                checks[f"{name}_{t}thread_network_k1_within_{limit:g}ms"] = row["network_k1_ms"] <= limit
                checks[f"{name}_{t}thread_query_k1_within_{limit:g}ms"] = row["query_k1_ms"] <= limit
        result = {"mode": "latency", "rows": rows, "targets": checks}
    print(json.dumps(result, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
