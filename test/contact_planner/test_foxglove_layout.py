"""``config/foxglove/run.json``, the Foxglove layout of a run's bag: its tree names exactly its panels; every topic a
panel names is recorded by the task runner (``record_topics``) and published by a node of the task graph
(``config/graphs/task.yaml``) as that node declares it, with a message type the panel draws; the fields the
clouds are coloured by are fields of the clouds those nodes build."""

from __future__ import annotations

import importlib
import importlib.metadata as md
import json
from types import SimpleNamespace

import numpy as np
import pytest

from contact_common.conversions import cloud_to_array
from contact_common.graph import load_graph
from contact_common.testing import repo_root
from contact_net.messages import heatmap_cloud
from contact_perception.messages import objects_cloud
from contact_planner.nodes.task_runner import INTERFACE as RUNNER

ROOT = repo_root()
LAYOUT = ROOT / "config" / "foxglove" / "run.json"
TASK_GRAPH = ROOT / "config" / "graphs" / "task.yaml"
DRAWS = {  # panel kind -> message types it shows
    "3D": {"sensor_msgs/PointCloud2", "nav_msgs/Path", "tf2_msgs/TFMessage"},
    "Image": {"sensor_msgs/Image", "sensor_msgs/CompressedImage"},
    "Plot": None,  # any message with numeric fields
}


@pytest.fixture(scope="module")
def layout() -> dict:
    return json.loads(LAYOUT.read_text())


def panels_in(tree) -> list[str]:
    if isinstance(tree, str):
        return [tree]
    assert set(tree) >= {"first", "second", "direction"}, tree
    return panels_in(tree["first"]) + panels_in(tree["second"])


def named_topics(layout: dict) -> dict[str, str]:
    """topic -> the kind of the panel naming it."""
    out = {}
    for panel_id, config in layout["configById"].items():
        kind = panel_id.split("!")[0]
        if kind == "3D":
            out.update(dict.fromkeys(config["topics"], kind))
        elif kind == "Image":
            out[config["imageMode"]["imageTopic"]] = kind
        elif kind == "Plot":
            out.update((p["value"].split(".")[0], kind) for p in config["paths"])
        else:
            raise AssertionError(f"panel {panel_id}: no check for {kind} panels here")
    return out


def resolve(name: str, node: str, namespace: str | None) -> str:
    """A declared endpoint's name as rcl resolves it for that node (absolute, ``~`` private, else relative)."""
    ns = (namespace or "").rstrip("/")
    if name.startswith("/"):
        return name
    if name.startswith("~/"):
        return f"{ns}/{node}/{name[2:]}"
    return f"{ns}/{name}"


def graph_publications() -> dict[str, str]:
    """topic -> message type, over every node of the task graph (from each node's declared interface)."""
    scripts = {ep.name: ep for ep in md.entry_points(group="console_scripts")}
    out = {}
    for spec in load_graph(TASK_GRAPH).nodes:
        interface = importlib.import_module(scripts[spec.executable].module).INTERFACE
        for endpoint in interface.publications:
            out[resolve(endpoint.name, spec.name, spec.namespace)] = endpoint.type
    return out


def test_the_layout_tree_names_exactly_its_panels(layout):
    placed = panels_in(layout["layout"])
    assert sorted(placed) == sorted(layout["configById"]), "a panel configured but not placed, or the reverse"
    assert len(set(placed)) == len(placed)


def test_every_topic_of_the_layout_is_recorded_and_published_by_the_task_graph(layout):
    recorded = set(next(p.default for p in RUNNER.parameters if p.name == "record_topics"))
    published = graph_publications()
    topics = named_topics(layout)
    assert {"/segmentation/clouds", "/heatmap/best_heatmap", "/object_planner/trajectory",
            "/camera/color/image_raw"} <= set(topics)  # the views of a run: clouds, heatmap, trajectory, camera
    for topic, kind in topics.items():
        assert topic in recorded, f"{topic} ({kind} panel) is not in task_runner_node's record_topics"
        assert topic in published, f"{topic} ({kind} panel) is published by no node of {TASK_GRAPH.name}"
        if DRAWS[kind] is not None:
            assert published[topic] in DRAWS[kind], f"{topic}: a {kind} panel cannot draw {published[topic]}"


def test_the_clouds_are_coloured_by_fields_they_have(layout):
    points = np.random.default_rng(0).normal(size=(10, 3)).astype(np.float32)
    header = SimpleNamespace(frame_id="base_link", stamp=None)
    proposal = SimpleNamespace(contact=np.linspace(0, 1, 10, dtype=np.float32), force=np.zeros((10, 3), np.float32))
    obj = SimpleNamespace(cloud=SimpleNamespace(points=points, normals=np.tile([0.0, 0.0, 1.0], (10, 1))))
    built = {"/heatmap/best_heatmap": heatmap_cloud(points, proposal, header),
             "/segmentation/clouds": objects_cloud([obj, obj], "base_link", None)}
    topics = layout["configById"]["3D!scene"]["topics"]
    for topic, cloud in built.items():
        field = topics[topic]["colorField"]
        assert field in [f.name for f in cloud.fields], f"{topic} has no field {field!r} to colour by"
    by_object = objects_cloud([obj, obj], "base_link", None)
    assert np.array_equal(cloud_to_array(by_object)["object"], np.repeat([0.0, 1.0], 10))
    assert len(cloud_to_array(objects_cloud([], "base_link", None))) == 0
