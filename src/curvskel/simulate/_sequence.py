"""Pressing sequences: a planar sheet pressed by rigid indenters along a trajectory,
sampled as a CAD-like cloud or seen by a depth camera, with the truth of every frame."""

from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import NDArray

from .._validation import check_fraction, check_positive, check_positive_int
from .._version import __version__
from ..errors import CurvskelWarning
from ._camera import Camera
from ._contact import (
    DEFAULT_MODULUS,
)
from ._indenters import (
    FALLOFFS,
    Fingertip,
    Sphere,
    _Indenter,
    check_nonnegative,
    check_vector,
)
from ._mechanics import Grid, Mechanics
from ._scene import SimFrame, _Scene
from ._sheet import _rotation_to
from ._tool_view import check_drawable

__all__ = ["Sheet", "Trajectory", "SimSequence", "simulate_sequence", "DEFAULT_NOISE"]


# -- pressing sequences --------------------------------------------------------------------

#: Automatic grid: cells per sheet side, cells across the smallest indenter radius,
#: and the largest automatic grid side (the BEM's FFTs are twice this).
GRID_CELLS_PER_SHEET = 256
GRID_CELLS_PER_RADIUS = 8
MAX_AUTO_GRID_CELLS = 640
#: Largest grid side accepted with an explicit ``grid_spacing``.
MAX_GRID_CELLS = 2048
#: Default noise (m, along the normal) of point sampling; that of dented_sheet.
DEFAULT_NOISE = 0.0005

_SAMPLINGS = ("poisson", "uniform", "camera")
_MECHANICS = ("elastic", "profile")


@dataclass(frozen=True)
class Sheet:
    """The undeformed sheet: a rectangle, possibly tilted or gently curved.

    Attributes
    ----------
    size : (float, float)
        Side lengths (m), centred on the sheet's origin.
    normal : (3,) tuple of float
        Unit normal (towards the indenters) of the sheet in the output frame
        of point sampling (ignored by the camera, which defines the frame).
    offset : (3,) tuple of float
        Position of the sheet's centre in that frame.
    curvature : (float, float)
        Base shape :math:`z = (\\kappa_x x^2 + \\kappa_y y^2)/2` in the sheet
        frame (1/m; positive bends the edges towards the indenters). The
        deformation is computed for a flat sheet and added along the sheet
        normal, which is accurate while the radius of curvature is much
        larger than the contact.
    """

    size: tuple[float, float] = (0.3, 0.3)
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    curvature: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self):
        size = check_vector(self.size, "size", 2)
        if min(size) <= 0:
            raise ValueError(f"`size` must be two lengths > 0; got {self.size!r}")
        normal = np.asarray(check_vector(self.normal, "normal", 3))
        if np.linalg.norm(normal) == 0:
            raise ValueError("`normal` must be a non-zero vector; got (0, 0, 0)")
        curvature = check_vector(self.curvature, "curvature", 2)
        bend = max(abs(k) * s / 2 for k, s in zip(curvature, size, strict=True))
        if bend > 0.3:
            warnings.warn(
                f"`curvature` {curvature} bends the sheet by {np.degrees(bend):.0f} degrees "
                f"at its edges; the displacements are only accurate on gently curved sheets",
                CurvskelWarning,
                stacklevel=3,
            )
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "normal", tuple(float(v) for v in normal / np.linalg.norm(normal)))
        object.__setattr__(self, "offset", check_vector(self.offset, "offset", 3))
        object.__setattr__(self, "curvature", curvature)

    def base(self, xy) -> NDArray[np.float64]:
        """Height of the undeformed sheet at sheet-frame points ``(..., 2)``."""
        xy = np.asarray(xy, dtype=np.float64)
        return 0.5 * (self.curvature[0] * xy[..., 0] ** 2 + self.curvature[1] * xy[..., 1] ** 2)

    def describe(self) -> dict:
        return {k: list(v) for k, v in asdict(self).items()}


@dataclass(frozen=True)
class Trajectory:
    """Depth command of the indenters over a sequence: approach, press, hold, release.

    Attributes
    ----------
    n_frames : int
        Frames in the sequence (60 in the paper's experiments). Frames after
        the release rest at depth 0.
    approach, press, hold, release : int
        Frames of each phase, in this order; their sum is at most
        ``n_frames``.
    max_depth : float
        Depth command at the end of the press (m).
    slide : (float, float)
        In-plane displacement of all indenters during the hold (m): they
        slide at constant depth, then release where they arrived.
    clearance : float
        Height of the indenters above the sheet at frame 0 (m).

    Notes
    -----
    Frame ``k`` has depth command (negative = above the sheet)

    * approach, ``k < A``: :math:`-c\\,(A - k)/A`;
    * press, ``A <= k < A + P``: :math:`\\delta_{max}(k - A + 1)/P`, so
      ``onset_frame = A`` is the first frame in contact and
      ``peak_frame = A + P - 1`` the first at full depth;
    * hold: :math:`\\delta_{max}`;
    * release, from ``release_frame = A + P + H``:
      :math:`\\delta_{max}(1 - (j + 1)/R)` at its ``j``-th frame, 0 at its last.

    An indenter with ``lift`` > 0 touches when the command exceeds its lift.
    """

    n_frames: int = 60
    approach: int = 10
    press: int = 20
    hold: int = 15
    release: int = 15
    max_depth: float = 0.008
    slide: tuple[float, float] = (0.0, 0.0)
    clearance: float = 0.005

    def __post_init__(self):
        object.__setattr__(self, "n_frames", check_positive_int(self.n_frames, "n_frames"))
        for name in ("approach", "hold", "release"):
            object.__setattr__(self, name, check_positive_int(getattr(self, name), name, minimum=0))
        object.__setattr__(self, "press", check_positive_int(self.press, "press"))
        object.__setattr__(self, "max_depth", check_positive(self.max_depth, "max_depth"))
        object.__setattr__(self, "slide", check_vector(self.slide, "slide", 2))
        object.__setattr__(self, "clearance", check_nonnegative(self.clearance, "clearance"))
        total = self.approach + self.press + self.hold + self.release
        if total > self.n_frames:
            raise ValueError(
                f"`approach` + `press` + `hold` + `release` = {total} must be at most "
                f"`n_frames` = {self.n_frames}"
            )
        if self.hold == 0 and any(self.slide):
            raise ValueError(
                f"`slide` {self.slide} needs `hold` > 0: the indenters slide while holding"
            )

    @property
    def onset_frame(self) -> int:
        return self.approach

    @property
    def peak_frame(self) -> int:
        return self.approach + self.press - 1

    @property
    def release_frame(self) -> int | None:
        return self.approach + self.press + self.hold if self.release else None

    def depths(self) -> NDArray[np.float64]:
        """``(n_frames,)`` depth command of each frame (m)."""
        a, p, h, r = self.approach, self.press, self.hold, self.release
        k = np.arange(self.n_frames, dtype=np.float64)
        out = np.zeros(self.n_frames)
        if a:
            out[:a] = -self.clearance * (a - k[:a]) / a
        out[a : a + p] = self.max_depth * (k[a : a + p] - a + 1) / p
        out[a + p : a + p + h] = self.max_depth
        if r:
            j = k[a + p + h : a + p + h + r] - (a + p + h)
            out[a + p + h : a + p + h + r] = self.max_depth * (1.0 - (j + 1) / r)
        return out

    def offsets(self) -> NDArray[np.float64]:
        """``(n_frames, 2)`` in-plane offset of the indenters (m)."""
        k = np.arange(self.n_frames, dtype=np.float64)
        if self.hold == 0:
            return np.zeros((self.n_frames, 2))
        start = self.approach + self.press - 1
        frac = np.clip((k - start) / self.hold, 0.0, 1.0)
        return frac[:, None] * np.asarray(self.slide)[None, :]

    def describe(self) -> dict:
        out = asdict(self)
        out["slide"] = list(self.slide)
        return out


@dataclass(frozen=True, eq=False)
class SimSequence:
    """A simulated pressing sequence.

    Attributes
    ----------
    frames : list of SimFrame
    truth : dict
        JSON-ready: ``generator``, ``version``, ``seed`` (``None`` when ``rng``
        was a Generator), ``parameters`` (every input, the ``method`` used
        and the simulation ``grid``; ``coordinates`` is "world", the frame of
        ``Sheet.normal`` and ``Sheet.offset``, or "camera"), ``onset_frame``,
        ``peak_frame``, ``release_frame`` and ``frames`` (per frame: ``index``, ``file``, ``depth_command``,
        ``offset``, ``n_points``, ``n_valid`` and ``deformations``, one per
        indenter in contact: ``id``, ``center``, ``contact_center``,
        ``depth``, ``max_displacement``, ``area``, ``volume``,
        ``contact_area``, ``force``). It is what ``truth.json`` holds.
    """

    frames: list[SimFrame]
    truth: dict


def _as_indenters(indenters) -> tuple:
    if isinstance(indenters, _Indenter):
        return (indenters,)
    try:
        items = tuple(indenters)
    except TypeError:
        raise TypeError(
            f"`indenters` must be an indenter (Sphere, Cube, FlatPunch, Fingertip) or a "
            f"sequence of them; got {type(indenters).__name__}"
        ) from None
    if not items:
        raise ValueError("`indenters` is empty; give at least one indenter")
    for i, item in enumerate(items):
        if not isinstance(item, _Indenter):
            raise TypeError(
                f"`indenters[{i}]` must be a Sphere, Cube, FlatPunch or Fingertip; "
                f"got {type(item).__name__}"
            )
    return items


def _choose_grid(indenters, sheet: Sheet, offsets, grid_spacing) -> Grid:
    half = np.asarray(sheet.size) / 2
    # fields live in the indenters' frame: the sheet seen from every offset, and the indenters
    lo = np.minimum(-half - offsets.max(axis=0), 0.0)
    hi = np.maximum(half - offsets.min(axis=0), 0.0)
    for ind in indenters:
        c = np.asarray(ind.center)
        lo = np.minimum(lo, c - ind.reach)
        hi = np.maximum(hi, c + ind.reach)
    extent = float((hi - lo).max())
    if grid_spacing is None:
        h = min(
            min(sheet.size) / GRID_CELLS_PER_SHEET,
            min(ind.size for ind in indenters) / GRID_CELLS_PER_RADIUS,
        )
        h = max(h, extent / MAX_AUTO_GRID_CELLS)
    else:
        h = check_positive(grid_spacing, "grid_spacing")
        if extent / h > MAX_GRID_CELLS:
            raise ValueError(
                f"`grid_spacing` {h:g} needs a grid of {extent / h:.0f} cells per side "
                f"(at most {MAX_GRID_CELLS}); choose a coarser spacing"
            )
    rows, cols = (int(np.ceil((hi[i] - lo[i]) / h)) + 1 for i in (1, 0))
    return Grid((float(lo[0]), float(lo[1])), float(h), (rows, cols))


def simulate_sequence(
    indenters,
    trajectory=None,
    *,
    sheet=None,
    sampling="poisson",
    spacing=0.002,
    camera=None,
    noise=None,
    mechanics="elastic",
    falloff="smooth",
    falloff_radius=None,
    modulus=DEFAULT_MODULUS,
    grid_spacing=None,
    footprint_fraction=0.1,
    noise_sigmas=2.0,
    resample=False,
    show_indenter=False,
    rng=0,
) -> SimSequence:
    """Simulate a sheet pressed by rigid indenters: clouds and ground truth for every frame.

    Parameters
    ----------
    indenters : indenter or sequence of indenters
        :class:`Sphere`, :class:`Cube`, :class:`FlatPunch`, :class:`Fingertip`
        (several at once, e.g. :func:`hand_grasp`), positioned in the sheet
        frame; each moves with the trajectory's depth command minus its
        ``lift``.
    trajectory : Trajectory, optional
        Default ``Trajectory()``: 60 frames, 8 mm deep.
    sheet : Sheet, optional
        Default ``Sheet()``: a flat 30 x 30 cm sheet.
    sampling : {"poisson", "uniform", "camera"}
        Poisson-disk or uniform random points (a CAD-like unstructured cloud,
        one point per ``spacing**2``, in the frame given by ``sheet.normal``
        and ``sheet.offset``), or a depth camera's organized view (points in
        the camera frame).
    spacing : float
        Mean point spacing of point sampling (m).
    camera : Camera, optional
        The camera of ``sampling="camera"`` (default ``Camera()``).
    noise : float, optional
        Gaussian noise along the sheet normal of point sampling (m); default
        0.5 mm. The camera has its own depth noise (``Camera.depth_noise``).
    mechanics : {"elastic", "profile"}
        "elastic": the sheet is an elastic half-space (closed forms for a lone
        sphere or flat punch, boundary elements otherwise; the lone sphere
        is Hertz's paraboloid, accurate while depth << radius, while spheres
        among other indenters keep their exact shape). "profile": each
        indenter pushes the sheet down by its depth times a sculpting
        ``falloff`` of the distance to its lowest points, like the
        proportional editing of a 3-D modelling tool (the paper's Blender
        scenes); the deepest indenter shapes the surface.
    falloff : str
        Falloff curve of the profile mode (see :func:`falloff`).
    falloff_radius : float, optional
        Falloff radius of the profile mode (m); default 3 x each indenter's
        radius (half side for a cube).
    modulus : float
        Plane-strain modulus :math:`E^*` of the sheet (Pa); only scales the
        reported forces (the motion is displacement-controlled).
    grid_spacing : float, optional
        Cell size of the simulation grid (m) on which contact is solved and
        areas and volumes are integrated; default the finer of sheet/256 and
        smallest indenter radius/8 (at most 640 cells per side).
    footprint_fraction : float
        A deformation's footprint is where its displacement reaches this
        fraction of its depth (0.1, as in :func:`dented_sheet`) ...
    noise_sigmas : float
        ... and at least this many noise standard deviations at that point.
    resample : bool
        Draw new sample positions for every frame (a scanner) instead of
        keeping them (a deforming mesh).
    show_indenter : bool, optional
        With ``sampling="camera"``: the camera sees the tool too (a
        :class:`Sphere` as a ball-ended tool with a shaft, a :class:`Fingertip`
        as its capsule; :mod:`curvskel.simulate._tool_view`), which hides the
        sheet behind it; its pixels are labelled -2 in the truth.
    rng : int or numpy.random.Generator
        Seed; every random number comes from ``np.random.default_rng(rng)``.

    Returns
    -------
    SimSequence

    Raises
    ------
    ValueError, TypeError
        For invalid parameters, naming the parameter.

    Notes
    -----
    *Mechanics.* Displacement-controlled frictionless contact of rigid
    indenters with an elastic half-space; only the normal displacement is
    modelled (in-plane surface displacements, which depend on Poisson's ratio,
    are ignored) and the sheet is infinitely thick and wide, so edges do not
    stiffen it. See :func:`hertz_displacement`, :func:`flat_punch_displacement`
    and :func:`solve_contact`. Sliding is quasi-static and frictionless: the
    field moves with the indenters. The indenters are not drawn and do not
    hide the sheet from the camera unless ``show_indenter``.

    *Ground truth.* Per point, as in :class:`SimFrame`; per deformation
    (``truth["frames"][k]["deformations"]``), integrated on the simulation
    grid over the sheet: ``depth`` = minus the indenter's penetration (signed
    like the analysis: negative for a dent), ``max_displacement`` = the
    deepest total displacement in its footprint, ``area`` and ``volume``
    (signed) of the footprint, ``contact_area``, ``force`` (N, elastic mode),
    ``center`` = the indenter's ``center`` on the undeformed sheet and
    ``contact_center`` = the centroid of its contact on the deformed sheet,
    both 3-D in the output frame.

    References
    ----------
    .. [1] C. M. Mateo, P. Gil, F. Torres, "Computation of curvature skeleton
           to measure deformations in surfaces", ROBOT 2017: Third Iberian
           Robotics Conference, Sect. 4 (the pressing experiments).

    Examples
    --------
    >>> seq = simulate_sequence(Sphere(0.02), Trajectory(n_frames=3, approach=1, press=1,
    ...                         hold=1, release=0), sheet=Sheet(size=(0.1, 0.1)), spacing=0.004)
    >>> [f["depth_command"] for f in seq.truth["frames"]]
    [-0.005, 0.008, 0.008]
    >>> int((seq.frames[0].labels >= 0).sum()), bool((seq.frames[1].labels == 0).any())
    (0, True)
    """
    inds = _as_indenters(indenters)
    traj = Trajectory() if trajectory is None else trajectory
    if not isinstance(traj, Trajectory):
        raise TypeError(f"`trajectory` must be a Trajectory; got {type(traj).__name__}")
    sheet = Sheet() if sheet is None else sheet
    if not isinstance(sheet, Sheet):
        raise TypeError(f"`sheet` must be a Sheet; got {type(sheet).__name__}")
    _check_choices(sampling=sampling, mechanics=mechanics, falloff=falloff)
    falloff_radius = check_positive(falloff_radius, "falloff_radius", allow_none=True)
    modulus = check_positive(modulus, "modulus")
    fraction = check_fraction(footprint_fraction, "footprint_fraction")
    n_sigmas = check_nonnegative(noise_sigmas, "noise_sigmas")
    camera, spacing, noise = _sampling(sampling, camera, spacing, noise, sheet)
    if show_indenter:
        if sampling != "camera":
            raise ValueError(
                "`show_indenter` draws the tool in a camera's frames: use sampling='camera'"
            )
        check_drawable(inds)
    gen = np.random.default_rng(rng)

    depths, offsets = traj.depths(), traj.offsets()
    _warn_too_deep(inds, traj)
    grid = _choose_grid(inds, sheet, offsets, grid_spacing)
    mech = Mechanics(
        inds,
        grid,
        mode=mechanics,
        modulus=modulus,
        falloff_kind=falloff,
        falloff_radius=falloff_radius,
    )
    scene = _Scene(
        sheet,
        sampling,
        spacing,
        camera,
        noise,
        gen,
        rotation=_rotation_to(sheet.normal),
        tool=inds if show_indenter else None,
    )
    parameters = {
        "indenters": [ind.describe() for ind in inds],
        "trajectory": traj.describe(),
        "sheet": sheet.describe(),
        "sampling": sampling,
        "spacing": spacing,
        "camera": None if camera is None else camera.describe(),
        "noise": noise,
        "mechanics": mechanics,
        "method": mech.method,
        "falloff": falloff,
        "falloff_radius": [float(r) for r in mech.falloff_radii]
        if mechanics == "profile"
        else None,
        "modulus": modulus,
        "grid": grid.describe(),
        "footprint_fraction": fraction,
        "noise_sigmas": n_sigmas,
        "resample": bool(resample),
        "show_indenter": bool(show_indenter),
        "frame_format": "pcd" if sampling == "camera" else "ply",
        "coordinates": "camera" if sampling == "camera" else "world",
    }
    frames = [
        scene.frame(
            k, mech.field(depths[k]), depths[k], offsets[k], fraction, n_sigmas, resample=resample
        )
        for k in range(traj.n_frames)
    ]
    truth = {
        "generator": "curvskel.simulate.simulate_sequence",
        "version": __version__,
        "seed": int(rng)
        if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool)
        else None,
        "parameters": parameters,
        "onset_frame": traj.onset_frame,
        "peak_frame": traj.peak_frame,
        "release_frame": traj.release_frame,
        "frames": [f.truth for f in frames],
    }
    return SimSequence(frames, truth)


def _check_choices(**given) -> None:
    for name, value in given.items():
        allowed = {"sampling": _SAMPLINGS, "mechanics": _MECHANICS, "falloff": FALLOFFS}[name]
        if value not in allowed:
            raise ValueError(f"`{name}` must be one of {', '.join(allowed)}; got {value!r}")


def _sampling(sampling, camera, spacing, noise, sheet):
    """The camera (camera sampling: a default one), point spacing and noise (point sampling)."""
    if sampling == "camera":
        camera = Camera() if camera is None else camera
        if not isinstance(camera, Camera):
            raise TypeError(f"`camera` must be a Camera; got {type(camera).__name__}")
        if noise is not None:
            raise ValueError(
                "`noise` applies to point sampling; for the camera set Camera(depth_noise=...)"
            )
        if sheet.normal != (0.0, 0.0, 1.0) or sheet.offset != (0.0, 0.0, 0.0):
            warnings.warn(
                "`sheet.normal` and `sheet.offset` are ignored with sampling='camera': the "
                "camera's distance, tilt and azimuth place the sheet",
                CurvskelWarning,
                stacklevel=3,
            )
        return camera, None, noise
    if camera is not None:
        raise ValueError(f"`camera` is only used with sampling='camera'; got sampling={sampling!r}")
    spacing = check_positive(spacing, "spacing")
    noise = DEFAULT_NOISE if noise is None else check_nonnegative(noise, "noise")
    return camera, spacing, noise


def _warn_too_deep(inds, traj) -> None:
    for i, ind in enumerate(inds):
        if isinstance(ind, (Sphere, Fingertip)) and traj.max_depth - ind.lift > ind.radius:
            warnings.warn(
                f"`indenters[{i}]` goes {traj.max_depth - ind.lift:g} m deep, more than its "
                f"radius {ind.radius:g} m: the contact reaches its side",
                CurvskelWarning,
                stacklevel=3,
            )
