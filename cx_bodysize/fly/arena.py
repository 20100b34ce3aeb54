"""The gap arena: where the far edge is, and the parallax angles a walking fly sees.

The fly walks along a catwalk towards a gap and stops with its eyes at the near edge. It
fixates the contrast corner of the far edge, which lies ``edge_offset_mm`` to the side of
its walking line (azimuth, as a walking fly measures it; the robot of the paper uses
elevation instead). Over the last ``E`` of its walk (the parallax baseline) the bearing of
that corner grows from alpha (at P1, E before the edge) to beta (at P2, the edge). With
the walking direction as x and the corner at (gap, y0) from P2::

    alpha = atan2(y0, gap + E)     beta = atan2(y0, gap)     D = hypot(gap, y0)

and Eq. 1 gives k = sin(alpha) / sin(beta - alpha) = D / E exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cx_bodysize.validation import Validated, param

__all__ = ["GapArena"]


@dataclass(frozen=True)
class GapArena(Validated):
    """Geometry of the gap as the fly sees it.

    Attributes
    ----------
    edge_offset_mm : float, mm, > 0
        y0, lateral offset of the fixated far-edge corner from the fly's walking line
        (1.5 mm: half of a 3 mm catwalk, our choice). It keeps the bearing angles large
        enough (alpha above 10 deg for a 6 mm gap) for the PB network to resolve k.
    """

    edge_offset_mm: float = param(1.5, gt=0)  # mm, y0

    def distance_mm(self, gap_mm) -> np.ndarray:
        """D (mm): from the eye at the near edge (P2) to the far-edge corner."""
        return np.hypot(np.asarray(gap_mm, dtype=float), self.edge_offset_mm)

    def angles(self, gap_mm, baseline_mm) -> tuple[np.ndarray, np.ndarray]:
        """Bearings of the far-edge corner at P1 and P2.

        Parameters
        ----------
        gap_mm : array_like of float, mm, >= 0
            Gap widths.
        baseline_mm : array_like of float, mm, > 0
            E, the distance walked between P1 and P2 (broadcast against ``gap_mm``).

        Returns
        -------
        alpha, beta : ndarray, rad, in (0, pi/2)
            Angles from the walking direction (beta > alpha), as :func:`cx_bodysize.parallax_ratio` takes.
        """
        g = np.asarray(gap_mm, dtype=float)
        e = np.asarray(baseline_mm, dtype=float)
        if np.any(~np.isfinite(g)) or np.any(g < 0):
            raise ValueError(f"gap_mm must be finite and >= 0 mm, got {gap_mm!r}")
        if np.any(~np.isfinite(e)) or np.any(e <= 0):
            raise ValueError(f"baseline_mm must be finite and > 0 mm, got {baseline_mm!r}")
        y0 = self.edge_offset_mm
        return np.arctan2(y0, g + e), np.arctan2(y0, g)

    def k(self, gap_mm, baseline_mm) -> np.ndarray:
        """k = D / E of Eq. 1 for gaps ``gap_mm`` (mm) seen over baselines ``baseline_mm`` (mm)."""
        return self.distance_mm(gap_mm) / np.asarray(baseline_mm, dtype=float)

    def gap_for_k(self, k, baseline_mm) -> np.ndarray:
        """The gap (mm) whose far edge lies at k = D/E; NaN where D < y0 (no such gap)."""
        d = np.asarray(k, dtype=float) * np.asarray(baseline_mm, dtype=float)
        with np.errstate(invalid="ignore"):
            return np.where(
                d >= self.edge_offset_mm,
                np.sqrt(np.maximum(d**2 - self.edge_offset_mm**2, 0)),
                np.nan,
            )
