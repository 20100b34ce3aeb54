"""The arena's parts of the generated documentation pages: its seed-0 run on
``docs/reproduction.md`` and the measured table of ``docs/data/arena.csv`` on
``docs/central_complex.md``.

The report module of ``ArenaExperiment.docs_report`` (:mod:`cx_bodysize.pages` says what a
report module is, and why the experiment names it rather than importing it).
"""

from __future__ import annotations

from cx_bodysize.pages import PageInputs, PageSection
from cx_bodysize.report_format import f2, seeds_of, table

__all__: list[str] = []


def reproduction(i: PageInputs) -> list[str]:
    """The arena on docs/reproduction.md: seed 0 (``results/arena/``) and the seeds of
    ``docs/data/arena.csv``."""
    s, t = i.summary("arena"), i.table("arena")
    f7 = s["fig7"]
    return [
        "## The arena: EB spatial memory and FB steering (Fig. 1, 5a, 7), seed 0",
        "",
        f"`results/arena/`: with the {100 * s['config']['tool_length_m']:.0f} cm tool, "
        f"{s['balls_caught']} of {s['balls']} balls caught in "
        f"{s['trials']} decisions, V_th {f2(s['v_th_final'])} mV at the end. Fig. 7, one target from "
        f'{f7["fig7_learning"]["starts"]} starts: {f7["fig7_learning"]["fired_not_taken"]} "fired and not '
        f'taken" events with a fresh model (during learning), {f7["fig7_after"]["fired_not_taken"]} with '
        f"the frozen learned one (after it). Over seeds {seeds_of(t)} (docs/central_complex.md): "
        f"{t['balls_caught'].min():.0f}-{t['balls_caught'].max():.0f} balls caught, "
        f'{t["fig7.fig7_after.fired_not_taken"].max():.0f} "fired and not taken" after learning at most.',
        "",
    ]


def measured(i: PageInputs) -> list[str]:
    """docs/central_complex.md's "Measured": every seed of ``docs/data/arena.csv``."""
    t = i.table("arena")
    rows = [
        [
            int(r["seed"]),
            f"{r['balls_caught']:.0f}/{r['balls']:.0f}",
            f"{r['trials']:.0f}",
            f2(r["v_th_final"]),
            f"{r['fig7.fig7_learning.fired_not_taken']:.0f} / "
            f"{r['fig7.fig7_after.fired_not_taken']:.0f}",
            f"{r['wall_s']:.0f} s",
        ]
        for r in t.to_dict("records")
    ]
    return [
        "## Measured",
        "",
        f"`cx-bodysize sweep --file sweeps/arena.toml --out sweeps/arena` (seeds {seeds_of(t)}; "
        "`docs/data/arena.csv`), the "
        + " / ".join(f"{100 * x:.0f} cm" for x in sorted(set(t["tool_length_m"].astype(float))))
        + " tool:",
        "",
        *table(
            [
                "seed",
                "caught",
                "decisions",
                "V_th at the end (mV)",
                "Fig. 7 fired-not-taken during / after learning",
                "wall",
            ],
            rows,
        ),
        "",
    ]


#: The arena's section of docs/reproduction.md (after the fly's) and docs/central_complex.md's
#: "Measured".
SECTIONS = (
    PageSection("reproduction.md", reproduction, order=50),
    PageSection("central_complex.md", measured, title="Measured"),
)
FIGURES = ()
