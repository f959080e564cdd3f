"""What ``task_runner_node`` declares (parameters, the action it serves, the services it calls): the table of its
``--help`` and the README."""

from __future__ import annotations

from contact_common.node import Endpoint, NodeInterface, Param
from contact_planner.core.runner import StageBudgets

STAGE_PARAMS = tuple(Param(f"budget_{s}_s", getattr(StageBudgets(), s), f"time budget of the {s} stage [s]")
                     for s in ("segment", "decompose", "plan", "predict", "refine", "execute", "check"))

INTERFACE = NodeInterface(
    package="contact_planner",
    executable="task_runner_node",
    node_name="task_runner",
    summary="instruction -> moved object: segment, decompose, plan, predict, refine, execute, check (action)",
    parameters=(
        Param("robot", "flexiv_leap", "robot of goals that name none: flexiv_leap, flexiv_allegro, movo"),
        Param("seed", 0, "seed of goals with seed < 0"),
        Param("sim_namespace", "sim", "simulator namespace for the ground-truth check; empty = a real cell"),
        Param("runs_dir", "runs", "each run writes <runs_dir>/<UTC time>/ (summary.json, report.html, bag)"),
        Param("record_bag", True, "record the run's topics into the run folder (MCAP)"),
        Param("record_topics", ["/objects", "/camera/color/image_raw", "/joint_states", "/tf_static",
                                "/segmentation/clouds", "/object_planner/trajectory", "/heatmap/best_heatmap"],
              "topics recorded with record_bag (config/foxglove/run.json shows them)"),
        *STAGE_PARAMS,
    ),
    clients=(
        Endpoint("segment_objects", "contact_interfaces/srv/SegmentObjects", "objects from the camera", "-"),
        Endpoint("decompose_task", "contact_interfaces/srv/DecomposeTask", "instruction -> sub-tasks", "-"),
        Endpoint("plan_object_trajectory", "contact_interfaces/srv/PlanObjectTrajectory", "object trajectory", "-"),
        Endpoint("predict_contacts", "contact_interfaces/srv/PredictContacts", "contact proposals", "-"),
        Endpoint("refine_grasp", "contact_interfaces/srv/RefineGrasp", "hand pose and joints", "-"),
        Endpoint("/sim/get_object_states", "contact_interfaces/srv/GetObjectStates", "ground truth (sim)", "-"),
        Endpoint("execute_grasp", "contact_interfaces/action/ExecuteGrasp", "arm + hand on the drivers", "-"),
    ),
    subscriptions=(
        Endpoint("/tf_static", "tf2_msgs/TFMessage", "world -> base_link: the ground truth in the robot's frame",
                 "latched"),
    ),
    actions=(
        Endpoint("execute_task", "contact_interfaces/action/ExecuteTask", "run an instruction end to end", "-"),
    ),
)
