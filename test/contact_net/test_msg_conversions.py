"""The conversion helpers heatmap_node added to contact_common.conversions: Point[] / Vector3[] / Wrench and
numeric sequence fields, round trips and message (de)serialisation under rclpy's strict field checks."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from contact_common.conversions import (
    array_to_point_msgs,
    array_to_vector3_msgs,
    array_to_wrench,
    from_sequence,
    point_msgs_to_array,
    to_sequence,
    vector3_msgs_to_array,
    wrench_to_array,
)


def test_round_trips():
    a = np.random.default_rng(0).normal(size=(5, 3))
    assert np.array_equal(point_msgs_to_array(array_to_point_msgs(a)), a)
    assert np.array_equal(vector3_msgs_to_array(array_to_vector3_msgs(a)), a)
    assert array_to_point_msgs(np.zeros((0, 3))) == [] and point_msgs_to_array([]).shape == (0, 3)
    w = np.arange(6.0)
    assert np.array_equal(wrench_to_array(array_to_wrench(w)), w)
    with pytest.raises(ValueError):
        array_to_point_msgs(np.zeros((3, 2)))
    with pytest.raises(ValueError):
        array_to_wrench(np.zeros(5))


@pytest.mark.parametrize("dtype", ["float32", "float64", "int32", "uint8", "int64"])
def test_sequences(dtype):
    values = np.arange(12).reshape(4, 3).astype(dtype)
    seq = to_sequence(values, dtype)
    assert len(seq) == 12 and np.array_equal(from_sequence(seq), values.reshape(-1))
    assert from_sequence(seq).dtype == np.dtype(dtype)
    assert from_sequence(bytes([1, 2])).tolist() == [1, 2] and from_sequence([1.5], np.float32).dtype == np.float32
    with pytest.raises(ValueError, match="unsupported"):
        to_sequence(values, "complex64")


def test_heatmap_messages_pass_strict_field_checks():
    code = """
import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from contact_common.conversions import *
from contact_interfaces.msg import ContactHeatmap
m = ContactHeatmap()
m.contact = to_sequence(np.linspace(0, 1, 7), "float32")
m.force = to_sequence(np.ones((7, 3)), "float32")
m.contact_indices = to_sequence([3, 1], "int32")
m.contact_points = array_to_point_msgs(np.ones((2, 3)))
m.contact_forces = array_to_vector3_msgs(np.ones((2, 3)))
m.target_wrench = array_to_wrench(np.arange(6.0))
m.wrench_residual = float("nan")
back = deserialize_message(serialize_message(m), ContactHeatmap)
assert np.allclose(from_sequence(back.contact), np.linspace(0, 1, 7))
assert from_sequence(back.contact_indices).tolist() == [3, 1]
assert np.array_equal(point_msgs_to_array(back.contact_points), np.ones((2, 3)))
assert np.array_equal(wrench_to_array(back.target_wrench), np.arange(6.0))
"""
    env = dict(os.environ, ROS_PYTHON_CHECK_FIELDS="1")
    result = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
