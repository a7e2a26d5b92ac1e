"""A frame budget: the finest decimation whose frames are analysed within a time budget.

``analyze_sequence(budget_ms=33)`` / ``curvskel sequence --budget-ms 33``
for "the best resolution at 30 frames/s" on whatever computer runs it: the
first frames are analysed at each decimation step in turn, finest first, and
the first step whose median frame time is within the budget is used for the
whole sequence. The times measured and the step chosen are recorded in
``sequence.json`` (``parameters.budget``).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable

import numpy as np

from ..errors import CurvskelWarning

__all__ = ["BUDGET_STEPS", "BUDGET_TRIAL_FRAMES", "choose_decimation"]

#: Decimation steps tried, finest first (``PointCloud.decimate``): each roughly halves
#: to thirds the pixels of the one before.
BUDGET_STEPS = (1, 2, 3, 4, 6, 8)
#: Frames timed per step (after one more that absorbs the one-off work: the scale
#: choice, the reference frame, compilation on a first run).
BUDGET_TRIAL_FRAMES = 3


def choose_decimation(budget_ms, run_trial: Callable[[int], list[float]]) -> tuple[int, dict]:
    """The first step of ``BUDGET_STEPS`` whose median frame time is within ``budget_ms``.

    Parameters
    ----------
    budget_ms : float
        Time budget per frame, milliseconds (positive).
    run_trial : callable
        ``run_trial(step)`` analyses the trial frames decimated by ``step``
        and returns their wall times in seconds (the warm-up frame left out).

    Returns
    -------
    step : int
        The step chosen (the coarsest one tried, with a warning, when even
        it misses the budget).
    record : dict
        ``budget_ms``, ``trial_frames``, ``median_ms`` per step tried,
        ``decimate`` (the step chosen) and ``met``.
    """
    try:
        budget = float(budget_ms)
    except (TypeError, ValueError):
        raise ValueError(f"`budget_ms` must be a time in milliseconds; got {budget_ms!r}") from None
    if not (math.isfinite(budget) and budget > 0):
        raise ValueError(
            f"`budget_ms` must be a positive number of milliseconds; got {budget_ms!r}"
        )
    medians: dict[str, float] = {}
    step = BUDGET_STEPS[-1]
    for s in BUDGET_STEPS:
        times = run_trial(s)
        medians[str(s)] = round(1e3 * float(np.median(times)), 2)
        if medians[str(s)] <= budget:
            step = s
            break
    met = medians[str(step)] <= budget
    if not met:
        warnings.warn(
            f"the frame budget of {budget:g} ms is not met: frames decimated by {step} (the "
            f"coarsest step tried) took {medians[str(step)]:g} ms; they are analysed at that step",
            CurvskelWarning,
            stacklevel=3,
        )
    return step, {
        "budget_ms": budget,
        "trial_frames": BUDGET_TRIAL_FRAMES,
        "median_ms": medians,
        "decimate": step,
        "met": met,
    }
