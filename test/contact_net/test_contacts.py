"""Contact selection and contact forces: NMS finds known peaks (with radius halving, inside the region mask),
the friction-cone program realises a feasible wrench exactly and reports an infeasible one, and the geometric
baseline gives valid antipodal contacts."""

from __future__ import annotations

import numpy as np
import pytest

from contact_geometry.wrench import FrictionConeProgram, contact_frames, grasp_matrix
from contact_net.core.network.baseline import antipodal_partner, baseline_residual, geometric_contacts
from contact_net.core.network.predictor import ContactQuery, NMSConfig, select_contacts
from contact_net.core.synthesis.synthetic import box_cloud


def sphere(n=2048, r=0.05, seed=0):
    v = np.random.default_rng(seed).normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return v * r, v


def bumps(points, centres, heights, sigma):
    d = np.linalg.norm(points[:, None] - centres[None], axis=-1)
    return (np.asarray(heights)[None] * np.exp(-0.5 * (d / sigma) ** 2)).max(axis=1)


def test_nms_picks_the_known_peaks_hottest_first():
    pts, _ = sphere()
    centres = pts[[10, 500, 1500]]
    heat = bumps(pts, centres, [0.6, 1.0, 0.8], 0.01)
    idx = select_contacts(pts, heat, 0.02, 4)
    assert len(idx) == 3
    assert np.allclose(pts[idx], centres[[1, 2, 0]], atol=0.004)


def test_nms_halves_the_radius_to_separate_close_peaks():
    pts, _ = sphere()
    a = pts[0]
    b = pts[np.argsort(np.linalg.norm(pts - a, axis=1))[40]]  # a close neighbour peak
    heat = bumps(pts, np.stack([a, b]), [1.0, 0.95], 0.004)
    gap = float(np.linalg.norm(a - b))
    wide = select_contacts(pts, heat, 3 * gap, 4, NMSConfig(max_halvings=0, target_contacts=2, min_group=1))
    halved = select_contacts(pts, heat, 3 * gap, 4, NMSConfig(max_halvings=3, target_contacts=2, min_group=1))
    assert len(wide) == 1 and len(halved) == 2


def test_nms_respects_the_region_mask_and_degenerate_heat():
    pts, _ = sphere()
    heat = bumps(pts, pts[[10, 500]], [1.0, 0.7], 0.01)
    allowed = np.linalg.norm(pts - pts[500], axis=1) < 0.03
    idx = select_contacts(pts, heat, 0.02, 4, allowed=allowed)
    assert len(idx) >= 1 and allowed[idx].all()
    assert np.linalg.norm(pts[idx[0]] - pts[500]) < 0.004
    assert len(select_contacts(pts, np.zeros(len(pts)), 0.02, 4)) == 1
    assert len(select_contacts(pts, heat, 0.02, 4, allowed=np.zeros(len(pts), bool))) == 0


def test_grasp_matrix_maps_forces_to_the_wrench():
    rng = np.random.default_rng(0)
    pos, nrm = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
    frames = contact_frames(nrm)
    assert np.allclose(np.einsum("kij,kil->kjl", frames, frames), np.eye(3), atol=1e-12)
    assert np.allclose(frames[:, :, 2], nrm / np.linalg.norm(nrm, axis=1, keepdims=True))
    local = rng.normal(size=(3, 3))
    world = np.einsum("kij,kj->ki", frames, local)
    expected = np.concatenate([world.sum(0), np.cross(pos, world).sum(0)])
    assert np.allclose(grasp_matrix(pos, frames) @ local.reshape(-1), expected)


@pytest.mark.parametrize("solver", ["CLARABEL", "OSQP"])
def test_friction_cone_program_realises_a_feasible_wrench(solver):
    # Two antipodal contacts on a 10 cm cube squeeze it; add a realisable push and a friction-carried lift.
    pos = np.array([[-0.05, 0.0, 0.0], [0.05, 0.0, 0.0]])
    inward = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    f_true = np.array([[1.0, 0.0, 0.2], [-0.6, 0.0, 0.2]])  # inside μ = 0.5 cones
    wrench = np.concatenate([f_true.sum(0), np.cross(pos, f_true).sum(0)])
    program = FrictionConeProgram(solver=solver)
    sol = program.solve(pos, inward, wrench, friction=0.5, length_scale=0.05)
    assert sol.residual < (1e-6 if solver == "CLARABEL" else 1e-4), sol
    scaled = np.concatenate([wrench[:3], wrench[3:] / 0.05])
    scaled /= np.linalg.norm(scaled)
    got = np.concatenate([sol.forces.sum(0), np.cross(pos / 0.05, sol.forces).sum(0)])
    assert np.allclose(got, scaled, atol=1e-4)
    assert (np.einsum("ki,ki->k", sol.forces, inward) >= -1e-6).all()  # pushing, never pulling


def test_friction_cone_program_reports_an_infeasible_wrench():
    pos = np.array([[0.0, 0.0, 0.05]])  # one contact on top, pushing down
    inward = np.array([[0.0, 0.0, -1.0]])
    lift = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    sol = FrictionConeProgram().solve(pos, inward, lift, friction=0.5, length_scale=0.05)
    assert sol.residual > 0.99
    sideways = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # tangential only: outside any friction cone
    assert FrictionConeProgram().solve(pos, inward, sideways, 0.5, 0.05).residual > 0.5
    assert FrictionConeProgram().solve(pos[:0], inward[:0], lift, 0.5, 0.05).residual == 1.0


def test_geometric_baseline_pushes_and_holds_antipodally():
    pts, nrm = box_cloud(np.array([0.05, 0.03, 0.02]), 2048, np.random.default_rng(0))
    motion = np.tile([0.02, 0.0, 0.0], (len(pts), 1))  # translate along +x
    idx = geometric_contacts(pts, nrm, motion, max_contacts=2)
    assert len(idx) == 2
    assert np.allclose(nrm[idx[0]], [-1, 0, 0]) and np.allclose(nrm[idx[1]], [1, 0, 0])  # back face, then front
    partner = antipodal_partner(pts, nrm, int(idx[0]), np.ones(len(pts), bool))
    assert np.allclose(nrm[partner], [1, 0, 0])
    query = ContactQuery(pts, nrm, "any", motion=motion, physics=np.array([0.5] + [np.nan] * 5))
    residual, contacts = baseline_residual(query, max_contacts=4)
    assert residual < 1e-4 and len(contacts) == 4
