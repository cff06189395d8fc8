"""Performance metrics of recorded responses (plain functions on arrays).

All functions take the time vector ``t`` (s, shape (n,)) and a signal ``y`` (shape (n,)).
Definitions (stated so the numbers can be checked by hand):

* rise time: first crossing of 90 % minus first crossing of 10 % of the step from y(0) to the
  reference (linear interpolation between samples);
* settling time: last time |y - r| > tolerance * |r - y(0)|, i.e. from then on y stays in the band;
* overshoot: max excursion beyond the reference, as a fraction of the step (0 when none);
* steady-state error: mean of r - y over the final ``window`` s;
* signed tracking error of a circle (Table 6.1): mean over the final window of
  (distance from the centre) - R, in mm, positive outside the path;
* convergence time: first time after which |error| stays below a band (region A of the figures);
* chattering: total variation of the control signal per second, TV(u)/T, in units of u per s;
* control effort: integral of |u| dt; energy: integral of u*v dt (or u^2 dt without v);
* fitted radius: least-squares circle through the (x, y) path over the final window (Kasa fit);
* max_abs: max |y| (over the final window when one is given);
* final_value: the last value of y (the end of the run); final_mean: the mean of y over the
  final window (default: the last 10 % of the run), for a signal that ripples or chatters;
* max_deviation: max |y - reference| from a start time on (disturbance rejection);
* fraction_within: share of the time of the final window (default: the last 10 % of the run)
  with |y| <= band, band in the unit of y (e.g. the time a sliding variable spends inside its
  boundary layer); y is linear between samples, so the share does not depend on the sampling;
* error integrals of an error signal e = y - reference (reference 0 for a signal that already
  is an error), from ``start`` s on: IAE = int |e| dt, ISE = int e^2 dt,
  ITAE = int (t - start) |e| dt, RMS = sqrt(ISE / duration) (trapezoidal rule).

:func:`metric_unit` gives the unit of every metric kind from the unit(s) of its signal(s).
"""
from __future__ import annotations

import numpy as np


def _crossing(t: np.ndarray, y: np.ndarray, level: float, rising: bool) -> float:
    """First time y crosses ``level`` in the given direction (NaN if never)."""
    above = y >= level if rising else y <= level
    idx = np.flatnonzero(above)
    if idx.size == 0:
        return float("nan")
    k = idx[0]
    if k == 0:
        return float(t[0])
    y0, y1 = y[k - 1], y[k]
    frac = 0.0 if y1 == y0 else (level - y0) / (y1 - y0)
    return float(t[k - 1] + frac * (t[k] - t[k - 1]))


def rise_time(t: np.ndarray, y: np.ndarray, reference: float, low: float = 0.1,
              high: float = 0.9) -> float:
    """10-90 % rise time in s of a step from y(0) to ``reference``."""
    y0 = float(y[0])
    step = reference - y0
    rising = step > 0
    t_lo = _crossing(t, y, y0 + low * step, rising)
    t_hi = _crossing(t, y, y0 + high * step, rising)
    return t_hi - t_lo


def settling_time(t: np.ndarray, y: np.ndarray, reference: float,
                  tolerance: float = 0.02) -> float:
    """Time in s after which y stays within ``tolerance`` * |step| of the reference."""
    band = tolerance * abs(reference - float(y[0]))
    outside = np.flatnonzero(np.abs(y - reference) > band)
    if outside.size == 0:
        return float(t[0])
    k = outside[-1]
    if k == len(t) - 1:
        return float("nan")  # never settled within the run
    return float(t[k + 1])


def overshoot(t: np.ndarray, y: np.ndarray, reference: float) -> float:
    """Overshoot beyond the reference as a fraction of the step (0 if none)."""
    step = reference - float(y[0])
    if step == 0:
        return 0.0
    excursion = (y - reference) / step
    return float(max(0.0, np.max(excursion)))


def _final(t: np.ndarray, window: float | None) -> np.ndarray:
    if window is None:
        window = 0.1 * (t[-1] - t[0])
    mask = t >= t[-1] - window
    return mask


def steady_state_error(t: np.ndarray, y: np.ndarray, reference: float,
                       window: float | None = None) -> float:
    """Mean of reference - y over the final ``window`` s (default: last 10 % of the run)."""
    return float(np.mean(reference - y[_final(t, window)]))


def circle_error(x: np.ndarray, y: np.ndarray, radius: float,
                 center: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """Signed distance to a circle in m: (distance from the centre) - R, positive outside."""
    return np.hypot(x - center[0], y - center[1]) - radius


def tracking_error_mm(t: np.ndarray, x: np.ndarray, y: np.ndarray, radius: float,
                      center: tuple[float, float] = (0.0, 0.0),
                      window: float | None = None) -> float:
    """Signed steady-state tracking error of Table 6.1 in mm (region B, positive outside)."""
    err = circle_error(x, y, radius, center)
    return float(1e3 * np.mean(err[_final(t, window)]))


def convergence_time(t: np.ndarray, error: np.ndarray, band: float) -> float:
    """First time in s after which |error| stays below ``band`` (NaN if it never does)."""
    outside = np.flatnonzero(np.abs(error) > band)
    if outside.size == 0:
        return float(t[0])
    k = outside[-1]
    return float("nan") if k == len(t) - 1 else float(t[k + 1])


def chattering(t: np.ndarray, u: np.ndarray) -> float:
    """Total variation of u per second: sum |u[k+1] - u[k]| / (t_end - t_start)."""
    duration = float(t[-1] - t[0])
    return float(np.sum(np.abs(np.diff(u))) / duration) if duration > 0 else 0.0


def control_effort(t: np.ndarray, u: np.ndarray) -> float:
    """Integral of |u| dt (trapezoidal), in units of u times s."""
    return float(np.trapezoid(np.abs(u), t))


def energy(t: np.ndarray, u: np.ndarray, v: np.ndarray | None = None) -> float:
    """Integral of u*v dt (e.g. voltage*current -> J); of u^2 dt when ``v`` is None."""
    return float(np.trapezoid(u * (u if v is None else v), t))


def max_abs(t: np.ndarray, y: np.ndarray, window: float | None = None) -> float:
    """max |y| over the final ``window`` s (the whole run when None)."""
    mask = np.ones_like(t, dtype=bool) if window is None else _final(t, window)
    return float(np.max(np.abs(y[mask])))


def final_value(t: np.ndarray, y: np.ndarray) -> float:
    """The last value of y (at the end of the run)."""
    return float(y[-1])


def final_mean(t: np.ndarray, y: np.ndarray, window: float | None = None) -> float:
    """Mean of y over the final ``window`` s (default: last 10 % of the run)."""
    return float(np.mean(y[_final(t, window)]))


def fitted_radius(t: np.ndarray, x: np.ndarray, y: np.ndarray,
                  window: float | None = None) -> float:
    """Radius in m of the least-squares circle through the path over the final window.

    Kasa's algebraic fit: x^2 + y^2 = 2 a x + 2 b y + c, R = sqrt(c + a^2 + b^2).
    """
    mask = _final(t, window)
    xs, ys = x[mask], y[mask]
    design = np.column_stack([2 * xs, 2 * ys, np.ones_like(xs)])
    (a, b, c), *_ = np.linalg.lstsq(design, xs**2 + ys**2, rcond=None)
    return float(np.sqrt(c + a**2 + b**2))


def fraction_within(t: np.ndarray, y: np.ndarray, band: float,
                    window: float | None = None) -> float:
    """Share (0..1) of the time of the final ``window`` s (default: the last 10 % of the run)
    with |y| <= ``band`` (the unit of y), y linear between samples."""
    mask = _final(t, window)
    t, y = t[mask], y[mask]
    if t.size < 2 or t[-1] <= t[0]:
        return float(np.all(np.abs(y) <= band))
    y0, dy = y[:-1], np.diff(y)
    flat = dy == 0
    slope = np.where(flat, 1.0, dy)
    ends = np.sort(np.stack([(-band - y0) / slope, (band - y0) / slope]), axis=0)
    inside = np.clip(ends[1], 0, 1) - np.clip(ends[0], 0, 1)  # share of each interval
    inside = np.where(flat, (np.abs(y0) <= band).astype(float), np.maximum(inside, 0.0))
    return float(np.sum(inside * np.diff(t)) / (t[-1] - t[0]))


def max_deviation(t: np.ndarray, y: np.ndarray, reference: float, start: float = 0.0) -> float:
    """max |y - reference| over t >= ``start`` s (e.g. the response to a load disturbance)."""
    mask = t >= start
    return float(np.max(np.abs(y[mask] - reference))) if mask.any() else float("nan")


def _error_window(t: np.ndarray, e: np.ndarray, start: float) -> tuple[np.ndarray, np.ndarray]:
    mask = t >= start
    return t[mask], e[mask]


def iae(t: np.ndarray, e: np.ndarray, start: float = 0.0) -> float:
    """Integral of |e| dt over t >= ``start`` s (units of e times s)."""
    tw, ew = _error_window(t, e, start)
    return float(np.trapezoid(np.abs(ew), tw))


def ise(t: np.ndarray, e: np.ndarray, start: float = 0.0) -> float:
    """Integral of e^2 dt over t >= ``start`` s (units of e squared times s)."""
    tw, ew = _error_window(t, e, start)
    return float(np.trapezoid(ew**2, tw))


def itae(t: np.ndarray, e: np.ndarray, start: float = 0.0) -> float:
    """Integral of (t - start) |e| dt over t >= ``start`` s (units of e times s^2)."""
    tw, ew = _error_window(t, e, start)
    return float(np.trapezoid((tw - start) * np.abs(ew), tw))


def rms(t: np.ndarray, e: np.ndarray, start: float = 0.0) -> float:
    """Root mean square of e over t >= ``start`` s: sqrt(ISE / duration) (units of e)."""
    tw, _ = _error_window(t, e, start)
    duration = float(tw[-1] - tw[0]) if tw.size > 1 else 0.0
    return float(np.sqrt(ise(t, e, start) / duration)) if duration > 0 else float("nan")


def _product(*units: str) -> str:
    """The product of units as one string ('m.s'), dropping dimensionless factors and
    cancelling a trailing '/s' against a factor 's' or 's^2' (rad/s times s is rad)."""
    parts = [u for u in units if u and u != "1"]
    time = next((i for i, u in enumerate(parts) if u in ("s", "s^2")), None)
    rate = next((i for i, u in enumerate(parts) if u.endswith("/s")), None)
    if time is not None and rate is not None:
        parts[rate] = parts[rate][:-2]
        parts[time] = "s" if parts[time] == "s^2" else ""
    return ".".join(p for p in parts if p) or "1"


def metric_unit(kind: str, unit: str = "", unit_y: str = "") -> str:
    """Unit of a metric of ``kind`` whose signal has ``unit`` (and second signal ``unit_y``)."""
    unit = unit or "1"
    fixed = {"rise_time": "s", "settling_time": "s", "convergence_time": "s", "overshoot": "1",
             "tracking_error_mm": "mm", "fitted_radius": "m", "fraction_within": "1"}
    if kind in fixed:
        return fixed[kind]
    per_second = f"{unit}^2" if unit.endswith("/s") else f"{unit}/s"  # rad/s -> rad/s^2
    return {"chattering": per_second if unit != "1" else "1/s",
            "control_effort": _product(unit, "s"), "iae": _product(unit, "s"),
            "ise": _product(f"({unit})^2" if "." in unit or "/" in unit else
                            (f"{unit}^2" if unit != "1" else ""), "s"),
            "itae": _product(unit, "s^2"),
            "energy": _product(unit, unit_y or unit, "s")}.get(kind, unit)
