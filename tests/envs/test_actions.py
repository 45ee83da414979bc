"""Actions: validation, the discrete table, and the motion of the cameras (batched)."""

import math

import numpy as np
import pytest

from envs.actions import (
    ACTION_MEANINGS,
    DISCRETE_MOTIONS,
    KEYS_TO_ACTION,
    CameraSteps,
    apply_motion,
    check_action,
    check_actions,
)

STEPS = CameraSteps.from_degrees(0.5, 30.0, 10.0)


def free_everywhere(p):
    return np.ones(len(p), bool)


def test_discrete_table_pairs_each_action_with_its_inverse():
    assert len(ACTION_MEANINGS) == len(DISCRETE_MOTIONS) == 8
    for a in range(0, 8, 2):
        np.testing.assert_array_equal(DISCRETE_MOTIONS[a], -DISCRETE_MOTIONS[a + 1])
    assert sorted(KEYS_TO_ACTION.values()) == list(range(8))


def test_check_action_returns_the_motion():
    np.testing.assert_array_equal(check_action(np.int64(4), False), [0, 0, 1, 0])
    np.testing.assert_array_equal(check_action(np.array(3), False), [0, 1, 0, 0])
    np.testing.assert_allclose(check_action(np.float32([1.0000001, 0, -0.5, 0]), True), [1, 0, -0.5, 0])
    np.testing.assert_array_equal(check_actions([0, 7], False, 2), DISCRETE_MOTIONS[[0, 7]])
    with pytest.raises(ValueError, match=r"actions must have shape \(2, 4\)"):
        check_actions(np.zeros(2), True, 2)


def test_an_action_followed_by_its_inverse_returns_the_camera():
    rng = np.random.default_rng(0)
    pos, yaw, pitch = rng.normal(size=(6, 3)), rng.uniform(-3, 3, 6), rng.uniform(-1, 1, 6)
    for a in range(0, 8, 2):
        if a in (0, 2):  # translations: along the heading, which turning does not change
            m = np.tile(DISCRETE_MOTIONS[a], (6, 1))
            p1, y1, q1, _ = apply_motion(pos, yaw, pitch, m, STEPS, free_everywhere)
            p2, y2, q2, _ = apply_motion(p1, y1, q1, -m, STEPS, free_everywhere)
            np.testing.assert_allclose(p2, pos, atol=1e-12)
            np.testing.assert_allclose(np.linalg.norm(p1 - pos, axis=1), 0.5)
            np.testing.assert_allclose(p1[:, 1], pos[:, 1])  # horizontal: height unchanged


def test_turning_wraps_yaw_and_pitch_is_clipped():
    pos = np.zeros((2, 3))
    yaw, pitch = np.array([math.pi - 0.1, 0.0]), np.array([0.0, 1.5])
    m = np.array([[0, 0, 1, 0], [0, 0, 0, 1]], float)
    _, y, p, _ = apply_motion(pos, yaw, pitch, m, STEPS, free_everywhere)
    assert -math.pi <= y[0] < math.pi and y[0] == pytest.approx(math.pi - 0.1 + math.radians(30) - 2 * math.pi)
    assert p[1] == pytest.approx(math.pi / 2)


def test_a_blocked_translation_keeps_the_camera_and_reports_a_collision():
    pos, yaw, pitch = np.zeros((3, 3)), np.zeros(3), np.zeros(3)
    m = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]], float)
    blocked_x = lambda p: p[:, 0] < 0.1  # noqa: E731  (strafing right along +x leaves free space)
    p, y, _, collision = apply_motion(pos, yaw, pitch, m, STEPS, blocked_x)
    np.testing.assert_array_equal(collision, [False, True, False])
    np.testing.assert_allclose(p[1], pos[1])
    np.testing.assert_allclose(p[0], [0, 0, -0.5])  # forward at yaw 0 = world -z
    assert y[2] == pytest.approx(math.radians(30))
