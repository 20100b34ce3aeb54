"""The fly's body: size, approach walk and the biomechanical limit of gap crossing.

A Drosophila of about 2.5 mm crosses gaps of a little more than 4 mm [Pick & Strauss 2005]:
about 1.7 body lengths. Adult size varies by about 15% with food and temperature, and the
limit scales with it. Whether one attempt succeeds is drawn from a probability that falls
smoothly (a logistic) around that limit, so the same fly sometimes makes and sometimes
misses a gap near its limit, as real flies do.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from cx_bodysize.validation import Validated, param

__all__ = ["FlyParams", "crossing_probability"]


@dataclass(frozen=True)
class FlyParams(Validated):
    """One fly: its body and how it walks up to a gap.

    Attributes
    ----------
    body_length_mm : float, mm
        Body length (wild type about 2.5 mm; small and large flies about 15% apart).
    walking_speed_mm_s : float, mm/s
        Mean approach speed over the last ``integration_time_s`` before the edge. It does
        not scale with body length (see ``docs/fly.md``: this is what keeps the parallax
        baseline E independent of size).
    speed_cv : float, in [0, 0.5]
        Coefficient of variation of that speed from one approach to the next; it makes E,
        and so k = D/E, vary between approaches of the same fly.
    integration_time_s : float, s, in [0.5, 2]
        Time over which the fly integrates parallax motion while walking (robot-fly
        studies of the Arena group: 0.5-2 s). E = speed x time.
    limit_body_lengths : float, body lengths
        Gap width crossed with probability 0.5 (1.7: a 2.5 mm fly crosses just over 4 mm).
    limit_width_body_lengths : float, body lengths
        Scale of the logistic fall of the crossing probability around the limit: it falls
        from 0.9 to 0.1 over 4.4 widths (0.06 body lengths: about 0.66 mm for 2.5 mm).
    """

    body_length_mm: float = param(2.5, gt=0)  # mm
    walking_speed_mm_s: float = param(2.4, gt=0)  # mm/s
    speed_cv: float = param(0.1, ge=0, le=0.5)  # 1
    integration_time_s: float = param(0.5, ge=0.5, le=2.0)  # s (flies integrate over 0.5-2 s)
    limit_body_lengths: float = param(1.7, gt=0)  # body lengths
    limit_width_body_lengths: float = param(0.06, gt=0)  # body lengths

    @property
    def limit_mm(self) -> float:
        """Widest gap (mm) crossed with probability 0.5: ``limit_body_lengths * body_length_mm``."""
        return self.limit_body_lengths * self.body_length_mm

    @property
    def baseline_mm(self) -> float:
        """Mean parallax baseline E (mm): the distance walked in ``integration_time_s``."""
        return self.walking_speed_mm_s * self.integration_time_s

    def with_body_length(self, body_length_mm: float) -> FlyParams:
        """The same fly with another body length (mm); everything else unchanged."""
        return replace(self, body_length_mm=float(body_length_mm))

    def success_probability(self, gap_mm) -> np.ndarray | float:
        """Probability that one crossing attempt of ``gap_mm`` (mm) succeeds.

        ``1 / (1 + exp((gap - limit) / width))``, with limit and width in mm.
        """
        return crossing_probability(
            gap_mm, self.limit_mm, self.limit_width_body_lengths * self.body_length_mm
        )


def crossing_probability(gap_mm, limit_mm, width_mm) -> np.ndarray | float:
    """Logistic crossing probability of gaps ``gap_mm`` (mm) for limits ``limit_mm`` (mm).

    Parameters
    ----------
    gap_mm : float or array_like, mm
        Gap widths.
    limit_mm : float or array_like, mm
        The 50% point (broadcast against ``gap_mm``).
    width_mm : float or array_like, mm, > 0
        Logistic scale.
    """
    g = np.asarray(gap_mm, dtype=float)
    z = (g - np.asarray(limit_mm, dtype=float)) / np.asarray(width_mm, dtype=float)
    p = 0.5 * (1.0 - np.tanh(0.5 * z))  # = 1 / (1 + exp(z)), without overflow
    return float(p) if p.ndim == 0 else p
