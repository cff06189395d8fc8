"""Closed-loop sanity of the controllers, each fused by hand with its plant into one CasADi ODE.

Linear loops are checked by eigenvalues against a state matrix written independently with numpy
from the thesis's equations; nonlinear and switching loops by integration (CVODES for smooth laws,
a fixed-step RK4 for relays, which chatter).
"""
from __future__ import annotations

from typing import Callable, Mapping

import casadi as ca
import numpy as np
import pytest

from models import registry
from models.block import BlockBuilder

M, m, l, g = 2.0, 0.1, 0.5, 9.81                    # Table 5.1
R_a, K_T, K_b, b_visc = 0.47, 0.041, 0.041, 0.01     # Table 4.1 (b: errata)
J = 5e-5 + 50e-3 / 16**2
K_m = K_T / (R_a * b_visc + K_T * K_b)              # (3.41), rad/(V s)
T_m = R_a * J / (R_a * b_visc + K_T * K_b)          # (3.41), s

PENDULUM_WIRES = {"x": "x", "x_dot": "x_dot", "theta": "theta", "theta_dot": "theta_dot"}
MOTOR_ANGLE_WIRES = {"y": "flange.phi", "y_dot": "flange.w"}


def closed_loop(plant, controller, to_controller: Mapping[str, str],
                to_plant: Mapping[str, str],
                external: Mapping[str, float | Callable] | None = None,
                plant_parameters=None, controller_parameters=None) -> dict:
    """ODE of plant + controller: controller inputs from plant outputs (``to_controller``) or
    ``external`` constants / functions of time, plant inputs from controller outputs."""
    external = external or {}
    t = ca.SX.sym("t")
    nxp = plant.x.numel()
    x = ca.SX.sym("x", nxp + controller.x.numel())
    xp, xc = x[:nxp], x[nxp:]
    pp = plant.parameter_vector(plant_parameters)
    pc = controller.parameter_vector(controller_parameters)
    zp, zc = plant.discrete_start_vector(), controller.discrete_start_vector()
    assert not any(plant.feedthrough[src] for src in to_controller.values())
    yp = plant.functions["output"](t, xp, zp, plant.input_vector(), pp)

    def source(var):
        if var.name in to_controller:
            return yp[plant.index("outputs", to_controller[var.name])]
        spec = external.get(var.name, var.start)
        return spec(t) if callable(spec) else spec

    uc = ca.vertcat(*[source(v) for v in controller.inputs])
    yc = controller.functions["output"](t, xc, zc, uc, pc)
    up = ca.vertcat(*[yc[controller.index("outputs", to_plant[v.name])] if v.name in to_plant
                      else v.start for v in plant.inputs])
    ode = ca.vertcat(plant.functions["ode"](t, xp, zp, up, pp),
                     controller.functions["ode"](t, xc, zc, uc, pc))
    return {"t": t, "x": x, "ode": ode, "controller": yc,
            "states": plant.names("states") + controller.names("states"),
            "x0": np.concatenate([plant.start_vector(), controller.start_vector()])}


def start(loop, **values: float) -> np.ndarray:
    """The loop's start state with some states (by name) replaced."""
    x0 = loop["x0"].copy()
    for name, value in values.items():
        x0[loop["states"].index(name)] = value
    return x0


def cvodes(loop, x0, times):
    """States at ``times`` (rows: states), integrated by CVODES."""
    dae = {"x": loop["x"], "t": loop["t"], "ode": loop["ode"]}
    F = ca.integrator("loop", "cvodes", dae, 0.0, list(times[1:]),
                      {"abstol": 1e-10, "reltol": 1e-8, "max_num_steps": 100000})
    return np.hstack([np.reshape(x0, (-1, 1)), np.array(F(x0=x0)["xf"])])


def rk4(loop, x0, dt, stop, every):
    """Fixed-step RK4 of the loop, for relay laws; returns (times, states every ``every``)."""
    f = ca.Function("f", [loop["t"], loop["x"]], [loop["ode"]])
    xa = ca.SX.sym("xa", loop["x"].numel() + 1)  # time is the first entry
    tk, xk = xa[0], xa[1:]
    k1 = f(tk, xk)
    k2 = f(tk + dt / 2, xk + dt / 2 * k1)
    k3 = f(tk + dt / 2, xk + dt / 2 * k2)
    k4 = f(tk + dt, xk + dt * k3)
    step = ca.Function("step", [xa], [ca.vertcat(tk + dt, xk + dt / 6 * (k1 + 2 * k2 + 2 * k3
                                                                        + k4))])
    burst = step.mapaccum("burst", every)
    sample = ca.Function("sample", [xa], [burst(xa)[:, -1]])
    run = sample.mapaccum("run", int(round(stop / (dt * every))))
    first = np.concatenate([[0.0], x0]).reshape(-1, 1)
    out = np.hstack([first, np.array(run(first))])
    return out[0], out[1:]


def controller_output(loop, name, controller, t, x):
    """A controller output along a trajectory (columns of x)."""
    fun = ca.Function("y", [loop["t"], loop["x"]], [loop["controller"]])
    i = controller.index("outputs", name)
    return np.array([float(fun(tk, x[:, k])[i]) for k, tk in enumerate(t)])


def loop_jacobian(loop):
    A = ca.Function("A", [loop["t"], loop["x"]], [ca.jacobian(loop["ode"], loop["x"])])
    return np.array(A(0.0, np.zeros(loop["x"].numel())))


def pendulum_state_matrix(k1, k3, k2, k4):
    """(C.10)-(C.11) with u = k1 x + k3 x_dot + k2 theta + k4 theta_dot, by hand."""
    open_loop = np.array([[0, 1, 0, 0], [0, 0, -m * g / M, 0], [0, 0, 0, 1],
                          [0, 0, (M + m) * g / (M * l), 0]])
    force_in = np.array([0, 1 / M, 0, -1 / (M * l)])
    return open_loop + np.outer(force_in, [k1, k3, k2, k4])


def pendulum_loop(plant_level, controller_level, parameters=None):
    plant = registry.create("cart_pendulum", plant_level)
    controller = registry.create("pendulum_controller", controller_level)
    loop = closed_loop(plant, controller, PENDULUM_WIRES, {"force": "force"},
                       controller_parameters=parameters)
    return loop, controller


# ---------------------------------------------------------------- pendulum
def test_linear_pendulum_with_the_pd_law_5_43_is_stable():
    loop, _ = pendulum_loop("linear", "pd")
    A = loop_jacobian(loop)
    np.testing.assert_allclose(A, pendulum_state_matrix(163.1, 73.4, 298.15, 60.7), atol=1e-9)
    poles = np.linalg.eigvals(A)
    assert np.all(poles.real < 0)
    dominant = poles[np.argmax(poles.real)]
    # 5.5.2: poles placed for a 2 s settling time (4 / sigma) and damping ratio 0.5
    assert 4 / -dominant.real == pytest.approx(2.0, rel=0.01)
    assert -dominant.real / abs(dominant) == pytest.approx(0.5, rel=0.01)


def test_proportional_law_5_27_is_only_critically_stable():
    loop, _ = pendulum_loop("linear", "p")
    A = loop_jacobian(loop)
    np.testing.assert_allclose(A, pendulum_state_matrix(0.49, 0, 103.6, 0), atol=1e-9)
    np.testing.assert_allclose(np.linalg.eigvals(A).real, 0.0, atol=1e-9)
    # below k2 = (M + m) g = 20.6 N/rad the pendulum falls (5.3.2)
    weak, _ = pendulum_loop("linear", "p", {"k1": 0.0, "k2": 0.95 * (M + m) * g})
    assert np.max(np.linalg.eigvals(loop_jacobian(weak)).real) > 0.5


def test_nonlinear_pendulum_recovers_with_the_pd_law():
    loop, _ = pendulum_loop("nonlinear", "pd")
    x = cvodes(loop, start(loop, pendulum_angle=-0.1), np.linspace(0, 10, 101))
    assert np.max(np.abs(x[:, -1])) < 1e-4
    assert np.max(np.abs(x[2])) == pytest.approx(0.1)  # it did start at -0.1 rad


@pytest.mark.parametrize("level", ["smc_decoupled", "smc_hyper", "smc_pure_inertial"])
def test_sliding_mode_controllers_absorb_the_pendulum_energy(level):
    """5.3.2: from theta = -0.1 rad the relay SMCs bring the nonlinear pendulum close to the
    upright, while the proportional law with the same gains keeps it swinging."""
    loop, controller = pendulum_loop("nonlinear", level, {"phi": 0.0})
    t, x = rk4(loop, start(loop, pendulum_angle=-0.1), 1e-4, 10.0, 100)
    late = t >= 5.0
    assert np.max(np.abs(x[2][late])) < 0.01
    assert np.max(np.abs(x[0])) < 0.5  # the cart stays near its start
    if level == "smc_hyper":
        force = controller_output(loop, "force", controller, t, x)
        np.testing.assert_allclose(np.abs(force), 90.0)  # a pure +-v relay (5.30)
    p_loop, _ = pendulum_loop("nonlinear", "p")
    p_t, p_x = rk4(p_loop, start(p_loop, pendulum_angle=-0.1), 1e-4, 10.0, 100)
    assert np.max(np.abs(p_x[2][p_t >= 5.0])) > 0.09


# ---------------------------------------------------------------- motor position (4.8-4.9)
def motor_position_loop(level, r, parameters=None, plant=None):
    plant = plant or registry.create("dc_motor", "first_order")
    controller = registry.create("position_controller", level)
    return closed_loop(plant, controller, MOTOR_ANGLE_WIRES, {"pin.v": "u"}, {"r": r},
                       controller_parameters=parameters)


def settling_time(t, y, target, band=0.02):
    outside = np.flatnonzero(np.abs(y - target) > band * abs(target))
    return t[outside[-1] + 1]


def test_motor_smc_slides_to_the_set_point_without_overshoot():
    """4.8.2: lambda = 110, k = +-218.9: no overshoot, faster than P with k = 17.16; on the
    surface the error decays as exp(-lambda t)."""
    r, lam = 20.0, 110.0
    t, x = rk4(motor_position_loop("smc", r), np.zeros(2), 1e-5, 0.5, 100)
    angle, speed = x
    assert np.max(angle) <= r * (1 + 1e-4)
    surface = lam * (r - angle) - speed
    on_surface = np.flatnonzero(np.abs(surface) < 1e-2 * lam * np.abs(r - angle) + 1e-9)
    reach = on_surface[0]
    assert 0.05 < t[reach] < 0.3  # a real reaching phase at the 24 V limit first
    k = reach + 20  # 20 ms later, still sliding
    assert (r - angle[k]) / (r - angle[reach]) == pytest.approx(np.exp(-lam * 0.02), rel=0.02)
    p_t, p_x = rk4(motor_position_loop("p", r), np.zeros(2), 1e-5, 0.5, 100)
    assert np.max(p_x[0]) > r * 1.03  # the P law overshoots
    assert settling_time(t, angle, r) < settling_time(p_t, p_x[0], r)


def test_mrac_gain_converges_to_the_model_matching_gain():
    """(4.51): from too low and too high initial gains K_c approaches the gain at which the P
    loop K_m K_c / (T_m s^2 + s + K_m K_c) equals the reference model: K_c = w_m^2 T_m / K_m."""
    w_m = 27.8
    matching = w_m**2 * T_m / K_m
    for initial in (0.5, 8.0):
        loop = motor_position_loop("mrac", 0.5)
        x = cvodes(loop, start(loop, K_c=initial), np.linspace(0, 1.0, 101))
        assert x[2, -1] == pytest.approx(matching, rel=0.05)
        assert abs(x[0, -1] - 0.5) < 1e-3


def test_smc_is_robust_to_the_plant_time_constant():
    """4.7, Fig 4.11: on G = 5.5/(a s^2 + s) the settling time of the SMC (k = +-5,
    lambda = 13) barely changes when a drops from 0.13 to 0.10, those of the proportional laws
    (k = 1, 2, 5) change by 10 % or more; the SMC is also the fastest and does not overshoot."""
    plant = registry.create("test_plant", "second_order")

    def settling(level, parameters, a):
        controller = registry.create("position_controller", level)
        loop = closed_loop(plant, controller, {"y": "y", "y_dot": "y_dot"}, {"u": "u"},
                           {"r": 1.0}, {"a": a}, parameters | {"u_max": 1e9})
        t, x = rk4(loop, np.zeros(2), 1e-4, 2.0, 10)
        output = 5.5 * x[0]  # y = K q
        assert np.max(output) <= 1.0 + 1e-3 or level == "p"
        return settling_time(t, output, 1.0)

    def change(level, parameters):
        nominal, varied = settling(level, parameters, 0.13), settling(level, parameters, 0.10)
        return nominal, abs(varied - nominal) / nominal

    smc_time, smc_change = change("smc", {"lambda": 13.0, "eta": 5.0})
    assert smc_change < 0.05
    for kp in (1.0, 2.0, 5.0):
        p_time, p_change = change("p", {"kp": kp})
        assert p_change > 0.1
        assert smc_time < p_time


# ---------------------------------------------------------------- speed loop
def speed_loop(level, w_ref, load=0.0):
    motor = registry.create("dc_motor", "first_order").with_values({"flange.tau": load})
    controller = registry.create("speed_loop", level)
    return closed_loop(motor, controller, {"w": "flange.w"}, {"pin.v": "v"}, {"w_ref": w_ref})


@pytest.mark.parametrize("level", ["pi", "smc"])
def test_speed_loop_tracks_a_step_on_the_first_order_motor(level):
    loop = speed_loop(level, 100.0)
    t, x = rk4(loop, loop["x0"], 1e-5, 0.3, 100)
    speed = x[1]
    assert abs(speed[-1] - 100.0) < 0.05
    assert np.max(speed) < 100.0 * 1.05
    voltage = controller_output(loop, "v", registry.create("speed_loop", level), t, x)
    assert np.max(np.abs(voltage)) <= 24.0 + 1e-12
    # steady state: the voltage that holds 100 rad/s against the motor's own friction
    assert voltage[-1] == pytest.approx(100.0 / K_m, rel=1e-3)


def test_pi_speed_loop_does_not_wind_up_at_the_voltage_limit():
    """An unreachable set-point (300 rad/s > 24 V K_m = 154 rad/s) for 0.5 s, then 50 rad/s:
    the loop recovers at once. A wound-up integrator (about 0.5 s * 146 rad/s * ki = 730 V)
    would hold the voltage at +24 V for most of a second."""
    loop = speed_loop("pi", lambda t: ca.if_else(t < 0.5, 300.0, 50.0))
    t, x = rk4(loop, loop["x0"], 1e-5, 1.0, 100)
    speed = x[1]
    at_switch = np.argmin(np.abs(t - 0.5))
    assert speed[at_switch] == pytest.approx(24.0 * K_m, rel=1e-3)  # saturated at full speed
    assert np.all(np.abs(speed[t >= 0.7] - 50.0) < 0.5)


def test_smc_speed_loop_keeps_a_loaded_motor_inside_the_boundary_layer():
    """With a load torque tau the feed-forward w_ref / K_m is short by R_a tau / K_T volts; the
    switching term eta e / phi (inside the layer) and the lower back-EMF make it up:
    e (eta / phi + 1 / K_m) = R_a tau / K_T, an error well inside the boundary layer."""
    tau, phi, eta = 0.1, 5.0, 24.0
    loop = speed_loop("smc", 100.0, load=tau)
    _, x = rk4(loop, loop["x0"], 1e-5, 0.3, 100)
    error = 100.0 - x[1, -1]
    assert error == pytest.approx(R_a * tau / K_T / (eta / phi + 1 / K_m), rel=1e-3)
    assert error < 0.1 * phi


# ---------------------------------------------------------------- path controller
def lagged_unicycle():
    """Test plant: a vehicle on a straight path along +x at speed V, its yaw rate following the
    command through a first-order lag (the drive); outputs the path errors of the contract."""
    b = BlockBuilder("unicycle", "lagged", "test vehicle for the path controller")
    V = b.parameter("V", "m/s", 0.8, "speed")
    lag = b.parameter("tau", "s", 0.05, "yaw-rate lag of the drive")
    command = b.input("yaw_rate_cmd", "rad/s", 0.0, "yaw-rate command")
    y = b.state("y_pos", "m", 0.0, "lateral position, the path is y = 0")
    heading = b.state("heading", "rad", 0.0, "heading from +x")
    yaw_rate = b.state("yaw", "rad/s", 0.0, "yaw rate")
    b.der(y, V * ca.sin(heading))
    b.der(heading, yaw_rate)
    b.der(yaw_rate, (command - yaw_rate) / lag)
    # the path (the x axis) seen from the vehicle: to its left when y < 0
    b.output("e_p", "m", -y * ca.cos(heading), "lateral offset of the path")
    b.output("e_theta", "rad", -heading, "path heading minus vehicle heading")
    b.output("e_p_dot", "m/s", -V * ca.sin(heading) * ca.cos(heading) + y * ca.sin(heading)
             * yaw_rate, "rate of e_p")
    b.output("e_theta_dot", "rad/s", -yaw_rate, "rate of e_theta")
    return b.build()


@pytest.mark.parametrize("level", ["p", "smc_decoupled", "smc_hyper"])
def test_path_controllers_bring_the_vehicle_onto_a_straight_path(level):
    """Sign conventions of the contract in a loop: from 0.1 m right of the path every level
    steers onto it (the hyper level slowly: on s = 0 with e_p_dot ~ V e_theta the remaining
    motion has a slow pole near -lambda1 V / (V + lambda2), about -0.08 1/s)."""
    plant = lagged_unicycle()
    controller = registry.create("path_controller", level)
    wires = {name: name for name in ("e_p", "e_theta", "e_p_dot", "e_theta_dot")}
    loop = closed_loop(plant, controller, wires, {"yaw_rate_cmd": "yaw_rate_cmd"})
    x = cvodes(loop, start(loop, y_pos=0.1), np.linspace(0, 60, 61))
    assert abs(x[0, -1]) < 5e-3 and abs(x[1, -1]) < 5e-3
    assert np.max(np.abs(x[0])) <= 0.1 + 1e-9  # it heads towards the path from the start
