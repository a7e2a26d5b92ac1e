"""Neighbourhoods of every point: k nearest, fixed radius, or an image window.

All three return the same :class:`Neighborhoods` CSR structure, indexed by the
cloud's full point order (invalid pixels of an organized cloud get empty
rows and never appear as anyone's neighbour). The mean point spacing
(:func:`point_spacing`, :func:`planar_rows`) is measured on them in
:mod:`curvskel.core._spacing`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .._kernels.cellgrid import _index_dtype
from .._kernels.knn import KnnMoments, farthest
from .._kernels.radius import RadiusCells, _scatter_pairs
from .._validation import check_positive, check_positive_int, check_shape, valid_subset
from ._nearest import KnnCells, _nearest, _tree, morton_order
from ._spacing import planar_rows, point_spacing

__all__ = [
    "Neighborhoods",
    "morton_order",
    "neighbors_knn",
    "neighbors_radius",
    "neighbors_window",
    "point_spacing",
    "planar_rows",
]


class Neighborhoods:
    """Per-point neighbour lists in compressed sparse row form.

    Attributes
    ----------
    indptr : (N + 1,) ndarray of int64
        Row ``i`` of the lists is ``indices[indptr[i]:indptr[i + 1]]``.
    indices : (nnz,) ndarray of int32 or int64
        Neighbour indices into the cloud; every valid point lists itself
        (as in PCL, the query point counts as one of its ``k`` neighbours).
    method : str
        ``"knn"``, ``"radius"`` or ``"window"``.
    parameters : dict
        The parameter that built it (``{"k": 30}``, ``{"radius": 0.01}``,
        ``{"window": 5}``).
    grid : tuple or None
        For image windows, ``(valid, (H, W))``: the rows are implied by the
        grid, so :func:`~curvskel.core.curvature.compute_curvature`, ``sizes`` and
        ``radii`` work from it directly, and ``indptr``/``indices`` are only
        built when first asked for (a 21 x 21 window on a 640 x 480 frame
        would list 135 million neighbours).
    balls : RadiusCells, RadiusPixels, KnnCells or None
        For radius neighbourhoods: the rows are implied by the search that
        finds them (a hashed cell grid, or the pixel windows that provably
        hold the balls of a pinhole frame) in the same way (the automatic
        radius lists 100-450 neighbours a point: 0.5 GB and more for a million
        points); the curvature and ``sizes`` come from it, the lists only on
        demand. For the k nearest neighbours :func:`~curvskel.core.pipeline.analyze`
        finds: the cell grid that found them (the PCA and the farthest
        neighbour's distance taken by the search; a few rows found again
        there for the scale estimates, all of them on demand).
    visit : (N,) ndarray of int64 or None
        For k nearest neighbours found on the cell grid: every row once, in the
        grid's cell order (a spatial order), the order the passes over the rows
        (PCA, radii) visit them in so that they read memory nearby; it changes
        no number.
    by_distance : (N,) ndarray of bool or None
        For k nearest neighbours: the rows sorted by increasing distance by the
        same sum of squares :meth:`radii` takes (those the grid settled; the
        kd-tree's rest are sorted by its own), whose last entry is the farthest.
    moments : KnnMoments or None
        For the k nearest neighbours :func:`~curvskel.core.pipeline.analyze`
        finds: the PCA of every row, taken while they were found, for the
        very coordinate array they were found in (the analysis's own copy of
        the cloud); the first :func:`~curvskel.core.curvature.compute_curvature`
        of that array takes it instead of gathering the rows again (the same
        sums, bit for bit).
    """

    __slots__ = (
        "_indptr",
        "_indices",
        "_sizes",
        "method",
        "parameters",
        "grid",
        "balls",
        "visit",
        "by_distance",
        "moments",
    )

    def __init__(
        self,
        indptr,
        indices,
        method: str,
        parameters: dict,
        *,
        grid=None,
        balls=None,
        visit=None,
        by_distance=None,
        moments=None,
    ):
        self._indptr = indptr
        self._indices = indices
        self._sizes: NDArray[np.int64] | None = None
        self.method = method
        self.parameters = parameters
        self.grid = grid
        self.balls = balls
        # how the rows were found, for the passes over them (not what they are): the rows in a
        # spatial order (every row once), and which rows are sorted by increasing distance
        # (their last entry the farthest, by the distance radii() measures)
        self.visit = visit
        self.by_distance = by_distance
        self.moments = moments

    def _build(self):
        from .._kernels.window import window_fill

        if self.balls is not None:
            self._indptr, self._indices = self.balls.lists()
            return
        valid, (h, w) = self.grid
        indptr = np.concatenate([[0], np.cumsum(self.sizes)])
        indices = np.empty(int(indptr[-1]), dtype=_index_dtype(h * w))
        window_fill(valid, h, w, self.parameters["window"] // 2, indptr, indices)
        self._indptr, self._indices = indptr, indices

    def implied_pca(self, points):
        """``(eigenvalues, normals, sizes)`` of rows implied by a grid or a radius search and not listed,
        or of listed rows whose PCA the search took from these same ``points`` (handed over once:
        the caller finishes them in place; see :func:`~curvskel.core.curvature.compute_curvature`);
        None otherwise."""
        taken = None if self.moments is None else self.moments.of(points)
        if taken is not None:
            self.moments = None
            return taken[0], taken[1], self.sizes
        if self._indptr is not None or self.method == "knn":
            return None
        if self.grid is not None:
            from .._kernels.window import window_pca

            valid, shape = self.grid
            evals, normals, sizes, _ = window_pca(points, valid, shape, self.parameters["window"])
        else:
            evals, normals, sizes = self.balls.pca(points)
        if (
            self._sizes is None
        ):  # the rows' sizes depend on the grid or search only: kept for `sizes`
            sizes.flags.writeable = False
            self._sizes = sizes
        return evals, normals, sizes

    @property
    def indptr(self) -> NDArray[np.int64]:
        if self._indptr is None:
            self._build()
        return self._indptr

    @property
    def indices(self) -> NDArray[np.integer]:
        if self._indices is None:
            self._build()
        return self._indices

    @property
    def n_points(self) -> int:
        if self.grid is not None:
            return int(self.grid[0].shape[0])
        if self.balls is not None:
            return int(self.balls.n)
        return int(self._indptr.shape[0] - 1)

    @property
    def sizes(self) -> NDArray[np.int64]:
        """Number of neighbours of each point (itself included); read-only for image windows
        and radius searches, whose counts are taken once."""
        if self.balls is not None and self._indptr is None:
            if self._sizes is None:
                counts = self.balls.counts()
                counts.flags.writeable = False
                self._sizes = counts
            return self._sizes
        if self.grid is None:
            return np.diff(self.indptr)
        if self._sizes is None:
            from .._kernels.window import window_counts

            valid, (h, w) = self.grid
            counts = np.zeros(h * w, dtype=np.int64)
            window_counts(valid, h, w, self.parameters["window"] // 2, counts)
            counts.flags.writeable = False
            self._sizes = counts
        return self._sizes

    def __getitem__(self, i: int) -> NDArray[np.integer]:
        return self.indices[self.indptr[i] : self.indptr[i + 1]]

    def means(self, points) -> NDArray[np.float64]:
        """Centroid of each point's neighbourhood (NaN for empty rows)."""
        pts = np.ascontiguousarray(points, dtype=np.float64)
        if self.grid is not None:
            from .._kernels.window import window_pca

            valid, shape = self.grid
            return window_pca(pts, valid, shape, self.parameters["window"], means=True)[3]
        import scipy.sparse as sp

        sizes = self.sizes
        weights = np.repeat(1.0 / np.maximum(sizes, 1), sizes)
        mean = sp.csr_matrix((weights, self.indices, self.indptr), shape=(len(pts), len(pts)))
        out = mean @ np.where(np.isfinite(pts), pts, 0.0)
        out[sizes == 0] = np.nan
        return out

    def uniform(self, labels) -> NDArray[np.bool_]:
        """Whether each point's neighbourhood holds one value of the integer ``labels`` only,
        its own (False for empty rows): the mean of the labels and of their squares over the
        neighbourhood are the point's own exactly when every label there is. A label's
        square is an integer below 2**53 and any two labels differ by at least 1, so float
        round-off (relative 1e-16) never reaches the 1/size a single other label makes."""
        lab = np.asarray(labels, dtype=np.float64)
        m = self.means(np.column_stack([lab, lab * lab, np.zeros_like(lab)]))
        tol = 0.5 / np.maximum(self.sizes, 1)
        with np.errstate(invalid="ignore"):
            same = (np.abs(m[:, 0] - lab) < tol) & (m[:, 1] - m[:, 0] * m[:, 0] < tol)
        return same & np.isfinite(m[:, 0])

    def radii(self, points, rows=None) -> NDArray[np.float64]:
        """Distance from each point to its farthest neighbour (0 for empty rows).

        With ``rows`` (indices), only those rows are measured (the others are NaN).
        """
        if (
            self.method == "knn" and self._indptr is None
        ):  # implied: the distances its search measured
            implied = self.balls.radii(points, rows)
            if implied is not None:
                return implied
        pts = np.ascontiguousarray(points, dtype=np.float64)
        if rows is None:
            rows = np.arange(self.n_points) if self.visit is None else self.visit
            out = np.zeros(self.n_points)
        else:
            rows = np.asarray(rows, dtype=np.int64)
            out = np.full(self.n_points, np.nan)
        if self.grid is not None and self._indptr is None:
            from .._kernels._first_run import use_peer
            from .._kernels.window import window_radii
            from .._kernels.window_numpy import window_radii_numpy

            valid, (h, w) = self.grid
            half = self.parameters["window"] // 2
            # a first run whose numba cache lacks the kernel may run its numpy peer (_first_run)
            peer = use_peer(window_radii, len(rows) * (2 * half + 1) ** 2)
            (window_radii_numpy if peer else window_radii)(pts, valid, h, w, half, rows, out)
        else:
            last = self.by_distance if self.by_distance is not None else np.zeros(0, dtype=np.bool_)
            farthest(pts, self.indptr, self.indices, rows, last, out)
        return out


def neighbors_knn(points, k: int, *, valid=None) -> Neighborhoods:
    """The ``k`` nearest neighbours of every point (the point itself included).

    Parameters
    ----------
    points : (N, 3) array_like of float
        Coordinates.
    k : int
        Neighbourhood size, the query point included (PCL's convention);
        at least 3 so that a plane can be fitted.
    valid : (N,) array_like of bool, optional
        Points to use; invalid points get empty neighbourhoods.

    Returns
    -------
    Neighborhoods

    Raises
    ------
    ValueError
        If ``k < 3`` or ``k`` exceeds the number of valid points.

    Notes
    -----
    Found on a hashed cell grid (cells for about ``0.75 k`` points each): a
    row is settled when its ``k``-th neighbour is nearer than the border of
    the 27 cells around the point's own; the few rows that are not (sparse
    corners, outliers) are asked of a kd-tree. Rows are sorted by distance,
    the point itself first; they are the kd-tree's up to the choice among
    equal distances (the grid takes the point its cell scan meets first). The
    search inside :func:`~curvskel.core.pipeline.analyze` also takes each row's PCA
    (``Neighborhoods.moments``) and lists no rows (``Neighborhoods.balls``: the
    grid, on which rows are found again when needed). Measured in
    ``benchmarks/speed/bench_analyze.md``.

    Examples
    --------
    >>> import numpy as np
    >>> nb = neighbors_knn(np.random.default_rng(0).random((50, 3)), 5)
    >>> nb.sizes[:3]
    array([5, 5, 5])
    """
    return _knn(points, k, valid, with_moments=False)


def _knn_with_moments(points, k: int, *, valid=None) -> Neighborhoods:
    """:func:`neighbors_knn` with each row's PCA (``moments``) for the array ``points``, which the
    caller must not change before the curvature takes it (``analyze``'s own copy of the cloud)."""
    return _knn(points, k, valid, with_moments=True)


def _knn(points, k, valid, *, with_moments: bool) -> Neighborhoods:
    pts, idx = valid_subset(points, valid)
    k = check_positive_int(k, "k", minimum=3)
    if k > len(idx):
        raise ValueError(f"`k` must not exceed the number of valid points ({len(idx)}); got {k}")
    moments = KnnMoments(pts) if with_moments else None
    cells = None if moments is None else KnnCells.build(pts, idx, k, len(pts), moments)
    if cells is not None:  # implied by the grid, not listed
        return Neighborhoods(None, None, "knn", {"k": k}, balls=cells, moments=moments)
    visit = np.empty(len(pts), dtype=np.int64)
    nn, tree_rows, spatial = _nearest(
        pts, idx, k, np.empty((len(idx), k), dtype=_index_dtype(len(pts))), visit=visit[: len(idx)]
    )
    counts = np.zeros(len(pts), dtype=np.int64)
    counts[idx] = k
    indptr = np.concatenate([[0], np.cumsum(counts)])
    indices = nn.reshape(-1)
    # rows the grid settled are sorted by the distance radii() measures; the kd-tree's by its own
    by_distance = np.zeros(len(pts), dtype=bool)
    by_distance[idx] = True
    by_distance[idx[tree_rows]] = False
    if spatial and len(idx) < len(pts):  # the invalid points' (empty) rows last
        invalid = np.ones(len(pts), dtype=bool)
        invalid[idx] = False
        visit[len(idx) :] = np.flatnonzero(invalid)
    return Neighborhoods(
        indptr, indices, "knn", {"k": k}, visit=visit if spatial else None, by_distance=by_distance
    )


def neighbors_radius(points, radius: float, *, valid=None, shape=None) -> Neighborhoods:
    """All points within Euclidean distance ``radius`` of each point (itself included).

    Parameters
    ----------
    points : (N, 3) array_like of float
        Coordinates.
    radius : float
        Search radius, in the cloud's units.
    valid : (N,) array_like of bool, optional
        Points to use; invalid points get empty neighbourhoods.
    shape : tuple of int, optional
        ``(H, W)`` of an organized cloud. When the cloud is a pinhole camera
        view (checked by fitting the projection), the neighbours are found by
        scanning a pixel window that provably holds the whole ball, not by a
        kd-tree: the same sets, several times faster.

    Returns
    -------
    Neighborhoods
        Each row starts with the point itself; the others follow in no
        particular order. ``parameters["search"]`` says how they were found
        (``"pixel-window"`` on pinhole views, else ``"cell-grid"``: a hashed
        grid of radius-sized cells scanned in compiled code; ``"kd-tree"``
        where the grid would be degenerate). The rows of the first two are
        implied, not listed: the curvature is summed straight from the scan
        and ``indptr``/``indices`` are built only when asked for.
    """
    pts, idx = valid_subset(points, valid)
    radius = check_positive(radius, "radius")
    if shape is not None:
        from .._kernels.organized import RadiusPixels, fit_pinhole

        h, w = check_shape(shape)
        if h * w != len(pts):
            raise ValueError(f"`shape` {(h, w)} does not match the {len(pts)} points")
        ok = np.zeros(len(pts), dtype=bool)
        ok[idx] = True
        camera = fit_pinhole(pts, ok, (h, w))
        if camera is not None:
            balls = RadiusPixels.build(pts, ok, (h, w), radius, camera)
            if balls is not None:  # rows implied by the pixel windows: listed only if asked for
                return Neighborhoods(
                    None, None, "radius", {"radius": radius, "search": "pixel-window"}, balls=balls
                )
    cells = RadiusCells.build(pts, idx, radius, len(pts))
    if cells is not None:  # rows implied by the cells: listed only if asked for
        return Neighborhoods(
            None, None, "radius", {"radius": radius, "search": "cell-grid"}, balls=cells
        )
    order = morton_order(pts[idx])
    pairs = order[_tree(pts[idx[order]]).query_pairs(radius, output_type="ndarray")]
    m = len(idx)
    counts_sub = np.bincount(pairs.ravel(), minlength=m) + 1  # +1: the point itself
    counts = np.zeros(len(pts), dtype=np.int64)
    counts[idx] = counts_sub
    indptr = np.concatenate([[0], np.cumsum(counts)])
    local = np.empty(int(counts_sub.sum()), dtype=_index_dtype(len(pts)))
    _scatter_pairs(pairs, np.concatenate([[0], np.cumsum(counts_sub)]), local)
    indices = idx.astype(local.dtype)[local] if len(idx) != len(pts) else local
    return Neighborhoods(indptr, indices, "radius", {"radius": radius, "search": "kd-tree"})


def neighbors_window(valid, shape: tuple[int, int], window: int) -> Neighborhoods:
    """The valid pixels in a ``window x window`` square around each pixel of an organized cloud.

    Parameters
    ----------
    valid : (H * W,) array_like of bool
        Pixel validity, row-major.
    shape : tuple of int
        ``(H, W)`` of the grid.
    window : int
        Odd side of the square window in pixels (3, 5, 7 ...).

    Returns
    -------
    Neighborhoods
        Rows list neighbours in row-major order. They are implied by the
        grid and only listed when ``indptr``/``indices`` are first used;
        :func:`~curvskel.core.curvature.compute_curvature` never needs them (it
        takes window moments in O(1) per pixel, whatever the window size).
    """
    h, w = check_shape(shape)
    window = check_positive_int(window, "window", minimum=3)
    if window % 2 == 0:
        raise ValueError(f"`window` must be odd (3, 5, 7 ...); got {window}")
    valid = np.array(valid, dtype=bool).reshape(-1)  # a copy: the rows are built from it later
    if valid.shape != (h * w,):
        raise ValueError(
            f"`valid` must have {h * w} entries for shape {(h, w)}; got {valid.shape[0]}"
        )
    return Neighborhoods(None, None, "window", {"window": window}, grid=(valid, (h, w)))
