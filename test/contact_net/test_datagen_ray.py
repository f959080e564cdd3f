"""One small generation on a local Ray with 2 workers: the same shards, byte for byte, as the serial path.
(About 13 s and 8 s here, most of it Ray's start-up.)"""

from __future__ import annotations

import pytest

from contact_net import datagen
from contact_net.core.synthesis import dataset_format

CONFIG = datagen.GenerateConfig(rigid=8, rope=6, examples_per_object=4, rope_per_object=3, deformable_task_size=3,
                                shard_size=4, seed=2, job_seconds=0.1)


def _files(directory) -> dict[str, str]:
    return {name: info["sha256"] for e in dataset_format.load_manifest(directory)["shards"]
            for name, info in e.get("files", {}).items()}


def test_ray_run_equals_serial_run(tmp_path, monkeypatch):
    pytest.importorskip("ray")
    monkeypatch.setenv("CONTACT_NET_CACHE", str(tmp_path / "cache"))
    serial = datagen.generate_dataset(CONFIG, tmp_path / "serial", executor=datagen.SerialExecutor(), progress=False)
    executor = datagen.RayExecutor(workers=2)
    try:
        assert executor.workers == 2
        parallel = datagen.generate_dataset(CONFIG, tmp_path / "ray", executor=executor, progress=False)
    finally:
        executor.close()
    assert parallel.shards_written == serial.shards_written == len(datagen.make_plan(CONFIG).shards)
    assert parallel.kept == serial.kept and parallel.kept["rope"] == 6 and parallel.kept["rigid"] > 0
    assert _files(tmp_path / "ray") == _files(tmp_path / "serial")
    assert set(parallel.worker_s) == {"rigid", "rope"}


def test_joining_a_running_cluster_is_the_same_code_path(tmp_path, monkeypatch):
    """``--address``: connect to a running Ray head (started here, in-process) instead of starting one."""
    cluster_utils = pytest.importorskip("ray.cluster_utils")
    monkeypatch.setenv("CONTACT_NET_CACHE", str(tmp_path / "cache"))
    config = datagen.GenerateConfig(rope=4, rope_per_object=2, deformable_task_size=2, shard_size=2, seed=3)
    cluster = cluster_utils.Cluster(initialize_head=True, head_node_args={"num_cpus": 2})
    try:
        executor = datagen.RayExecutor(address=cluster.address)
        try:
            assert executor.workers == 2
            joined = datagen.generate_dataset(config, tmp_path / "joined", executor=executor, progress=False)
        finally:
            executor.close()
    finally:
        cluster.shutdown()
    serial = datagen.generate_dataset(config, tmp_path / "serial", executor=datagen.SerialExecutor(), progress=False)
    assert joined.kept == serial.kept == {"rope": 4}
    assert _files(tmp_path / "joined") == _files(tmp_path / "serial")
