"""Tiled analysis of a survey too large for one process: square XY tiles with a halo, one task each.

:func:`analyze_tiled` (``curvskel analyze SURVEY.laz --tile SIZE``) cuts the
survey into square XY tiles (a LAS/LAZ file streamed by chunks), decides the
whole-survey parameters once (:class:`~curvskel.core.plan.SurveyPlan`, from a
few tiles or given), and analyses every tile with its halo as one task, in
this process or on a Dask cluster. Every deformation is reported once, by
the tile that owns its critical point, computed from the same points with the
same numbers as ``analyze(whole, plan=plan)``; one too large for the halo is
analysed again on a grown window. Finished tiles are written as they come,
so an interrupted survey resumes.
"""

from ..core.plan import SurveyPlan, survey_plan
from ._cut import TileGrid
from ._run import TiledAnalysis, analyze_tiled, plan_tiles
from ._task import analyze_tile, tile_halo

__all__ = [
    "analyze_tiled",
    "plan_tiles",
    "tile_halo",
    "analyze_tile",
    "TiledAnalysis",
    "TileGrid",
    "SurveyPlan",
    "survey_plan",
]
