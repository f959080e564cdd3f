"""A run's requests round-trip through its run folder: CDR files and an index, read back as the same messages."""

from __future__ import annotations

import json

import numpy as np
import pytest

from contact_common.conversions import points_to_cloud
from contact_planner.run_requests import Call, interface_type, load_requests, save_requests


def test_requests_and_goals_round_trip(tmp_path):
    from contact_interfaces.action import ExecuteGrasp
    from contact_interfaces.srv import RefineGrasp

    req = RefineGrasp.Request(hand="leap_hand", method="wbr", seed=4)
    req.object_cloud = points_to_cloud(np.arange(30, dtype=np.float32).reshape(10, 3), "base_link")
    res = RefineGrasp.Response(success=True, message="ok", joint_torques=[0.1, -0.2])
    goal = ExecuteGrasp.Goal(robot="flexiv_leap", hold=True, time_from_start=[0.0, 0.5])
    index = save_requests(tmp_path / "requests", [Call("refine_grasp", req, res, 1.25),
                                                  Call("execute_grasp", goal)])  # no result came
    entries = json.loads(index.read_text())
    assert [(e["service"], e["type"], e["kind"]) for e in entries] == [
        ("refine_grasp", "contact_interfaces/srv/RefineGrasp", "srv"),
        ("execute_grasp", "contact_interfaces/action/ExecuteGrasp", "action")]
    assert entries[1]["response"] is None
    calls = load_requests(tmp_path)  # the run folder; its requests/ folder is found
    assert calls[0].request == req and calls[0].response == res and calls[0].duration_s == 1.25
    assert calls[1].request == goal and calls[1].response is None
    assert calls[1].type == "contact_interfaces/action/ExecuteGrasp"


def test_nothing_to_keep_writes_nothing_and_bad_input_is_named(tmp_path):
    from std_msgs.msg import String

    assert save_requests(tmp_path / "requests", []) is None and not (tmp_path / "requests").exists()
    with pytest.raises(ValueError, match="not a service request"):
        interface_type(String())
    with pytest.raises(FileNotFoundError):
        load_requests(tmp_path)
    (tmp_path / "index.json").write_text(json.dumps([{"n": 1, "service": "x", "type": "no_pkg/srv/Nothing",
                                                      "kind": "srv", "request": None, "response": None}]))
    with pytest.raises(ValueError, match="unknown interface"):
        load_requests(tmp_path)
