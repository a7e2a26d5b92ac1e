"""Compiled engines (numba) behind the pipeline's stages: every numba-compiled function of
curvskel lives here (``tests/test_layout.py`` checks it).

They import nothing of curvskel but each other and the shared validation
helpers, so a kernel can be read, tested and replaced on its own:

- :mod:`.eigen`: the analytic symmetric 3 x 3 eigen-solver, the PCA of
  listed neighbourhoods, and the curvature and oriented normals from it;
- :mod:`.cellgrid`: a uniform cell grid of an unstructured cloud (points sorted by cell);
- :mod:`.radius`: fixed-radius rows (and their PCA) on the cell grid;
- :mod:`.knn`: k nearest neighbours on the cell grid (its numpy peer: :mod:`.knn_numpy`);
- :mod:`.window`: pixel windows of organized clouds (moments merged with the
  pairwise formula of Chan, Golub & LeVeque; its numpy peer: :mod:`.window_numpy`);
- :mod:`.organized`: radius neighbourhoods of organized clouds over the image;
- :mod:`.columngrid`: exact nearest points of a mostly flat surface, on a grid of columns over its plane;
- :mod:`.normaldist`: offsets from a sampled reference surface along its normals;
- :mod:`.meshdist`: exact signed distances to a triangle mesh;
- :mod:`.voxelgraph`: the octree's 26-adjacency rows and its largest connected piece;
- :mod:`.pixelgraph`: the 8-connected pixel graph of organized clouds (spacing, kept edges);
- :mod:`.edgelength`: an edge's length, stored or taken again from the coordinates;
- :mod:`.graph`: the bounded Dijkstra, breadth-first components, mask
  growth, the median edge and induced subgraphs on CSR graphs;
- :mod:`.stats`: selection medians, bounds, column means, the PCA plane, Otsu's threshold;
- :mod:`.raster`: the holes a closed binary raster encloses, the points in them;
- :mod:`.duplicates`: exact duplicate rows of a cloud;
- :mod:`.rvl`: the RVL depth codec's decoder (compressed ROS depth messages);
- :mod:`.changetiles`: the change gate's pass over a fixed camera's frame (its displacement, per-tile sums; its numpy peer: :mod:`.changetiles_numpy`);
- :mod:`.blocknoise`: the change map's robust noise per image block (numpy's quantile and sum, bit for bit);
- :mod:`.raycast`, :mod:`.poissondisk`: the simulator's camera rays and Poisson-disk samples.

:mod:`.compiling` times numba's compilations apart from the method's time;
:mod:`._first_run` runs the numpy peers while numba's cache lacks a kernel.
"""
