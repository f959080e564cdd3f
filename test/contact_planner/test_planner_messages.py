"""The request → problem mapping of object_planner_node (contact_planner.messages), without DDS: the planning
frame must be named, and the parts of a request must be in it."""

from __future__ import annotations

import numpy as np
import pytest

from contact_common.conversions import array_to_pose_array, points_to_cloud
from contact_common.errors import ContactError, error_code
from contact_interfaces.srv import PlanObjectTrajectory
from contact_planner.messages import problem_from_request


def request(frame: str, *, cloud_frame: str | None = None, waypoint_frame: str | None = None):
    req = PlanObjectTrajectory.Request()
    req.header.frame_id = frame
    req.object_cloud = points_to_cloud(np.zeros((4, 3)), "object")
    req.obstacle_cloud = points_to_cloud(np.ones((4, 3)), frame if cloud_frame is None else cloud_frame)
    req.start_pose.orientation.w = 1.0
    req.waypoints = array_to_pose_array(np.array([[0.1, 0, 0, 0, 0, 0, 1.0]]),
                                        frame if waypoint_frame is None else waypoint_frame)
    req.workspace_max.x = req.workspace_max.y = req.workspace_max.z = 1.0
    return req


@pytest.mark.parametrize("frame", ["", "  "])
def test_an_unnamed_planning_frame_is_refused(frame):
    with pytest.raises(ContactError) as info:
        problem_from_request(request(frame, cloud_frame="world", waypoint_frame="world"))
    assert info.value.code == error_code("UNKNOWN_FRAME")
    assert "header.frame_id is empty" in info.value.message


def test_parts_in_another_frame_are_refused_and_unnamed_parts_are_in_the_planning_frame():
    with pytest.raises(ContactError) as info:
        problem_from_request(request("world", cloud_frame="camera"))
    assert info.value.code == error_code("UNKNOWN_FRAME") and "obstacle_cloud is in 'camera'" in info.value.message
    with pytest.raises(ContactError) as info:
        problem_from_request(request("world", waypoint_frame="base_link"))
    assert "waypoints is in 'base_link'" in info.value.message
    problem = problem_from_request(request("world", cloud_frame="", waypoint_frame=""))
    assert problem.waypoints.shape == (1, 7) and problem.scene_points.shape == (4, 3)
