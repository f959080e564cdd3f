"""contact_launch respawn: the graph keys (strictly validated), the growing back-off and the limit after which a
respawning node counts as failed, the ros2 launch mapping, and a real graph recovering from a SIGKILLed planner."""

from __future__ import annotations

import io
import math
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from contact_common.graph import MAX_RESPAWN_DELAY_S, GraphError, load_graph
from contact_common.launch_file import node_kwargs
from contact_common.supervisor import Supervisor
from contact_common.testing import wait_until

from .test_bringup import SLEEPER, script, write_graph

# Appends one line per start to the file in argv[1], then exits with code 3 (a crash, as far as the graph knows).
CRASHER = """
import sys
with open(sys.argv[1], "a") as f:
    f.write("start\\n")
print("crashing", flush=True)
raise SystemExit(3)
"""


def crasher(folder: Path, **keys) -> dict:
    return {"name": "crasher", "executable": script(folder, "crasher", CRASHER), "args": [str(folder / "starts")],
            **keys}


@pytest.mark.parametrize(("keys", "message"), [
    ({"respawn": "yes"}, "'respawn' must be true or false, got 'yes'"),
    ({"respawn": 1}, "'respawn' must be true or false"),
    ({"respawn_delay_s": 1.0}, "'respawn_delay_s' is given but 'respawn' is not true"),
    ({"respawn": False, "max_respawns": 2}, "'max_respawns' is given but 'respawn' is not true"),
    ({"respawn": True, "respawn_delay_s": -0.5}, "'respawn_delay_s' must be a number of seconds in [0, 60]"),
    ({"respawn": True, "respawn_delay_s": math.nan}, "'respawn_delay_s' must be a number of seconds"),
    ({"respawn": True, "respawn_delay_s": 1e9}, "'respawn_delay_s' must be a number of seconds in [0, 60]"),
    ({"respawn": True, "respawn_delay_s": "1 s"}, "'respawn_delay_s' must be a number of seconds"),
    ({"respawn": True, "respawn_delay_s": True}, "'respawn_delay_s' must be a number of seconds"),
    ({"respawn": True, "max_respawns": -1}, "'max_respawns' must be a whole number >= 0, got -1"),
    ({"respawn": True, "max_respawns": 2.5}, "'max_respawns' must be a whole number >= 0, got 2.5"),
    ({"respawn": True, "max_respawns": True}, "'max_respawns' must be a whole number >= 0"),
    ({"respawn": True, "max_respawn": 3}, "unknown key 'max_respawn' (did you mean 'max_respawns'?)"),
])  # fmt: skip
def test_respawn_keys_are_validated_strictly(tmp_path, keys, message):
    path = write_graph(tmp_path, [crasher(tmp_path, **keys)])
    with pytest.raises(GraphError) as info:
        load_graph(path)
    assert str(info.value).startswith(f"{path}: nodes[0] ('crasher'): "), info.value
    assert message in str(info.value)


def test_respawn_defaults_and_a_back_off_that_doubles_up_to_its_cap(tmp_path):
    plain, default, custom = load_graph(write_graph(tmp_path, [
        crasher(tmp_path, name="plain"), crasher(tmp_path, name="default", respawn=True),
        crasher(tmp_path, name="custom", respawn=True, respawn_delay_s=0.5, max_respawns=0)])).nodes
    assert not plain.respawn and default.respawn and (default.respawn_delay_s, default.max_respawns) == (1.0, 5)
    assert (custom.respawn_delay_s, custom.max_respawns) == (0.5, 0)
    assert [default.respawn_delay(k) for k in range(8)] == [1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 60.0, 60.0]
    assert default.respawn_delay(1000) == MAX_RESPAWN_DELAY_S


def test_a_crashing_node_is_respawned_with_growing_delays_then_fails_the_graph(tmp_path):
    graph = load_graph(write_graph(tmp_path, [
        {"name": "steady", "executable": script(tmp_path, "steady", SLEEPER)},
        crasher(tmp_path, respawn=True, respawn_delay_s=0.05, max_respawns=2)]))
    out, err = io.StringIO(), io.StringIO()
    code = Supervisor(graph, stdout=out, stderr=err, log_dir=tmp_path / "logs", shutdown_timeout_s=5.0).run()
    said = err.getvalue()
    assert code == 1, said
    assert (tmp_path / "starts").read_text().splitlines() == ["start"] * 3  # the first start and 2 respawns
    assert "node 'crasher' exited with code 3 (respawn: starting it again in 0.05 s, respawn 1 of 2)" in said
    assert "node 'crasher' exited with code 3 (respawn: starting it again in 0.1 s, respawn 2 of 2)" in said
    assert "started node 'crasher' again (respawn 2 of 2)" in said
    assert "node 'crasher' exited with code 3 (respawn: all 2 respawns used: not started again)" in said
    assert "required node 'crasher' has ended: stopping the graph" in said
    assert "node 'steady' exited with code 0" in said  # stopped cleanly by the SIGINT
    assert (tmp_path / "logs" / "crasher.log").read_text().count("crashing") == 3  # appended, not overwritten


def test_a_non_required_node_out_of_respawns_leaves_the_graph_running(tmp_path):
    graph = load_graph(write_graph(tmp_path, [
        crasher(tmp_path, required=False, respawn=True, respawn_delay_s=0.0, max_respawns=1)]))
    err = io.StringIO()
    assert Supervisor(graph, stdout=io.StringIO(), stderr=err).run() == 0, err.getvalue()
    assert (tmp_path / "starts").read_text().count("start") == 2
    assert "all 1 respawns used: not started again) (not required: the others keep running)" in err.getvalue()
    assert "every node has exited" in err.getvalue()


def test_a_respawn_still_waiting_is_dropped_when_the_graph_stops(tmp_path, launch):
    graph = write_graph(tmp_path, [{"name": "steady", "executable": script(tmp_path, "steady", SLEEPER)},
                                   crasher(tmp_path, respawn=True, respawn_delay_s=30.0)])
    proc = launch("contact_launch", graph)
    wait_until(lambda: "respawn 1 of 5)" in proc.output(), 20.0, "the crasher's first exit")
    proc.send(signal.SIGINT)
    assert proc.wait(20) == 0, proc.output()
    assert "node 'crasher' is not respawned: the graph is stopping" in proc.output()
    assert (tmp_path / "starts").read_text().count("start") == 1


def test_ros2_launch_gets_respawn_and_its_delay_and_no_shutdown_on_exit(tmp_path):
    spec, = load_graph(write_graph(tmp_path, [crasher(tmp_path, respawn=True, respawn_delay_s=2.0)])).nodes
    kwargs = node_kwargs(spec)
    assert kwargs["respawn"] is True and kwargs["respawn_delay"] == 2.0 and "on_exit" not in kwargs
    from contact_common.launch_file import generate_launch_source

    source = generate_launch_source(load_graph(write_graph(tmp_path, [crasher(tmp_path, respawn=True)])))
    assert "respawn=True" in source and "Shutdown" not in source


PLANNER_GRAPH = {"name": "object_planner", "package": "contact_planner", "executable": "object_planner_node",
                 "parameters": {"seed": 3}, "respawn": True, "respawn_delay_s": 0.5, "max_respawns": 2}


def plan_request():
    from contact_common.conversions import points_to_cloud
    from contact_common.testing.fuzz import _plan_request, planner_problems

    free = planner_problems()[0]
    return _plan_request(dict(
        frame="world", waypoint_frame="world", object_cloud=points_to_cloud(free["object_points"], "object"),
        obstacle_cloud=points_to_cloud(free["scene_points"], "world"), start=(free["start"][:3], free["start"][3:]),
        waypoints=[(w[:3], w[3:]) for w in free["waypoints"]], bounds=(free["bounds_lo"], free["bounds_hi"]),
        planning_time=1.0, steps=(0.0, 0.0)))


def read_pid(path: Path) -> int:
    try:
        return int(path.read_text())
    except (OSError, ValueError):
        return 0


@pytest.mark.dds
def test_a_killed_planner_is_respawned_and_the_next_plan_call_succeeds(tmp_path, launch, ros):
    from contact_interfaces.srv import PlanObjectTrajectory

    logs = tmp_path / "logs"
    proc = launch("contact_launch", write_graph(tmp_path, [PLANNER_GRAPH], graph="respawn"), "--log-dir", logs)
    req = plan_request()
    res = ros.call(PlanObjectTrajectory, "/plan_object_trajectory", req, timeout=60.0)
    assert res.success, res.message
    first = read_pid(logs / "object_planner.pid")
    servers = ros.service_servers("/plan_object_trajectory")
    assert servers
    os.kill(first, signal.SIGKILL)
    wait_until(lambda: read_pid(logs / "object_planner.pid") not in (0, first), 20.0, "the planner's respawn")
    # The killed server stays in the DDS graph until its lease ends; a request now could reach only it.
    ros.wait_for_new_service_server("/plan_object_trajectory", servers, timeout=60.0)
    t0 = time.monotonic()
    res = ros.call(PlanObjectTrajectory, "/plan_object_trajectory", req, timeout=60.0)
    assert res.success, res.message + proc.output()[-3000:]
    assert len(res.trajectory.poses) >= 2 and np.allclose(
        [res.trajectory.poses[0].position.x, res.trajectory.poses[0].position.z], [req.start_pose.position.x,
                                                                               req.start_pose.position.z])
    out = proc.output()
    assert "node 'object_planner' exited with code -9 (killed by SIGKILL) (respawn: starting it again in 0.5 s, " \
           "respawn 1 of 2)" in out, out
    assert "started node 'object_planner' again (respawn 1 of 2)" in out
    assert proc.alive() and time.monotonic() - t0 < 60.0
    proc.send(signal.SIGINT)
    assert proc.wait(30) == 0, proc.output()[-3000:]
