"""Contact mechanics figures of :mod:`curvskel.viz.plot`: a contact's pressure map and a sequence's
force-indentation curve (from the ``contact`` blocks of ``analysis.json`` and ``sequence.json``)."""

from __future__ import annotations

import numpy as np

from ._plot_map import _axes

__all__ = ["plot_pressure", "plot_force_indentation"]


def plot_pressure(contact: dict, *, ax=None, title: str | None = None):
    """The pressure map of one contact (a deformation's ``contact`` block of ``analysis.json``).

    In Pa when the block has a modulus, else in units of the modulus :math:`E^*`. Returns the axes.
    """
    ax = _axes(ax, (6.4, 4.8))
    p = contact.get("pressure") or {}
    grid = np.asarray(p.get("per_modulus") or [[0.0]], dtype=np.float64)
    modulus = (contact.get("modulus") or {}).get("value")
    values, label = (grid * modulus / 1e3, "pressure [kPa]") if modulus else (grid, "pressure / E*")
    h = float(p.get("grid_spacing") or 1.0)
    u0, v0 = p.get("origin") or (0.0, 0.0)
    extent = (
        u0 - h / 2,
        u0 + h * (grid.shape[1] - 0.5),
        v0 - h / 2,
        v0 + h * (grid.shape[0] - 0.5),
    )
    im = ax.imshow(
        np.where(grid > 0, values, np.nan),
        origin="lower",
        extent=extent,
        cmap="magma",
        interpolation="nearest",
    )
    ax.figure.colorbar(im, ax=ax, label=label)
    ax.set_aspect("equal")
    unit = p.get("unit", "")
    ax.set_xlabel(f"u [{unit}]")
    ax.set_ylabel(f"v [{unit}]")
    ind = contact.get("indenter") or {}
    ax.set_title(
        title
        or f"{ind.get('shape', '?')}: contact area {contact['area']['value']:.4g} "
        f"{contact['area']['unit']}"
    )
    return ax


def plot_force_indentation(stiffness: dict, *, ax=None, title: str | None = None):
    """A sequence's measured force against indentation and the fitted law (``sequence.json``
    ``contact.stiffness``): :math:`\\tfrac43E^*R^{1/2}\\delta^{3/2}` (sphere), :math:`2E^*a\\delta`
    (punch), or the points alone. Returns the axes."""
    ax = _axes(ax, (6.4, 4.8))
    curve = stiffness["curve"]
    d = np.asarray(curve["indentation_m"], dtype=np.float64) * 1000.0
    f = np.asarray(curve["force_n"], dtype=np.float64)
    ax.plot(d, f, "o", color="#1f77b4", label="frames (measured force)")
    e = stiffness["modulus"]["value"]
    lo, hi = stiffness["modulus"]["interval"]
    size = (stiffness.get("indenter_size") or {}).get("value")
    shape = stiffness["shape"]
    if d.size and size and shape in ("sphere", "flat_punch"):
        x = np.linspace(0.0, d.max() * 1.05, 200) / 1000.0
        law = 4.0 / 3.0 * np.sqrt(size) * x**1.5 if shape == "sphere" else 2.0 * size * x
        ax.plot(
            x * 1000,
            e * law,
            "-",
            color="#d62728",
            label=f"{'Hertz' if shape == 'sphere' else 'flat punch'} fit, E* = {e / 1e6:.3g} MPa",
        )
        ax.fill_between(
            x * 1000,
            lo * law,
            hi * law,
            color="#d62728",
            alpha=0.15,
            label=f"{int(round(100 * stiffness['modulus']['confidence']))} % interval "
            f"[{lo / 1e6:.3g}, {hi / 1e6:.3g}] MPa",
        )
    ax.set_xlabel("indentation [mm]")
    ax.set_ylabel("force [N]")
    ax.set_xlim(left=0)
    ax.set_ylim(bottom=0)
    ax.legend(loc="upper left", fontsize="small")
    ax.set_title(
        title or f"Force-indentation ({shape}; exponent {stiffness['exponent']['value']:.2f})"
    )
    return ax
