"""``contact_net generate``: the plan, resumption (an interrupted run finishes to the same bytes as an
uninterrupted one), plan mismatches, the refusal of the evaluation-only hand, and the dataset card."""

from __future__ import annotations

import json

import pytest

from contact_net import datagen
from contact_net.core.synthesis import dataset_format

# Rope examples cost ~0.2 s each: the cheapest real generator for end-to-end runs.
SMALL = datagen.GenerateConfig(rope=12, rope_per_object=6, deformable_task_size=3, shard_size=3, seed=4)


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("CONTACT_NET_CACHE", str(tmp_path_factory.getbasetemp() / "contact_net_cache"))


def _shard_files(directory) -> dict[str, str]:
    manifest = dataset_format.load_manifest(directory)
    return {name: info["sha256"] for e in manifest["shards"] for name, info in e.get("files", {}).items()}


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    import os

    os.environ["CONTACT_NET_CACHE"] = str(tmp_path_factory.getbasetemp() / "contact_net_cache")
    out = tmp_path_factory.mktemp("full")
    summary = datagen.generate_dataset(SMALL, out, executor=datagen.SerialExecutor(), progress=False)
    return out, summary


def test_plan_is_deterministic_and_sharded():
    a, b = datagen.make_plan(SMALL), datagen.make_plan(SMALL)
    assert a.sha256 == b.sha256 and a.tasks == b.tasks
    assert [s.name for s in a.shards] == [f"rope-{i:05d}" for i in range(4)]
    assert sum(t["count"] for t in a.tasks) == 12
    assert len({t["seed"] for t in a.tasks}) == len(a.tasks)
    assert datagen.make_plan(datagen.GenerateConfig(**{**SMALL.to_json(), "seed": 5})).sha256 != a.sha256


def test_rigid_plan_uses_every_hand_and_four_scales():
    plan = datagen.make_plan(datagen.GenerateConfig(rigid=96, examples_per_object=4, shard_size=50))
    tasks = [t for t in plan.tasks if t["kind"] == "rigid"]
    assert sum(t["count"] for t in tasks) == 96
    assert {t["hand"] for t in tasks} == set(datagen.DEFAULT_HANDS)
    by_recipe: dict[str, set] = {}
    for t in tasks:
        by_recipe.setdefault(json.dumps(t["recipe"], sort_keys=True), set()).add(t["scale"])
    assert all(len(s) == 4 for s in by_recipe.values())
    assert all(0.05 <= t["scale"] <= 0.4 for t in tasks)
    assert [s.kind for s in plan.shards] == ["rigid", "rigid"]


def test_full_run(uninterrupted):
    out, summary = uninterrupted
    assert summary.shards_written == 4 and summary.shards_skipped == 0
    ds = dataset_format.Dataset(out)
    assert ds.counts() == {"rope": summary.kept["rope"]} and summary.kept["rope"] == 12
    assert ds.verify() == []
    manifest = ds.manifest
    assert manifest["plan_sha256"] == datagen.make_plan(SMALL).sha256
    assert manifest["stats"]["rope"]["attempted"] >= 12
    assert all(e["status"] == "done" for e in manifest["shards"])


def test_interrupted_run_resumes_to_identical_files(uninterrupted, tmp_path):
    full_dir, _ = uninterrupted
    part = datagen.generate_dataset(SMALL, tmp_path, executor=datagen.SerialExecutor(), progress=False,
                                    stop_after_shards=2)
    assert part.shards_written == 2
    manifest = dataset_format.load_manifest(tmp_path)
    assert [e["status"] for e in manifest["shards"]].count("done") == 2
    # Damage one finished shard too: the re-run must notice by checksum and redo it.
    done = next(e for e in manifest["shards"] if e["status"] == "done")
    (tmp_path / dataset_format.SHARD_DIR / f"{done['name']}.jsonl.gz").write_bytes(b"garbage")
    rest = datagen.generate_dataset(SMALL, tmp_path, executor=datagen.SerialExecutor(), progress=False)
    assert rest.shards_skipped == 1 and rest.shards_written == 3
    assert _shard_files(tmp_path) == _shard_files(full_dir)
    again = datagen.generate_dataset(SMALL, tmp_path, executor=datagen.SerialExecutor(), progress=False)
    assert again.shards_written == 0 and again.shards_skipped == 4


def test_other_request_in_same_directory_is_refused(uninterrupted):
    out, _ = uninterrupted
    other = datagen.GenerateConfig(**{**SMALL.to_json(), "hands": tuple(SMALL.hands), "seed": 99})
    with pytest.raises(datagen.PlanMismatch, match="different request"):
        datagen.generate_dataset(other, out, executor=datagen.SerialExecutor(), progress=False)


def test_cli_refuses_the_evaluation_hand(tmp_path, capsys):
    out = tmp_path / "ds"
    assert datagen.main([str(out), "--rigid", "10", "--hands", "leap_hand,allegro_hand", "--no-ray"]) == 2
    assert "allegro_hand" in capsys.readouterr().err
    assert not out.exists()
    with pytest.raises(ValueError, match="evaluation"):
        datagen.GenerateConfig(rigid=1, hands=("allegro_hand",))


def test_cli_refuses_bad_requests(tmp_path, capsys):
    assert datagen.main([str(tmp_path / "a")]) == 2
    assert "nothing to do" in capsys.readouterr().err
    assert datagen.main([str(tmp_path / "b"), "--rope", "-1", "--no-ray"]) == 2
    assert datagen.main([str(tmp_path / "c"), "--rigid", "4", "--hands", "no_such_hand", "--no-ray"]) == 2


def test_dataset_card(uninterrupted, tmp_path):
    import shutil

    from contact_net import dataset_cli

    out = tmp_path / "copy"
    shutil.copytree(uninterrupted[0], out)  # a dataset moves: nothing in it depends on its location
    assert dataset_cli.main([str(out), "--render", "1", "--verify"]) == 0
    card = json.loads((out / "card.json").read_text())
    rope = card["kinds"]["rope"]
    assert rope["examples"] == 12 and rope["hands"] == {"leap_hand": 12}
    assert rope["ranges"]["physics.friction"][0] >= 0.3
    assert len(card["images"]) == 1 and (out / card["images"][0]).stat().st_size > 10_000
    assert "# Dataset card" in (out / "card.md").read_text()
    assert rope["bytes_per_example"] == pytest.approx(rope["bytes"] / 12, abs=0.1)


def test_overwrite_replaces_another_request(uninterrupted, tmp_path):
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(uninterrupted[0], out)
    other = datagen.GenerateConfig(rope=3, rope_per_object=3, deformable_task_size=3, shard_size=3, seed=21)
    summary = datagen.generate_dataset(other, out, executor=datagen.SerialExecutor(), progress=False, overwrite=True)
    assert summary.shards_written == 1 and dataset_format.Dataset(out).counts() == {"rope": 3}
    assert sorted(p.name for p in (out / dataset_format.SHARD_DIR).iterdir()) == ["rope-00000.jsonl.gz",
                                                                       "rope-00000.safetensors"]


def test_grouped_request_configures_its_rigid_tasks_and_keeps_earlier_plans():
    plain = datagen.GenerateConfig(rigid=40, seed=2)
    grouped = datagen.GenerateConfig(rigid=40, seed=2, sets_per_query=4, force_closure=0.25)
    plain_plan, grouped_plan = datagen.make_plan(plain), datagen.make_plan(grouped)
    assert all("config" not in t for t in plain_plan.tasks)
    assert all(t["config"] == {"group_sets": 4, "force_closure_fraction": 0.25} for t in grouped_plan.tasks)
    assert [{k: v for k, v in t.items() if k != "config"} for t in grouped_plan.tasks] == plain_plan.tasks
    assert plain_plan.sha256 != grouped_plan.sha256
    # the committed reference set was made before these options: its plan (and so its resumption) is unchanged
    from pathlib import Path

    manifest = json.loads((Path(__file__).parents[2] / "data/contact_net/reference/manifest.json").read_text())
    cfg = datagen.GenerateConfig(**{k: tuple(v) if k == "hands" else v for k, v in manifest["config"].items()})
    assert datagen.make_plan(cfg).sha256 == manifest["plan_sha256"]
    with pytest.raises(ValueError, match="force-closure"):
        datagen.GenerateConfig(rigid=4, force_closure=1.5)
