"""Ground truth by search: the boundary of what a motor program achieves in the physics
(a reach, a stride, a clearance), found on throw-away noise-free scenes. For evaluation
only: never fed to learning. Pure Python: the scenes are the caller's."""

from __future__ import annotations

from collections.abc import Callable, Sequence

__all__ = ["bisect_boundary", "farthest_boundary"]

#: The bisection's resolution, m.
TOLERANCE_M = 5e-4


def bisect_boundary(
    holds: Callable[[float], bool],
    lo: float,
    hi: float,
    tol: float = TOLERANCE_M,
    *,
    known: bool = False,
) -> float:
    """The value between ``lo`` (where ``holds`` is True) and ``hi`` (where it is taken to
    be False) at which it turns False, to ``tol``; NaN if it does not hold at ``lo``
    (``known``: it is known to hold there, and is not tried again)."""
    if not known and not holds(lo):
        return float("nan")
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if holds(mid):
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def farthest_boundary(
    holds: Callable[[float], bool], grid: Sequence[float], step: float, tol: float = TOLERANCE_M
) -> float:
    """A coarse sweep of ``grid`` (spaced ``step``) finds the farthest value where ``holds``
    (the near end may fail, e.g. a long tool right at the toes), then bisection to ``tol``
    beyond it; NaN if it holds nowhere on the grid."""
    held = [holds(float(x)) for x in grid]
    if not any(held):
        return float("nan")
    lo = float(grid[max(j for j, h in enumerate(held) if h)])
    return bisect_boundary(holds, lo, lo + step, tol, known=True)
