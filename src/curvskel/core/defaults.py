"""The defaults of :func:`~curvskel.analyze` a user sets, in one module that imports nothing:
the stages read them from here, and so do the command line's options (``curvskel --help``
shows them) without loading the pipeline."""

__all__ = [
    "HISTOGRAM_BINS",
    "N_LEVELS",
    "N_PATHS",
    "MIN_REGION_POINTS",
    "FOOTPRINT_FRACTION",
    "METHODS",
]

#: Histogram bins of the curvature (Eq. 7 of the paper).
HISTOGRAM_BINS = 256
#: Curvature levels, the flat one included (Eq. 6).
N_LEVELS = 8
#: Paths reported per deformation by default (Fig. 3 of the paper shows 12).
N_PATHS = 12
#: Smallest deformation, in points.
MIN_REGION_POINTS = 30
#: A footprint is where the surface is displaced by at least this fraction
#: of the deformation's depth (and FOOTPRINT_SIGMAS of the sensor noise).
FOOTPRINT_FRACTION = 0.1
#: The methods :func:`~curvskel.analyze` runs: ours (the default), and the paper's
#: algorithm as written (:mod:`curvskel.core.paper`).
METHODS = ("default", "paper")
