"""contact_net.core.synthesis.validate: pybullet agrees with the rigid dynamics model on correct labels and catches
wrong ones (flipped forces, flipped or foreign motion)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from contact_geometry.mass import hull_inertia
from contact_net.core.example import MASS, fit_rigid_transform, rigid_motion
from contact_net.core.synthesis import rigid
from contact_net.core.synthesis.validate import DEFAULT_THRESHOLD, RigidValidator, validate

RECIPE = {"family": "l_shape", "params": {"long": 1.0, "short": 0.6, "thickness": 0.2, "width": 0.3}, "seed": 0}


@pytest.fixture(scope="module")
def examples():
    result = rigid.generate({"kind": "rigid", "recipe": RECIPE, "scale": 0.2, "hand": "leap_hand", "seed": 4,
                             "count": 4})
    assert len(result.records) == 4
    return [rigid.derive(r) for r in result.records]


def test_correct_labels_agree(examples):
    for example in examples:
        ok, agreement = validate(example)
        assert ok and agreement > 0.999


def test_the_validation_threshold_is_far_from_every_label(examples):
    # Whether an example is kept must not depend on the machine: correct labels agree to ~1 - 1e-9
    # and wrong ones are negative, so a threshold of 0.95 decides with a margin of > 0.04 either way,
    # orders of magnitude above pybullet's differences between builds.
    assert DEFAULT_THRESHOLD <= 0.96
    for example in examples:
        assert validate(example)[1] - DEFAULT_THRESHOLD > 0.04
        assert validate(dataclasses.replace(example, contact_forces=-example.contact_forces))[1] < 0.0


def test_flipped_forces_are_caught(examples):
    for example in examples:
        wrong = dataclasses.replace(example, contact_forces=-example.contact_forces)
        ok, agreement = validate(wrong)
        assert not ok and agreement < -0.99


def first_order_field(points: np.ndarray, motion: np.ndarray) -> np.ndarray:
    rotvec, t, _ = fit_rigid_transform(points, motion)
    return t + np.cross(rotvec, points)


def test_flipped_or_foreign_motion_is_caught(examples):
    # A flipped displacement field is not a rigid motion once the example turns (the label's rotation
    # is up to ~0.5 rad): its rigid fit is not the exact negation, so the agreement is clearly negative
    # but not -1 (-0.98 for a 27 degree turn).  What holds on every machine: the flipped motion is
    # rejected, and the agreement is what the two labelled fields give (pybullet adds < 1e-6 here).
    for example in examples:
        ok, agreement = validate(dataclasses.replace(example, motion=-example.motion))
        labelled = first_order_field(example.points, example.motion)
        flipped = first_order_field(example.points, -example.motion)
        expected = float(np.sum(labelled * flipped) / (np.linalg.norm(labelled) * np.linalg.norm(flipped)))
        assert not ok and agreement < -0.9
        assert agreement == pytest.approx(expected, abs=1e-3)
    a, b = examples[0], examples[1]
    assert not np.allclose(a.wrench, b.wrench)
    ok, agreement = validate(dataclasses.replace(a, motion=b.motion))
    assert agreement < validate(a)[1]


def test_pybullet_matches_newton_euler_for_a_known_push():
    # A push through the centre of mass translates; an off-centre push also turns the body about I^-1 τ.
    rng = np.random.default_rng(0)
    points = rng.uniform(-1, 1, size=(2048, 3)) * [0.1, 0.04, 0.02]
    inertia = hull_inertia(points, MASS)
    with RigidValidator(points, inertia) as validator:
        rotvec, t = validator.simulate(np.zeros((1, 3)), np.array([[1.0, 0.0, 0.0]]))
        assert np.linalg.norm(rotvec) < 1e-9 and t[0] > 0 and abs(t[1]) < 1e-12
        contact, force = np.array([[0.1, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]])
        rotvec, t = validator.simulate(contact, force)
        omega = np.linalg.solve(inertia, np.cross(contact[0], force[0]))
        assert np.dot(rotvec, omega) / (np.linalg.norm(rotvec) * np.linalg.norm(omega)) > 0.9999
        motion = rigid_motion(points, np.concatenate([force[0], np.cross(contact[0], force[0])]), inertia, 0.03)
        ok, agreement = validator.check(contact, force, motion)
        assert ok and agreement > 0.9999
        assert validator.check(contact, -force, motion)[0] is False


def test_non_rigid_examples_are_refused(examples):
    with pytest.raises(ValueError, match="only rigid"):
        validate(dataclasses.replace(examples[0], object_type="cloth"))
