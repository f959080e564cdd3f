"""Every node executable, started, offers exactly the interface it declares.

The README's node table and ``--help`` are made from each node's ``INTERFACE``; this test checks that table against
the running node: its publishers, subscriptions, services, service and action clients and action servers as the ROS
graph reports them (``get_publisher_names_and_types_by_node`` and the like), names resolved as rcl resolves them
(relative names under the namespace, ``~`` under the node), types compared as ``package/Name``, and the QoS tag of
each topic against the endpoint's reliability and durability. Both ways: a declared endpoint the node does not
offer fails, and so does an endpoint the node offers but does not declare (ROS's own ``/rosout``,
``/parameter_events`` and parameter services aside).

``<placeholder>`` names (one per controller group, say) match one or more names of that form; ``ABSENT`` lists,
per executable, the declared endpoints the configuration started here does not create.
"""

from __future__ import annotations

import importlib
import importlib.metadata as md
import re

import pytest

from contact_common.testing import unique_node_name

pytestmark = pytest.mark.dds

# Light configurations: each node starts in seconds and still creates its whole declared interface.
PARAMS = {
    "sim_node": {"scene": "tabletop", "camera_width": 160, "camera_height": 120, "camera_rate_hz": 2.0,
                 "clock_rate_hz": 10.0},
    "heatmap_node": {"threads": 1, "num_samples": 1},
    "segmentation_node": {"detector": "ground_truth"},  # the backend that subscribes to the sim's topics too
}
# Declared endpoints that exist only in another configuration than the one started here (not compared).
ABSENT = {
    "driver_node": {"<remote_joint_states>", "<remote_controllers>"},  # backend:=movo_bridge only
}
SLOW = {"sim_node", "heatmap_node"}  # pybullet + a render process; torch + the checkpoint

PARAMETER_SERVICES = {"describe_parameters", "get_parameter_types", "get_parameters", "list_parameters",
                      "set_parameters", "set_parameters_atomically", "get_type_description"}
ROS_TOPICS = {"/rosout", "/parameter_events"}


def short_type(name: str) -> str:
    """``sensor_msgs/msg/Image`` and ``sensor_msgs/Image`` → ``sensor_msgs/Image``."""
    parts = name.split("/")
    return f"{parts[0]}/{parts[-1]}"


def resolved(name: str, node: str, namespace: str = "/") -> str:
    if name.startswith("~"):
        return f"{namespace.rstrip('/')}/{node}{name[1:]}"
    if name.startswith("/"):
        return name
    return f"{namespace.rstrip('/')}/{name}"


def pattern(name: str, node: str) -> re.Pattern:
    """The live names a declared name stands for; each ``<placeholder>`` is one or more name segments."""
    full = resolved(name, node) if not name.startswith("<") else "/" + name
    parts = re.split(r"(<[^>]+>)", full)
    return re.compile("".join(r"[^<>]+" if p.startswith("<") else re.escape(p) for p in parts) + r"\Z")


def matches(declared, live: dict[str, str], node: str, absent: set[str]) -> list[str]:
    """Differences between declared endpoints and ``live`` (name → short type), as readable lines."""
    problems = []
    claimed: set[str] = set()
    for ep in declared:
        if ep.name in absent:
            continue
        pat = pattern(ep.name, node)
        hits = [n for n in live if pat.match(n)]
        if not hits:
            problems.append(f"declared {ep.name} [{ep.type}] is not offered")
        for hit in hits:
            claimed.add(hit)
            if live[hit] != short_type(ep.type):
                problems.append(f"{hit}: declared type {ep.type}, offered {live[hit]}")
    problems += [f"offered {n} [{t}] is not declared" for n, t in sorted(live.items()) if n not in claimed]
    return problems


def by_name(names_and_types) -> dict[str, str]:
    out = {}
    for name, types in names_and_types:
        assert len(types) == 1, (name, types)
        out[name] = short_type(types[0])
    return out


def live_interface(ros, node: str, namespace: str = "/") -> dict[str, dict[str, str]]:
    from rclpy.action.graph import get_action_client_names_and_types_by_node, get_action_server_names_and_types_by_node

    n = ros.node

    def query():
        return {
            "publications": n.get_publisher_names_and_types_by_node(node, namespace),
            "subscriptions": n.get_subscriber_names_and_types_by_node(node, namespace),
            "services": n.get_service_names_and_types_by_node(node, namespace),
            "clients": n.get_client_names_and_types_by_node(node, namespace),
            "actions": get_action_server_names_and_types_by_node(n, node, namespace),
            "action_clients": get_action_client_names_and_types_by_node(n, node, namespace),
        }

    raw = ros.on_executor(query)
    own = f"{namespace.rstrip('/')}/{node}/"

    def keep(name: str) -> bool:  # what rcl and rclpy make for every node, and the topics/services of actions
        if "/_action/" in name or name in ROS_TOPICS:
            return False
        return not (name.startswith(own) and name[len(own):] in PARAMETER_SERVICES)

    live = {k: {name: t for name, t in by_name(v).items() if keep(name)} for k, v in raw.items()}
    live["clients"].update(live.pop("action_clients"))
    return live


QOS_TAGS = {"sensor_data": ("BEST_EFFORT", None), "latched": ("RELIABLE", "TRANSIENT_LOCAL"),
            "reliable": ("RELIABLE", "VOLATILE")}


def qos_problems(ros, declared, node: str, publishers: bool) -> list[str]:
    problems = []
    n = ros.node
    for ep in declared:
        if ep.name.startswith("<") or ep.qos not in QOS_TAGS:
            continue
        topic = resolved(ep.name, node)
        infos = ros.on_executor(lambda t=topic: (n.get_publishers_info_by_topic(t) if publishers
                                                 else n.get_subscriptions_info_by_topic(t)))
        mine = [i for i in infos if i.node_name == node]
        reliability, durability = QOS_TAGS[ep.qos]
        for info in mine:
            got_r, got_d = info.qos_profile.reliability.name, info.qos_profile.durability.name
            if got_r != reliability or (durability is not None and got_d != durability):
                problems.append(f"{topic}: declared {ep.qos}, offered {got_r} + {got_d}")
    return problems


def node_params():
    """The console scripts of this project whose module declares one node (``INTERFACE``)."""
    ours = ("contact_common", "contact_perception", "contact_planner", "contact_net", "hand_controller", "sim_bridge")
    eps = sorted((ep for ep in md.entry_points(group="console_scripts") if ep.value.split(".")[0] in ours),
                 key=lambda ep: ep.name)
    return [pytest.param(ep, id=ep.name, marks=[pytest.mark.slow] if ep.name in SLOW else [])
            for ep in eps if hasattr(importlib.import_module(ep.module), "INTERFACE")]


@pytest.mark.parametrize("ep", node_params())
def test_live_interface_is_the_declared_interface(ep, ros, launch):
    interface = importlib.import_module(ep.module).INTERFACE
    # A name of its own: a node of the default name from an earlier test can stay in the DDS graph until its
    # participant's lease runs out (20 s when its goodbye was lost).
    node = unique_node_name(interface.node_name)
    proc = launch(ep.name, params=PARAMS.get(ep.name), node_name=node)
    ros.wait_for_node(node, timeout=60)
    absent = ABSENT.get(ep.name, set())
    declared = {"publications": interface.publications, "subscriptions": interface.subscriptions,
                "services": interface.services, "clients": interface.clients, "actions": interface.actions}

    def differences() -> list[str]:
        live = live_interface(ros, node)
        return [f"{kind}: {line}" for kind in declared for line in matches(declared[kind], live[kind], node, absent)]

    # Endpoints are announced one by one after the node itself: wait until the graph agrees (or time out).
    last: list[list[str]] = [[]]

    def agrees() -> bool:
        assert proc.alive(), proc.output()
        last[0] = differences()
        return not last[0]

    try:
        ros.wait_until(agrees, 30, "the live interface to match the declared one", poll_s=0.25)
    except TimeoutError:
        pytest.fail(f"{ep.name}: live interface differs from INTERFACE:\n  " + "\n  ".join(last[0]))
    problems = (qos_problems(ros, interface.publications, node, publishers=True)
                + qos_problems(ros, interface.subscriptions, node, publishers=False))
    assert not problems, "\n".join(problems)
