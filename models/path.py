"""The reference path of the TAGV (PRODUCT.md 4a) and the planar geometry shared by path users.

Block ``reference_path`` (pure algebraic, no states), two levels with one port interface:

* in ``pose.x``, ``pose.y`` [m], ``pose.theta`` [rad]: the pose whose target is wanted;
* out ``target.x``, ``target.y`` [m], ``target.theta`` [rad]: the point b of (6.2)/Fig. 6.2, a
  look-ahead arc length ahead of the pose's projection on the path, with the path tangent there;
* out ``error`` [m]: signed distance to the path, positive OUTSIDE (right of a left turn);
* out ``path.theta`` [rad]: path tangent heading at the projection;
* out ``path.curvature`` [1/m]: signed curvature d(theta)/ds of the path at the projection
  (left turns positive), the feed-forward of a path-following law (6.5).

Levels:

* ``circle``: radius R, entered tangentially at the origin heading +x and turning left, so the
  centre is (0, R) and error = (distance from the centre) - R (the metric of Table 6.1);
* ``line``: through the origin along +x; error = -y (positive to the right);
* sampled paths, shaped by the level's ``options`` (scenario key ``options``), tabulated at
  ``samples`` points along their arc length (:class:`PathTable`, :func:`path_table`):
  ``lane_change`` (a straight line with a cosine lane change), ``figure_eight`` (Bernoulli's
  lemniscate), ``waypoints`` (a polyline), ``spline`` (a smoothing cubic spline through
  points, scipy's ``splprep``) and ``table`` (points from a CSV file, as polyline or spline).
  The pose is projected on the segment that minimises distance^2 + w (1 - cos(heading
  difference)), w = (``heading_weight`` m)^2, so that at the crossing of a figure-eight the
  branch the vehicle drives along is kept.

Angles: the vehicle's heading grows without bound while it circles, so every heading output is
given on the branch (multiple of 2 pi) nearest to ``pose.theta``; differences such as
target.theta - pose.theta are then small and continuous.

The helpers work on floats, numpy arrays and CasADi symbols alike.
"""
from __future__ import annotations

from typing import NamedTuple

from dataclasses import dataclass
from typing import Sequence

import casadi as ca
import numpy as np

from models.block import POSITIVE, Block, BlockBuilder
from models.columns import read_table
from models.errors import InputError
from models.registry import register

LOOKAHEAD_DEFAULT = 1.0  # m; the thesis gives none. > V T* = 0.8 * 0.5 m so b is still ahead
CIRCLE_RADIUS_DEFAULT = 3.0  # m, the R = 3 m circle of Table 6.1


class _Ops(NamedTuple):
    sin: object
    cos: object
    atan2: object
    atan: object
    tan: object
    sqrt: object


_NUMPY = _Ops(np.sin, np.cos, np.arctan2, np.arctan, np.tan, np.sqrt)
_CASADI = _Ops(ca.sin, ca.cos, ca.atan2, ca.atan, ca.tan, ca.sqrt)


def is_casadi(*values) -> bool:
    """True when any of ``values`` is a CasADi matrix (SX, MX or DM)."""
    return any(isinstance(v, (ca.SX, ca.MX, ca.DM)) for v in values)


def math_ops(*values) -> _Ops:
    """The elementary functions fitting ``values``: CasADi's for CasADi types, else numpy's."""
    return _CASADI if is_casadi(*values) else _NUMPY


def wrap_angle(angle):
    """``angle`` mapped to (-pi, pi] rad."""
    m = math_ops(angle)
    return m.atan2(m.sin(angle), m.cos(angle))


def nearest_branch(angle, reference):
    """The value of ``angle`` (mod 2 pi) closest to ``reference`` [rad]."""
    return reference + wrap_angle(angle - reference)


def to_local(x, y, origin_x, origin_y, origin_theta):
    """World point (x, y) [m] in the frame at (origin_x, origin_y) with heading origin_theta."""
    m = math_ops(x, y, origin_x, origin_y, origin_theta)
    c, s = m.cos(origin_theta), m.sin(origin_theta)
    dx, dy = x - origin_x, y - origin_y
    return c * dx + s * dy, -s * dx + c * dy


def to_world(local_x, local_y, origin_x, origin_y, origin_theta):
    """Inverse of :func:`to_local`: a point of the frame (origin_x, origin_y, origin_theta)."""
    m = math_ops(local_x, local_y, origin_x, origin_y, origin_theta)
    c, s = m.cos(origin_theta), m.sin(origin_theta)
    return origin_x + c * local_x - s * local_y, origin_y + s * local_x + c * local_y


def circle_arc_angle(x, y, radius):
    """Arc angle psi [rad] in (-pi, pi] of the projection of (x, y) on the reference circle.

    The circle is entered at the origin heading +x turning left (centre (0, R)); psi = 0 at the
    origin, and psi is also the path tangent heading there.
    """
    return math_ops(x, y, radius).atan2(x, radius - y)


def circle_point(arc_angle, radius):
    """Point (x, y) [m] of the reference circle at arc angle ``arc_angle`` [rad]."""
    m = math_ops(arc_angle, radius)
    return radius * m.sin(arc_angle), radius * (1 - m.cos(arc_angle))


def circle_tracking_error(x, y, radius):
    """Signed distance [m] of (x, y) to the reference circle: |p - centre| - R, positive outside."""
    return math_ops(x, y, radius).sqrt(x**2 + (y - radius) ** 2) - radius


def circle_geometry(radius: float) -> tuple[float, float, float]:
    """(x_c, y_c, R) in m of the level ``circle``'s reference circle: centre (0, R), entered at
    the origin (the geometry of :func:`circle_tracking_error`)."""
    return 0.0, float(radius), float(radius)


def line_tracking_error(x, y):
    """Signed distance [m] of (x, y) to the reference line y = 0 along +x, positive to the right."""
    return -y


def _pose(b: BlockBuilder) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
    """Declare the pose inputs and the look-ahead parameter shared by both levels."""
    x = b.input("pose.x", "m", 0.0, "x of the pose whose target is wanted")
    y = b.input("pose.y", "m", 0.0, "y of the pose whose target is wanted")
    theta = b.input("pose.theta", "rad", 0.0, "heading of that pose (left turn positive)")
    lookahead = b.parameter(
        "lookahead", "m", LOOKAHEAD_DEFAULT,
        "arc length from the pose's projection to the target b (not given in the thesis; must "
        "exceed V T* so that b is still ahead when the delayed fix arrives)", min=0.0)
    return x, y, theta, lookahead


def _finish(b: BlockBuilder, target: tuple[ca.SX, ca.SX], target_theta: ca.SX,
             error: ca.SX, path_theta: ca.SX, curvature: ca.SX) -> Block:
    """Declare the outputs shared by all levels and build the block."""
    b.output("target.x", "m", target[0], "x of the look-ahead target b on the path")
    b.output("target.y", "m", target[1], "y of the look-ahead target b on the path")
    b.output("target.theta", "rad", target_theta,
             "path tangent heading at b, on the branch nearest to pose.theta")
    b.output("error", "m", error, "signed distance to the path, positive outside/right")
    b.output("path.theta", "rad", path_theta,
             "path tangent heading at the pose's projection, nearest branch to pose.theta")
    b.output("path.curvature", "1/m", curvature,
             "signed path curvature at the pose's projection (left positive), (6.5)")
    return b.build()


@register("reference_path", "circle", default=True)
def circle() -> Block:
    """Circle of radius R entered tangentially at the origin heading +x, turning left."""
    b = BlockBuilder("reference_path", "circle",
                     "circular reference path, centre (0, R), entered at the origin heading +x")
    x, y, theta, lookahead = _pose(b)
    radius = b.parameter("R", "m", CIRCLE_RADIUS_DEFAULT, "radius of the reference circle",
                         **POSITIVE)
    psi = circle_arc_angle(x, y, radius)
    path_theta = nearest_branch(psi, theta)
    advance = lookahead / radius
    return _finish(b, circle_point(psi + advance, radius), path_theta + advance,
                    circle_tracking_error(x, y, radius), path_theta, 1.0 / radius)


@register("reference_path", "line")
def line() -> Block:
    """Straight line through the origin along +x."""
    b = BlockBuilder("reference_path", "line", "straight reference path y = 0 along +x")
    x, y, theta, lookahead = _pose(b)
    path_theta = nearest_branch(ca.SX(0.0), theta)
    return _finish(b, (x + lookahead, ca.SX(0.0)), path_theta, line_tracking_error(x, y),
                    path_theta, ca.SX(0.0))


# ----------------------------------------------------------------------------- sampled paths
SAMPLES_DEFAULT = 100  # points along a sampled path (expression size grows linearly; the
#: error to the curve is corrected for the chords' sagitta, see _sampled_block)
HEADING_WEIGHT_DEFAULT = 0.5  # m; see the module docstring


@dataclass(frozen=True)
class PathTable:
    """A path tabulated along its arc length: ``s`` [m] (increasing from 0), points ``x``,
    ``y`` [m], tangent heading ``theta`` [rad] (continuous, unwrapped) and curvature
    ``kappa`` [1/m]; ``closed`` when the end joins the start (s wraps modulo the length);
    ``corners`` for a polyline, whose heading is constant on each segment (``theta[k]`` of
    the segment from point k) and turns at the points."""

    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    kappa: np.ndarray
    closed: bool = False
    corners: bool = False

    @property
    def length(self) -> float:
        """Arc length of the path in m."""
        return float(self.s[-1])


def _parametric(t: np.ndarray, xy: np.ndarray, d1: np.ndarray, d2: np.ndarray,
                closed: bool) -> PathTable:
    """A table from points ``xy`` (2, n) at parameter values ``t`` with first and second
    derivatives d/dt: theta = atan2(y', x'), kappa = (x' y'' - y' x'') / |r'|^3."""
    speed = np.hypot(d1[0], d1[1])
    if np.any(speed < 1e-12):
        raise InputError("path: the curve has a point of zero speed (repeated points?); its "
                         "heading is undefined there")
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(xy[0]), np.diff(xy[1])))])
    theta = np.unwrap(np.arctan2(d1[1], d1[0]))
    kappa = (d1[0] * d2[1] - d1[1] * d2[0]) / speed**3
    return PathTable(s, xy[0], xy[1], theta, kappa, closed)


def lane_change_table(width: float = 3.5, start: float = 5.0, length: float = 10.0,
                      end: float = 30.0, samples: int = SAMPLES_DEFAULT) -> PathTable:
    """Straight line along +x from the origin with a lane change of ``width`` m to the left
    (negative: right) between x = ``start`` and ``start + length`` m, to x = ``end`` m:
    y = width/2 (1 - cos(pi (x - start)/length)) inside the change (curvature continuous in
    heading, y'' jumps at the ends)."""
    if not (length > 0 and start >= 0 and end > start + length):
        raise InputError(f"lane_change: needs length > 0, start >= 0 and end > start + length"
                         f" (got start {start}, length {length}, end {end})")
    x = np.linspace(0.0, end, int(samples))
    x = np.union1d(x, [start, start + length])  # the ends of the change are vertices
    inside = (x > start) & (x < start + length)
    phase = np.pi * np.clip(x - start, 0.0, length) / length
    y = width / 2 * (1 - np.cos(phase))
    dy = np.where(inside, width * np.pi / (2 * length) * np.sin(phase), 0.0)
    ddy = np.where(inside, width * np.pi**2 / (2 * length**2) * np.cos(phase), 0.0)
    return _parametric(x, np.vstack([x, y]), np.vstack([np.ones_like(x), dy]),
                       np.vstack([np.zeros_like(x), ddy]), closed=False)


def figure_eight_table(a: float = 8.0, samples: int = SAMPLES_DEFAULT) -> PathTable:
    """Bernoulli's lemniscate r^2 = a^2 cos(2 phi), x = a cos t / (1 + sin^2 t),
    y = a sin t cos t / (1 + sin^2 t): a figure-eight of half-width ``a`` m through the origin
    (its crossing), curvature 3 r / a^2 (at most 3/a at the tips, 0 at the crossing). It is
    turned about the origin so that it leaves the origin heading +x into a left-turning lobe,
    like the circle; derivatives are CasADi's of the parametrisation."""
    if a <= 0:
        raise InputError(f"figure_eight: the half-width a must be > 0 m, got a = {a}")
    t = ca.SX.sym("t")
    r = ca.vertcat(a * ca.cos(t), a * ca.sin(t) * ca.cos(t)) / (1 + ca.sin(t) ** 2)
    d1 = ca.jacobian(r, t)
    curve = ca.Function("lemniscate", [t], [r, d1, ca.jacobian(d1, t)])
    ts = np.linspace(-np.pi / 2, 3 * np.pi / 2, int(samples) + 1)  # crossing to crossing
    xy, v, acc = (np.array(m) for m in curve.map(len(ts))(ts))
    turn = -np.arctan2(v[1, 0], v[0, 0])
    mirror = np.diag([1.0, 1.0 if (v[0, 0] * acc[1, 0] - v[1, 0] * acc[0, 0]) >= 0 else -1.0])
    rot = mirror @ np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]])
    xy[:, 0] = xy[:, -1] = 0.0  # the crossing exactly (cos(pi/2) is 6e-17)
    return _parametric(ts, rot @ xy, rot @ v, rot @ acc, closed=True)


def _points(points: Sequence[Sequence[float]], where: str, closed: bool = False) -> np.ndarray:
    """The [x, y] points [m] of a path as an (n, 2) array; of a ``closed`` path without a
    repeated closing point (a last point equal to the first is legal and dropped: the path
    closes itself). InputError for too few, non-finite or consecutive equal points."""
    try:
        pts = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{where}: points must be a list of [x, y] pairs in m") from None
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2 or not np.all(np.isfinite(pts)):
        raise InputError(f"{where}: points must be at least two finite [x, y] pairs in m, "
                         f"got shape {pts.shape}")
    if np.any(np.hypot(*np.diff(pts, axis=0).T) <= 0):
        raise InputError(f"{where}: two consecutive points are equal")
    if closed and np.array_equal(pts[0], pts[-1]):
        pts = pts[:-1]
    if closed and len(pts) < 3:
        raise InputError(f"{where}: a closed path needs at least three distinct points (two "
                         f"points make a line that doubles back on itself; leave out "
                         f"'closed' for the line through them), got {len(pts)}")
    return pts


def waypoints_table(points: Sequence[Sequence[float]] = ((0, 0), (5, 0), (10, 3), (15, 3)),
                    closed: bool = False) -> PathTable:
    """A polyline through ``points`` ([x, y] in m): straight segments, curvature 0 on each
    (the heading turns at the corners; use ``spline`` for a smooth path)."""
    pts = _points(points, "waypoints", closed)
    if closed:
        pts = np.vstack([pts, pts[:1]])
    heading = np.unwrap(np.arctan2(*np.diff(pts, axis=0).T[::-1]))
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    # each vertex carries the heading of the segment after it (the last: the one before)
    return PathTable(s, pts[:, 0], pts[:, 1], np.append(heading, heading[-1]),
                     np.zeros(len(pts)), closed, corners=True)


def spline_table(points: Sequence[Sequence[float]] = ((0, 0), (5, 0), (10, 3), (15, 3)),
                 smoothing: float = 0.0, closed: bool = False,
                 samples: int = SAMPLES_DEFAULT) -> PathTable:
    """A cubic smoothing spline through ``points`` (scipy ``splprep``; ``smoothing`` is its
    ``s``: 0 interpolates, larger values trade closeness for smoothness, in m^2), periodic
    when ``closed``; heading and curvature from the spline's derivatives."""
    from scipy.interpolate import splev, splprep
    pts = _points(points, "spline", closed)
    if closed:
        pts = np.vstack([pts, pts[:1]])
    degree = min(3, len(pts) - 1)
    try:
        tck, _ = splprep(pts.T, s=float(smoothing), k=degree, per=int(bool(closed)))
    except (ValueError, TypeError) as exc:
        raise InputError(f"spline: cannot fit the points ({exc})") from None
    u = np.linspace(0.0, 1.0, int(samples) + 1)
    xy, d1 = np.array(splev(u, tck)), np.array(splev(u, tck, der=1))
    d2 = np.array(splev(u, tck, der=2)) if degree > 1 else np.zeros_like(d1)
    return _parametric(u, xy, d1, d2, closed=bool(closed))


def table_points(file: str) -> np.ndarray:
    """[x, y] points [m] of a CSV file with columns ``x`` and ``y`` (a header row; units in
    the header, ``x [mm]``, are converted to m)."""
    table = read_table(file, f"path table {file}")
    columns = table.in_units({"x": "m", "y": "m"})
    return np.column_stack([columns["x"], columns["y"]])


def table_table(file: str = "", smoothing: float | None = None, closed: bool = False,
                samples: int = SAMPLES_DEFAULT) -> PathTable:
    """Points from a CSV file (:func:`table_points`): a polyline, or a smoothing spline when
    ``smoothing`` is given."""
    if not file:
        return waypoints_table()
    pts = table_points(file)
    if smoothing is None:
        return waypoints_table(pts, closed)
    return spline_table(pts, smoothing, closed, samples)


#: level -> function tabulating the path from the level's options
TABLES = {"lane_change": lane_change_table, "figure_eight": figure_eight_table,
          "waypoints": waypoints_table, "spline": spline_table, "table": table_table}


def path_table(level: str, **options) -> PathTable:
    """The table of a sampled reference-path level with its options (InputError if the
    options do not fit; ``heading_weight`` belongs to the block, not the table)."""
    options.pop("heading_weight", None)
    try:
        return TABLES[level](**options)
    except TypeError as exc:
        raise InputError(f"reference_path/{level}: options {options} do not fit ({exc})") \
            from None


def _ramp_sum(s: ca.SX, knots: np.ndarray, values: np.ndarray) -> ca.SX:
    """The piecewise-linear interpolant of ``values`` at ``knots`` evaluated at ``s``
    (held beyond both ends): v0 + sum_k slope_k clip(s - s_k, 0, ds_k)."""
    ds = np.diff(knots)
    slopes = np.diff(values) / ds
    expr = ca.SX(values[0])
    for k in np.flatnonzero(slopes):
        expr += slopes[k] * ca.fmin(ca.fmax(s - knots[k], 0.0), ds[k])
    return expr


def _step_sum(s: ca.SX, knots: np.ndarray, values: np.ndarray) -> ca.SX:
    """The piecewise-constant ``values[k]`` on [knots[k], knots[k+1]) evaluated at ``s``."""
    expr = ca.SX(values[0])
    for k in range(1, len(knots) - 1):
        expr += (values[k] - values[k - 1]) * (s >= knots[k])
    return expr


def _sampled_block(level: str, description: str, table: PathTable,
                   heading_weight: float) -> Block:
    """A reference_path level following ``table``."""
    b = BlockBuilder("reference_path", level, description)
    x, y, theta, lookahead = _pose(b)
    weight = b.constant("heading_weight", "m", heading_weight, "distance that weighs as "
                        "much as a heading difference of 1 rad in the projection") ** 2
    metre = b.constant("metre", "m", 1.0, "the unit of the table's numbers (x, y, s: m; "
                                          "curvature: 1/m)")
    best = None
    for k in range(len(table.s) - 1):  # projection on every segment, the cheapest kept
        ax, ay = table.x[k], table.y[k]
        dx, dy = table.x[k + 1] - ax, table.y[k + 1] - ay
        norm2 = dx * dx + dy * dy
        t = ca.fmin(ca.fmax(((x - ax) * dx + (y - ay) * dy) / (norm2 * metre), 0.0), 1.0)
        qx, qy = ax + t * dx * metre, ay + t * dy * metre
        seg = np.arctan2(dy, dx)
        cost = (x - qx) ** 2 + (y - qy) ** 2 + weight * (1 - ca.cos(theta - seg))
        side = (dx * (y - ay) - dy * (x - ax)) / np.sqrt(norm2)  # > 0: left of the path
        blend = 0.0 if table.corners else t  # a polyline's heading is its segment's
        ds = table.s[k + 1] - table.s[k]
        # the arc lies kappa/2 t (1 - t) ds^2 to the right of its chord (away from the
        # centre of curvature of a left turn): the error to the curve, not to the chord (to
        # second order; exact for a polyline, kappa = 0)
        bulge = 0.25 * (table.kappa[k] + table.kappa[k + 1]) * t * (1 - t) * ds**2 * metre
        values = [cost, (table.s[k] + t * ds) * metre,
                  -(side + bulge), table.theta[k] + blend * (table.theta[k + 1] - table.theta[k]),
                  (table.kappa[k] + t * (table.kappa[k + 1] - table.kappa[k])) / metre]
        best = values if best is None else [ca.if_else(cost < best[0], v, w)
                                            for v, w in zip(values, best)]
    _, s_proj, error, path_theta, kappa = best
    s_target = s_proj + lookahead
    if table.closed:
        s_target = s_target - table.length * ca.floor(s_target / table.length)
    target = (_ramp_sum(s_target, table.s, table.x), _ramp_sum(s_target, table.s, table.y))
    heading = _step_sum if table.corners else _ramp_sum
    target_theta = nearest_branch(heading(s_target / metre, table.s, table.theta), theta)
    return _finish(b, target, target_theta, error, nearest_branch(path_theta, theta), kappa)


def _sampled(level: str, description: str, options: dict) -> Block:
    """The block of a sampled level from its factory's options."""
    weight = float(options.get("heading_weight", HEADING_WEIGHT_DEFAULT))
    return _sampled_block(level, description, path_table(level, **options), weight)


#: sampled level -> its description (options of :data:`TABLES`' functions)
SAMPLED_LEVELS = {
    "lane_change": "straight path along +x with a cosine lane change (options width, start, "
                   "length, end in m)",
    "figure_eight": "figure-eight (Bernoulli's lemniscate) through the origin, leaving it "
                    "heading +x (option a: half-width in m)",
    "waypoints": "polyline through waypoints (options points [[x, y], ...] in m, closed)",
    "spline": "smoothing cubic spline through points (options points, smoothing in m^2, "
              "closed)",
    "table": "path through the points of a CSV file (options file, smoothing, closed)",
}


def _register_sampled(level: str, description: str) -> None:
    def factory(**options) -> Block:
        return _sampled(level, description, options)

    factory.__name__ = level
    factory.__doc__ = f"{description[0].upper()}{description[1:]} ({TABLES[level].__name__})."
    register("reference_path", level)(factory)


for _level, _description in SAMPLED_LEVELS.items():
    _register_sampled(_level, _description)
