"""Colours, labels and display units shared by the figures and the interactive report view."""

from __future__ import annotations

import numpy as np

__all__ = [
    "CURVATURE_LABEL",
    "CURVATURE_CMAP",
    "FLAT_COLOR",
    "NONE_COLOR",
    "level_colors",
    "region_color",
    "display_units",
    "format_level",
]

#: Axis / colour-bar label of the curvature of Eq. (5).
CURVATURE_LABEL = "curvature λ0/(λ0+λ1+λ2)"
#: Perceptually uniform and readable by colour-blind readers.
CURVATURE_CMAP = "viridis"
#: The flat level (level 0) and points outside every deformation.
FLAT_COLOR = "#cfcfcf"
NONE_COLOR = "#dedede"
#: Qualitative colours of deformations (matplotlib's tab10 without its grey).
_REGION_COLORS = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#bcbd22",
    "#17becf",
)


def _plasma(t):
    # A short stop list of matplotlib's "plasma", so the report's 3-D view
    # needs no matplotlib and both show the same level colours.
    stops = (
        np.array(
            [
                [13, 8, 135],
                [84, 2, 163],
                [139, 10, 165],
                [185, 50, 137],
                [219, 92, 104],
                [244, 136, 73],
                [254, 188, 43],
                [240, 249, 33],
            ],
            dtype=float,
        )
        / 255.0
    )
    x = np.linspace(0.0, 1.0, len(stops))
    return np.column_stack([np.interp(t, x, stops[:, i]) for i in range(3)])


def level_colors(n_levels: int) -> list[str]:
    """Hex colours of levels ``0 .. n_levels - 1``: grey for the flat level, then plasma, ordered."""
    rgb = _plasma(np.linspace(0.0, 0.85, max(n_levels - 1, 1)))
    return [FLAT_COLOR] + [
        "#" + "".join(f"{int(round(255 * c)):02x}" for c in row) for row in rgb[: n_levels - 1]
    ]


def region_color(i: int) -> str:
    """Colour of deformation ``i`` (cycles after nine)."""
    return _REGION_COLORS[i % len(_REGION_COLORS)]


def display_units(units: str) -> dict[str, tuple[str, float]]:
    """Display unit and factor for lengths, areas and volumes.

    Deformations on metre-scale clouds are millimetres deep and a few square
    centimetres large: those are shown in mm / cm² / cm³ (as in
    :meth:`curvskel.Analysis.summary`); other units are shown as they are.
    """
    if units == "m":
        return {"length": ("mm", 1e3), "area": ("cm²", 1e4), "volume": ("cm³", 1e6)}
    return {"length": (units, 1.0), "area": (f"{units}²", 1.0), "volume": (f"{units}³", 1.0)}


def format_level(level: int, edges) -> str:
    """Legend text of a level: its curvature band."""
    edges = list(edges)
    if level == 0:
        return f"level 0 (flat): c < {edges[0]:.3g}" if edges else "level 0 (flat)"
    if level < len(edges):
        return f"level {level}: {edges[level - 1]:.3g} ≤ c < {edges[level]:.3g}"
    return f"level {level}: c ≥ {edges[level - 1]:.3g}"
