"""driver_node's set-up without DDS: the backend registry, the groups a backend serves, YAML-valued parameters."""

from __future__ import annotations

import pytest

from contact_common.node import NodeStartError
from hand_controller.drivers.registry import BACKENDS, owned_groups, yaml_mapping
from hand_controller.nodes.driver import INTERFACE

GROUPS = {"arm_controller": ["a1", "a2"], "hand_controller": ["f1", "f2"]}


def test_every_backend_the_node_offers_is_registered():
    assert INTERFACE.param("backend").default == "fake"
    assert set(BACKENDS) == {"leap_dynamixel", "flexiv_rdk", "movo_bridge", "fake"}
    assert all(name in INTERFACE.param("backend").description for name in BACKENDS)


def test_owned_groups():
    hand = {"f1", "f2"}
    assert owned_groups(GROUPS, hand, [], "x") == {"hand_controller": ["f1", "f2"]}
    assert owned_groups(GROUPS, {"a1", "a2", "f1", "f2"}, ["arm_controller"], "x") == {"arm_controller": ["a1", "a2"]}
    with pytest.raises(NodeStartError, match="the robot has no group"):
        owned_groups(GROUPS, hand, ["leg_controller"], "x")
    with pytest.raises(NodeStartError, match="backend x does not drive arm_controller"):
        owned_groups(GROUPS, hand, ["arm_controller"], "x")
    with pytest.raises(NodeStartError, match="drives none of the robot's groups"):
        owned_groups(GROUPS, {"a1"}, [], "x")


def test_yaml_mapping():
    assert yaml_mapping("", "p") == {} and yaml_mapping("{a: 1}", "p") == {"a": "1"}
    with pytest.raises(NodeStartError, match="p must be a YAML mapping"):
        yaml_mapping("[1, 2]", "p")
    with pytest.raises(NodeStartError, match="p is not valid YAML"):
        yaml_mapping("{a: [", "p")

