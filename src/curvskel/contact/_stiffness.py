"""Forces measured beside the camera, and the stiffness of the pressed object over a sequence.

A force file is a CSV with a header: a ``frame`` (or ``index``) column or a
``stamp`` (or ``time``, seconds) column, and a ``force`` (or ``newtons``,
``fz``) column in newtons. Frames are matched by index, or by time stamp
(the force interpolated linearly at the frame's stamp, within the file's
time span).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..errors import CurvskelError

__all__ = [
    "ForceRecord",
    "ForceFileError",
    "read_forces",
    "StiffnessFit",
    "fit_stiffness",
    "CONFIDENCE",
]

#: Level of the confidence interval of the fitted modulus.
CONFIDENCE = 0.95
#: The force-indentation law of each indenter class: F proportional to indentation to this power.
EXPONENTS = {"sphere": 1.5, "flat_punch": 1.0}

_FRAME_NAMES = ("frame", "index", "frame_index")
_STAMP_NAMES = ("stamp", "time", "t", "timestamp", "seconds")
_FORCE_NAMES = ("force", "newtons", "n", "fz", "force_n", "f")


class ForceFileError(CurvskelError, ValueError):
    """A force file is missing, malformed, or matches no frame."""


@dataclass(frozen=True, eq=False)
class ForceRecord:
    """Forces (N) by frame index or by time stamp (s).

    Attributes
    ----------
    key : {"frame", "stamp"}
    at : (M,) ndarray of float
        Frame indices or stamps, increasing.
    newtons : (M,) ndarray of float
    source : str
    """

    key: str
    at: NDArray[np.float64]
    newtons: NDArray[np.float64]
    source: str = "forces"

    def force(self, index: int, stamp: float | None) -> float | None:
        """The force of frame ``index`` (with ``stamp``), or None where the record says nothing."""
        if self.key == "frame":
            hit = np.flatnonzero(self.at == index)
            return float(self.newtons[hit[0]]) if hit.size else None
        if stamp is None or not self.at[0] <= stamp <= self.at[-1]:
            return None
        return float(np.interp(stamp, self.at, self.newtons))

    def describe(self) -> dict:
        return {"source": self.source, "key": self.key, "n": int(self.at.size)}


#: The message type of ``read_forces(bag, topic=...)``.
WRENCH = "geometry_msgs/msg/WrenchStamped"


def _read_wrench_topic(path, topic: str) -> ForceRecord:
    from ..io._bag import Recording

    rec = Recording(path)
    try:
        if topic not in rec.topics:
            wrenches = [n for n, (t, _, _) in sorted(rec.topics.items()) if t == WRENCH]
            raise ForceFileError(
                f"{str(path)!r} has no topic {topic!r}; its WrenchStamped topics: "
                f"{', '.join(wrenches) or 'none'}"
            )
        if rec.topics[topic][0] != WRENCH:
            raise ForceFileError(
                f"topic {topic!r} of {str(path)!r} holds {rec.topics[topic][0]}, not {WRENCH}"
            )
        from ..io._ros import stamp_seconds

        at, newtons = [], []
        for t, msg in rec._messages(topic):
            stamp = stamp_seconds(msg.header)
            f = msg.wrench.force
            at.append(stamp if stamp is not None else t * 1e-9)
            newtons.append(float(np.sqrt(f.x * f.x + f.y * f.y + f.z * f.z)))
    finally:
        rec.close()
    if not at:
        raise ForceFileError(f"topic {topic!r} of {str(path)!r} has no messages")
    order = np.argsort(at, kind="stable")
    return ForceRecord(
        "stamp", np.asarray(at)[order], np.asarray(newtons)[order], f"{Path(path).name}:{topic}"
    )


def read_forces(path, *, topic: str | None = None) -> ForceRecord:
    """Read a force CSV (see the module's docstring), or a bag's ``geometry_msgs/WrenchStamped`` topic.

    Parameters
    ----------
    path : str or os.PathLike
        The CSV; or with ``topic`` a ROS 1 / ROS 2 bag (``curvskel[ros]``).
    topic : str, optional
        A WrenchStamped topic: each message's header stamp (its bag time if
        unset) and the magnitude of its force (N; the normal force of a
        frictionless contact, whatever the sensor's axes).

    Raises
    ------
    ForceFileError
        If the file is missing or unreadable, has no recognised columns,
        holds a value that is not a finite number, or is empty; or the
        topic is missing, of another type or empty.
    """
    if topic is not None:
        return _read_wrench_topic(path, topic)
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise ForceFileError(
            f"force file {str(p)!r} cannot be read ({exc.strerror or exc}); give a CSV of "
            f"frame,force or stamp,force in newtons"
        ) from None
    rows = [r for r in csv.reader(text.splitlines()) if r and any(c.strip() for c in r)]
    if not rows:
        raise ForceFileError(
            f"force file {str(p)!r} is empty; give a CSV with a header frame,force "
            f"(or stamp,force) and one row per frame, in newtons"
        )
    header = [c.strip().lower() for c in rows[0]]
    key_col = next(((i, "frame") for i, c in enumerate(header) if c in _FRAME_NAMES), None) or next(
        ((i, "stamp") for i, c in enumerate(header) if c in _STAMP_NAMES), None
    )
    force_col = next((i for i, c in enumerate(header) if c in _FORCE_NAMES), None)
    if key_col is None or force_col is None:
        raise ForceFileError(
            f"force file {str(p)!r}: the header {','.join(rows[0])!r} needs a frame (or stamp) "
            f"column and a force column, e.g. 'frame,force'"
        )
    at, newtons = [], []
    for line, r in enumerate(rows[1:], start=2):
        try:
            a, f = float(r[key_col[0]]), float(r[force_col])
        except (ValueError, IndexError):
            raise ForceFileError(
                f"force file {str(p)!r} line {line}: {','.join(r)!r} is not two numbers "
                f"({header[key_col[0]]}, {header[force_col]})"
            ) from None
        if not (np.isfinite(a) and np.isfinite(f)):
            raise ForceFileError(
                f"force file {str(p)!r} line {line}: {','.join(r)!r} is not finite"
            )
        at.append(a)
        newtons.append(f)
    if not at:
        raise ForceFileError(f"force file {str(p)!r} has a header but no rows")
    order = np.argsort(at, kind="stable")
    return ForceRecord(key_col[1], np.asarray(at)[order], np.asarray(newtons)[order], p.name)


@dataclass(frozen=True)
class StiffnessFit:
    """The force-indentation law of a sequence and the plane-strain modulus it gives.

    Attributes
    ----------
    shape : str
        The indenter class seen in most frames.
    modulus : float
        :math:`E^*` (Pa), the mean of the frames' :math:`F_k / C_k`.
    modulus_interval : (float, float)
        Its ``CONFIDENCE`` interval (Student's t on the residuals, and the
        indenter size's own uncertainty).
    exponent, exponent_error : float
        The power :math:`n` of :math:`F \\propto \\delta^n` fitted in log-log
        (1.5 for a sphere, 1 for a flat punch), a check of the model.
    frames : list of int
        The frames used.
    indentation, force : (K,) ndarray of float
        Their indentations (m) and forces (N): the force-indentation curve.
    size : float or None
        The indenter size pooled over the frames (m), which sets ``C_k``.
    """

    shape: str
    modulus: float
    modulus_interval: tuple[float, float]
    exponent: float
    exponent_error: float
    frames: list
    indentation: NDArray[np.float64]
    force: NDArray[np.float64]
    size: float | None

    def to_dict(self) -> dict:
        return {
            "shape": self.shape,
            "modulus": {
                "value": self.modulus,
                "interval": list(self.modulus_interval),
                "confidence": CONFIDENCE,
                "unit": "Pa",
            },
            "exponent": {
                "value": self.exponent,
                "error": self.exponent_error,
                "expected": EXPONENTS.get(self.shape),
            },
            "indenter_size": {"value": self.size, "unit": "m"},
            "frames": list(self.frames),
            "curve": {"indentation_m": self.indentation.tolist(), "force_n": self.force.tolist()},
        }


def fit_stiffness(points: list[dict]) -> StiffnessFit:
    """Fit :math:`E^*` to a sequence's contacts and forces.

    Parameters
    ----------
    points : list of dict
        One per frame: ``frame``, ``force`` (N), and the frame's contact
        summary (``shape``, ``indentation_m``, ``contact_radius_m``,
        ``size_m``, ``size_error_m``, ``load_per_modulus`` (m²)).

    Returns
    -------
    StiffnessFit

    Raises
    ------
    ForceFileError
        With fewer than two frames holding both a contact and a force > 0.

    Notes
    -----
    The shape is the majority of the frames'. A sphere's radius :math:`R`
    and a punch's radius :math:`a` are pooled (inverse-variance mean over
    the frames) and each frame's compliance is
    :math:`C_k = \\tfrac43 R^{1/2}\\delta_k^{3/2}` (Hertz) or
    :math:`2a\\delta_k`; for another shape the deconvolved load
    :math:`C_k = \\sum p h^2/E^*`. Then :math:`E^*` is the mean of the frames'
    :math:`F_k/C_k` (errors relative to the force, as a load cell's and the indentation's are),
    its interval Student's t on their spread, widened by the pooled size's uncertainty.
    """
    pts = [
        p
        for p in points
        if p.get("force") is not None and p["force"] > 0 and p["indentation_m"] > 0
    ]
    if len(pts) < 2:
        raise ForceFileError(
            f"the stiffness needs at least two frames with both a contact and a force > 0; "
            f"{len(pts)} found: check that the force file's frames (or stamps) match the "
            f"sequence's"
        )
    shapes = [p["shape"] for p in pts]
    shape = max(("sphere", "flat_punch", "other", *sorted(set(shapes))), key=shapes.count)
    delta = np.array([p["indentation_m"] for p in pts])
    force = np.array([p["force"] for p in pts])
    size = None
    size_rel = 0.0
    if shape in EXPONENTS:
        same = [p for p in pts if p["shape"] == shape and p.get("size_error_m")]
        s = np.array([p["size_m"] for p in same])
        var = np.array([p["size_error_m"] for p in same]) ** 2
        if s.size:
            wts = 1.0 / np.maximum(var, 1e-300)
            size = float(np.sum(wts * s) / wts.sum())
            size_rel = float(np.sqrt(1.0 / wts.sum())) / size
        else:
            size = float(np.median([p["size_m"] for p in pts]))
    if shape == "sphere":
        assert size is not None  # pooled above for every shape of EXPONENTS
        c = 4.0 / 3.0 * np.sqrt(size) * delta**1.5
        size_rel *= 0.5  # E* goes as R^(-1/2)
    elif shape == "flat_punch":
        assert size is not None  # pooled above for every shape of EXPONENTS
        c = 2.0 * size * delta
    else:
        c = np.array([p["load_per_modulus"] for p in pts])
    from scipy import stats

    # relative errors (a force sensor's, the indentation's): each frame's F/C weighs the same
    each = force / c
    modulus = float(each.mean())
    n = len(pts)
    rel = float(each.std(ddof=1)) / np.sqrt(n) / modulus if modulus > 0 else np.inf
    t = float(stats.t.ppf(0.5 + CONFIDENCE / 2, max(n - 1, 1)))
    half = modulus * t * float(np.sqrt(rel**2 + size_rel**2))
    lx, ly = np.log(delta), np.log(force)
    if n >= 3 and np.ptp(lx) > 0:
        reg = stats.linregress(lx, ly)
        exponent, exp_err = float(reg.slope), float(reg.stderr)
    else:
        exponent, exp_err = float("nan"), float("nan")
    return StiffnessFit(
        shape,
        modulus,
        (modulus - half, modulus + half),
        exponent,
        exp_err,
        [p["frame"] for p in pts],
        delta,
        force,
        size,
    )
