"""Vision/navigation sensor: exact delay of the fixes, odometry between fixes, slip drift."""
from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from models import vision
from models.errors import InputError
from models.simulate import simulate

R_SPROCKET, N_GEAR, B_TRACK = 0.05, 1 / 16, 0.43


def encoder_speeds(speed, yaw_rate):
    """Motor speeds (w_R, w_L) [rad/s] that odometry reads as (speed, yaw_rate), (3.3)-(3.4)."""
    return ((speed + yaw_rate * B_TRACK / 2) / (R_SPROCKET * N_GEAR),
            (speed - yaw_rate * B_TRACK / 2) / (R_SPROCKET * N_GEAR))


def curve(t):
    """A smooth analytic motion: position, heading, speed and yaw rate (any t: float or SX)."""
    x, y = 1.0 + 0.8 * t, 2.0 + 0.4 * ca.sin(1.3 * t)
    dx, dy = 0.8, 0.52 * ca.cos(1.3 * t)
    ddx, ddy = 0.0, -0.676 * ca.sin(1.3 * t)
    speed = ca.sqrt(dx**2 + dy**2)
    return {"x": x, "y": y, "theta": ca.atan2(dy, dx), "V": speed,
            "yaw_rate": (dx * ddy - dy * ddx) / speed**2}


def pose_inputs(motion, prefix="pose"):
    """Time-callable inputs pose.x/y/theta (or target.*) following ``motion``."""
    return {f"{prefix}.{k}": (lambda t, k=k: motion(t)[k]) for k in ("x", "y", "theta")}


def target_motion(t):
    return {"x": 5.0 + ca.cos(t), "y": -1.0 + 0.5 * t, "theta": 0.7 * ca.sin(2 * t)}


def as_float(value) -> float:
    return float(np.array(ca.DM(value)).ravel()[0])


@pytest.mark.parametrize("delay", [0.5, 0.3, 0.0])
def test_fix_is_the_pose_captured_exactly_t_delay_earlier(delay):
    frame = 0.1
    res = simulate(vision.delayed(), 2.0, 0.05, parameters={"T_delay": delay},
                   inputs=pose_inputs(curve) | pose_inputs(target_motion, "target"))
    for t, *fix_and_goal in zip(res.time, *(res[f"{g}.{k}"] for g in ("fix", "goal")
                                            for k in ("x", "y", "theta"))):
        frame_time = math.floor(t / frame + 1e-9) * frame  # the last frame at or before t
        captured = max(frame_time - delay, 0.0)  # before T_delay: the start pose (first fill)
        pose, target = curve(captured), target_motion(captured)
        expected = [as_float(pose[k]) for k in ("x", "y", "theta")]
        expected += [as_float(target[k]) for k in ("x", "y", "theta")]
        np.testing.assert_allclose(fix_and_goal, expected, atol=1e-12)


def test_consistent_odometry_tracks_the_true_pose_at_all_times():
    def encoders(t):
        m = curve(t)
        return encoder_speeds(m["V"], m["yaw_rate"])

    inputs = pose_inputs(curve) | {"encoder_R.w": lambda t: encoders(t)[0],
                                   "encoder_L.w": lambda t: encoders(t)[1]}
    res = simulate(vision.delayed(), 3.0, 0.01, inputs=inputs, rtol=1e-11, atol=1e-12)
    for k in ("x", "y", "theta"):
        truth = np.array([as_float(curve(t)[k]) for t in res.time])
        np.testing.assert_allclose(res[f"estimate.{k}"], truth, atol=1e-7)
    truth_speed = np.array([as_float(curve(t)["V"]) for t in res.time])
    np.testing.assert_allclose(res["estimate.V"], truth_speed, rtol=1e-12)
    assert np.ptp(res["fix.x"]) > 1.0  # the fixes did move on


def arc(speed, yaw_rate, duration):
    """Local displacement (dx, dy, dtheta) after moving ``duration`` on a constant arc."""
    turn = yaw_rate * duration
    return speed / yaw_rate * ca.sin(turn), speed / yaw_rate * (1 - ca.cos(turn)), turn


def compose(pose, local):
    """Pose reached from ``pose`` by the displacement ``local`` given in its own frame."""
    x, y, theta = pose
    dx, dy, dtheta = local
    return (x + ca.cos(theta) * dx - ca.sin(theta) * dy,
            y + ca.sin(theta) * dx + ca.cos(theta) * dy, theta + dtheta)


def test_slip_drifts_between_fixes_and_each_fix_corrects_it():
    """True motion: circle, 4 % slower and tighter than the encoders say (slip)."""
    v_enc, w_enc = 0.8, 0.8 / 3.0
    v_true, w_true = 0.768, 0.3
    start = (0.0, -0.1, 0.0)

    def truth(t):
        return compose(start, arc(v_true, w_true, t))

    inputs = {f"pose.{k}": (lambda t, i=i: truth(t)[i]) for i, k in enumerate("x y theta".split())}
    w_right, w_left = encoder_speeds(v_enc, w_enc)
    inputs |= {"encoder_R.w": w_right, "encoder_L.w": w_left}
    frame, delay, stop = 0.1, 0.5, 6.0
    res = simulate(vision.delayed(), stop, 0.01, inputs=inputs, rtol=1e-11, atol=1e-12)

    error = []
    for i, t in enumerate(res.time):
        frame_time = math.floor(t / frame + 1e-9) * frame
        captured = max(frame_time - delay, 0.0)
        expected = compose(truth(captured), arc(v_enc, w_enc, t - captured))
        got = (res["estimate.x"][i], res["estimate.y"][i], res["estimate.theta"][i])
        assert got == pytest.approx(expected, abs=1e-7)
        error.append(math.dist(got[:2], truth(t)[:2]))
    error = np.array(error)
    per_frame = round(frame / 0.01)
    fixes = np.arange(round(delay / 0.01) + per_frame, len(res.time), per_frame)  # t_k > T*
    # the drift grows within a frame and drops at each fix
    assert np.all(error[fixes] < error[fixes - 1])
    # with fixes the error stays bounded; dead reckoning alone would drift far away
    dead_reckoning = compose(start, arc(v_enc, w_enc, stop))
    assert math.dist(dead_reckoning[:2], truth(stop)[:2]) > 10 * error.max()


def test_ideal_level_passes_the_true_pose_through():
    block = vision.ideal()
    inputs = {"pose.x": 1.0, "pose.y": -2.0, "pose.theta": 7.0, "target.x": 3.0,
              "target.y": 4.0, "target.theta": 0.5}
    w_right, w_left = encoder_speeds(0.8, 0.2)
    y = block.functions["output"](0.0, [], [], block.input_vector(
        inputs | {"encoder_R.w": w_right, "encoder_L.w": w_left}), block.parameter_vector())
    out = dict(zip(block.names("outputs"), np.array(y).ravel()))
    for k in ("x", "y", "theta"):
        assert out[f"estimate.{k}"] == out[f"fix.{k}"] == inputs[f"pose.{k}"]
        assert out[f"goal.{k}"] == inputs[f"target.{k}"]
    assert (out["estimate.V"], out["estimate.yaw_rate"]) == pytest.approx((0.8, 0.2))


def test_delay_must_be_a_whole_number_of_frames_within_the_register():
    block = vision.delayed(slots=4)
    vision.check_timing(block, {"T_delay": 0.4})
    with pytest.raises(InputError, match="T_delay.*whole number of frames"):
        vision.check_timing(block, {"T_delay": 0.25})
    with pytest.raises(InputError, match="between 0 and 4 frames"):
        vision.check_timing(block, {"T_delay": 0.5})
    with pytest.raises(InputError, match="T_frame"):
        vision.check_timing(block, {"T_frame": 0.0})
    with pytest.raises(InputError, match="slots"):
        vision.delayed(slots=0)
