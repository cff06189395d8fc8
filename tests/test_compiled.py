"""The compiled step function reproduces the Jacobi co-simulation master (the simple path)."""
from __future__ import annotations

import numpy as np
import pytest

from models.errors import InputError, SimulationFailure
from orchestrator.scenarios.build import build_system, recorded_signals
from orchestrator.stepping.compiled import CompiledSystem
from orchestrator.scenarios.schema import load_scenario
from orchestrator.system import System


def _compare(system: System, stop: float, record: float, signals, step: float = 1e-3):
    compiled = CompiledSystem(system, step, record).simulate(stop, record, signals)
    master = system.run(stop, algorithm="jacobi", record=signals, record_interval=record,
                        progress=False)
    assert np.allclose(compiled.time, master.time, rtol=0, atol=1e-12)
    return max(float(np.max(np.abs(compiled[n] - master[n]))) for n in signals), compiled


def test_tagv_loop_matches_the_jacobi_master(repo_root):
    scenario, sources, folder = load_scenario(repo_root / "scenarios" / "tagv_circle.yaml",
                                              ["experiment.stop=1.0"])
    system = build_system(scenario, sources, folder)
    signals = recorded_signals(scenario, system)
    pose = ["vehicle.x", "vehicle.y", "vehicle.theta", "path.error"]
    worst, compiled = _compare(system, 1.0, 0.01, pose)
    assert worst < 1e-9
    # switching signals (relay/boundary layer) amplify rounding-order differences a little
    master = system.run(1.0, algorithm="jacobi", record=signals, record_interval=0.01,
                        progress=False)
    compiled = CompiledSystem(system, 1e-3, 0.01).simulate(1.0, 0.01, signals)
    for name in signals:
        span = float(np.ptp(master[name])) or 1.0
        assert np.max(np.abs(compiled[name] - master[name])) < 1e-5 * span, name
    # the vehicle moved: the comparison is not between two resting systems
    assert compiled["vehicle.x"][-1] > 0.5


def test_multi_rate_hold_matches_the_master():
    """A 10 ms sampled-and-held controller on a 1 ms motor (outputs held between points)."""
    system = System("two_rate")
    system.add_block("motor", "dc_motor", "first_order", step=1e-3)
    system.add_block("ctrl", "position_controller", "pd", step=1e-2,
                     parameters={"kp": 5.0, "kd": 0.1})
    from orchestrator.scenarios.schema import Stimulus
    from orchestrator.scenarios.stimuli import stimulus_block
    system.add_block("ref", stimulus_block("ref", Stimulus(type="step", final=2.0, unit="rad")),
                     step=1e-3)
    system.connect("ref.y", "ctrl.r")
    system.connect("motor.flange.phi", "ctrl.y")
    system.connect("motor.flange.w", "ctrl.y_dot")
    system.connect("ctrl.u", "motor.pin.v")
    signals = ["motor.flange.phi", "ctrl.u"]
    worst, compiled = _compare(system, 0.5, 1e-3, signals)
    assert worst < 1e-9
    u = compiled["ctrl.u"]
    # held for 10 ms: the voltage changes only at multiples of 10 ms
    changes = np.flatnonzero(np.abs(np.diff(u)) > 0) + 1
    assert len(changes) > 5 and np.all(changes % 10 == 0)


def test_algebraic_loop_and_delays_are_refused():
    from models.block import BlockBuilder

    def gain() -> object:
        b = BlockBuilder("gain", "static", "y = 0.5 u")
        b.output("y", "1", 0.5 * b.input("u", "1", 0.0, "input"), "output")
        return b.build()

    system = System("loop")
    system.add_block("a", gain(), step=1e-3)
    system.add_block("b", gain(), step=1e-3)
    system.connect("a.y", "b.u")
    system.connect("b.y", "a.u")
    with pytest.raises(InputError, match="algebraic loop"):
        CompiledSystem(system, 1e-3)
    delayed = System("delayed")
    delayed.add_block("m", "dc_motor", step=1e-3)
    delayed.add_block("k", "speed_loop", step=1e-3)
    delayed.connect("m.flange.w", "k.w", delay=0.01)
    with pytest.raises(InputError, match="transport delay"):
        CompiledSystem(delayed, 1e-3)


def test_non_finite_values_stop_the_run_and_keep_the_steps_before():
    from models.block import BlockBuilder
    b = BlockBuilder("blowup", "riccati", "dx/dt = x^2, x(0) = 1: infinite at t = 1 s")
    x = b.state("x", "1", 1.0, "state")
    b.der(x, x * x / b.constant("second", "s", 1.0, "the unit of time"))
    b.output("y", "1", x, "the state")
    system = System("blow_up")
    system.add_block("plant", b.build(), step=1e-3)
    with pytest.raises(SimulationFailure) as failure:
        CompiledSystem(system, 1e-3).simulate(5.0, 1e-3, ["plant.y"], chunk=100)
    partial = failure.value.result
    assert not partial.complete and 900 < len(partial.time) < 1100
    assert np.all(np.isfinite(partial["plant.y"]))
    # the steps before the fault are kept: they follow 1/(1 - t) up to shortly before t = 1
    early = partial.time < 0.9
    assert partial["plant.y"][early] == pytest.approx(1 / (1 - partial.time[early]), rel=1e-6)
    assert failure.value.time == pytest.approx(partial.time[-1] + 1e-3)
    assert failure.value.signal == "plant.y"
