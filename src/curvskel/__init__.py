"""curvskel: find and measure deformations on mostly flat surfaces from 3-D point clouds.

An implementation of Mateo, Gil & Torres, *Computation of Curvature Skeleton
to Measure Deformations in Surfaces* (ROBOT 2017): PCA curvature, a curvature
histogram with an Otsu threshold, level curves, octree 26-adjacency, region
growing from the maximum-curvature point and Dijkstra minimum paths from the
critical point to the boundary.

The pipeline, one public function per stage:

====================  ===========================================
read                  :func:`read_cloud`, :func:`from_depth`, :func:`open_frames` (sequences, ROS bags)
neighbourhoods        :func:`neighbors_knn`, :func:`neighbors_radius`, :func:`neighbors_window`
curvature             :func:`compute_curvature`
histogram, threshold  :func:`curvature_histogram`, :func:`threshold_otsu`, :func:`threshold_noise_floor`
level curves          :func:`curvature_levels`
adjacency             :func:`adjacency_voxel`, :func:`adjacency_grid`
regions               :func:`grow_regions`, :func:`find_regions`, :func:`boundary_points`
skeleton              :func:`curvature_skeleton`
descriptors           :func:`describe_region`, :func:`describe_paths`
all of it             :func:`analyze`
live                  :class:`Monitor`: each frame as it comes, tracked, contact events causal
first run             :func:`warmup`: compile the kernels once, ahead of the first analysis
====================  ===========================================
"""

from ._threads import configure_threads as _configure_threads
from ._version import __version__

_configure_threads()  # before any numba kernel starts its threads (see _threads)

#: Where each public name lives; imported on first use (PEP 562), so that
#: ``curvskel --version`` and ``import curvskel.errors`` do not load numba and scipy.
_LAZY = {
    "adjacency_connected": ".core.adjacency",
    "adjacency_grid": ".core.adjacency",
    "adjacency_voxel": ".core.adjacency",
    "Analysis": ".core.result",
    "Deformation": ".core.result",
    "analyze": ".core.pipeline",
    "PointCloud": ".cloud",
    "as_cloud": ".io",
    "CurvatureField": ".core.curvature",
    "compute_curvature": ".core.curvature",
    "DeformationDescription": ".core.describe",
    "PathProfile": ".core.describe",
    "describe_paths": ".core.describe",
    "describe_region": ".core.describe",
    "point_areas": ".core.describe",
    "CloudFormatError": ".errors",
    "CurvskelError": ".errors",
    "CurvskelWarning": ".errors",
    "CurvskelDeprecationWarning": ".errors",
    "IntrinsicsError": ".errors",
    "OutputError": ".errors",
    "FrameSource": ".io.frames",
    "open_frames": ".io.frames",
    "from_depth": ".io",
    "read_cloud": ".io",
    "curvature_levels": ".core.levels",
    "CurvatureScale": ".core.multiscale",
    "curvature_scales": ".core.multiscale",
    "Neighborhoods": ".core.neighbors",
    "neighbors_knn": ".core.neighbors",
    "neighbors_radius": ".core.neighbors",
    "neighbors_window": ".core.neighbors",
    "point_spacing": ".core.neighbors",
    "Plane": ".core.reference",
    "fit_plane": ".core.reference",
    "fit_quadric": ".core.reference",
    "Region": ".core.regions",
    "boundary_points": ".core.regions",
    "find_regions": ".core.regions",
    "grow_regions": ".core.regions",
    "ScaleChoice": ".core.scale",
    "choose_radius": ".core.scale",
    "choose_window": ".core.scale",
    "estimate_noise": ".core.scale",
    "Skeleton": ".core.skeleton",
    "curvature_skeleton": ".core.skeleton",
    "CurvatureHistogram": ".core.threshold",
    "curvature_histogram": ".core.threshold",
    "threshold_noise_floor": ".core.threshold",
    "threshold_otsu": ".core.threshold",
    "warmup": "._warmup",
    "Monitor": ".live",
}


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'curvskel' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))


__all__ = [
    "__version__",
    "Analysis",
    "Deformation",
    "analyze",
    "PointCloud",
    "read_cloud",
    "as_cloud",
    "from_depth",
    "FrameSource",
    "open_frames",
    "Neighborhoods",
    "neighbors_knn",
    "neighbors_radius",
    "neighbors_window",
    "point_spacing",
    "CurvatureField",
    "compute_curvature",
    "CurvatureHistogram",
    "curvature_histogram",
    "threshold_otsu",
    "threshold_noise_floor",
    "curvature_levels",
    "adjacency_voxel",
    "adjacency_connected",
    "adjacency_grid",
    "CurvatureScale",
    "curvature_scales",
    "Plane",
    "fit_plane",
    "fit_quadric",
    "Region",
    "grow_regions",
    "boundary_points",
    "find_regions",
    "Skeleton",
    "curvature_skeleton",
    "DeformationDescription",
    "PathProfile",
    "describe_region",
    "describe_paths",
    "point_areas",
    "ScaleChoice",
    "choose_radius",
    "choose_window",
    "estimate_noise",
    "CurvskelError",
    "CloudFormatError",
    "IntrinsicsError",
    "OutputError",
    "CurvskelWarning",
    "CurvskelDeprecationWarning",
    "warmup",
    "Monitor",
]
