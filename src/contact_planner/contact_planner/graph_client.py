"""The task runner's stages as calls into the running graph (rclpy): every stage is a service or action of another
node, reached over DDS — never an in-process shortcut — so a task script, the ``execute_task`` action and a real
robot cell run the same code.

=========  ==============================================================================================
stage      call
=========  ==============================================================================================
segment    ``segment_objects`` (segmentation_node) with its standing prompts, then with ``*`` and the
           doors and drawers of every object found and their handles (``part_kinds``: what door tasks need)
decompose  ``decompose_task`` (task_decomposer_node)
plan       ``plan_object_trajectory`` (object_planner_node): the object's cloud with its parts' (a door's
           handle) in its own frame, the other objects as obstacles (less the points within
           ``support_clearance_m`` of those: its support),
           the sub-task's waypoints
predict    ``predict_contacts`` (heatmap_node): the motion of the trajectory's first ``motion_horizon_m``, a whole
           object touched no lower than ``contact_clearance_m`` (or ``contact_clearance_fraction`` of its
           height, where less) above its lowest point
refine     ``refine_grasp`` (wbr_node) on the best proposal whose grasp the arm can reach (an ``execute_grasp`` dry
           run), the next one otherwise (skipping the copies of a contact set already refined);
           the other objects (the table included) as the scene the hand keeps out of
execute    ``execute_grasp`` action (grasp_executor_node): arm + hand trajectories on the drivers, clear of the other
           objects (the scene cloud) and of the object on the way to it
check      ``<sim>/get_object_states`` where the simulator runs (ground truth), else ``segment_objects`` again:
           the object within ``goal_tolerance_m`` / ``goal_tolerance_rad`` of the trajectory's end
=========  ==============================================================================================

Each call waits for its server at most the stage's budget (a missing node is a ``NOT_READY`` failure naming it)
and for its answer for the rest of it (``TimeoutError`` naming the service); a response with ``success = false``
is a :class:`~contact_planner.core.runner.StageFailure` with the response's own code and message.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from rclpy.action import ActionClient
from rclpy.callback_groups import ReentrantCallbackGroup
from scipy.spatial import cKDTree
from tf2_msgs.msg import TFMessage

from contact_common.conversions import (
    cloud_xyz_normals,
    matrix_to_pose,
    point_msgs_to_array,
    points_to_cloud,
    pose_array_to_array,
    pose_to_matrix,
    transform_to_matrix,
)
from contact_common.errors import code_name
from contact_common.qos import LATCHED
from contact_geometry.rotations import invert_transform, matrix_to_quaternion, rotation_angle, transform_points
from contact_interfaces.action import ExecuteGrasp
from contact_interfaces.srv import (
    DecomposeTask,
    GetObjectStates,
    PlanObjectTrajectory,
    PredictContacts,
    RefineGrasp,
    SegmentObjects,
)
from contact_planner.core.report import View
from contact_planner.core.runner import StageFailure
from contact_planner.core.task.lexicon import PART_WORDS, name_words
from contact_planner.core.task.scene import TABLE_WORDS
from contact_planner.run_requests import Call

RETRY_S = 0.5  # pause between two asks of a service that is not ready yet
ALL_OBJECTS = "*"  # segmentation_node's prompt for every object it finds
HANDS = {"flexiv_leap": "leap_hand", "flexiv_allegro": "allegro_hand", "movo": "kg3_gripper"}


# execute_grasp's answers for a grasp the arm cannot take the hand to: the next proposal is tried.
UNREACHABLE_GRASP = ("ARM_UNREACHABLE", "IN_COLLISION", "TRAJECTORY_INFEASIBLE")


@dataclass(frozen=True)
class GraphClientConfig:
    robot: str = "flexiv_leap"
    seed: int = 0
    sim_namespace: str = "sim"  # where get_object_states is; empty = no simulator (check by perception)
    motion_horizon_m: float = 0.05  # predict contacts for the motion of the trajectory's first this-many metres
    num_samples: int = 10  # proposals asked for; refined best first until one the arm can take (most fail)
    max_contacts: int = 4
    goal_tolerance_m: float = 0.02
    goal_tolerance_rad: float = 0.1745  # 10 degrees
    workspace_margin_m: float = 0.3  # planner bounds: the objects' bounding box grown by this
    support_clearance_m: float = 0.015  # obstacle points this close to the object at its start are its support
    # A whole object standing on something is touched no lower than this above its lowest point, or than this
    # fraction of its height where that is less: the fingers and the palm must fit between the contacts and the
    # support (a LEAP fingertip link is ~3 cm across, its palm 4 cm thick). Parts (a handle) are not restricted.
    contact_clearance_m: float = 0.05
    contact_clearance_fraction: float = 0.4
    min_refine_s: float = 5.0  # a proposal after the first is refined only with this much of the stage left [s]
    # The parts asked for after the whole objects (segment stage): per object, these and their handles.
    part_kinds: tuple[str, ...] = ("door", "drawer")


def _wait(future: Any, timeout_s: float, what: str) -> Any:
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    if not done.wait(timeout_s):
        future.cancel()
        raise TimeoutError(f"{what} did not answer within {timeout_s:.1f} s (is its node running?)")
    return future.result()


def _other_points(objects: Any, obj: Any, also: frozenset[str] = frozenset()) -> np.ndarray:
    """(N, 3) every perceived object's points but ``obj``'s and those of the ids in ``also`` (their frame)."""
    others = [cloud_xyz_normals(o.cloud)[0] for o in objects.objects if o.id != obj.id and o.id not in also]
    return np.concatenate(others) if others else np.zeros((0, 3), np.float32)


def parts_of(objects: Any, obj: Any) -> list[Any]:
    """The perceived parts that move with ``obj``: those whose label names it as their owner ("the handle of the
    microwave door" of "microwave door", "microwave door" of "microwave")."""
    own = set(name_words(obj.label))
    return [o for o in objects.objects if o.id != obj.id and (words := set(name_words(o.label))) >= own
            and (words - own) & PART_WORDS]


def perceived_after_motion(world_robot: np.ndarray, truth_start: np.ndarray, truth_now: np.ndarray,
                           perceived_start: np.ndarray) -> np.ndarray:
    """The perceived object pose (robot frame, 4x4) after the simulator's body moved from ``truth_start`` to
    ``truth_now`` (world frame): the body's motion, taken into the robot's frame (``world_robot``: the robot base
    in the world), applied to the pose perceived at the start (the perceived frame sits at an offset from the
    body's that the object carries along)."""
    moved = invert_transform(world_robot) @ truth_now @ invert_transform(truth_start) @ world_robot
    return moved @ perceived_start


def part_prompts(labels: list[str], kinds: tuple[str, ...]) -> dict[str, str]:
    """The part prompts for perceived objects → the part each needs found first ('' for none): per object (less
    the table, and labels that name a part already) "<label> <kind>" and "the handle of the <label> <kind>" for
    each of ``kinds`` (door, drawer)."""
    out: dict[str, str] = {}
    for label in labels:
        words = name_words(label)
        if set(words) & (TABLE_WORDS | PART_WORDS):
            continue
        name = " ".join(words)
        for kind in kinds:
            out[f"{name} {kind}"] = ""
            out[f"the handle of the {name} {kind}"] = f"{name} {kind}"
    return out


def distinct_parts(objects: list[Any], prompts: dict[str, str], same_m: float = 0.01) -> list[Any]:
    """``objects`` (ObjectClouds answering "*" and ``prompts``) less the parts that are not parts: a prompt whose
    detection is an object already there (pose and size within ``same_m``: a detector that matched "bread drawer"
    to the bread), and a handle whose door or drawer was not found."""
    kept: list[Any] = []
    found: set[str] = set()

    def box(o: Any) -> np.ndarray:
        return np.array([o.pose.position.x, o.pose.position.y, o.pose.position.z, o.size.x, o.size.y, o.size.z])

    for o in sorted(objects, key=lambda o: (o.label in prompts, bool(prompts.get(o.label)))):  # objects first
        if o.label in prompts:
            if prompts[o.label] and prompts[o.label] not in found:
                continue
            if any(np.abs(box(o) - box(k)).max() <= same_m for k in kept):
                continue
            found.add(o.label)
        kept.append(o)
    return kept


def contact_set(proposal: Any) -> tuple:
    """A proposal's contacts as a comparable key: its contact points' indices into the object cloud (in any order),
    or the points themselves where it names none. Two proposals with one key are refined alike; contacts a few
    millimetres apart are not the same (the finger assignment, hence the grasp, can differ)."""
    if len(proposal.contact_indices):
        return ("indices", tuple(sorted(int(i) for i in proposal.contact_indices)))
    points = point_msgs_to_array(proposal.contact_points)
    return ("points", tuple(sorted(tuple(np.round(p, 6)) for p in points)))


def _checked(response: Any, what: str) -> Any:
    if not response.success:
        raise StageFailure(code_name(response.error_code), f"{what}: {response.message}")
    return response


class GraphClient:
    """:class:`~contact_planner.core.runner.TaskStages` over the graph. ``node`` must be spun by a multi-threaded
    executor (the calls block the calling thread until their futures are done)."""

    def __init__(self, node: Any, config: GraphClientConfig = GraphClientConfig()):
        if config.robot not in HANDS:
            raise ValueError(f"unknown robot {config.robot!r}; robots: {', '.join(HANDS)}")
        self.node, self.config, self.hand = node, config, HANDS[config.robot]
        group = ReentrantCallbackGroup()
        sim = config.sim_namespace.strip("/")
        self._clients = {
            "segment_objects": node.create_client(SegmentObjects, "segment_objects", callback_group=group),
            "decompose_task": node.create_client(DecomposeTask, "decompose_task", callback_group=group),
            "plan_object_trajectory": node.create_client(PlanObjectTrajectory, "plan_object_trajectory",
                                                         callback_group=group),
            "predict_contacts": node.create_client(PredictContacts, "predict_contacts", callback_group=group),
            "refine_grasp": node.create_client(RefineGrasp, "refine_grasp", callback_group=group),
        }
        if sim:
            self._clients["get_object_states"] = node.create_client(GetObjectStates, f"/{sim}/get_object_states",
                                                                    callback_group=group)
        self._execute = ActionClient(node, ExecuteGrasp, "execute_grasp", callback_group=group)
        # Every call of the current run (from remember_start): its run folder keeps them (run_requests).
        self.calls: list[Call] = []
        self._start_truth: dict[str, np.ndarray] | None = None  # ground truth before the task (remember_start)
        # Static transforms (parent, child) -> 4x4: the simulator's ground truth is in its world frame.
        self._static: dict[tuple[str, str], np.ndarray] = {}
        node.create_subscription(TFMessage, "/tf_static", self._on_tf_static, LATCHED, callback_group=group)

    def _on_tf_static(self, msg: Any) -> None:
        for t in msg.transforms:
            self._static[(t.header.frame_id.lstrip("/"), t.child_frame_id.lstrip("/"))] = transform_to_matrix(
                t.transform)

    # ------------------------------------------------------------------------------------------- plumbing

    def _call(self, name: str, request: Any, timeout_s: float, retry_not_ready: bool = False) -> Any:
        """One service call within ``timeout_s``; ``retry_not_ready``: a NOT_READY answer (e.g. no camera frame
        yet, right after bring-up) is asked again every ``RETRY_S`` until the budget is spent."""
        client = self._clients[name]
        deadline = time.monotonic() + timeout_s
        if not client.wait_for_service(timeout_sec=timeout_s):
            raise StageFailure("NOT_READY", f"service {client.srv_name} is not available (is its node running?)")
        while True:
            left = max(0.1, deadline - time.monotonic())
            call = Call(name, request)
            self.calls.append(call)
            t0 = time.monotonic()
            response = _wait(client.call_async(request), left, f"service {client.srv_name}")
            call.response, call.duration_s = response, time.monotonic() - t0
            if not (retry_not_ready and code_name(response.error_code) == "NOT_READY"
                    and deadline - time.monotonic() > RETRY_S):
                return _checked(response, name)
            time.sleep(RETRY_S)

    def _object(self, objects: Any, object_id: str) -> Any:
        for obj in objects.objects:
            if obj.id == object_id:
                return obj
        known = ", ".join(f"{o.id} ({o.label})" for o in objects.objects) or "none"
        raise StageFailure("UNKNOWN_TASK_OBJECT", f"sub-task object {object_id!r} was not perceived; objects: {known}")

    # ------------------------------------------------------------------------------------------- stages

    def segment(self, instruction: str, timeout_s: float) -> Any:
        # Every object (the node's standing prompts), then again with the doors, drawers and handles of what was
        # found: a door task needs the door and its handle as parts (the decomposer infers the hinge from them),
        # and "every object" gives whole objects only.
        deadline = time.monotonic() + timeout_s
        whole = self._call("segment_objects", SegmentObjects.Request(), timeout_s, retry_not_ready=True).objects
        prompts = part_prompts([o.label for o in whole.objects], self.config.part_kinds)
        if not prompts:
            return whole
        request = SegmentObjects.Request(prompts=[ALL_OBJECTS, *prompts])
        both = self._call("segment_objects", request, max(0.1, deadline - time.monotonic())).objects
        both.objects = distinct_parts(list(both.objects), prompts)
        return both

    def decompose(self, instruction: str, objects: Any, timeout_s: float):
        req = DecomposeTask.Request(instruction=instruction, objects=objects, robot=self.config.robot)
        res = self._call("decompose_task", req, timeout_s)
        if not res.subtasks:
            raise StageFailure("TASK_NOT_UNDERSTOOD", "the decomposition has no sub-tasks")
        return list(res.subtasks), res.reasoning, res.backend_used

    def subtask_summary(self, subtask: Any) -> dict[str, Any]:
        return {"instruction": subtask.instruction, "object": f"{subtask.object_label} ({subtask.object_id})",
                "part": subtask.part, "type": subtask.object_type, "waypoints": len(subtask.waypoints.poses),
                "end": subtask.end_action}

    def plan(self, subtask: Any, objects: Any, timeout_s: float) -> Any:
        if subtask.object_type not in ("rigid", "articulated", ""):
            raise StageFailure("UNSUPPORTED", f"sub-task {subtask.instruction!r}: {subtask.object_type} objects are "
                                              "not planned as rigid trajectories yet")
        obj = self._object(objects, subtask.object_id)
        points, normals = cloud_xyz_normals(obj.cloud)
        # What moves: the object and its parts (a door carries its handle); the rest is in the way, less what the
        # moving points rest on or lean against (a door's frame in its body, the table under a cup).
        parts = parts_of(objects, obj)
        clouds = [(points, normals), *(cloud_xyz_normals(o.cloud) for o in parts)]
        moving, moving_normals = np.concatenate([c[0] for c in clouds]), np.concatenate([c[1] for c in clouds])
        # The sub-task's part (a door's handle), where perceived: where the hand may touch (predict's region).
        owner = np.repeat(np.arange(len(clouds)), [len(c[0]) for c in clouds])
        part = next((k + 1 for k, o in enumerate(parts) if subtask.part and o.label == subtask.part), None)
        t_obj = pose_to_matrix(obj.pose)
        local = transform_points(invert_transform(t_obj), moving)
        ignored = {o.id for o in parts}
        if subtask.object_type == "articulated":
            # A door or drawer moves on its joint, so its own body is not in its way (the hinge is inferred from
            # one view: centimetres off, the arc grazes the body's frame), nor is what the body stands on, which
            # its bottom edge sweeps a few millimetres above.
            ignored |= {o.id for o in objects.objects if o.id != obj.id and obj in parts_of(objects, o)}
        obstacles = _other_points(objects, obj, frozenset(ignored))
        if len(obstacles):
            near, _ = cKDTree(moving).query(obstacles, distance_upper_bound=self.config.support_clearance_m)
            obstacles = obstacles[~np.isfinite(near)]
            if subtask.object_type == "articulated":  # the base frame's z is up (REP 103)
                obstacles = obstacles[obstacles[:, 2] > moving[:, 2].min() + self.config.support_clearance_m]
        every = np.concatenate([moving, obstacles, pose_array_to_array(subtask.waypoints)[:, :3]])
        lo, hi = every.min(axis=0) - self.config.workspace_margin_m, every.max(axis=0) + self.config.workspace_margin_m
        frame = obj.header.frame_id
        req = PlanObjectTrajectory.Request()
        req.header.frame_id = frame
        req.object_cloud = points_to_cloud(local, frame)
        req.start_pose = obj.pose
        req.waypoints = subtask.waypoints
        req.obstacle_cloud = points_to_cloud(obstacles, frame)
        req.workspace_min.x, req.workspace_min.y, req.workspace_min.z = (float(v) for v in lo)
        req.workspace_max.x, req.workspace_max.y, req.workspace_max.z = (float(v) for v in hi)
        req.planning_time = float(min(5.0, 0.5 * timeout_s))
        res = self._call("plan_object_trajectory", req, timeout_s)
        cloud = obj.cloud if not parts else points_to_cloud(moving, frame, normals=moving_normals)
        return {"object": obj, "points": moving, "normals": moving_normals, "cloud": cloud,
                "moving_ids": frozenset(o.id for o in parts), "part_mask": None if part is None else owner == part,
                "response": res}

    def _motion_delta(self, trajectory: Any) -> Any:
        poses = [pose_to_matrix(p) for p in trajectory.poses]
        start = poses[0]
        end = next((p for p in poses if np.linalg.norm(p[:3, 3] - start[:3, 3]) >= self.config.motion_horizon_m),
                   poses[-1])
        return matrix_to_pose(end @ invert_transform(start))

    def predict(self, subtask: Any, objects: Any, plan: Any, timeout_s: float) -> Any:
        obj = plan["object"]
        req = PredictContacts.Request(hand=self.hand, object_type=subtask.object_type or "rigid",
                                      num_samples=self.config.num_samples, max_contacts=self.config.max_contacts,
                                      seed=self.config.seed)
        req.header = obj.header
        req.object_cloud = plan["cloud"]  # the object with its parts (a door with its handle)
        req.target_pose_delta = self._motion_delta(plan["response"].trajectory)
        height = plan["points"][:, 2] - plan["points"][:, 2].min()  # the base frame's z is up (REP 103)
        if plan["part_mask"] is not None:
            req.region_mask = plan["part_mask"].astype(np.uint8).tobytes()
        elif not subtask.part:
            floor = min(self.config.contact_clearance_m, self.config.contact_clearance_fraction * height.max())
            req.region_mask = (height >= floor).astype(np.uint8).tobytes()
        res = self._call("predict_contacts", req, timeout_s)
        if not res.heatmaps:
            raise StageFailure("NO_FEASIBLE_GRASP", "predict_contacts returned no proposal")
        return {"points": plan["points"], "response": res, "plan": plan}

    def refine(self, subtask: Any, objects: Any, contacts: Any, timeout_s: float) -> Any:
        plan = contacts["plan"]
        plan_obj = plan["object"]
        scene = points_to_cloud(_other_points(objects, plan_obj, plan["moving_ids"]), plan_obj.header.frame_id)
        failures = []
        tried: list[tuple] = []  # the contact sets of the proposals refined so far
        deadline = time.monotonic() + timeout_s
        # Best proposal first; the next one when no grasp realises it, or when the arm cannot take the hand to
        # the grasp (an execute_grasp dry run: the wrench refinement knows the object, not the table under it).
        for i, proposal in enumerate(contacts["response"].heatmaps):
            key = contact_set(proposal)
            same = tried.index(key) if key in tried else None
            tried.append(key)
            if same is not None:
                failures.append(f"proposal {i + 1}: the contacts of proposal {same + 1}, not refined again")
                continue
            left = deadline - time.monotonic()
            if left <= 0.1 or (i and left < self.config.min_refine_s):  # one cut short keeps wbr_node busy
                failures.append(f"proposals {i + 1}-{len(contacts['response'].heatmaps)}: not tried, "
                                f"{max(left, 0.0):.1f} s of the stage's {timeout_s:g} s left")
                break
            req = RefineGrasp.Request(hand=self.hand, proposal=proposal, method="wbr", seed=self.config.seed)
            req.header = plan_obj.header
            req.object_cloud = plan["cloud"]
            req.scene_cloud = scene  # the hand stays out of the table and the neighbours
            try:
                grasp = {"proposal": proposal, "object": plan_obj, "points": plan["points"],
                         "response": self._call("refine_grasp", req, left)}
            except StageFailure as exc:
                if exc.code != "NO_FEASIBLE_GRASP":
                    raise
                failures.append(f"proposal {i + 1}: {exc.message}")
                continue
            if "plan" not in contacts:
                return grasp
            try:
                self.execute(subtask, objects, contacts["plan"], grasp, True, deadline - time.monotonic(),
                             lambda: None)
                return grasp
            except StageFailure as exc:
                if exc.code not in UNREACHABLE_GRASP:
                    raise
                failures.append(f"proposal {i + 1}: refined, but {exc.message}")
        raise StageFailure("NO_FEASIBLE_GRASP", "; ".join(failures) or f"no proposal refined within {timeout_s:g} s")

    def execute(self, subtask: Any, objects: Any, plan: Any, grasp: Any, dry_run: bool, timeout_s: float,
                on_motion: Callable[[], None]) -> Any:
        t0 = time.monotonic()
        if not self._execute.wait_for_server(timeout_sec=timeout_s):
            raise StageFailure("NOT_READY", "action execute_grasp is not available (is grasp_executor_node running?)")
        g, traj = grasp["response"], plan["response"]
        goal = ExecuteGrasp.Goal(robot=self.config.robot, palm_pose=g.palm_pose, hand_joints=g.hand_joints,
                                 joint_torques=list(g.joint_torques), object_start_pose=plan["object"].pose,
                                 object_trajectory=traj.trajectory, time_from_start=list(traj.time_from_start),
                                 dry_run=dry_run, hold=subtask.end_action == "hold")
        goal.header = plan["object"].header
        # What the arm must not hit: every other object as perceived (its support included), and the object
        # itself on the way to the pre-grasp pose.
        frame = plan["object"].header.frame_id
        goal.object_cloud = points_to_cloud(plan["points"], frame)
        goal.scene_cloud = points_to_cloud(_other_points(objects, plan["object"], plan["moving_ids"]), frame)

        def feedback(msg: Any) -> None:
            if msg.feedback.phase not in ("", "plan") and not dry_run:
                on_motion()

        left = max(0.1, timeout_s - (time.monotonic() - t0))
        handle = _wait(self._execute.send_goal_async(goal, feedback_callback=feedback), left, "action execute_grasp")
        if not handle.accepted:
            raise StageFailure("EXECUTION_FAILED", "execute_grasp refused the goal")
        left = max(0.1, timeout_s - (time.monotonic() - t0))
        call = Call("execute_grasp", goal)
        if not dry_run:  # the dry runs of the proposals are not kept: their refine calls are
            self.calls.append(call)
        try:
            result = _wait(handle.get_result_async(), left, "action execute_grasp").result
        except TimeoutError:
            handle.cancel_goal_async()
            raise
        call.response, call.duration_s = result, time.monotonic() - t0
        return _checked(result, "execute_grasp")

    def check(self, subtask: Any, objects: Any, plan: Any, timeout_s: float) -> Any:
        goal = pose_to_matrix(plan["response"].trajectory.poses[-1])
        if self._start_truth is not None:
            res = self._call("get_object_states", GetObjectStates.Request(names=[plan["object"].label]), timeout_s)
            if not res.objects:
                raise StageFailure("UNKNOWN_OBJECT", f"the simulator has no object {plan['object'].label!r}")
            state = res.objects[0].pose
            # Ground truth is the body's base pose in the simulator's world frame; the perceived object frame (in
            # the robot's frame) sits at an offset from it that the object carries along: the body's motion, taken
            # into the robot's frame, moves the perceived pose.
            frame = plan["object"].header.frame_id.lstrip("/")
            world_robot = np.eye(4) if frame == "world" else self._static.get(("world", frame))
            if world_robot is None:
                raise StageFailure("NOT_READY", f"no world -> {frame} transform on /tf_static: the simulator's "
                                                "ground truth cannot be put in the robot's frame")
            reached = pose_to_matrix(state)
            start_truth = self._start_truth.get(plan["object"].label, reached)
            final = perceived_after_motion(world_robot, start_truth, reached, pose_to_matrix(plan["object"].pose))
        else:
            again = self._call("segment_objects", SegmentObjects.Request(prompts=[plan["object"].label]), timeout_s)
            if not again.objects.objects:
                raise StageFailure("STAGE_FAILED", f"{plan['object'].label!r} is no longer seen")
            final = pose_to_matrix(again.objects.objects[0].pose)
        dist = float(np.linalg.norm(final[:3, 3] - goal[:3, 3]))
        angle = float(rotation_angle(matrix_to_quaternion(final), matrix_to_quaternion(goal)))
        if dist > self.config.goal_tolerance_m or angle > self.config.goal_tolerance_rad:
            raise StageFailure("STAGE_FAILED", f"{plan['object'].label!r} ended {dist * 100:.1f} cm / "
                                               f"{np.degrees(angle):.1f} deg from its goal (tolerance "
                                               f"{self.config.goal_tolerance_m * 100:g} cm / "
                                               f"{np.degrees(self.config.goal_tolerance_rad):g} deg)")
        return {"distance_m": dist, "angle_rad": angle}

    def remember_start(self, timeout_s: float = 15.0) -> None:
        """Record the simulator's ground-truth poses before anything moves (for :meth:`check`); when no simulator
        answers (a real cell, or one still starting), this task's :meth:`check` falls back to perception — the
        next task asks again. A new run's calls start here."""
        self.calls = []
        self._start_truth = None
        if "get_object_states" not in self._clients:
            return
        try:
            res = self._call("get_object_states", GetObjectStates.Request(), timeout_s)
        except (StageFailure, TimeoutError) as exc:
            self.node.get_logger().warning(f"no ground truth ({exc}); the outcome is checked by perception")
            return
        self._start_truth = {o.name: pose_to_matrix(o.pose) for o in res.objects}

    # ------------------------------------------------------------------------------------------- the report

    def describe(self, stage: str, result: Any) -> dict[str, Any]:
        if stage == "segment":
            return {"objects": [f"{o.id} ({o.label})" for o in result.objects]}
        if stage == "plan":
            r = result["response"]
            return {"poses": len(r.trajectory.poses), "duration_s": float(r.time_from_start[-1]) if len(
                r.time_from_start) else 0.0, "planning_time_s": round(r.planning_time, 3)}
        if stage == "predict":
            best = result["response"].heatmaps[0]
            return {"proposals": len(result["response"].heatmaps), "contacts": len(best.contact_points),
                    "best_residual": round(float(best.wrench_residual), 4)}
        if stage == "refine":
            r = result["response"]
            return {"fingers": list(r.fingers), "residual": round(r.wrench_residual, 4),
                    "max_penetration_m": round(r.max_penetration, 4), "iterations": r.iterations}
        if stage == "execute":
            return {"phases": list(result.phases), "execution_time_s": round(result.execution_time, 2)}
        if stage == "check":
            return {k: round(float(v), 4) for k, v in result.items()}
        return {}

    def views(self, stage: str, result: Any) -> list[View]:
        if stage == "segment":
            clouds = [cloud_xyz_normals(o.cloud)[0] for o in result.objects]
            labels = [o.label for o in result.objects]
            return [View("clouds", "segmented objects", {"clouds": clouds, "labels": labels})]
        if stage == "plan":
            poses = pose_array_to_array(result["response"].trajectory)
            way = pose_array_to_array(result["response"].reached_waypoints)
            return [View("trajectory", "object trajectory", {"positions": poses[:, :3], "waypoints": way[:, :3],
                                                             "cloud": result["points"]})]
        if stage == "predict":
            best = result["response"].heatmaps[0]
            return [View("heatmap", "contact heatmap (best proposal)", {
                "points": result["points"], "heat": np.asarray(best.contact, np.float64),
                "contacts": np.array([[p.x, p.y, p.z] for p in best.contact_points]).reshape(-1, 3),
                "forces": np.array([[f.x, f.y, f.z] for f in best.contact_forces]).reshape(-1, 3)})]
        if stage == "refine":
            r = result["response"]
            points = result["points"]
            palm = np.array([r.palm_pose.position.x, r.palm_pose.position.y, r.palm_pose.position.z])
            return [View("grasp", "refined grasp", {
                "points": points, "fingertips": np.array([[p.x, p.y, p.z] for p in r.fingertip_points]),
                "forces": np.array([[f.x, f.y, f.z] for f in r.fingertip_forces]), "palm": palm,
                "fingers": list(r.fingers)})]
        return []

