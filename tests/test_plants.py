"""The plants of thesis 4.7 against scipy.signal's step responses of (4.27) and (4.28)."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from models import registry
from models.simulate import simulate


def step_responses(numerator, denominator, time):
    """Step responses of G and of s G (the output rate), from scipy.signal."""
    _, y = signal.step(signal.lti(numerator, denominator), T=time)
    _, y_dot = signal.step(signal.lti(np.polymul(numerator, [1, 0]), denominator), T=time)
    return y, y_dot


@pytest.mark.parametrize("level, parameters, numerator, denominator", [
    ("fourth_order", {}, [1.0], [1, 5, 8, 6, 0]),                      # (4.27)
    ("second_order", {}, [5.5], [0.13, 1, 0]),                         # (4.28), a = 0.13
    ("second_order", {"a": 0.10}, [5.5], [0.10, 1, 0]),                # (4.28), a varied
])
def test_step_response_matches_the_transfer_function(level, parameters, numerator,
                                                     denominator):
    block = registry.create("test_plant", level)
    res = simulate(block, 6.0, 0.01, inputs={"u": 1.0}, parameters=parameters)
    y, y_dot = step_responses(numerator, denominator, res.time)
    scale = np.max(np.abs(y))
    np.testing.assert_allclose(res["y"], y, atol=1e-6 * scale)
    np.testing.assert_allclose(res["y_dot"], y_dot, atol=1e-6 * np.max(np.abs(y_dot)))


def test_second_order_time_constant_changes_the_response():
    """a = 0.10 and a = 0.13 give measurably different responses (the robustness study)."""
    block = registry.create("test_plant", "second_order")
    slow = simulate(block, 1.0, 0.01, inputs={"u": 1.0})["y_dot"]
    fast = simulate(block, 1.0, 0.01, inputs={"u": 1.0}, parameters={"a": 0.10})["y_dot"]
    # y_dot = 5.5 (1 - exp(-t/a)); at t = 0.1 s: 3.00 vs 3.48
    assert fast[10] - slow[10] == pytest.approx(5.5 * (np.exp(-1 / 1.3) - np.exp(-1)), rel=1e-6)
