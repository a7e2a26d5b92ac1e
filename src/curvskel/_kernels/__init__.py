"""Compiled engines (numba) behind the pipeline's stages.

They import nothing of curvskel but each other and the shared validation
helpers, so a kernel can be read, tested and replaced on its own:

- :mod:`.eigen`: the analytic symmetric 3 x 3 eigen-solver and the PCA of
  listed neighbourhoods;
- :mod:`.cellgrid`: a uniform cell grid for k nearest and fixed-radius rows;
- :mod:`.window`: pixel windows of organized clouds (moments merged with the
  pairwise formula of Chan, Golub & LeVeque);
- :mod:`.organized`: radius neighbourhoods of organized clouds over the image;
- :mod:`.columngrid`: exact nearest points of a mostly flat surface, on a grid of columns over its plane;
- :mod:`.graph`: the bounded Dijkstra, breadth-first components, mask
  growth and induced subgraphs on CSR graphs;
- :mod:`.stats`: selection medians, bounds, column means, the PCA plane, Otsu's threshold;
- :mod:`.raster`: the holes a closed binary raster encloses.
- :mod:`.rvl`: the RVL depth codec's decoder (compressed ROS depth messages).
- :mod:`.changetiles`: the change gate's pass over a fixed camera's frame (its displacement, per-tile sums).
"""
