"""What pybullet needs about a robot beyond its URDF: the ``sim`` block of ``config/robots/<name>.yaml``.

ROS-free. The URDF gives rigid shapes and the motors' rated efforts; two things of the real cell are not in it:

- ``effort_limits``: controller group or joint → the torque [N m] (force [N]) the real driver lets the motors
  use, where it is below the URDF effort (e.g. the LEAP Hand's Dynamixels in current-based position control at
  their Goal Current). The simulated position servos are capped there (pybullet ``POSITION_CONTROL`` ``force``).
- ``link_dynamics``: link → pybullet contact parameters (``changeDynamics``) of that link, e.g. the soft
  fingertip pads a rigid sphere does not model: ``lateral_friction`` (pybullet multiplies the two bodies'
  coefficients), ``spinning_friction`` and ``rolling_friction`` [m] (the torsional / rolling torque limit per
  newton of normal force, combined as ``a_spin * b_friction + b_spin * a_friction``), ``contact_stiffness``
  [N/m] with ``contact_damping`` [N s/m], ``restitution``.

Example (the format)::

    sim:
      effort_limits: {hand_controller: 0.18}
      link_dynamics:
        index_tip: {lateral_friction: 1.0, spinning_friction: 0.003}

The real drivers never read this block; a robot without it simulates with the URDF alone.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from contact_common.errors import ContactError
from contact_geometry.config import ConfigError, load_yaml

# YAML key → pybullet changeDynamics keyword
DYNAMICS_KEYS = {
    "lateral_friction": "lateralFriction",
    "spinning_friction": "spinningFriction",
    "rolling_friction": "rollingFriction",
    "contact_stiffness": "contactStiffness",
    "contact_damping": "contactDamping",
    "restitution": "restitution",
}


@dataclass(frozen=True)
class RobotPhysics:
    """The parsed ``sim`` block: ``effort_limits`` per joint [N m or N], ``link_dynamics`` per link (pybullet
    ``changeDynamics`` keywords)."""

    effort_limits: dict[str, float] = field(default_factory=dict)
    link_dynamics: dict[str, dict[str, float]] = field(default_factory=dict)


def _number(value: Any, where: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ContactError("INVALID_INPUT", f"{where}: {value!r} is not a number") from None
    if not math.isfinite(v) or v < 0.0:
        raise ContactError("INVALID_INPUT", f"{where}: {v} must be finite and >= 0")
    return v


def parse_robot_physics(block: Any, groups: Mapping[str, tuple[str, ...]], links: set[str], where: str
                        ) -> RobotPhysics:
    """``block`` (the YAML's ``sim`` value, or None) checked against the robot's ``groups`` (name → joints) and
    link names; bad entries raise ContactError INVALID_INPUT naming ``where`` and the key."""
    if block is None:
        return RobotPhysics()
    if not isinstance(block, Mapping):
        raise ContactError("INVALID_INPUT", f"{where}: sim must be a mapping")
    unknown = sorted(set(block) - {"effort_limits", "link_dynamics"})
    if unknown:
        raise ContactError("INVALID_INPUT", f"{where}: sim: unknown keys {unknown} (effort_limits, link_dynamics)")
    joints = {j for js in groups.values() for j in js}
    efforts: dict[str, float] = {}
    for name, value in (block.get("effort_limits") or {}).items():
        name = str(name)
        limit = _number(value, f"{where}: sim.effort_limits.{name}")
        if limit <= 0.0:
            raise ContactError("INVALID_INPUT", f"{where}: sim.effort_limits.{name} must be > 0")
        if name in groups:
            efforts.update(dict.fromkeys(groups[name], limit))
        elif name in joints:
            efforts[name] = limit
        else:
            raise ContactError("INVALID_INPUT", f"{where}: sim.effort_limits: {name!r} is neither a group "
                               f"({sorted(groups)}) nor a joint")
    dynamics: dict[str, dict[str, float]] = {}
    for link, params in (block.get("link_dynamics") or {}).items():
        link = str(link)
        if link not in links:
            raise ContactError("INVALID_INPUT", f"{where}: sim.link_dynamics: no link {link!r}")
        if not isinstance(params, Mapping) or not params:
            raise ContactError("INVALID_INPUT", f"{where}: sim.link_dynamics.{link} must be a non-empty mapping")
        bad = sorted(set(params) - set(DYNAMICS_KEYS))
        if bad:
            raise ContactError("INVALID_INPUT", f"{where}: sim.link_dynamics.{link}: unknown keys {bad} "
                               f"({', '.join(DYNAMICS_KEYS)})")
        dynamics[link] = {DYNAMICS_KEYS[k]: _number(v, f"{where}: sim.link_dynamics.{link}.{k}")
                          for k, v in params.items()}
    return RobotPhysics(efforts, dynamics)


def load_robot_physics(robot: Any, links: set[str]) -> RobotPhysics:
    """The ``sim`` block of a ``contact_description.RobotDescription``'s YAML (``robot.source``)."""
    try:
        config = load_yaml(robot.source, "robot file")
    except ConfigError as exc:
        raise ContactError("INVALID_INPUT", str(exc)) from None
    block = config.get("sim") if isinstance(config, Mapping) else None
    return parse_robot_physics(block, robot.groups, links, robot.source.name)
