"""contact_geometry.wrench: contact frames and the grasp matrix, the bounded friction-cone program, the
linearised friction pyramids (NNLS screen and its solution) and the greedy wrench-aware contact choice."""

from __future__ import annotations

import numpy as np
import pytest

from contact_geometry.wrench import (
    FrictionConeProgram,
    contact_frames,
    grasp_matrix,
    greedy_contacts,
    pyramid_generators,
    pyramid_residual,
    pyramid_solution,
)

HALF = np.array([0.05, 0.03, 0.02])  # the box's half-extents [m]


def box(n=2048, seed=0):
    """``n`` points spread uniformly (by area) over the surface of the box of half-extents HALF, with their
    outward normals."""
    rng = np.random.default_rng(seed)
    axis = np.array([0, 0, 1, 1, 2, 2])
    sign = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
    area = np.array([np.prod(np.delete(HALF, a)) for a in axis])
    face = rng.choice(6, size=n, p=area / area.sum())
    pts = rng.uniform(-1.0, 1.0, (n, 3)) * HALF
    nrm = np.zeros((n, 3))
    pts[np.arange(n), axis[face]] = sign[face] * HALF[axis[face]]
    nrm[np.arange(n), axis[face]] = sign[face]
    return pts, nrm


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


def test_pyramid_residual_agrees_with_the_friction_cone_program():
    rng = np.random.default_rng(0)
    pts, nrm = box()
    program = FrictionConeProgram()
    compared = 0
    for _ in range(60):
        k = int(rng.integers(1, 5))
        sel = rng.choice(len(pts), k, replace=False)
        wrench, friction = rng.normal(size=6), float(rng.uniform(0.2, 1.0))
        nnls_r = pyramid_residual(pts[sel], -nrm[sel], wrench, friction, 0.05)
        sol = program.solve(pts[sel], -nrm[sel], wrench, friction, 0.05)
        assert nnls_r <= sol.residual + 1e-6  # no bound on the normal force: never worse
        if np.einsum("ki,ki->k", sol.forces, -nrm[sel]).max() < 0.99 * program.f_max:  # the bound does not bind
            assert nnls_r == pytest.approx(sol.residual, abs=1e-3)
            compared += 1
    assert compared > 40
    assert pyramid_residual(pts[:0], nrm[:0], np.ones(6), 0.5, 0.05) == 1.0
    assert pyramid_residual(pts[:2], -nrm[:2], np.zeros(6), 0.5, 0.05) == 0.0


def test_pyramid_solution_is_the_programs_answer_or_defers_to_it():
    """Where its normal forces keep the program's bounds, the screen's solution realises the wrench as well as the
    program does (same residual, forces in the cones); otherwise it returns None and the program is solved."""
    rng = np.random.default_rng(1)
    pts, nrm = box()
    program = FrictionConeProgram()
    used = deferred = 0
    for _ in range(60):
        k = int(rng.integers(1, 5))
        sel = rng.choice(len(pts), k, replace=False)
        wrench, friction = rng.normal(size=6), float(rng.uniform(0.2, 1.0))
        w = wrench.copy()
        w[3:] /= 0.05
        w /= np.linalg.norm(w)
        gens = pyramid_generators(pts[sel], -nrm[sel], friction, 0.05)
        fast = pyramid_solution(gens, w, program)
        if fast is None:
            deferred += 1
            continue
        used += 1
        exact = program.solve(pts[sel], -nrm[sel], wrench, friction, 0.05)
        assert fast.residual == pytest.approx(exact.residual, abs=1e-4)
        normal = np.einsum("ki,ki->k", fast.forces, -nrm[sel])
        tangential = np.linalg.norm(fast.forces + normal[:, None] * nrm[sel], axis=1)
        assert np.all(normal >= -1e-12) and np.all(normal <= program.f_max + 1e-9)
        assert np.all(tangential <= friction * normal + 1e-9)  # inside the (circumscribing) Coulomb cone
    assert used > 30 and deferred > 0


def test_pyramid_generators_are_the_pyramid_edges():
    inward = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    gens = pyramid_generators(np.zeros((2, 3)), inward, friction=0.5, length_scale=0.05, facets=8)
    assert gens.shape == (2, 6, 8)
    force = gens[:, :3].transpose(0, 2, 1)  # (k, facets, 3), world
    assert np.allclose(np.einsum("kfi,ki->kf", force, inward), 1.0)  # unit normal force
    assert np.allclose(np.linalg.norm(force - inward[:, None], axis=2), 0.5)  # tangential magnitude mu
    assert np.allclose(gens[:, 3:], 0.0)  # at the origin: no torque


def test_greedy_stops_early_and_breaks_ties_by_heat():
    # Candidates, hottest first: the centre of the +x face, the centre of the -x face, and the -x centre again.
    pos = np.array([[0.05, 0.0, 0.0], [-0.05, 0.0, 0.0], [-0.05, 0.0, 0.0]])
    gens = pyramid_generators(pos, np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]), 0.5, 0.05)
    push = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # along +x through the centre: one -x contact suffices
    chosen, residual = greedy_contacts(gens, push, max_contacts=4, tolerance=0.01)
    assert chosen.tolist() == [1] and residual < 1e-9  # the hotter of the two equal ones, and nothing more
    lift = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])  # a squeeze carries it by friction: two contacts
    chosen, residual = greedy_contacts(gens, lift, max_contacts=4, tolerance=0.01)
    assert chosen.tolist() == [0, 1] and residual < 1e-9
    roll = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0])  # torque about the contacts' own axis: impossible
    chosen, residual = greedy_contacts(gens, roll, max_contacts=4, tolerance=0.01)
    assert chosen.tolist() == [0] and residual == pytest.approx(1.0)  # one contact anyway, no useless ones
    assert greedy_contacts(gens, lift, max_contacts=1, tolerance=0.01)[0].size == 1
    assert greedy_contacts(gens[:0], push, 4, 0.01)[0].size == 0
