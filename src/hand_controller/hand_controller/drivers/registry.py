"""How ``driver_node`` makes each backend from its parameters: the registry :data:`BACKENDS`, backend name →
factory.

A factory takes the :class:`Setup` (the node, its parameter values, the robot's groups, limits and default pose)
and the groups asked for (empty: all the backend owns), and returns the backend, the groups it serves and a line
saying where it runs.  A configuration that cannot work raises ``NodeStartError`` naming the parameter.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from rclpy.executors import SingleThreadedExecutor

from contact_common.node import NodeStartError
from contact_description import JointLimit, limit_array
from contact_geometry.config import parse_yaml
from hand_controller.core.backend import FirstOrderJoints
from hand_controller.drivers.flexiv_backend import BackendUnavailable, FlexivArmBackend, RdkArm, import_flexivrdk
from hand_controller.drivers.movo_bridge import MovoBridge, default_remote_action

FLEXIV_GROUP = "arm_controller"  # the robot-description group of the Rizon's joints, in RDK joint order


@dataclass
class Setup:
    node: Any  # the rclpy node (movo_bridge makes its clients and subscription on it)
    p: dict[str, Any]
    robot_groups: dict[str, list[str]]
    limits: Mapping[str, JointLimit]
    default_pose: dict[str, float]
    rdk: Any = None  # the flexivrdk module (flexiv_rdk only)


@dataclass
class Made:
    backend: Any
    groups: dict[str, list[str]]
    where: str


def hand_config_path(name_or_path: str) -> Path:
    """A ``config/hands`` name (``$CONTACT_ROOT``, else this source tree) or a YAML path."""
    if name_or_path.endswith((".yaml", ".yml")) or os.sep in name_or_path:
        return Path(name_or_path).expanduser()
    roots = [Path(os.environ["CONTACT_ROOT"])] if os.environ.get("CONTACT_ROOT") else []
    roots.append(Path(__file__).resolve().parents[4])  # src/hand_controller/hand_controller/drivers/<this file>
    for root in roots:
        path = root / "config" / "hands" / f"{name_or_path}.yaml"
        if path.is_file():
            return path
    searched = ", ".join(str(r / "config" / "hands") for r in roots)
    raise NodeStartError(f"no hand configuration {name_or_path!r} in {searched}")


def yaml_mapping(text: str, what: str) -> dict[str, str]:
    """A parameter holding a YAML mapping (empty text: ``{}``), keys and values as text."""
    if not text.strip():
        return {}
    try:
        value = parse_yaml(text)
    except yaml.YAMLError as exc:
        raise NodeStartError(f"{what} is not valid YAML: {exc}") from None
    if not isinstance(value, dict):
        raise NodeStartError(f"{what} must be a YAML mapping, got {type(value).__name__}: {text!r}")
    return {str(k): str(v) for k, v in value.items()}


def owned_groups(
    groups: dict[str, list[str]], joints: set[str], wanted: list[str], backend: str
) -> dict[str, list[str]]:
    """The groups whose joints the backend has, narrowed to ``wanted`` (empty: all of them)."""
    owned = {g: js for g, js in groups.items() if set(js) <= joints}
    unknown = [g for g in wanted if g not in groups]
    if unknown:
        raise NodeStartError(f"controllers: the robot has no group(s) {', '.join(unknown)} "
                             f"(it has {', '.join(groups)})")
    not_owned = [g for g in wanted if g not in owned]
    if not_owned:
        raise NodeStartError(f"controllers: backend {backend} does not drive {', '.join(not_owned)} "
                             f"(it drives {', '.join(owned) or 'none of the groups'})")
    served = {g: owned[g] for g in wanted} if wanted else owned
    if not served:
        raise NodeStartError(f"backend {backend} drives none of the robot's groups ({', '.join(groups)})")
    return served


def make_leap_dynamixel(s: Setup, wanted: list[str]) -> Made:
    # dynamixel_sdk is needed by this backend only
    from hand_controller.drivers.dynamixel_hand import DynamixelHand, HandBusError, HandConfig
    from hand_controller.drivers.leap_backend import LeapHandBackend

    port = str(s.p["port"])
    if not port:
        raise NodeStartError("backend leap_dynamixel needs port (the U2D2, e.g. /dev/serial/by-id/usb-FTDI_...)")
    path = hand_config_path(str(s.p["hand_config"]))
    try:
        config = HandConfig.from_yaml(path)
    except (OSError, ValueError, TypeError) as exc:
        raise NodeStartError(f"hand_config {path}: {exc}") from None
    groups = owned_groups(s.robot_groups, set(config.joint_names), wanted, "leap_dynamixel")
    try:
        hand = DynamixelHand(port, config)
    except HandBusError as exc:
        raise NodeStartError(str(exc)) from None
    try:
        backend = LeapHandBackend(hand, poll_rate_hz=float(s.p["poll_rate_hz"]))
    except (HandBusError, ValueError) as exc:
        hand.close()
        raise NodeStartError(str(exc)) from None
    caps = sorted({f"{m.goal_current_mA} mA (limit {m.current_limit_mA} mA)" for m in config.motors})
    return Made(backend, groups,
                f"{len(config.motors)} motors on {port}, effort capped by the motors at {', '.join(caps)}")


def flexiv_rdk() -> Any:
    """The ``flexivrdk`` module, or ``NodeStartError`` saying how to install it."""
    try:
        return import_flexivrdk()
    except BackendUnavailable as exc:
        raise NodeStartError(str(exc)) from None


def make_flexiv_rdk(s: Setup, wanted: list[str]) -> Made:
    serial = str(s.p["robot_serial"])
    if not serial:
        raise NodeStartError("backend flexiv_rdk needs robot_serial (e.g. Rizon4s-123456)")
    joints = s.robot_groups.get(FLEXIV_GROUP)
    if not joints:
        raise NodeStartError(f"robot {s.p['robot']!r} has no {FLEXIV_GROUP} group (the Rizon's joints)")
    groups = owned_groups(s.robot_groups, set(joints), wanted, "flexiv_rdk")
    network = [n for n in str(s.p["network"]).replace(",", " ").split() if n]
    try:
        arm = RdkArm(s.rdk, serial, network, timeout_s=float(s.p["startup_timeout_s"]))
        backend = FlexivArmBackend(arm, joints, max_velocities=limit_array(s.limits, joints, "velocity").tolist())
    except Exception as exc:  # noqa: BLE001 - the RDK raises its own (pybind11) types; one line, exit 2
        raise NodeStartError(f"Flexiv RDK, robot {serial}: {type(exc).__name__}: {exc}") from None
    return Made(backend, groups, f"{serial}, RDK NRT joint-position streaming")


def make_movo_bridge(s: Setup, wanted: list[str]) -> Made:
    node, ns = s.node, str(s.p["remote_namespace"])
    every_joint = {j for js in s.robot_groups.values() for j in js}  # the robot's controllers drive all
    groups = owned_groups(s.robot_groups, every_joint, wanted, "movo_bridge")
    renamed = yaml_mapping(str(s.p["remote_controllers"]), "remote_controllers")
    unknown = sorted(set(renamed) - set(s.robot_groups))
    if unknown:
        raise NodeStartError(f"remote_controllers names unknown group(s): {', '.join(unknown)}")
    remote = {g: _absolute(node, renamed.get(g) or default_remote_action(ns, g)) for g in groups}
    states = _absolute(node, str(s.p["remote_joint_states"]) or f"{ns.rstrip('/')}/joint_states")
    own = {_absolute(node, f"{g}/follow_joint_trajectory") for g in groups}
    loops = sorted(own & set(remote.values())) + ([states] if states == _absolute(node, "joint_states") else [])
    if loops:
        raise NodeStartError(f"movo_bridge would forward to itself ({', '.join(loops)}): set remote_namespace "
                             f"to the robot's namespace or run this node in another one")
    bridge = MovoBridge(node, groups, remote, states, joint_state_timeout_s=float(s.p["remote_timeout_s"]))
    timeout = float(s.p["startup_timeout_s"])
    _spin_until(node, lambda: bridge.has_state, timeout)
    if not bridge.has_state:
        bridge.close()
        raise NodeStartError(f"no joint_states from the robot on {states} within {timeout:g} s (is the robot's "
                             f"ros1_bridge running, and remote_namespace / remote_joint_states right?)")
    _spin_until(node, lambda: all(bridge.servers_ready().values()), min(timeout, 5.0))
    missing = [name for name, ok in bridge.servers_ready().items() if not ok]
    if missing:  # goals to these are refused with their names until they appear
        node.get_logger().warning(f"robot action server(s) not available yet: {', '.join(missing)}")
    return Made(bridge, groups, f"robot at {ns}: joint states {states}")


def make_fake(s: Setup, wanted: list[str]) -> Made:
    joints = [j for js in s.robot_groups.values() for j in js]
    groups = owned_groups(s.robot_groups, set(joints), wanted, "fake")
    backend = FirstOrderJoints(joints, s.limits, initial_positions=s.default_pose,
                               time_constant_s=float(s.p["time_constant_s"]))
    return Made(backend, groups, f"mock joints of {s.p['robot']}, no hardware")


BACKENDS: dict[str, Callable[[Setup, list[str]], Made]] = {
    "leap_dynamixel": make_leap_dynamixel,
    "flexiv_rdk": make_flexiv_rdk,
    "movo_bridge": make_movo_bridge,
    "fake": make_fake,
}


def _absolute(node: Any, name: str) -> str:
    return name if name.startswith("/") else f"{node.get_namespace().rstrip('/')}/{name}"


def _spin_until(node: Any, predicate: Callable[[], bool], timeout_s: float) -> None:
    """Serve the node's callbacks until ``predicate()`` (start-up only: run_node's executor comes later)."""
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        deadline = time.monotonic() + timeout_s
        while not predicate() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.remove_node(node)
        executor.shutdown()
