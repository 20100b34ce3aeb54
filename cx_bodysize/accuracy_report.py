"""The parallax experiment's part of the generated documentation pages: the PB network's
decoded k against Eq. 1 on ``docs/reproduction.md``.

The report module of ``ParallaxExperiment.docs_report`` (:mod:`cx_bodysize.pages` says what
a report module is, and why the experiment names it rather than importing it).
"""

from __future__ import annotations

from cx_bodysize.pages import PageInputs, PageSection
from cx_bodysize.report_format import f3, pct1, table

__all__: list[str] = []


def reproduction(i: PageInputs) -> list[str]:
    """docs/reproduction.md's PB parallax network: seed 0 (``results/parallax/``)."""
    p = i.summary("parallax")
    return [
        "## The PB parallax network (Section III, Eq. 1 and 2)",
        "",
        f"{p['n_cases']} cases, k evenly spaced from {p['config']['k_lo']} to {p['config']['k_hi']}, alpha "
        f"drawn from {p['config']['alpha_lo_deg']:g} to {p['config']['alpha_hi_deg']:g} degrees "
        "(`results/parallax/`).",
        "",
        *table(
            ["figure", "ours", "paper"],
            [
                [
                    "resolvable k",
                    f"{p['k_range'][0]:g} to {p['k_range'][1]:g} in steps of "
                    f"{p['config']['params']['gain_step']:g} (N = {p['N']})",
                    "1 to 5.45 times E (Eq. 2, N = 90)",
                ],
                [f"cases within {p['config']['tolerance']} of Eq. 1", pct1(p["accuracy"]), "-"],
                ["exactly one layer-2 winner", pct1(p["one_winner"]), "winner-takes-all"],
                ["largest error of the decoded k", f3(p["max_abs_error"]), "-"],
                ["latest winner (ms after the start)", f"{p['winner_time_ms_max']:.1f}", "-"],
            ],
        ),
        "",
    ]


#: The parallax network's section of docs/reproduction.md, the page's first.
SECTIONS = (PageSection("reproduction.md", reproduction, order=10),)
FIGURES = ()
