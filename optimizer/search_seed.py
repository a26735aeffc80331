"""A refiner seed from the fallback search's path (docs/design.md §12): its least-squares B-spline fit.

The search (:func:`nnwarmstart.search.search_path`) returns dense G1 poses; the refiner takes a clamped
degree-7 B-spline with its compiled number of control points. The fit is
:func:`optimizer.fit.fit_reference` (boundary points from the start, goal and start curvature as the
tree builds them, inner points by regularised linear least squares, re-parametrised by arc length),
the same fit the benchmarks use for reference paths. It lives in ``optimizer`` rather than next to the
search because the core may not import ``optimizer``, and this is the only fit the project keeps.
"""

from __future__ import annotations

from nnwarmstart.bspline import BSplinePath
from nnwarmstart.errors import InputError
from nnwarmstart.geometry import Pose
from nnwarmstart.search import SearchResult

from .fit import fit_reference


def search_seed(result: SearchResult, start: Pose, goal: Pose, n_control: int = 12, degree: int = 7,
                smooth: float = 0.05) -> BSplinePath:
    """The clamped B-spline (``n_control`` points of ``degree``, clamped uniform knots) that fits a found
    search path from ``start`` to ``goal`` (grid frame) in the least-squares sense; a seed for
    ``Refiner.refine``. Raises :class:`~nnwarmstart.errors.InputError` unless ``result.found``, and
    :class:`~nnwarmstart.errors.GoalError` if the goal is not ahead of the start (as the refiner does)."""
    if not isinstance(result, SearchResult):
        raise InputError(f"result must be a SearchResult, got {type(result).__name__}")
    if not result.found:
        raise InputError(f"the search found no path (status {result.status!r}); there is nothing to fit")
    return fit_reference(start, goal, result.poses, n_control=n_control, degree=degree, smooth=smooth)
