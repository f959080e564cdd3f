"""wbr_node: contact proposal → hand pose and finger joints whose fingertip forces realise the wrench (a service).

``refine_grasp`` answers with the wrench-based refinement (``hand_controller.core.grasp``: finger assignment by a
Kabsch fit of the rest-pose fingertips, then the refinement loop over the palm's free flyer and the finger joints
— contact forces in the friction pyramids, a linearised step QP per iteration with non-penetration, finger–finger
collision, joint limits and step bounds), or with the comparison methods ``no_wbr`` and ``baseline``. Each
request is answered with the project's error convention; a failed refinement still returns its best state.
"""

from __future__ import annotations

import threading

from rclpy.node import Node

from contact_common.errors import ContactError
from contact_common.node import (
    Endpoint,
    NodeInterface,
    NodeStartError,
    Param,
    declare_parameters,
    guarded_service,
    main_for,
    read_parameters,
)
from contact_description.hands import HAND_NAMES
from contact_interfaces.srv import RefineGrasp
from hand_controller.core.grasp.api import METHODS, refine_grasp
from hand_controller.core.grasp.model import grasp_hand
from hand_controller.messages import fill_grasp_response, grasp_request_from_message, grasp_summary

INTERFACE = NodeInterface(
    package="hand_controller",
    executable="wbr_node",
    node_name="wbr",
    summary="wrench-based grasp refinement: contacts + wrench -> palm pose, finger joints, fingertip forces",
    parameters=(
        Param("friction", 0.5, "Coulomb friction of requests with friction 0"),
        Param("max_iterations", 100, "refinement iterations of requests with max_iterations 0"),
        Param("seed", 0, "seed of requests with seed < 0"),
        Param("preload_hands", ["leap_hand"], "hand models built at start (seconds each), not in the first request"),
    ),
    services=(
        Endpoint("refine_grasp", "contact_interfaces/srv/RefineGrasp",
                 f"refine a contact proposal into a grasp ({', '.join(METHODS)})", "-"),
    ),
)


class WbrNode(Node):
    INTERFACE = INTERFACE

    def __init__(self) -> None:
        super().__init__(INTERFACE.node_name)
        declare_parameters(self, INTERFACE)
        self.defaults = read_parameters(self, INTERFACE)
        if not self.defaults["friction"] > 0 or not 1 <= self.defaults["max_iterations"] <= 10_000:
            raise NodeStartError("friction must be > 0 and max_iterations in 1..10000")
        for hand in self.defaults["preload_hands"]:
            try:
                grasp_hand(str(hand))
            except KeyError:
                raise NodeStartError(f"preload_hands: unknown hand {hand!r}; hands: {', '.join(HAND_NAMES)}") from None
        self.requests = 0
        serve = guarded_service(self._refine, self.get_logger(), label=lambda: f"request {self.requests}",
                                lock=threading.Lock(), log_refusals=True, elapsed_field="solve_time")
        self.create_service(RefineGrasp, INTERFACE.service("refine_grasp").name, serve)

    def _refine(self, request, response) -> str:
        self.requests += 1
        result = refine_grasp(grasp_request_from_message(request, self.defaults))
        fill_grasp_response(response, result)
        summary = grasp_summary(result)
        self.get_logger().info(f"request {self.requests}: {summary}")
        if not result.success:
            raise ContactError("NO_FEASIBLE_GRASP", f"no grasp met the criterion ({summary}); the best state found is "
                               "returned")
        return summary


main = main_for(WbrNode)


if __name__ == "__main__":
    raise SystemExit(main())
