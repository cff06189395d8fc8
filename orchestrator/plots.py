"""Figures of a run: time responses, phase portraits with the sliding surface, x-y paths with
zoomed regions (A) and (B) like the thesis's Figs 6.6-6.8. Matplotlib, Agg backend, PNG files.

``results`` maps a case label (e.g. "P", "SMC hyper") to an object with ``time`` and item access
by signal name ("component.port"); several cases are overlaid in one figure.
"""
from __future__ import annotations

import pathlib
import textwrap
from typing import Mapping, Protocol

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from orchestrator.scenario import Plot  # noqa: E402


class Series(Protocol):
    """What a plot needs of a result: a time vector and signals by name."""

    time: np.ndarray

    def __getitem__(self, name: str) -> np.ndarray: ...


def _axes_path(ax, spec: Plot, results: Mapping[str, Series]) -> None:
    if spec.circle is not None:
        xc, yc, radius = spec.circle
        phi = np.linspace(0, 2 * np.pi, 721)
        ax.plot(xc + radius * np.cos(phi), yc + radius * np.sin(phi), "k--", lw=1.0,
                label="reference path")
    for label, res in results.items():
        for ysig in spec.y:
            ax.plot(res[spec.x], res[ysig], lw=1.2, label=label if len(spec.y) == 1
                    else f"{label}: {ysig}")
    ax.set_aspect("equal", adjustable="datalim")


def _axes_time(ax, spec: Plot, results: Mapping[str, Series]) -> None:
    for label, res in results.items():
        for ysig in spec.y:
            x = res.time if spec.x in (None, "time") else res[spec.x]
            ax.plot(x, res[ysig], lw=1.2,
                    label=label if len(spec.y) == 1 else f"{label}: {ysig}".strip(": "))


def _axes_phase(ax, spec: Plot, results: Mapping[str, Series]) -> None:
    if spec.reference is None:
        _axes_time(ax, spec, results)
    else:  # error coordinates e = r - x, de/dt = -dx/dt
        for label, res in results.items():
            for ysig in spec.y:
                ax.plot(spec.reference - res[spec.x], -res[ysig], lw=1.2, label=label)
    if spec.surface_slope is not None:
        lo, hi = ax.get_xlim()
        e = np.linspace(lo, hi, 2)
        ax.plot(e, -spec.surface_slope * e, "k--", lw=1.0,
                label=f"sliding surface s = {spec.surface_slope:g} e + de/dt = 0")
        ax.set_xlim(lo, hi)
    ax.axhline(0, color="0.7", lw=0.6)
    ax.axvline(0, color="0.7", lw=0.6)


_DRAW = {"path": _axes_path, "time": _axes_time, "phase": _axes_phase}


def draw(spec: Plot, results: Mapping[str, Series], folder: pathlib.Path) -> pathlib.Path:
    """Draw one figure (main axes plus one axes per zoom region) and save it as PNG."""
    folder.mkdir(parents=True, exist_ok=True)
    n = 1 + len(spec.zoom)
    fig, axes = plt.subplots(1, n, figsize=(6.0 + 4.0 * (n - 1), 4.5), squeeze=False)
    main = axes[0][0]
    for ax in axes[0]:
        _DRAW[spec.kind](ax, spec, results)
        ax.grid(True, lw=0.4, alpha=0.6)
        ax.set_xlabel("time [s]" if spec.kind == "time" and spec.x in (None, "time")
                      else (spec.x or ""))
        ax.set_ylabel(", ".join(spec.y))
        if spec.kind == "phase" and spec.reference is not None:
            ax.set_xlabel(f"e = {spec.reference:g} - {spec.x}")
            ax.set_ylabel(f"de/dt = -{spec.y[0]}")
    for ax, zoom in zip(axes[0][1:], spec.zoom):
        ax.set_aspect("auto")
        ax.set_xlim(*zoom.xlim)
        ax.set_ylim(*zoom.ylim)
        ax.set_title(f"region ({zoom.name})")
        main.add_patch(plt.Rectangle((zoom.xlim[0], zoom.ylim[0]), zoom.xlim[1] - zoom.xlim[0],
                                     zoom.ylim[1] - zoom.ylim[0], fill=False, lw=0.8,
                                     ls=":", color="0.3"))
        main.annotate(f"({zoom.name})", (zoom.xlim[1], zoom.ylim[1]), fontsize=9)
    main.set_title(textwrap.fill(spec.title or spec.name, 55), fontsize=10)
    main.legend(fontsize=8, loc="best")
    fig.tight_layout()
    path = folder / f"{spec.name}.png"
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    return path
