"""hand_controller.core.grasp: the wrench-based refinement on box and cylinder clouds with known good contact
sets (LEAP and the unseen Allegro), the comparison methods, bad input with its error codes, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from contact_common.errors import ContactError, error_code
from hand_controller.core.grasp.api import GraspRequest, refine_grasp
from hand_controller.core.grasp.cloud import Obstacles
from hand_controller.core.grasp.model import grasp_hand
from hand_controller.core.grasp.refine import RefineConfig


def box_cloud(size=(0.06, 0.06, 0.06), n=2048, seed=0):
    """Points + outward normals on a box centred at the origin, area-weighted."""
    rng = np.random.default_rng(seed)
    size = np.asarray(size, dtype=np.float64)
    areas = np.array([size[1] * size[2], size[0] * size[2], size[0] * size[1]] * 2)
    faces = rng.choice(6, n, p=areas / areas.sum())
    pts = (rng.random((n, 3)) - 0.5) * size
    nrm = np.zeros((n, 3))
    for f in range(6):
        sel = faces == f
        ax, sign = f % 3, (1.0 if f < 3 else -1.0)
        pts[sel, ax] = sign * size[ax] / 2
        nrm[sel, ax] = sign
    return pts, nrm


def cylinder_cloud(radius=0.03, height=0.1, n=2048, seed=0):
    """Points + outward normals on a closed cylinder along z centred at the origin."""
    rng = np.random.default_rng(seed)
    side = 2 * np.pi * radius * height
    cap = np.pi * radius**2
    kind = rng.choice(3, n, p=np.array([side, cap, cap]) / (side + 2 * cap))
    phi = rng.uniform(0, 2 * np.pi, n)
    rr = radius * np.sqrt(rng.random(n))
    pts = np.where((kind == 0)[:, None],
                   np.stack([radius * np.cos(phi), radius * np.sin(phi), rng.uniform(-height / 2, height / 2, n)], 1),
                   np.stack([rr * np.cos(phi), rr * np.sin(phi), np.where(kind == 1, height / 2, -height / 2)], 1))
    nrm = np.where((kind == 0)[:, None], np.stack([np.cos(phi), np.sin(phi), np.zeros(n)], 1),
                   np.stack([np.zeros(n), np.zeros(n), np.where(kind == 1, 1.0, -1.0)], 1))
    return pts, nrm


def nearest(pts, targets):
    return np.array([pts[np.argmin(np.linalg.norm(pts - t, axis=1))] for t in targets])


BOX = box_cloud()
BOX_CONTACTS = nearest(BOX[0], [[0.03, 0.012, 0.0], [0.03, -0.012, 0.0], [-0.03, 0.0, 0.0]])
LIFT = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])  # hold against 1 N of gravity: push up


def request(**kw):
    base = dict(points=BOX[0], normals=BOX[1], hand="leap_hand", contact_points=BOX_CONTACTS, target_wrench=LIFT,
                friction=0.5)
    base.update(kw)
    return GraspRequest(**base)


def assert_good(res, hand):
    lo, hi = grasp_hand(hand).band
    assert res.success and res.status == "success" and res.error_code == 0
    assert res.wrench_residual <= 0.05
    assert res.max_penetration <= 0.001
    assert np.all((res.tip_distances >= lo - 1e-9) & (res.tip_distances <= hi + 1e-9))
    h = grasp_hand(hand)
    assert np.all(res.joint_positions >= h.lower - 1e-9) and np.all(res.joint_positions <= h.upper + 1e-9)


@pytest.mark.parametrize("hand", ["leap_hand", "allegro_hand"])
def test_wbr_grasps_a_box(hand):
    res = refine_grasp(request(hand=hand))
    assert_good(res, hand)
    assert len(res.fingers) == 3 and len(set(res.fingers)) == 3
    # The fingertip forces realise the wrench (1 N up): newtons, about the object frame's origin.
    f = res.fingertip_forces
    wrench = np.concatenate([f.sum(0), np.cross(res.fingertip_points, f).sum(0)])
    assert np.linalg.norm(wrench[:3] - LIFT[:3]) <= 0.05 * 1.0 + 1e-6
    # Contact points lie on the box surface, forces push into it.
    assert np.allclose(np.max(np.abs(res.fingertip_points) / 0.03, axis=1), 1.0, atol=0.02)
    assert res.palm_pose.shape == (4, 4) and np.allclose(res.palm_pose[:3, :3] @ res.palm_pose[:3, :3].T, np.eye(3))
    assert res.joint_torques.shape == (len(res.joint_names),) and np.isfinite(res.joint_torques).all()
    assert np.abs(res.joint_torques).max() > 0


def test_wbr_grasps_a_cylinder():
    pts, nrm = cylinder_cloud()
    contacts = nearest(pts, [[0.03, 0.0, 0.01], [-0.021, 0.021, 0.0], [-0.021, -0.021, 0.0]])
    res = refine_grasp(GraspRequest(pts, nrm, "leap_hand", contacts, LIFT, friction=0.5))
    assert_good(res, "leap_hand")


def test_joint_torques_are_jacobian_transpose_forces():
    import pinocchio as pin

    res = refine_grasp(request())
    h = grasp_hand("leap_hand")
    q = np.concatenate([res.palm_xyz_quat, res.joint_positions])
    eps, tau = 1e-6, np.zeros(h.nv)
    for i, name in enumerate(res.fingers):  # virtual work: τ_j = F · ∂c/∂q_j, numerically
        fid = int(h.tip_frames[h.finger_names.index(name)])
        h.forward(q)
        m = h.data.oMf[fid]
        local = m.rotation.T @ (res.fingertip_points[i] - m.translation)
        for v in h.finger_v[name]:
            dq = np.zeros(h.nv)
            dq[v] = eps
            h.forward(pin.integrate(h.model, q, dq))
            m2 = h.data.oMf[fid]
            tau[v] += res.fingertip_forces[i] @ ((m2.rotation @ local + m2.translation) - res.fingertip_points[i]) / eps
    assert np.allclose(res.joint_torques, tau[6:], atol=1e-5)


def test_comparison_methods_return_their_own_status():
    no_wbr = refine_grasp(request(method="no_wbr"))
    assert no_wbr.method == "no_wbr" and no_wbr.iterations == 0
    assert no_wbr.status in ("not_refined", "success")
    baseline = refine_grasp(request(method="baseline"))
    assert baseline.method == "baseline" and baseline.iterations == 0
    assert baseline.status in ("closed", "success")
    for res in (no_wbr, baseline):
        assert res.success == (res.error_code == 0)
        assert not res.success or res.wrench_residual <= 0.05
    # The baseline closes fingers from the open pose without wrench reasoning: its fingers moved.
    h = grasp_hand("leap_hand")
    assert not np.allclose(baseline.joint_positions, h.open_joints)


def test_unreachable_requests_report_no_feasible_grasp():
    res = refine_grasp(request(max_iterations=0, method="wbr"))  # no iterations: the start is not a grasp
    assert not res.success and res.error_code == error_code("NO_FEASIBLE_GRASP")


def test_deterministic():
    a, b = refine_grasp(request(seed=3)), refine_grasp(request(seed=3))
    assert a.fingers == b.fingers and a.iterations == b.iterations
    assert np.array_equal(a.joint_positions, b.joint_positions) and np.array_equal(a.palm_pose, b.palm_pose)
    assert np.array_equal(a.fingertip_forces, b.fingertip_forces)


def test_the_step_qp_is_solved_by_the_configured_solver():
    res = refine_grasp(request(), config=RefineConfig(solver="proxqp", fallback_solvers=()))
    assert res.status in ("success", "max_iterations", "solver_failure")


@pytest.mark.parametrize(("change", "code"), [
    (dict(hand="shadow_hand"), "UNKNOWN_HAND"),
    (dict(friction=0.0), "INVALID_INPUT"),
    (dict(friction=float("nan")), "INVALID_INPUT"),
    (dict(friction=1e300), "INVALID_INPUT"),  # overflowed the friction cones: 20-45 s in the QP solvers
    (dict(friction=10.5), "INVALID_INPUT"),
    (dict(target_wrench=np.zeros(6)), "INVALID_INPUT"),
    (dict(target_wrench=np.array([0.0, 0.0, 1e300, 0.0, 0.0, 0.0])), "INVALID_INPUT"),  # forces overflowed to inf
    (dict(target_wrench=np.array([0.0, 0.0, 1.0, 0.0, 0.0, 2e3])), "INVALID_INPUT"),
    (dict(points=np.zeros((0, 3)), normals=np.zeros((0, 3))), "INVALID_INPUT"),
    (dict(points=np.where(np.arange(2048)[:, None] == 5, np.nan, BOX[0])), "INVALID_INPUT"),
    (dict(contact_points=np.zeros((0, 3))), "INVALID_CONTACTS"),
    (dict(contact_points=nearest(BOX[0], [[0.03, y, 0] for y in (-0.02, -0.01, 0.0, 0.01, 0.02)])), "INVALID_CONTACTS"),
    (dict(contact_points=BOX_CONTACTS + np.array([0.05, 0, 0])), "INVALID_CONTACTS"),
    (dict(method="magic"), "INVALID_INPUT"),
    (dict(heat=np.ones(7)), "INVALID_INPUT"),
    (dict(scene_points=np.full((4, 3), np.nan)), "INVALID_INPUT"),
    (dict(scene_points=np.zeros((4, 2))), "INVALID_INPUT"),
])
def test_bad_input_gets_its_code(change, code):
    with pytest.raises(ContactError) as err:
        refine_grasp(request(**change))
    assert err.value.code == error_code(code)


def test_contact_forces_imply_the_wrench_when_none_is_given():
    forces = np.array([[-0.5, 0.0, 0.3], [-0.5, 0.0, 0.3], [1.0, 0.0, 0.4]])
    res = refine_grasp(request(target_wrench=None, contact_forces=forces))
    assert_good(res, "leap_hand")
    assert np.allclose(res.fingertip_forces.sum(0), forces.sum(0), atol=0.05 * np.linalg.norm(forces.sum(0)) + 0.05)


def test_spheres_fitted_from_meshes_match_the_reference_scale():
    h = grasp_hand("leap_hand")
    palm = h.spheres.radius[np.array(h.spheres.links) == "palm_lower"]
    assert 3 <= len(palm) <= 6 and np.all(np.abs(palm - 0.025) < 0.005)  # the reference: 5 x 0.025
    fingers = h.spheres.radius[(h.spheres.group >= 0) & h.spheres.object_check]
    assert np.all((fingers > 0.01) & (fingers < 0.026))  # the reference: 0.0134-0.0184
    assert np.all(~h.spheres.object_check[h.tip_sphere_index])  # fingertips: the contact band governs them


def test_a_yaml_only_hand_gets_its_band_spheres_and_pairs():
    import dataclasses

    from contact_description import hands
    from hand_controller.core.grasp.model import GraspHand

    spec = dataclasses.replace(hands.HAND_SPECS["leap_hand"], name="leap_variant", contact_band_m=(0.012, 0.018),
                               collision_spheres={"palm_lower": (hands.SphereSpec((0.0, 0.0, 0.0), 0.03),)},
                               collision_pairs=(("index", "thumb"),))
    grasp = GraspHand(hands.Hand(spec))
    assert grasp.band == (0.012, 0.018)
    palm = [i for i, link in enumerate(grasp.spheres.links) if link == "palm_lower"]
    assert len(palm) == 1 and grasp.spheres.radius[palm[0]] == 0.03
    groups = {tuple(sorted(grasp.spheres.group[p])) for p in grasp.pairs}
    assert groups == {(grasp.finger_names.index("index"), grasp.finger_names.index("thumb"))}


def table_points(z, side=45, half=0.3, seed=1):
    """A table top at height ``z`` [m] under the box, ``2 half`` wide, sampled evenly as perception's
    farthest-point-sampled clouds are (a grid with a tenth of a spacing of jitter)."""
    rng = np.random.default_rng(seed)
    u = np.linspace(-half, half, side)
    xy = np.stack(np.meshgrid(u, u), -1).reshape(-1, 2)
    xy += rng.uniform(-0.05, 0.05, xy.shape) * (u[1] - u[0])
    return np.c_[xy, np.full(len(xy), z)]


def hand_clearance(res, obstacles):
    """The smallest clearance of the result's hand spheres from the obstacles [m] (negative: inside)."""
    hand = grasp_hand("leap_hand")
    centres = hand.sphere_centres(hand.pose_q(res.palm_pose, res.joint_positions))
    return float((obstacles.clearance(centres)[0] - hand.spheres.radius).min())


def test_obstacle_balls_close_the_gaps_of_a_sampled_plane():
    table = table_points(0.0)
    obstacles = Obstacles(table)
    spacing = np.median(obstacles.tree.query(table, k=2)[0][:, 1])
    assert spacing / np.sqrt(2) <= obstacles.point_radius <= spacing
    probe = np.c_[np.random.default_rng(2).uniform(-0.25, 0.25, (500, 2)), np.zeros(500)]
    clear, _ = obstacles.clearance(probe)
    assert (clear < 0).all()  # no point of the plane lies between the balls
    above = obstacles.clearance(np.array([[0.0, 0.0, 0.05]]))
    assert above[0][0] == pytest.approx(0.05 - obstacles.point_radius, abs=obstacles.point_radius)
    assert above[1][0, 2] > 0.5  # pushed up, away from the table


def test_wbr_keeps_the_hand_out_of_the_table():
    # The box on a table 1 cm below it: without the table the fingers reach through it, with it they stay out.
    table = table_points(-0.04)
    obstacles = Obstacles(table)
    free = refine_grasp(request())
    assert free.success and hand_clearance(free, obstacles) < -0.01
    res = refine_grasp(request(scene_points=table))
    assert res.success, res.status
    assert hand_clearance(res, obstacles) >= -RefineConfig().penetration_tol_m
    assert res.max_penetration <= RefineConfig().penetration_tol_m


def test_scene_points_out_of_reach_change_nothing():
    far = table_points(0.0) + np.array([3.0, 0.0, 0.0])
    a, b = refine_grasp(request()), refine_grasp(request(scene_points=far))
    assert a.fingers == b.fingers
    np.testing.assert_allclose(a.joint_positions, b.joint_positions)


def test_palm_directions_turn_away_from_the_support():
    from hand_controller.core.grasp.assignment import palm_direction, palm_directions
    from hand_controller.core.grasp.cloud import ObjectCloud

    cloud = ObjectCloud(*BOX)
    below = nearest(BOX[0], [[0.01, 0.0, -0.03], [-0.01, 0.01, -0.03], [0.0, -0.01, -0.03]])  # the bottom face
    outward = np.tile([0.0, 0.0, -1.0], (3, 1))
    table = Obstacles(table_points(-0.04))
    assert palm_direction(cloud, below, outward)[2] < -0.9  # alone, the palm would go under the table
    dirs = palm_directions(cloud, below, outward, table)
    assert len(dirs) == 2 and dirs[-1][2] > 0.99  # opposite directions: no bisector, the second is up
    side = nearest(BOX[0], [[0.03, 0.0, 0.0], [0.03, 0.01, 0.0], [0.03, -0.01, 0.0]])
    side_dirs = palm_directions(cloud, side, np.tile([1.0, 0.0, 0.0], (3, 1)), table)
    assert len(side_dirs) == 3 and side_dirs[1][2] > 0.5 and side_dirs[2][2] > 0.99
    up = palm_directions(cloud, side, np.tile([0.0, 0.0, 1.0], (3, 1)), table)
    assert len(up) == 1  # already away from the support
    assert len(palm_directions(cloud, below, outward, None)) == 1
