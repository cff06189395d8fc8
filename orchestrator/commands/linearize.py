"""``smcosim linearize SCENARIO.yaml``: A, B, C, D, poles and damping of a system or component.

What is linearised:

* default: the scenario's composed system (symbolic blocks, fused into one CasADi model by
  :func:`orchestrator.stepping.fusion.fuse`), inputs = its unconnected inputs;
* ``--component NAME``: that component alone, open loop (a block: CasADi Jacobians; an FMU:
  :mod:`orchestrator.design.fmu_linearization`, FMI 2/3 directional derivatives or central
  differences), at its start values;
* ``--input SIG [--output SIG ...]``: the closed loop between two points: a perturbation
  added to the signal SIG (a component output, e.g. controller.u) where it enters its
  connections, to the outputs named (default: all).

A system with FMU components (which the fusion cannot take) is linearised from its
components' own linearisations at their start values, joined through the connections
(:func:`orchestrator.design.linearization.interconnected_state_space`).

Operating point: ``--at equilibrium`` (default) starts from the start values; when they are not
an equilibrium the report says so and how far (|der(x)| there), the nearest equilibrium is
sought by least squares on der(x) = 0 and its distance and residual are reported (a failed
search says that the point is not an equilibrium). ``--at time [--time T]`` linearises at the
state the fused model (fixed-step RK4, the scenario's step) reaches at T s (0 < T <= stop).
A loop with sampled components (a sampled controller holding its output between samples) is
linearised in discrete time: the Jacobian of its one-period map with zero-order hold, at a fixed
point of the map (or the ``--at time`` state), with its poles in z and their s-plane equivalents
ln(z)/T (:mod:`orchestrator.design.sampled_linearization`); ``--root-locus`` and ``--input`` are
refused for such loops. ``--case`` picks a matrix case; ``--set`` overrides are applied after the case's own overrides
(a key both set is reported). ``--root-locus PARAM --range a:b [--points N]`` sweeps one
parameter and reports the stability boundaries. Writes linearization.json (and
root_locus.png) to ``--out``.
"""
from __future__ import annotations

import argparse
import contextlib
import math
import pathlib
import sys
from typing import TYPE_CHECKING, Iterator

from models.errors import InputError
from orchestrator.commands.scenario_args import add_scenario_arguments, load_from_args

if TYPE_CHECKING:
    import numpy as np

HELP = "linearise the composed system, one component, or the loop between two signals"
MAX_POINTS = 10000
INTERCONNECTED = "none: components linearised alone at their start values"
FMU_START = "none: an FMU is linearised at its initialised start point"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the command."""
    add_scenario_arguments(parser)
    parser.add_argument("--at", default="equilibrium", choices=["equilibrium", "time"],
                        help="operating point: the (nearest) equilibrium, or the state reached "
                             "at --time")
    parser.add_argument("--time", type=float, default=None,
                        help="with --at time: the instant in s (default: the stop time)")
    parser.add_argument("--case", help="a case of the scenario's matrix (\"row / column\"); "
                                       "default: the scenario without matrix overrides")
    parser.add_argument("--component", help="linearise this component alone (open loop)")
    parser.add_argument("--input", dest="input_point", metavar="SIG",
                        help="closed loop from a perturbation added to this component output "
                             "(e.g. controller.u)")
    parser.add_argument("--output", dest="output_points", metavar="SIG", action="append",
                        default=[], help="output signal of the linearisation (repeatable)")
    parser.add_argument("--root-locus", metavar="PARAM",
                        help="parameter to sweep, e.g. controller.k2")
    parser.add_argument("--range", metavar="A:B", help="sweep range of --root-locus")
    parser.add_argument("--points", type=int, default=201,
                        help=f"sweep points (default 201, 2 to {MAX_POINTS})")
    parser.add_argument("--out", help="output folder (default build/linearize/<scenario>)")


def _range(text: str | None) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in (text or "").split(":"))
    except ValueError:
        raise InputError(f"--range: expected A:B with two numbers, got '{text}'") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or not hi > lo:
        raise InputError(f"--range: the end {hi} must be above the start {lo} (finite)")
    return lo, hi


def equilibrium(rate, x0: np.ndarray, tol: float = 1e-9, settled=None) -> dict:
    """The start state if der(x) = 0 there, else the nearest equilibrium (least squares,
    bounded work); when that search stalls (a saturated law has a flat residual) and
    ``settled`` is given, the search restarts from ``settled()`` (the state the run reaches
    at its stop time). Returns the point and how far the start is from being an equilibrium."""
    import numpy as np
    from scipy.optimize import least_squares

    x0 = np.asarray(x0, dtype=float)
    start = float(np.max(np.abs(rate(x0)), initial=0.0))

    def search(x: np.ndarray) -> tuple[np.ndarray, float]:
        if x.size and float(np.max(np.abs(rate(x)))) > tol:
            x = least_squares(rate, x, xtol=1e-14, ftol=1e-14, gtol=1e-14,
                              max_nfev=200 * (x.size + 1)).x
        return x, float(np.max(np.abs(rate(x)), initial=0.0))

    x, residual = search(x0)
    found = lambda r: r <= max(tol, 1e-9 * max(1.0, start))  # noqa: E731
    how = "least squares from the start"
    if not found(residual) and settled is not None:
        x, residual = search(np.asarray(settled(), dtype=float))
        how = "least squares from the state at the stop time"
    return {"x": x, "start_residual": start, "equilibrium_residual": residual,
            "distance": float(np.linalg.norm(x - x0)), "start_is_equilibrium": start <= tol,
            "equilibrium_found": found(residual), "search": how}


def describe_point(point: dict) -> str:
    """One line on the operating point."""
    verdict = "an equilibrium" if point["start_is_equilibrium"] else "NOT an equilibrium"
    if point.get("search") == INTERCONNECTED:
        return (f"each component at its own start values and start inputs (the connected "
                f"values are not iterated), {verdict} (max |der(x)| there = "
                f"{point['start_residual']:.3g})")
    if point.get("search") == FMU_START:
        return (f"the FMU's initialised start point, {verdict} (|der(x)| = "
                f"{point['start_residual']:.3g} there; an FMU's equilibrium is not searched), "
                f"by {point['method']}")
    if "time" in point:  # --at time: the state the trajectory reaches, no search
        return (f"linearised at the state reached at t = {point['time']:g} s, {verdict} "
                f"(|der(x)| = {point['start_residual']:.3g} there; no equilibrium is "
                "searched along the trajectory)")
    if point["start_is_equilibrium"]:
        return f"the start point is an equilibrium (|der(x)| = {point['start_residual']:.3g})"
    text = (f"the start point is NOT an equilibrium (|der(x)| = "
            f"{point['start_residual']:.3g} there)")
    if point["equilibrium_found"]:
        return (text + f"; linearised at an equilibrium ({point.get('search', '')}) at "
                       f"distance {point['distance']:.4g} from it (residual "
                       f"{point['equilibrium_residual']:.3g})")
    return (text + f"; no equilibrium found nearby: linearised at the point least squares "
                   f"reached (distance {point['distance']:.4g}, |der(x)| = "
                   f"{point['equilibrium_residual']:.3g}), NOT an equilibrium")


def select_case(scenario, label: str | None, overrides: list[str] | None = None):
    """The scenario of one matrix case by label (None: the scenario itself) with the ``--set``
    ``overrides`` applied after the case's own; returns (scenario, keys both set)."""
    from orchestrator.scenarios.schema import apply_overrides, cases, parse_override

    if label is None:
        return scenario, []
    found = {" / ".join(p for p in (r, c) if p): (r, c, s) for r, c, s in cases(scenario)}
    if label not in found:
        raise InputError(f"--case '{label}': no such case; the cases are {list(found)}")
    row, col, case = found[label]
    mine = {**scenario.matrix.rows.get(row, {}), **scenario.matrix.columns.get(col, {})}
    again, both = {}, []
    for text in overrides or []:
        segments, value = parse_override(text)
        key = ".".join(segments)
        if key.startswith("matrix") or key.startswith("expectations"):
            continue
        again[key] = value
        both += [key for k in mine if key == k or key.startswith(k + ".")
                 or k.startswith(key + ".")]
    return (apply_overrides(case, again) if again else case), sorted(set(both))


def _fused_equilibrium(fused, scenario) -> dict:
    """The (nearest) equilibrium of a fused system, with the stop-time state as fallback."""
    import numpy as np

    exp = scenario.experiment

    def settled() -> np.ndarray:
        ref = fused.simulate(exp.stop, exp.step, method="rk4", substeps=1, signals=[])
        return np.array(ref.metadata["final_state"])

    return equilibrium(lambda x: np.array(fused.f(0.0, x, fused.z0, fused.u0,
                                                  fused.p0).full()).ravel(),
                       fused.x0, settled=settled)


def _along_trajectory(fused, scenario, at_time: float | None):
    """State space at the state reached at ``at_time`` s; residual = |der(x)| there. Also
    returns the operating point (t, x, z)."""
    import numpy as np

    from models.design.linearize import StateSpace

    exp = scenario.experiment
    t = exp.stop if at_time is None else at_time
    if not 0 < t <= exp.stop:
        raise InputError(f"--time: {t} s is outside (0, {exp.stop}] s, the scenario's "
                         "experiment.stop (the trajectory is not simulated beyond it)")
    print(f"linearize: simulating the trajectory to t = {t:g} s (fixed-step RK4 at "
          f"{exp.step:g} s)", file=sys.stderr, flush=True)  # a long one says what it does
    ref = fused.simulate(t, exp.step, method="rk4", substeps=1, signals=[])
    x = np.array(ref.metadata["final_state"])
    z = np.array(ref.metadata["final_discrete_state"])
    A, B, C, D = fused.linearize(x=x, z=z, t=t)
    rate = np.array(fused.f(t, x, z, fused.u0, fused.p0).full()).ravel()
    ss = StateSpace(A, B, C, D, tuple(fused.state_names), tuple(fused.input_names),
                    tuple(fused.output_names))
    residual = float(np.max(np.abs(rate), initial=0.0))
    return ss, {"time": t, "start_residual": residual, "equilibrium_residual": residual,
                "distance": 0.0, "start_is_equilibrium": residual <= 1e-9,
                "equilibrium_found": False}, (t, x, z)


def _component(scenario, sources, folder: pathlib.Path, name: str, at: str):
    """One component alone: a block by its Jacobians, an FMU numerically."""
    import casadi as ca
    import numpy as np

    from models import registry
    from models.design.linearize import StateSpace, linearize
    from orchestrator.scenarios.build import block_options, located

    if name not in scenario.components:
        raise InputError(f"--component '{name}': no such component; the components are "
                         f"{list(scenario.components)}")
    comp = scenario.components[name]
    if at == "time":
        raise InputError("--component linearises the component alone at its start values; "
                         "--at time needs the composed system (drop --component)")
    if comp.fmu is not None:
        from orchestrator.design.fmu_linearization import linearize_fmu

        path = pathlib.Path(comp.fmu)
        with located(sources, ("components", name)):  # e.g. a value the FMU cannot take
            lin = linearize_fmu(path if path.is_absolute() else folder / path,
                                parameters=comp.parameters, start=comp.start,
                                at=("components", name))
        ss = StateSpace(lin.A, lin.B, lin.C, lin.D, lin.states, lin.inputs, lin.outputs)
        r = lin.residual
        return ss, {"start_residual": r, "equilibrium_residual": r, "distance": 0.0,
                    "start_is_equilibrium": r <= 1e-9, "equilibrium_found": r <= 1e-9,
                    "search": FMU_START, "method": lin.method}
    block = registry.create(comp.block, comp.level, **block_options(comp, folder)).with_values(
        dict(comp.parameters) | dict(comp.start))
    ss0 = linearize(block)
    f = ca.Function("f", [block.x], [ca.substitute(
        block.ode, ca.vertcat(block.t, block.z, block.u, block.p),
        ca.vertcat(0.0, block.discrete_start_vector(), block.input_vector(),
                   block.parameter_vector()))])
    point = equilibrium(lambda x: np.array(f(x).full()).ravel(), block.start_vector())
    ss = linearize(block, at=dict(zip(block.names("states"), point.pop("x"))))
    return StateSpace(ss.A, ss.B, ss.C, ss.D, ss0.states, ss0.inputs, ss0.outputs), point


def _between_points(scenario, sources, folder, signal: str, outputs: list[str]):
    """The closed loop from a perturbation d added to ``signal`` where it enters its
    connections (u_target = scale (signal + d)) to ``outputs``."""
    import numpy as np

    from models.design.linearize import StateSpace
    from orchestrator.scenarios.build import build_system
    from orchestrator.scenarios.schema import apply_overrides
    from orchestrator.stepping.fusion import fuse

    fused = fuse(build_system(scenario, sources, folder))
    if fused.updates:
        raise InputError(f"--input: the loop has sampled components "
                         f"({', '.join(u.component for u in fused.updates)}): a continuous "
                         f"loop between two points does not describe it; drop --input for "
                         f"the loop's discrete-time poles at the sample period")
    point = _fused_equilibrium(fused, scenario)
    x = point.pop("x")
    cut = [c for c in scenario.connections if c.source == signal]
    if not cut:
        raise InputError(f"--input '{signal}': no connection starts at it; give a component "
                         "output that drives other components (e.g. controller.u)")
    opened = apply_overrides(scenario, {"connections": [
        c.model_dump(by_alias=True, exclude_none=True) for c in scenario.connections
        if c.source != signal]})
    o = fuse(build_system(opened, None, folder))
    names = outputs or [n for n in o.output_names if n != signal]
    for n in names + [signal]:
        if n not in o.output_names:
            raise InputError(f"--output '{n}': not a signal of the system; signals are "
                             f"{o.output_names}")
    order = [o.state_names.index(s) for s in fused.state_names]
    x_o = np.empty_like(x)
    x_o[order] = x
    A, B, C, D = o.linearize(x=x_o, outputs=[signal] + names)
    b = np.zeros((A.shape[0], 1))
    d = np.zeros((len(names), 1))
    for c in cut:
        scale = 1.0 if c.scale is None else c.scale
        if c.scale is None and o.units.get(c.source) != o.units.get(c.target):
            raise InputError(f"--input '{signal}': the connection to {c.target} converts "
                             f"units ({o.units.get(c.source)} -> {o.units.get(c.target)}); "
                             "give it an explicit 'scale'")
        j = o.input_names.index(c.target)
        if D[0, j] != 0:
            raise InputError(f"--input '{signal}' depends directly on {c.target}: an "
                             "algebraic loop")
        b += scale * B[:, [j]]
        d += scale * D[1:, [j]]
    A_cl = A[np.ix_(order, order)] + b[order] @ C[[0]][:, order]
    C_cl = C[1:][:, order] + d @ C[[0]][:, order]
    ss = StateSpace(A_cl, b[order], C_cl, d, tuple(fused.state_names), (signal,),
                    tuple(names))
    return ss, point, fused, (0.0, x, fused.z0)


@contextlib.contextmanager
def _out_folder(args: argparse.Namespace, scenario) -> Iterator[pathlib.Path]:
    """The ``--out`` folder, locked while the files are written (another command writing
    there: exit code 2); a root locus of an earlier run that this one does not draw goes."""
    from orchestrator.output.outputs import OutputLock

    out = pathlib.Path(args.out or pathlib.Path("build") / "linearize" / scenario.name)
    with OutputLock(out, "--out") as lock:
        if not args.root_locus:
            lock.manifest.remove_own(out, ["root_locus.png"])
        yield out


def _sampled_loop(fused, scenario, args: argparse.Namespace) -> int:
    """A loop with sampled components: the discrete-time linearisation of its one-period map
    (zero-order hold) at a fixed point of the map (``--at equilibrium``) or at the state the
    trajectory reaches at ``--time`` (a sample instant), with its poles in z and their
    s-plane equivalents (:mod:`orchestrator.design.sampled_linearization`)."""
    import numpy as np

    from models.strict_json import write_json
    from orchestrator.design.sampled_linearization import fixed_point, linearize_sampled

    names = ", ".join(f"{u.component} (T = {u.period:g} s)" for u in fused.updates)
    if args.root_locus:
        raise InputError(f"--root-locus: the loop has sampled components ({names}); the "
                         f"locus of its discrete-time poles is not computed; linearise it "
                         f"without --root-locus, once per gain (--set)")
    exp = scenario.experiment
    if args.at == "time":
        _, point, (t, x, z) = _along_trajectory(fused, scenario, args.time)
        residual = None
    else:
        t = 0.0
        x, z, residual = fixed_point(fused, exp.step, fused.x0, fused.z0)
        if residual > 1e-9:  # e.g. a saturated law at the start: from where the run settles
            ref = fused.simulate(exp.stop, exp.step, method="rk4", substeps=1, signals=[])
            x, z, residual = fixed_point(fused, exp.step, np.array(ref.metadata["final_state"]),
                                         np.array(ref.metadata["final_discrete_state"]))
    lin = linearize_sampled(fused, x, z, t, exp.step)
    found = residual is not None and residual <= 1e-9 * max(1.0, float(np.max(np.abs(
        np.concatenate([x, z])), initial=0.0)))
    where = (f"at the state reached at t = {t:g} s (one-period map residual "
             f"{lin.residual:.3g})" if residual is None else
             f"at a fixed point of the one-period map (residual {residual:.3g})" if found else
             f"NOT at a fixed point: the search stopped at residual {residual:.3g}")
    print(f"{scenario.name}: sampled-data loop, {len(lin.states)} states "
          f"({len(fused.state_names)} continuous, {len(fused.discrete_state_names)} "
          f"discrete), period T = {lin.period:g} s of {names}; {lin.verdict()}; {where}")
    print("  discrete-time linearisation with zero-order hold: poles in z and s = ln(z)/T")
    for pz, ps in zip(lin.poles_z(), lin.poles_s()):
        s_plane = "s -inf (a deadbeat mode)" if pz == 0 else f"s {ps.real:+.5g} {ps.imag:+.5g}j"
        print(f"  pole z {pz.real:+.6g} {pz.imag:+.6g}j  |z| {abs(pz):.6g}  ->  {s_plane}")
    with _out_folder(args, scenario) as out:
        write_json(out / "linearization.json", lin.describe() | {
            "operating_point": where, "fixed_point_residual": residual,
            "note": "the continuous A with the controller's held outputs frozen is the "
                    "open-loop plant's, not the loop's; these poles include the sampled "
                    "controller"})
    print(f"  written {out / 'linearization.json'}")
    return 0


def run(args: argparse.Namespace) -> int:
    """Linearise, print the poles, optionally sweep a gain."""
    import numpy as np

    from models.design.linearize import StateSpace
    from models.design.root_locus import classify, plot_root_locus
    from models.strict_json import write_json
    from orchestrator.design.linearization import fused_gain_sweep, interconnected_state_space
    from orchestrator.scenarios.build import build_system
    from orchestrator.stepping.fusion import fuse

    if args.time is not None and args.at != "time":
        raise InputError("--time goes with --at time")
    if args.range and not args.root_locus:
        raise InputError("--range needs --root-locus PARAM")
    if not 2 <= args.points <= MAX_POINTS:
        raise InputError(f"--points: {args.points} is outside 2..{MAX_POINTS} (the number of "
                         "gain values of --root-locus)")
    if args.output_points and not args.input_point:
        raise InputError("--output goes with --input SIG (the loop between two points)")
    if args.component and (args.input_point or args.root_locus):
        raise InputError("--component linearises one component alone; --input and "
                         "--root-locus act on the composed system")
    sweep_range = _range(args.range) if args.root_locus else None
    scenario, sources, folder = load_from_args(args)
    scenario, both = select_case(scenario, args.case, args.overrides)
    for key in both:
        print(f"note: --set {key} is also set by case '{args.case}'; the --set value is "
              "applied last", file=sys.stderr)
    fused = operating = None  # operating point (t, x, z) of a fused system
    if args.component:
        ss, point = _component(scenario, sources, folder, args.component, args.at)
    elif any(c.fmu for c in scenario.components.values()):
        if args.at == "time" or args.root_locus:
            raise InputError("a system with FMU components is linearised from its components' "
                             "linearisations at their start values; --at time and "
                             "--root-locus need an all-symbolic system")
        ss, r = interconnected_state_space(scenario, folder, args.input_point,
                                           args.output_points or None)
        point = {"start_residual": r, "equilibrium_residual": r, "distance": 0.0,
                 "start_is_equilibrium": r <= 1e-9, "equilibrium_found": r <= 1e-9,
                 "search": INTERCONNECTED}
    elif args.input_point:
        if args.at == "time":
            raise InputError("--input linearises at the (nearest) equilibrium; drop --at time")
        ss, point, fused, operating = _between_points(scenario, sources, folder, args.input_point,
                                           args.output_points)
    else:
        fused = fuse(build_system(scenario, sources, folder))
        if fused.updates:  # a sampled-data loop: its one-period map, not a continuous A
            return _sampled_loop(fused, scenario, args)
        if args.at == "time":
            ss, point, operating = _along_trajectory(fused, scenario, args.time)
        else:
            point = _fused_equilibrium(fused, scenario)
            operating = (0.0, point.pop("x"), fused.z0)
            A, B, C, D = fused.linearize(x=operating[1])
            ss = StateSpace(A, B, C, D, tuple(fused.state_names), tuple(fused.input_names),
                            tuple(fused.output_names))
    with _out_folder(args, scenario) as out:
        damping = ss.damping()
        result = ss.describe() | point | {
            "verdict": classify(ss.A) if ss.A.size else "no states",
            "damping": [{"pole": [d["pole"].real, d["pole"].imag], "wn": d["wn"],
                         "zeta": d["zeta"]} for d in damping]}
        what = args.component or (f"{args.input_point} -> {', '.join(ss.outputs)}"
                                  if args.input_point else scenario.name)
        print(f"{what}: {len(ss.states)} states, {result['verdict']}; {describe_point(point)}")
        for d in damping:
            zeta = "- (a pole at the origin)" if d["wn"] == 0 else f"{d['zeta']:.4g}"
            print(f"  pole {d['pole'].real:+.5g} {d['pole'].imag:+.5g}j  wn {d['wn']:.5g} rad/s  "
                  f"zeta {zeta}")
        if args.root_locus:
            lo, hi = sweep_range
            t, x, z = operating  # the point of the poles printed above
            locus = fused_gain_sweep(fused, args.root_locus, x=x, z=z, t=t).locus(
                np.linspace(lo, hi, args.points))
            title = (f"{scenario.name}{f', case {args.case}' if args.case else ''}: poles over "
                     f"{args.root_locus}")
            result["root_locus"] = locus.describe() | {"title": title, "values": [
                float(v) for v in locus.values], "poles": [[[float(p.real), float(p.imag)]
                                                            for p in row] for row in locus.poles]}
            result["root_locus"]["plot"] = plot_root_locus(locus, str(out / "root_locus.png"),
                                                           title)
            bounds = ", ".join(f"{b:.6g}" for b in locus.boundaries) or "none in the range"
            print(f"  stability boundaries of {args.root_locus}: {bounds}")
        write_json(out / "linearization.json", result)
        print(f"  written {out / 'linearization.json'}")
        return 0
