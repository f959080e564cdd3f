"""contact_description.joint_limits: the one URDF limit parser (the drivers, the simulator and the trajectory
checks all take these limits)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from contact_description import JointLimit, assembly, joint_limits, limit_array


def robot(joints: str):
    return assembly.from_xml(f'<robot name="r"><link name="a"/><link name="b"/><link name="c"/>{joints}</robot>')


def joint(name: str, kind: str, limit: str = "", child: str = "b") -> str:
    return f'<joint name="{name}" type="{kind}"><parent link="a"/><child link="{child}"/>{limit}</joint>'


def test_types_defaults_and_the_zero_is_unlimited_rule() -> None:
    limits = joint_limits(robot(
        joint("j", "revolute", '<limit upper="1.0" velocity="0"/>')
        + joint("c", "continuous", '<limit lower="-1" upper="1" velocity="3" effort="20"/>', child="c")
        + joint("s", "prismatic", '<limit lower="0.0" upper="0.3" velocity="0.5" effort="100"/>', child="a")
        + joint("f", "fixed", child="c")))
    assert list(limits) == ["j", "c", "s"]  # URDF order, fixed joints left out
    # URDF spec: a missing lower is 0; velocity 0 / a missing effort mean "unknown", not "no motion".
    assert limits["j"] == JointLimit(0.0, 1.0, math.inf, math.inf)
    assert limits["c"] == JointLimit(-math.inf, math.inf, 3.0, 20.0)  # continuous: unbounded in position
    assert limits["s"] == JointLimit(0.0, 0.3, 0.5, 100.0)
    assert limits["s"].contains(0.3) and not limits["s"].contains(0.31)
    names = ["s", "unknown", "c"]
    np.testing.assert_array_equal(limit_array(limits, names, "lower"), [0.0, -math.inf, -math.inf])
    np.testing.assert_array_equal(limit_array(limits, names, "upper"), [0.3, math.inf, math.inf])
    np.testing.assert_array_equal(limit_array(limits, names, "effort"), [100.0, math.inf, 20.0])


@pytest.mark.parametrize("joints, message", [
    (joint("j", "revolute", '<limit lower="1" upper="0"/>'), "lower limit 1.0 > upper limit 0.0"),
    (joint("j", "revolute"), "a revolute joint needs <limit>"),
    (joint("j", "floating"), "floating joints have no scalar limits"),
])
def test_bad_limits_are_refused(joints: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        joint_limits(robot(joints))
