"""What the points can tell of a cube edge's contact area: the Cramer-Rao bound of the stadium
model and the stadium fit's own errors, on the half-space solution (run by hand)

    python benchmarks/accuracy/contact_edge.py [--out benchmarks/accuracy/contact_edge.md] [--sets 6]

Issue 33. A 2 cm cube pressed edge first (a 90 degree wedge 2 cm long) 2-8 mm into the half-space:
the truth is the boundary-element solution on 0.2 mm cells (``solve_contact``), its displacement
computed on the same cells by FFT and read at Poisson-disk points (the simulator's sampler) of
2 mm with 0.5 mm of Gaussian noise (and 1 mm with 0.25 mm at one depth, for the scaling). For
each of ``--sets`` point sets:

- the stadium fit (``curvskel.contact._stadium.fit_stadium``) on the noise-free displacement: the
  model's own error (the stadium's shape and its grid, no noise);
- the Fisher information of the stadium model at the points, :math:`J^TJ/\\sigma^2` with
  :math:`J` the derivatives of the model's displacement in its 10 parameters (centre, angle,
  half-width, length, the two pressure amplitudes, the plane) at that fit, computed here by central
  differences apart from the library; its inverse bounds the variance of any unbiased estimate of
  the area :math:`2b\\ell + \\pi b^2` (Cramer-Rao), for the model with the pressure's shape free
  (the estimator's), with it known (a pure wedge, a pure round), and with the fall-off alone (the
  points more than one spacing outside the true contact);
- the fit on the noisy displacement: its error and its reported one sigma.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
import warnings
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import scipy.fft as sfft
from scipy import ndimage

import curvskel
from curvskel.contact._stadium import _Forward, fit_stadium
from curvskel.simulate import Cube, influence_coefficients, solve_contact
from curvskel.simulate._camera import sample_poisson

CELL = 0.0002  # truth cells (m)
WINDOW = 0.03  # the fit's half side (m)
DEPTHS_MM = (2, 4, 6, 8)
TARGET = 0.15
#: The points (m) the stadium the bound is taken at is fitted on.
DENSE = 0.0007


def _truth(depth):
    """Pressure / E* of the cube edge on CELL cells, its contact area and its displacement field."""
    ind = Cube(0.02, orientation="edge")
    half = ind.reach + 0.002
    g = np.arange(-half, half + CELL / 2, CELL)
    x, y = np.meshgrid(g, g)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sol = solve_contact(ind.profile(np.dstack([x, y])), depth, spacing=CELL, modulus=1.0)
    p = sol.pressure
    n = int(round(2 * (WINDOW + 0.01) / CELL)) + 1
    big = np.zeros((n, n))
    off = (n - len(g)) // 2
    big[off : off + len(g), off : off + len(g)] = p
    size = sfft.next_fast_len(2 * n)
    k = np.arange(size)
    k = np.where(k <= size // 2, k, k - size) * CELL
    ker = sfft.rfft2(influence_coefficients(k[None, :], k[:, None], CELL))
    w = sfft.irfft2(sfft.rfft2(big, s=(size, size)) * ker, s=(size, size))[:n, :n]
    origin = -(n - 1) / 2 * CELL
    return {
        "area": float((p > 0).sum() * CELL**2),
        "mid_width": float((p[:, len(g) // 2] > 0).sum() * CELL),
        "contact": (g[0], p > 0),
        "w": (origin, w),
    }


def _read(field, uv):
    origin, w = field
    rc = np.vstack([(uv[:, 1] - origin) / CELL, (uv[:, 0] - origin) / CELL])
    return ndimage.map_coordinates(w, rc, order=1)


def _near_contact(contact, uv, spacing):
    g0, mask = contact
    grown = ndimage.binary_dilation(mask, iterations=int(round(spacing / CELL)))
    ij = np.rint((uv - g0) / CELL).astype(int)
    ok = np.all((ij >= 0) & (ij < mask.shape[0]), axis=1)
    out = np.zeros(len(uv), dtype=bool)
    out[ok] = grown[ij[ok, 1], ij[ok, 0]]
    return out


def _crb(uv, w, fit, spacing, sigma, keep=None):
    """Relative one-sigma Cramer-Rao bound of the area: shape free, pure wedge, pure round."""
    h = max(spacing, 2.0 * WINDOW / 160)
    n = int(np.ceil(2.0 * WINDOW / h)) + 1
    fwd = _Forward(-h * (n - 1) / 2.0 * np.ones(2), h, n, max(1, min(3, 192 // n)))
    rc = np.vstack([(uv[:, 1] - fwd.v[0, 0]) / fwd.hf, (uv[:, 0] - fwd.u[0, 0]) / fwd.hf])
    plane = np.column_stack([np.ones(len(uv)), uv / WINDOW])
    t = np.array([*fit.center, fit.angle, fit.half_width, fit.length])

    def cols(tt):
        return [fwd.at(q, rc) for q in fwd.bases(tt)]

    k1, k2 = cols(t)
    coef = np.linalg.lstsq(np.column_stack([k1, k2, plane]), w, rcond=None)[0]
    steps = [0.05 * spacing, 0.05 * spacing, 5e-3, 0.03 * t[3], 0.05 * spacing]
    jac = []
    for i, s in enumerate(steps):
        up, dn = t.copy(), t.copy()
        up[i] += s
        dn[i] -= s
        a, b = cols(up), cols(dn)
        jac.append((coef[0] * (a[0] - b[0]) + coef[1] * (a[1] - b[1])) / (2 * s))
    jac = np.column_stack(jac + [k1, k2, plane])
    if keep is not None:
        jac = jac[keep]
    bw, ln = t[3], t[4]
    g = np.zeros(10)
    g[3], g[4] = 2 * ln + 2 * np.pi * bw, 2 * bw
    area = 2 * bw * ln + np.pi * bw * bw
    out = []
    for drop in ([], [5], [6]):
        use = [j for j in range(10) if j not in drop]
        cov = np.linalg.pinv(jac[:, use].T @ jac[:, use]) * sigma**2
        out.append(float(np.sqrt(max(g[use] @ cov @ g[use], 0.0))) / area)
    return out


def _points(spacing, seed):
    gen = np.random.default_rng(seed)
    uv = sample_poisson((2 * WINDOW + 0.004, 2 * WINDOW + 0.004), spacing, gen)
    return uv[np.linalg.norm(uv, axis=1) <= WINDOW], gen


def _depth_rows(depth_mm, spacing, sigma, sets):
    tr = _truth(depth_mm / 1000)
    kw = {"center": np.zeros(2), "window": WINDOW, "indentation": depth_mm / 1000}
    # the bound is taken at one stadium for every point set: the best stadium for the truth,
    # fitted to its noise-free displacement at dense points
    dense, _ = _points(DENSE, 999)
    best = fit_stadium(dense, _read(tr["w"], dense), spacing=DENSE, **kw)
    rows = []
    for s in range(sets):
        uv, gen = _points(spacing, 1000 + s)
        w0 = _read(tr["w"], uv)
        clean = fit_stadium(uv, w0, spacing=spacing, **kw)
        near = _near_contact(tr["contact"], uv, spacing)
        crb = _crb(uv, _model(uv, best, spacing), best, spacing, sigma)
        crb_fall = _crb(uv, _model(uv, best, spacing), best, spacing, sigma, keep=~near)[0]
        noisy = fit_stadium(uv, w0 + sigma * gen.standard_normal(len(uv)), spacing=spacing, **kw)
        rows.append(
            [
                clean.area / tr["area"] - 1,
                *crb,
                crb_fall,
                noisy.area / tr["area"] - 1,
                noisy.area_error / tr["area"],
            ]
        )
    r = np.array(rows)
    return {
        "depth": depth_mm,
        "spacing": spacing,
        "sigma": sigma,
        "area_mm2": tr["area"] * 1e6,
        "best_err": best.area / tr["area"] - 1,
        "width_spacings": tr["mid_width"] / spacing,
        "bias": r[:, 0],
        "crb": np.median(r[:, 1:4], axis=0),
        "crb_fall": float(np.median(r[:, 4])),
        "err": r[:, 5],
        "sigma_rep": float(np.median(r[:, 6])),
    }


def _model(uv, fit, spacing):
    """The fitted stadium's own displacement at ``uv`` (its pressure map, by FFT)."""
    pm = fit.pressure
    n = pm.pressure.shape[0]
    size = sfft.next_fast_len(2 * n)
    k = np.arange(size)
    k = np.where(k <= size // 2, k, k - size) * pm.spacing
    ker = sfft.rfft2(influence_coefficients(k[None, :], k[:, None], pm.spacing))
    w = sfft.irfft2(sfft.rfft2(pm.pressure, s=(size, size)) * ker, s=(size, size))[:n, :n]
    rc = np.vstack([(uv[:, 1] - pm.origin[1]) / pm.spacing, (uv[:, 0] - pm.origin[0]) / pm.spacing])
    return ndimage.map_coordinates(w, rc, order=1, mode="nearest")


def _fmt(v):
    return f"{100 * v:.1f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("contact_edge.md"))
    ap.add_argument("--sets", type=int, default=6, help="Point sets per depth.")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    runs = [_depth_rows(d, 0.002, 0.0005, args.sets) for d in DEPTHS_MM]
    scale = _depth_rows(4, 0.001, 0.00025, max(2, args.sets // 2))
    for r in runs + [scale]:
        print(r["depth"], r["spacing"], np.round(100 * r["crb"], 1), flush=True)
    total = time.perf_counter() - t0
    lines = [
        "# The cube edge's contact area: what the points can tell (issue 33)",
        "",
        f"`python benchmarks/accuracy/contact_edge.py --sets {args.sets}`; "
        f"{datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC, {platform.machine()}, Python "
        f"{sys.version.split()[0]}, curvskel {curvskel.__version__}; {total:.0f} s.",
        "",
        "A 2 cm cube pressed edge first; truth: the half-space solution on 0.2 mm cells; Poisson-disk "
        f"points, {args.sets} point sets per depth (the 1 mm row: {max(2, args.sets // 2)}). "
        "'width': the contact's width at the edge's middle, in point spacings. 'best stadium': the "
        "area error of the stadium fitted to the noise-free displacement at 0.7 mm points (the "
        "model's own error). 'noise-free fit': the same at the row's points (min to max over the "
        "sets). 'CRB': the Cramer-Rao bound at the best stadium, one sigma of any unbiased estimate "
        "of the area over the area (median over the sets), for the model with its pressure's shape "
        "free (the estimator's), with the shape known (a pure wedge; a pure round), and from the "
        "fall-off alone (the points more than one spacing outside the true contact). 'noisy fit': "
        "the fit's error with the noise (rms; rows within 15 %) and its reported one sigma (median).",
        "",
        "| depth mm | spacing mm / noise mm | area mm² | width (spacings) | best stadium % | "
        "noise-free fit % | CRB % shape free | CRB % wedge | CRB % round | CRB % fall-off only | "
        "noisy fit rms % | within 15 % | reported σ % |",
        "|" + "---|" * 13,
    ]
    for r in runs + [scale]:
        ok = int(np.sum(np.abs(r["err"]) <= TARGET))
        lines.append(
            f"| {r['depth']} | {1000 * r['spacing']:.0f} / {1000 * r['sigma']:.2f} | "
            f"{r['area_mm2']:.1f} | {r['width_spacings']:.1f} | {100 * r['best_err']:+.0f} | "
            f"{100 * r['bias'].min():+.0f} to {100 * r['bias'].max():+.0f} | "
            f"{_fmt(r['crb'][0])} | {_fmt(r['crb'][1])} | {_fmt(r['crb'][2])} | "
            f"{_fmt(r['crb_fall'])} | {100 * np.sqrt(np.mean(r['err'] ** 2)):.1f} | "
            f"{ok}/{len(r['err'])} | {_fmt(r['sigma_rep'])} |"
        )
    # the Fisher information grows with the points' density over the noise's variance: the bound
    # scales as spacing x noise, so the sampling at which it meets the target follows
    lines += [
        "",
        "The bound scales as spacing × noise (the Fisher information is the points' density over "
        "the noise's variance): the 1 mm / 0.25 mm row's bound over the 2 mm / 0.5 mm row's at 4 mm "
        f"is {scale['crb'][0] / runs[1]['crb'][0]:.2f} (1/4 expected). So the bound meets the target, "
        "at one sigma (a typical row within 15 %) or at two (95 % of the rows), where spacing × noise "
        "is this fraction of 2 mm × 0.5 mm, that is, at 0.5 mm of noise, where the edge's contact is "
        "this many spacings wide; with the pressure's shape free (the estimator's model) and, as the "
        "floor no fit can pass, with it known (a pure wedge):",
        "",
        "| depth mm | width now (spacings) | shape free, 1 σ: spacing × noise | width (spacings) | "
        "2 σ: spacing × noise | width (spacings) | wedge known, 1 σ: width (spacings) | "
        "2 σ: width (spacings) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in runs:
        f1, f2 = TARGET / r["crb"][0], TARGET / (2.0 * r["crb"][0])
        g1, g2 = TARGET / r["crb"][1], TARGET / (2.0 * r["crb"][1])
        ws = r["width_spacings"]
        lines.append(
            f"| {r['depth']} | {ws:.1f} | {f1:.2f} | {ws / f1:.1f} | {f2:.2f} | {ws / f2:.1f} | "
            f"{ws / g1:.1f} | {ws / g2:.1f} |"
        )
    lines.append("")
    args.out.write_text("\n".join(lines), encoding="utf-8")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
