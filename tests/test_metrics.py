"""Metrics against closed-form responses of first- and second-order systems."""
from __future__ import annotations

import math

import numpy as np
import pytest

from orchestrator.output import metrics

TAU = 0.2
T = np.linspace(0.0, 3.0, 30001)
FIRST = 1.0 - np.exp(-T / TAU)


def second_order(zeta: float, wn: float) -> np.ndarray:
    wd = wn * math.sqrt(1 - zeta**2)
    phi = math.acos(zeta)
    return 1 - np.exp(-zeta * wn * T) * np.sin(wd * T + phi) / math.sqrt(1 - zeta**2)


def test_rise_time_of_first_order_is_tau_ln9():
    assert metrics.rise_time(T, FIRST, 1.0) == pytest.approx(TAU * math.log(9), rel=1e-4)


def test_settling_time_2_percent_is_tau_ln50():
    assert metrics.settling_time(T, FIRST, 1.0, 0.02) == pytest.approx(TAU * math.log(50),
                                                                       abs=2e-4)


def test_first_order_has_no_overshoot():
    assert metrics.overshoot(T, FIRST, 1.0) == 0.0


@pytest.mark.parametrize("zeta", [0.2, 0.5, 0.7])
def test_overshoot_of_second_order(zeta):
    expected = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert metrics.overshoot(T, second_order(zeta, 10.0), 1.0) == pytest.approx(expected,
                                                                                rel=1e-4)


def test_downward_step_metrics_are_symmetric():
    down = 1.0 - FIRST  # from 1 to 0
    assert metrics.rise_time(T, down, 0.0) == pytest.approx(TAU * math.log(9), rel=1e-4)
    assert metrics.overshoot(T, down, 0.0) == 0.0


def test_settling_never_reached_is_nan():
    assert math.isnan(metrics.settling_time(T, 0.5 * FIRST, 1.0))


def test_steady_state_error_over_final_window():
    y = 0.9 * FIRST
    assert metrics.steady_state_error(T, y, 1.0, window=0.5) == pytest.approx(0.1, abs=1e-5)


def test_tracking_error_sign_outside_positive():
    phi = np.linspace(0, 2 * np.pi, 1000)
    t = np.linspace(0, 10, 1000)
    r = 3.0 + 0.0042
    x, y = r * np.sin(phi), 3.0 - r * np.cos(phi)
    assert metrics.tracking_error_mm(t, x, y, 3.0, center=(0.0, 3.0)) == pytest.approx(4.2)
    r = 3.0 - 0.016
    x, y = r * np.sin(phi), 3.0 - r * np.cos(phi)
    assert metrics.tracking_error_mm(t, x, y, 3.0, center=(0.0, 3.0)) == pytest.approx(-16.0)


def test_chattering_of_a_square_wave():
    t = np.linspace(0, 1, 1001)
    u = np.where((np.arange(1001) // 10) % 2 == 0, 1.0, -1.0)  # switches every 10 samples
    switches = np.count_nonzero(np.diff(u))
    assert metrics.chattering(t, u) == pytest.approx(2.0 * switches / 1.0)
    assert metrics.chattering(t, np.ones_like(t)) == 0.0


def test_effort_and_energy_of_a_sine():
    t = np.linspace(0, 1, 100001)
    u = np.sin(2 * np.pi * t)
    assert metrics.control_effort(t, u) == pytest.approx(2 / np.pi, rel=1e-6)
    assert metrics.energy(t, u) == pytest.approx(0.5, rel=1e-6)
    assert metrics.energy(t, u, 2 * u) == pytest.approx(1.0, rel=1e-6)


def test_convergence_time_of_decaying_error():
    err = 0.1 * np.exp(-T / TAU)
    assert metrics.convergence_time(T, err, 0.001) == pytest.approx(TAU * math.log(100),
                                                                    abs=2e-4)


def test_fitted_radius_of_an_arc_and_windowed_amplitudes():
    t = np.linspace(0, 10, 2001)
    phi = 0.3 * t
    x, y = 1.0 + 3.81 * np.sin(phi), 2.0 - 3.81 * np.cos(phi)
    assert metrics.fitted_radius(t, x, y, window=4.0) == pytest.approx(3.81, rel=1e-9)
    decaying = np.exp(-t) * np.sin(5 * t)
    assert metrics.max_abs(t, decaying) == pytest.approx(np.max(np.abs(decaying)))
    assert metrics.max_abs(t, decaying, window=2.0) < 1e-3
    assert metrics.final_mean(t, 2 + decaying, window=2.0) == pytest.approx(2.0, abs=1e-3)


def test_fraction_within_a_band():
    t = np.linspace(0, 1, 1001)
    y = np.sin(2 * np.pi * t)
    # |sin| <= 0.5 for a third of the period
    assert metrics.fraction_within(t, y, 0.5, window=1.0) == pytest.approx(1 / 3, abs=1e-5)
    assert metrics.fraction_within(t, y, 2.0, window=0.2) == 1.0


def test_max_deviation_after_a_start_time():
    t = np.linspace(0, 2, 2001)
    y = 1.0 + np.where(t > 1.0, 0.3 * np.exp(-(t - 1.0) * 5) * np.sin(20 * (t - 1.0)), 0.0)
    y[:100] = 5.0  # the start transient is excluded
    assert metrics.max_deviation(t, y, 1.0, start=0.5) == pytest.approx(
        np.max(np.abs(y[t >= 0.5] - 1.0)))
    assert metrics.max_deviation(t, y, 1.0, start=0.5) < 0.3


def _within_half_amplitude(lo: float, hi: float) -> float:
    """Exact share of [lo, hi] s where |2 sin(2 pi t)| <= 1: the phase in [0, 1/12],
    [5/12, 7/12] or [11/12, 1] of each 1 s period."""
    pieces = [(k + a, k + b) for k in range(int(lo) - 1, int(hi) + 2)
              for a, b in ((0, 1 / 12), (5 / 12, 7 / 12), (11 / 12, 1))]
    return sum(max(0.0, min(b, hi) - max(a, lo)) for a, b in pieces) / (hi - lo)


@pytest.mark.parametrize("window", [None, 0.2, 1.1, 3.0])
def test_fraction_within_is_the_share_of_the_final_window_inside_the_band(tmp_path, window):
    """Broken: fraction_within took the settling `tolerance` (0.02) as its band and the whole
    run as its window, and had no `band` key. Through the CLI, the sine 2 sin(2 pi t) m over
    3 s with band: 1.0 m: the exact share of the final window (default the last 10 %)."""
    import json

    import yaml

    from orchestrator.cli import main

    metric = {"name": "inside", "kind": "fraction_within", "signal": "ref.y", "band": 1.0}
    data = {"name": "band", "components": {}, "connections": [],
            "stimuli": {"ref": {"type": "sine", "amplitude": 2.0, "frequency": 1.0,
                                "unit": "m"}},
            "experiment": {"stop": 3.0, "step": 0.001, "mode": "compiled", "master": "jacobi"},
            "metrics": [metric | ({} if window is None else {"window": window})]}
    path = tmp_path / "band.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["run", str(path), "-o", str(tmp_path / "out"), "--quiet"]) == 0
    out = json.loads((tmp_path / "out" / "metrics.json").read_text())
    (case,) = out["cases"]
    w = 0.3 if window is None else window
    assert case["metrics"]["inside"] == pytest.approx(_within_half_amplitude(3.0 - w, 3.0),
                                                      abs=1e-5)
    assert out["metric_units"]["inside"] == "1"


@pytest.mark.parametrize("metric, expected", [
    ({"kind": "fraction_within", "tolerance": 0.1}, "fraction_within needs 'band'"),
    ({"kind": "fraction_within"}, "fraction_within needs 'band'"),
    ({"kind": "max_abs", "band": 0.1}, "'band' belongs to kind fraction_within"),
    ({"kind": "fraction_within", "band": -1.0}, "band")])
def test_fraction_within_band_mistakes_exit_2_naming_the_key(tmp_path, capsys, metric,
                                                             expected):
    import yaml

    from orchestrator.cli import main

    data = {"name": "band", "components": {}, "connections": [],
            "stimuli": {"ref": {"type": "constant", "value": 1.0, "unit": "m"}},
            "experiment": {"stop": 1.0, "step": 0.01},
            "metrics": [{"name": "m", "signal": "ref.y"} | metric]}
    path = tmp_path / "band.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "metrics" in err and expected in err, err
