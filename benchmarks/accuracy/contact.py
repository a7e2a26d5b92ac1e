"""Contact mechanics read back from simulated presses: how far off are the area, the sphere radius,
the force and the modulus? (run by hand)

    python benchmarks/accuracy/contact.py [--out benchmarks/accuracy/contact.md] [--quick]

Issue 33. Simulated presses the estimator was not fitted to (its constants come from the noise
model and two fixed fractions; no scene here tuned them): a sphere (R 2 cm; Hertz closed-form
truth), a flat punch (a 1 cm; Boussinesq closed form), a cube (2 cm) face first and edge first
and a finite cylinder laid on its side (a capsule, r 8 mm, 3 cm long) with the simulator's
half-space boundary-element truth; indentations 1-8 mm; Poisson-disk points (2 mm, 0.5 mm
noise) and the simulator's depth camera (320 x 240, z^2 noise, quantization). Each frame is
analysed against its first (``analyze_sequence(reference="first")``), and
``curvskel.contact.with_contact`` is run once with the true modulus (E* 1 MPa: the force is
scored) and once with the true force (E* is scored). Rows outside the model: a small sphere
pressed as deep as half its radius with its exact (not paraboloid) profile (large strain;
boundary-element truth). A thin sheet on a rigid table cannot be simulated (the simulator's
sheet is a half-space): not measured. The same frames are scored again with the indenter given
(``with_contact(indenter=...)``, ``GIVEN``): its class, and its class with its radius.
"""

from __future__ import annotations

import argparse
import functools
import platform
import sys
import time
import warnings
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

import curvskel
from curvskel.contact import with_contact
from curvskel.sequence import analyze_sequence
from curvskel.simulate import (
    Camera,
    Cube,
    Fingertip,
    FlatPunch,
    Sheet,
    Sphere,
    Trajectory,
    simulate_sequence,
    solve_contact,
)

E_STAR = 1.0e6
TARGET = 0.15
DEPTHS_MM = (1, 2, 4, 6, 8)
#: The camera with the tool drawn in its frames (``simulate_sequence(show_indenter=True)``).
TOOL = "camera, tool in view"
#: The boundary-element truth's contact area is solved again on cells of this side (m) over the
#: indenter alone: the simulator's grid (0.78 mm for a 20 cm sheet) counts a narrow contact's cells
#: coarsely (the cube edge's strip at 2 mm: 17.7 mm^2 there, 29.1 mm^2 on 0.2 mm cells).
TRUTH_GRID = 0.0002
#: The indenter as its user would give it (``with_contact(indenter=...)``): its class, and its class
#: with its size (None: the class takes no size). The cube's face is a square punch: its size is
#: the round punch of the same area, whose compliance is within 1.2 % of the square's (Pharr,
#: Oliver & Brotzen, J. Mater. Res. 7, 613, 1992, doi:10.1557/JMR.1992.0613).
GIVEN = {
    "sphere R20": ("sphere", "sphere:0.02"),
    "flat punch a10": ("flat_punch", "flat_punch:0.01"),
    "cube 20 face": ("flat_punch", f"flat_punch:{0.02 / np.sqrt(np.pi):.6f}"),
    "cube 20 edge": ("edge", None),
    "cylinder r8 x30 on its side": ("cylinder", None),
    "sphere R6, deep (large strain)": ("sphere", "sphere:0.006"),
}


def _indenters():
    far = Sphere(0.006, center=(0.07, 0.07), lift=1.0)  # never touches: forces the exact-shape BEM
    return [
        ("sphere R20", [Sphere(0.02)], "closed form", True),
        ("flat punch a10", [FlatPunch(0.01)], "closed form", True),
        ("cube 20 face", [Cube(0.02)], "half-space BEM", True),
        ("cube 20 edge", [Cube(0.02, orientation="edge")], "half-space BEM", True),
        (
            "cylinder r8 x30 on its side",
            [Fingertip(0.008, 0.03, angle=0.0)],
            "half-space BEM",
            True,
        ),
        (
            "sphere R6, deep (large strain)",
            [Sphere(0.006), far],
            "half-space BEM, exact sphere",
            False,
        ),
    ]


@functools.cache
def _converged_area(indenter, depth: float) -> float:
    """The contact area of ``indenter`` pressed ``depth`` into the half-space on ``TRUTH_GRID`` cells."""
    half = indenter.reach + 0.002
    g = np.arange(-half, half + TRUTH_GRID / 2, TRUTH_GRID)
    x, y = np.meshgrid(g + indenter.center[0], g + indenter.center[1])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sol = solve_contact(
            indenter.profile(np.dstack([x, y])), depth, spacing=TRUTH_GRID, modulus=E_STAR
        )
    return float(np.count_nonzero(sol.pressure > 0) * TRUTH_GRID**2)


def _rows(name, inds, truth_kind, in_model, sampling, quick):
    depths = DEPTHS_MM[1::2] if quick else DEPTHS_MM
    n_press = max(depths)
    traj = Trajectory(
        n_frames=n_press + 1, approach=1, press=n_press, hold=0, release=0, max_depth=n_press / 1000
    )
    kw = (
        {"sampling": "camera", "camera": Camera(), "show_indenter": sampling == TOOL}
        if sampling in ("camera", TOOL)
        else {"sampling": "poisson", "spacing": 0.002, "noise": 0.0005}
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        seq = simulate_sequence(
            inds, traj, sheet=Sheet(size=(0.2, 0.2)), modulus=E_STAR, rng=7, **kw
        )
    frames = [f.cloud for f in seq.frames]
    out = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = analyze_sequence(
            frames,
            reference="first",
            keep_analyses=True,
            **({"up": (0.0, 0.0, 1.0)} if sampling == "poisson" else {}),
        )
    for k, analysis in enumerate(res.analyses, start=0):
        index = res.frames[k].index
        depth_mm = round(seq.truth["frames"][index]["depth_command"] * 1000)
        if depth_mm not in depths:
            continue
        truth = dict(seq.truth["frames"][index]["deformations"][0])
        if "BEM" in truth_kind:  # the simulator's grid's area, and the converged one scored
            truth["grid_contact_area"] = truth["contact_area"]
            truth["contact_area"] = _converged_area(inds[0], -truth["depth"])
        row = {
            "indenter": name,
            "truth": truth_kind,
            "sampling": sampling,
            "depth_mm": depth_mm,
            "view": "tool" if sampling == TOOL else "clear",
            "in_model": in_model,
            "true_area": truth["contact_area"],
            "true_force": truth["force"],
        }
        spacing = 0.002 if sampling == "poisson" else _camera_spacing(analysis)
        row["contact_radius_spacings"] = float(np.sqrt(truth["contact_area"] / np.pi) / spacing)
        if not analysis.deformations:
            out.append(dict(row, found=False))
            continue
        t0 = time.perf_counter()
        a = with_contact(analysis, modulus=E_STAR)
        row["seconds"] = time.perf_counter() - t0
        d = max(a.deformations, key=lambda d: d.contact.compliance_load if d.contact else -1)
        c = d.contact
        if c is None:
            out.append(dict(row, found=False))
            continue
        f = with_contact(analysis, force=truth["force"])
        cf = max((x.contact for x in f.deformations if x.contact), key=lambda c: c.compliance_load)
        noise = float(d.region.noise)
        row["snr"] = -truth["depth"] / noise if noise > 0 else None
        load_err = c.compliance_load_error
        row.update(
            area_sigma=(c.contact_area_error / truth["contact_area"])
            if c.contact_area_error
            else None,
            force_sigma=(load_err / c.compliance_load)
            if load_err and c.compliance_load > 0
            else None,
            radius_sigma=(c.size_error / inds[0].radius)
            if c.size_error and c.shape == "sphere" and isinstance(inds[0], Sphere)
            else None,
        )
        row.update(
            found=True,
            shape=c.shape,
            area_err=c.contact_area / truth["contact_area"] - 1,
            grid_area_err=(c.contact_area / truth["grid_contact_area"] - 1)
            if "grid_contact_area" in truth
            else None,
            force_err=c.force / truth["force"] - 1,
            modulus_err=(cf.modulus / E_STAR - 1) if cf.modulus else None,
            indentation_err=c.indentation / (-truth["depth"]) - 1,
            radius_err=(c.size / inds[0].radius - 1)
            if c.shape == "sphere" and isinstance(inds[0], Sphere)
            else None,
            size_z=(abs(c.size - inds[0].radius) / c.size_error)
            if c.shape == "sphere" and isinstance(inds[0], Sphere) and c.size_error
            else None,
        )
        for kind, spec in zip(("class", "size"), GIVEN[name], strict=True):
            if spec is not None:
                row[kind] = dict(_given(analysis, spec, truth, inds[0]), indenter=spec)
        out.append(row)
    return out


def _given(analysis, spec, truth, ind) -> dict:
    """The errors with the indenter given (``spec``): the modulus given scores the force, the force
    given (the same fit completed by it) scores E*."""
    g = with_contact(analysis, modulus=E_STAR, indenter=spec)
    found = [d.contact for d in g.deformations if d.contact is not None]
    if not found:
        return {"found": False}
    c = max(found, key=lambda c: c.compliance_load)
    cf = c.with_force_or_modulus(force=truth["force"])
    sphere = c.shape == "sphere" and isinstance(ind, Sphere)
    return {
        "found": True,
        "shape": c.shape,
        "area_err": c.contact_area / truth["contact_area"] - 1,
        "area_sigma": (c.contact_area_error / truth["contact_area"])
        if c.contact_area_error
        else None,
        "force_err": c.force / truth["force"] - 1,
        "modulus_err": (cf.modulus / E_STAR - 1) if cf.modulus else None,
        "radius_err": (c.size / ind.radius - 1) if sphere and c.size_error else None,
    }


def _camera_spacing(analysis) -> float:
    p = analysis.parameters.get("scale_choice") or {}
    sp = p.get("spacing") if isinstance(p, dict) else None
    if sp:
        return float(sp)
    pts = analysis.cloud.points.reshape(analysis.cloud.shape + (3,))
    step = np.linalg.norm(np.diff(pts, axis=1), axis=2)
    return float(np.nanmedian(step))


def _pct(v):
    return "-" if v is None else f"{100 * v:+.1f}"


def _table(rows):
    lines = [
        "| indenter | truth | sampling | depth mm | a / spacing | δ/σ | shape | area % | area σ % | force % (E* given) | "
        "E* % (F given) | δ % | sphere R % | R err / σ | area % (simulator's grid) |",
        "|" + "---|" * 15,
    ]
    for r in rows:
        if not r.get("found"):
            lines.append(
                f"| {r['indenter']} | {r['truth']} | {r['sampling']} | {r['depth_mm']} | "
                f"{r['contact_radius_spacings']:.1f} | | not found | | | | | | | | |"
            )
            continue
        lines.append(
            f"| {r['indenter']} | {r['truth']} | {r['sampling']} | {r['depth_mm']} | "
            f"{r['contact_radius_spacings']:.1f} | {r['snr']:.0f} | {r['shape']} | {_pct(r['area_err'])} | "
            f"{'-' if r['area_sigma'] is None else format(100 * r['area_sigma'], '.1f')} | "
            f"{_pct(r['force_err'])} | {_pct(r['modulus_err'])} | {_pct(r['indentation_err'])} | "
            f"{_pct(r['radius_err'])} | {'-' if r['size_z'] is None else format(r['size_z'], '.1f')} | "
            f"{_pct(r['grid_area_err'])} |"
        )
    return lines


_GROUPS = (
    (
        "sphere, flat punch, cube face (closed forms)",
        ("sphere R20", "flat punch a10", "cube 20 face"),
    ),
    (
        "cube edge, cylinder on its side (other: stadium fit)",
        ("cube 20 edge", "cylinder r8 x30 on its side"),
    ),
    (
        "sphere, cylinder on its side, the tool in view (camera)",
        ("sphere R20", "cylinder r8 x30 on its side"),
    ),
)


def _holds_from(vals, i) -> str:
    """The smallest value of column ``i`` from which every row is within the target."""
    levels = sorted({round(v[i], 2) for v in vals})
    found = next((x for x in levels if all(v[1] <= TARGET for v in vals if v[i] >= x)), None)
    return "-" if found is None else f"{found:.1f}"


def _summary(rows):
    lines = [
        "| indenters | quantity | rows within 15 % | median abs error % | max abs error % | "
        "holds from contact radius (spacings) | holds from δ/σ | error within 2 reported σ |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for group, names in _GROUPS:
        view = "tool" if "tool in view" in group else "clear"
        inside = [r for r in rows if r["in_model"] and r["indenter"] in names and r["view"] == view]
        for key, label, err_key in (
            ("area_err", "contact area", "area_sigma"),
            ("force_err", "force given E*", "force_sigma"),
            ("modulus_err", "E* given the force", "force_sigma"),
            ("radius_err", "sphere radius", "radius_sigma"),
        ):
            vals = [
                (r["contact_radius_spacings"], abs(r[key]), r.get(err_key), r.get("snr") or 0.0)
                for r in inside
                if r.get("found") and r.get(key) is not None
            ]
            missed = sum(1 for r in inside if not r.get("found"))
            if not vals:
                continue
            errs = np.array([v[1] for v in vals])
            ok = errs <= TARGET

            cover = [v[1] <= 2 * v[2] for v in vals if v[2]]
            lines.append(
                f"| {group} | {label} | {ok.sum()}/{ok.size}"
                f"{f' ({missed} not found)' if missed else ''} | {100 * np.median(errs):.1f} | "
                f"{100 * errs.max():.1f} | {_holds_from(vals, 0)} | {_holds_from(vals, 3)} | "
                f"{f'{sum(cover)}/{len(cover)}' if cover else '-'} |"
            )
    return lines


def _given_cells(g) -> str:
    if g is None:
        return "| - | | | | | |"
    if not g["found"]:
        return f"| {g['indenter']} | not found | | | | |"
    sigma = "-" if g["area_sigma"] is None else format(100 * g["area_sigma"], ".1f")
    return (
        f"| {g['indenter']} | {_pct(g['area_err'])} | {sigma} | {_pct(g['force_err'])} | "
        f"{_pct(g['modulus_err'])} | {_pct(g['radius_err'])} |"
    )


def _given_table(rows):
    lines = [
        "| indenter | sampling | depth mm | a / spacing | shape inferred | area % inferred | "
        "class given | area % | area σ % | force % (E* given) | E* % (F given) | sphere R % | "
        "class and size given | area % | area σ % | force % (E* given) | E* % (F given) | sphere R % |",
        "|" + "---|" * 18,
    ]
    for r in rows:
        if not r.get("found"):
            continue
        lines.append(
            f"| {r['indenter']} | {r['sampling']} | {r['depth_mm']} | "
            f"{r['contact_radius_spacings']:.1f} | {r['shape']} | {_pct(r['area_err'])} "
            f"{_given_cells(r.get('class'))} {_given_cells(r.get('size'))[1:]}"
        )
    return lines


def _given_summary(rows):
    """Rows within the target, inferred against given, over the same rows (those found)."""
    lines = [
        "| indenters | quantity | shape inferred | class given | class and size given | "
        "area within 2 reported σ: inferred / class / class and size |",
        "|---|---|---|---|---|---|",
    ]
    for group, names in _GROUPS:
        view = "tool" if "tool in view" in group else "clear"
        inside = [
            r
            for r in rows
            if r["in_model"] and r["indenter"] in names and r["view"] == view and r.get("found")
        ]
        for key, label in (
            ("area_err", "contact area"),
            ("force_err", "force given E*"),
            ("modulus_err", "E* given the force"),
            ("radius_err", "sphere radius"),
        ):
            cells, cover = [], []
            for kind in (None, "class", "size"):
                got = [r if kind is None else r.get(kind) for r in inside]
                given = [g for g in got if g is not None]
                errs = [abs(g[key]) for g in given if g.get("found") and g.get(key) is not None]
                lost = sum(1 for g in given if not g.get("found"))
                cells.append(
                    "-"
                    if not errs
                    else f"{sum(e <= TARGET for e in errs)}/{len(errs)}"
                    + (f" ({lost} lost)" if lost else "")
                    + f", median {100 * np.median(errs):.1f} %"
                )
                pairs = [
                    abs(g["area_err"]) <= 2 * g["area_sigma"]
                    for g in given
                    if g.get("found") and g.get("area_sigma")
                ]
                cover.append(f"{sum(pairs)}/{len(pairs)}" if pairs else "-")
            if all(c == "-" for c in cells):
                continue
            lines.append(
                f"| {group} | {label} | {' | '.join(cells)} | "
                f"{' / '.join(cover) if key == 'area_err' else ''} |"
            )
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("contact.md"))
    ap.add_argument(
        "--quick", action="store_true", help="Two depths per press, Poisson sampling only."
    )
    args = ap.parse_args(argv)
    rows = []
    t0 = time.perf_counter()
    for sampling in ("poisson",) if args.quick else ("poisson", "camera", TOOL):
        for name, inds, truth_kind, in_model in _indenters():
            if sampling == TOOL and name not in _GROUPS[-1][1]:
                continue  # the camera draws balls and fingers only
            got = _rows(name, inds, truth_kind, in_model, sampling, args.quick)
            for r in got:
                print(
                    name,
                    sampling,
                    r["depth_mm"],
                    r.get("shape"),
                    _pct(r.get("area_err")),
                    _pct(r.get("force_err")),
                    _pct(r.get("modulus_err")),
                    _pct(r.get("radius_err")),
                    flush=True,
                )
            rows += got
    total = time.perf_counter() - t0
    secs = [r["seconds"] for r in rows if "seconds" in r]
    text = [
        "# Contact mechanics from measured dents (issue 33)",
        "",
        f"`python benchmarks/accuracy/contact.py{' --quick' if args.quick else ''}`; "
        f"{datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC, {platform.machine()} "
        f"{platform.processor() or ''}, Python {sys.version.split()[0]}, curvskel {curvskel.__version__}; "
        f"{total:.0f} s in all; `with_contact` median {np.median(secs):.2f} s per frame.",
        "",
        "Errors are estimate / truth - 1. Truth: `truth.json`'s `contact_area` and `force` of the frame, "
        "E* = 1 MPa; for the boundary-element rows the contact area is solved again on 0.2 mm cells over "
        "the indenter (`TRUTH_GRID`): the simulator's 0.78 mm grid counts a strip of a few cells coarsely "
        "(the cube edge at 2-8 mm: -32 to +8 % of the converged area; the column 'area % (simulator's "
        "grid)' scores against it). 'a / spacing': the true contact radius sqrt(area / pi) in point spacings (the "
        "camera's: the median pixel step on the sheet). 'R err / σ': the sphere radius's error over its "
        "reported one-sigma uncertainty; 'error within 2 reported σ': how often the reported uncertainty "
        "(closed forms: the fit covariance scaled by the residual, its variances raised to the "
        "delete-a-sector jackknife's where larger, plus the systematic misfit beyond the noise moving the "
        "rim, widened where a sphere and a punch fit alike; for the stadium fit of other shapes, its covariance and half "
        "the spread of the areas of the fits the data cannot tell apart; with the contact hidden by the tool, the area itself) covers the error. "
        "'camera, tool in view': the tool drawn in the frames (`show_indenter=True`; the camera draws "
        "balls and fingers only); its pixels are left out of the fit and a dent whose middle it hides is "
        "fitted on its visible fall-off. 'holds from': the "
        "smallest true contact radius (or indentation over the displacement noise σ the analysis measured "
        "around the dent: 'δ/σ') from which every row of the group is within 15 %. "
        "Target: within 15 %.",
        "",
        "## Inside the model (half-space, frictionless, small strain)",
        "",
        *_summary(rows),
        "",
        "## Every row",
        "",
        *_table(rows),
        "",
        "## The indenter given (`with_contact(indenter=...)`)",
        "",
        "The same frames with the indenter's class given (only that model fitted), and its class and "
        "size (a sphere's or a punch's radius: not fitted). The cube's face is given as the round punch "
        "of its area (`GIVEN`); the edge as `edge` (the stadium with a wedge's pressure only), the "
        "lying cylinder as `cylinder` (a round pressure only); these take no size. A sphere radius "
        "given is not scored (it is the truth). 'lost': no estimate with the shape given (the closed "
        "form given did not fit). The rows scored are those found (detection does not depend on "
        "the option).",
        "",
        *_given_summary(rows),
        "",
        *_given_table(rows),
        "",
        "## Outside the model",
        "",
        "- 'sphere R6, deep': 4-8 mm into a 6 mm ball (δ/R 0.7-1.3; Hertz assumes δ << R), boundary-element "
        "truth with the ball's exact profile: outside the model. The exact ball steepens away from its "
        "tip, which the paraboloid fit reads as a smaller sphere: the radius comes out 24-33 % low at 6-8 mm "
        "(4 % at 4 mm), while the area (-33 to +21 %) and the force (within 8 %), set by the contact's "
        "size and the fall-off, stay closer.",
        "- A thin sheet on a rigid table: not measured: the simulator's sheet is a half-space. It is "
        "stiffer than a half-space (the force for a given indentation is larger), so the modulus from a "
        "force comes out too high and the force from a modulus too low, more so as the contact grows "
        "against the thickness.",
        "- Friction, adhesion, viscoelasticity: not modelled.",
        "",
    ]
    args.out.write_text("\n".join(text), encoding="utf-8")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
