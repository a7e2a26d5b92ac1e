"""Shared hypothesis strategies: seeded clouds, rigid motions, random graphs.

Hypothesis draws only small integers and floats (seeds, sizes, angles); the
arrays themselves come from ``np.random.default_rng(seed)``, so every example
is reproducible from its printed arguments and free of the pathological
duplicates that raw float strategies produce.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from hypothesis import strategies as st

__all__ = [
    "seeds",
    "cloud_kinds",
    "make_cloud",
    "clouds",
    "rotation_from_quaternion",
    "rotations",
    "translations",
    "scales",
    "random_graph",
    "graphs_with_curvature",
]

seeds = st.integers(min_value=0, max_value=2**32 - 1)
cloud_kinds = st.sampled_from(["blob", "noisy_plane", "sphere_patch", "dented_sheet"])


def make_cloud(seed: int, n: int, kind: str = "blob") -> np.ndarray:
    """A small ``(n, 3)`` cloud of one of a few surface-like shapes."""
    rng = np.random.default_rng(seed)
    if kind == "blob":
        return rng.normal(size=(n, 3)) * np.array([1.0, 0.7, 0.4])
    xy = rng.uniform(-1.0, 1.0, size=(n, 2))
    if kind == "noisy_plane":
        z = 1e-3 * rng.normal(size=n)
    elif kind == "sphere_patch":
        z = np.sqrt(4.0 - (xy**2).sum(axis=1))
    elif kind == "dented_sheet":
        z = -0.3 * np.exp(-(xy**2).sum(axis=1) / 0.1) + 1e-4 * rng.normal(size=n)
    else:  # pragma: no cover - a typo in a test
        raise ValueError(kind)
    return np.column_stack([xy, z])


@st.composite
def clouds(draw, min_points: int = 20, max_points: int = 80, kinds=cloud_kinds):
    """A seeded cloud ``(n, 3)``; the seed and kind are shown on failure."""
    seed = draw(seeds)
    n = draw(st.integers(min_value=min_points, max_value=max_points))
    kind = draw(kinds)
    return make_cloud(seed, n, kind)


def rotation_from_quaternion(q) -> np.ndarray:
    """The rotation matrix of the (normalised) quaternion ``q = (w, x, y, z)``."""
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


@st.composite
def rotations(draw) -> np.ndarray:
    """A uniformly random rotation (a normalised Gaussian quaternion)."""
    q = np.random.default_rng(draw(seeds)).normal(size=4)
    return rotation_from_quaternion(q)


translations = st.lists(st.floats(-100.0, 100.0), min_size=3, max_size=3).map(np.array)
scales = st.floats(min_value=1e-3, max_value=1e3)


def random_graph(rng: np.random.Generator, n: int, mean_degree: float) -> sp.csr_matrix:
    """A symmetric random graph (Erdos-Renyi) without self-loops, unit weights."""
    p = min(1.0, mean_degree / max(n - 1, 1))
    upper = np.triu(rng.random((n, n)) < p, k=1)
    dense = (upper | upper.T).astype(np.float64)
    return sp.csr_matrix(dense)


@st.composite
def graphs_with_curvature(draw, min_points: int = 5, max_points: int = 60):
    """``(adjacency, curvature)``: a random sparse graph and curvatures with a few NaN."""
    rng = np.random.default_rng(draw(seeds))
    n = draw(st.integers(min_value=min_points, max_value=max_points))
    degree = draw(st.floats(min_value=0.5, max_value=4.0))
    adjacency = random_graph(rng, n, degree)
    curvature = rng.random(n)
    curvature[rng.random(n) < 0.05] = np.nan
    return adjacency, curvature
