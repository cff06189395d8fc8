"""Gearbox / track drive (models/drive.py): power balance, (A.3) reflection, speed ratio."""
from __future__ import annotations

import itertools

import numpy as np
import pytest

from models import drive, motor, registry, vehicle

SPEEDS = [-300.0, -12.0, 0.5, 154.21, 320.0]  # rad/s at the motor shaft
FORCES = [-180.0, -3.0, 0.0, 7.6, 190.0]  # N at the track


def evaluate(level: str, w_m: float, force: float, **parameters: float) -> dict[str, float]:
    """Outputs of the gearbox for motor speed w_m and track force ``force``."""
    blk = registry.create("gearbox", level)
    u = blk.input_vector({"flange_a.w": w_m, "track.f": force})
    p = blk.parameter_vector(parameters)
    y = np.array(blk.functions["output"](0.0, [], [], u, p)).ravel()
    return dict(zip(blk.names("outputs"), y))


@pytest.mark.parametrize("level", ["ideal", "lossy"])
def test_causality_motor_imposes_speed_track_returns_force(level):
    blk = registry.create("gearbox", level)
    flange, track = blk.connector("flange_a"), blk.connector("track")
    assert (flange.kind, track.kind) == ("rotational", "translational")
    assert flange.port("w") in blk.names("inputs") and flange.port("tau") in blk.names("outputs")
    assert track.port("v") in blk.names("outputs") and track.port("f") in blk.names("inputs")
    assert blk.feedthrough["track.v"] == ("flange_a.w",)
    assert blk.feedthrough["sprocket.w"] == ("flange_a.w",)
    expected = {"track.f"} if level == "ideal" else {"track.f", "flange_a.w"}  # friction
    assert set(blk.feedthrough["flange_a.tau"]) == expected
    assert blk.states == ()


def test_connectors_meet_motor_and_vehicle_with_opposite_causality():
    """motor.flange -> gearbox.flange_a and gearbox.track -> vehicle.track_R: at each joint one
    side outputs the flow (speed) and the other the effort (torque, force)."""
    gear = registry.create("gearbox", "ideal")
    joints = [(registry.create("dc_motor", "first_order"), "flange", "flange_a"),
              (registry.create("tracked_vehicle", "skid_dynamic"), "track_R", "track")]
    for other, other_name, gear_name in joints:
        a, b = other.connector(other_name), gear.connector(gear_name)
        assert a.kind == b.kind
        for role in dict(a.members):
            out_a = a.port(role) in other.names("outputs")
            out_b = b.port(role) in gear.names("outputs")
            assert out_a != out_b, (other_name, role)


@pytest.mark.parametrize("level", ["ideal", "lossy"])
@pytest.mark.parametrize("n", [1 / 16, 1 / 5])
def test_speed_ratio(level, n):
    r = 0.05
    for w_m in SPEEDS:
        y = evaluate(level, w_m, 10.0, n=n, r=r)
        assert y["sprocket.w"] == pytest.approx(n * w_m, rel=1e-15)
        assert y["track.v"] == pytest.approx(r * n * w_m, rel=1e-15)
    # thesis scale: 154.21 rad/s through 1:16 on r = 0.05 m is 0.482 m/s of track
    assert evaluate(level, 154.21, 0.0)["track.v"] == pytest.approx(154.21 / 16 * 0.05)


def test_ideal_gearbox_conserves_power_exactly():
    for w_m, force in itertools.product(SPEEDS, FORCES):
        y = evaluate("ideal", w_m, force)
        assert y["flange_a.tau"] * w_m == pytest.approx(force * y["track.v"], rel=1e-14,
                                                        abs=1e-12)
    # and the torque itself: 190 N on r = 0.05 m through 1:16 is 0.594 N m on the motor
    assert evaluate("ideal", 100.0, 190.0)["flange_a.tau"] == pytest.approx(190 * 0.05 / 16)


def test_lossy_reflects_sprocket_friction_as_n_squared_b_L():
    for n, b_L in [(1 / 16, 0.1), (1 / 4, 0.3)]:
        for w_m in SPEEDS:
            y = evaluate("lossy", w_m, 0.0, n=n, b_L=b_L, eta=1.0)
            assert y["flange_a.tau"] == pytest.approx(n**2 * b_L * w_m, rel=1e-12)  # (A.3)


@pytest.mark.parametrize("eta", [0.9, 0.75])
def test_lossy_efficiency_in_the_direction_of_power_flow(eta):
    b_L, n = 0.1, 1 / 16
    for w_m, force in itertools.product(SPEEDS, FORCES):
        y = evaluate("lossy", w_m, force, eta=eta, b_L=b_L)
        w_s = n * w_m
        sprocket_power = force * y["track.v"] + b_L * w_s**2  # to the track + sprocket friction
        motor_power = y["flange_a.tau"] * w_m
        # outside the 0.1 W smoothing band the efficiency applies in full (to tanh(10))
        if sprocket_power > 1.0:  # the motor drives: it supplies more than the sprocket takes
            assert eta * motor_power == pytest.approx(sprocket_power, rel=1e-9)
        elif sprocket_power < -1.0:  # the track drives the motor back: it receives less
            assert motor_power == pytest.approx(eta * sprocket_power, rel=1e-9)
        # either way the gear mesh dissipates, never creates, power
        assert motor_power - sprocket_power >= -1e-12


def test_lossy_torque_is_continuous_through_zero_speed():
    """The efficiency switch is smoothed, so a speed reversal under load has no torque jump."""
    taus = [evaluate("lossy", w, 150.0)["flange_a.tau"] for w in (-1e-4, 0.0, 1e-4)]
    assert np.ptp(taus) < 1e-3 * abs(taus[1])
    # the blend sits at the ideal torque at zero power
    assert taus[1] == pytest.approx(evaluate("ideal", 0.0, 150.0)["flange_a.tau"], rel=1e-12)


def test_available_thrust_inverts_the_gear_and_shows_the_thesis_drive_is_undersized():
    for tau in (0.05, 0.25, 1.0):
        F = drive.available_thrust(tau)
        assert evaluate("ideal", 100.0, F)["flange_a.tau"] == pytest.approx(tau, rel=1e-14)
    # Table 4.1 motor at its rated 6.1 A: K_T i = 0.25 N m -> 80 N of track thrust ...
    rated = motor.TABLE_4_1["K_T"][1] * 6.1
    assert drive.available_thrust(rated) == pytest.approx(80.0, rel=1e-3)
    # ... against about 195 N that (3.21) asks of the outer track on the R = 3 m circle
    assert vehicle.required_thrust(0.8, 0.8 / 3.0)[0] > 2 * drive.available_thrust(rated)
