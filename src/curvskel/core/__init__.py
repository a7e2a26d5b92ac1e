"""The paper's pipeline, one stage a module (Mateo, Gil & Torres, ROBOT 2017).

=====================  =======================  ==========================================
stage                  module                   paper
=====================  =======================  ==========================================
neighbourhoods         :mod:`.neighbors`        §2: k nearest, fixed radius, pixel window
scale                  :mod:`.scale`            Fig. 5: radius or window from spacing and noise
curvature              :mod:`.curvature`        Eq. 1-5: PCA, c = λ0 / (λ0 + λ1 + λ2)
histogram, threshold   :mod:`.threshold`        Eq. 7, [17]: Otsu's ε, the noise floor
level curves           :mod:`.levels`           Eq. 6, Figs. 1-2
adjacency              :mod:`.adjacency`        §3.2: octree leaves, 26-connected
coarser scales         :mod:`.multiscale`       Fig. 5: curvature at octaves of the radius
reference surface      :mod:`.reference`        the plane (or quadric) heights are measured from
regions                :mod:`.regions`          §3.1-3.2, lines 14-25: seeds, growth, boundary
footprint              :mod:`.footprint`        where the surface moved (one swappable stage)
lobes                  :mod:`.lobes`            one footprint pressed by several contacts
skeleton               :mod:`.skeleton`         §3.2, lines 26-30: Dijkstra paths
descriptors            :mod:`.describe`         §4.1: lengths, profiles, slope, depth, area
level-curve clusters   :mod:`.level_clusters`   Eq. 6, Fig. 1: connected levels, their nesting
gradient paths         :mod:`.gradient_paths`   §3.2: steepest descent; line 27: c ≡ ε boundary
transversal profiles   :mod:`.transversal`      §4.1, §5, Figs. 3, 6: gaps, curvature slope, branches
the paper as written   :mod:`.paper`            lines 14-30: ``analyze(..., method="paper")``
all of it              :mod:`.pipeline`         :func:`analyze` → :class:`Analysis`
=====================  =======================  ==========================================

Nothing is imported here: the public names are reached from :mod:`curvskel`
(``curvskel.analyze``, ``curvskel.compute_curvature``, ...) or from the
module that defines them.
"""

__all__: list[str] = []
