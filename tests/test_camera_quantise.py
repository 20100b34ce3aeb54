"""docs/robot.md's table of the camera's pixel quantisation (``benchmarks/camera_quantise.py``).

It catches a page that drifts from its evidence (``docs/data/camera_quantise.csv``, a
20-seed sweep), and, under ``-m slow``, evidence that drifts from the model: a change to
the camera, the loop or learning that moves a run's learned reach.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
from conftest import load_script

ROOT = Path(__file__).resolve().parents[1]


def _bench():
    return load_script("benchmarks/camera_quantise.py")


def test_the_page_quotes_the_committed_sweep():
    """The table in docs/robot.md's camera section is `block` of the committed file, whose
    four cells hold the seeds the page names, both cameras, with and without the tool."""
    bench = _bench()
    t = pd.read_csv(bench.DATA)
    page = bench.PAGE.read_text(encoding="utf-8")
    assert bench.page_block(page) == bench.block(t), (
        "docs/robot.md's quantisation table differs from docs/data/camera_quantise.csv: run "
        "`python benchmarks/camera_quantise.py --page-only`"
    )
    lo, hi = (int(s) for s in bench.SEEDS.split("-"))
    for (tool, quantise), g in t.groupby(["tool_length_m", "quantise"]):
        assert sorted(g["seed"]) == list(range(lo, hi + 1)), (tool, quantise)
    assert set(t["tool_length_m"]) == set(bench.TOOLS_M)
    assert set(t["quantise"]) == {True, False}
    assert set(t["centroid_noise_px"]) == {bench.NOISE_PX}
    assert "python benchmarks/camera_quantise.py" in page
    from robot_bridge.tasks.catch import CatchConfig

    assert CatchConfig().centroid_noise_px == bench.NOISE_PX
    assert f"at the default {bench.NOISE_PX:g} px of noise" in " ".join(page.split())


def test_the_pages_reading_of_the_table_holds():
    """docs/robot.md says quantisation moves the median test accuracy by less than 0.02 at
    either tool, and that a run's learned reach is one of a few values: both from the
    committed file."""
    bench = _bench()
    page = " ".join(bench.PAGE.read_text(encoding="utf-8").split())
    assert (
        "Quantisation moves the frozen model's median test accuracy by less than 0.02 at "
        "either tool" in page
    )
    cells = {(c["tool_m"], c["quantise"]): c for c in bench.cells(pd.read_csv(bench.DATA))}
    for tool in bench.TOOLS_M:
        moved = cells[(tool, True)]["accuracy"] - cells[(tool, False)]["accuracy"]
        assert abs(moved) < 0.02, (tool, moved)
    assert all(c["reaches"] <= c["seeds"] // 4 for c in cells.values())


@pytest.mark.slow
@pytest.mark.parametrize("quantise", [False, True])
def test_a_fresh_run_gives_the_committed_row(quantise):
    """Seed 300 with the 12 cm tool, run now, learns what the committed file records (the
    sweep runs the same ``run_catch``; a task takes about 10 s).

    Not bit for bit: the builds are compiled for the machine's own vectors under
    ``-ffast-math`` (docs/reliability.md, "The same files on another CPU"), and on an AVX2
    machine this seed's runs took other trial counts than the committed file's (123 and 120
    against 117 and 119), with the quantised run ending one Eq. 3 step away. So the run
    must end within one step dV_th of the committed row's V_th, its learned reach error must
    be one of the values that the cell's 20 seeds take (the reach is learned in steps), and
    its trials must lie within the cell's range: a change to the camera, the loop or
    learning that moves the learned reach still fails here."""
    from robot_bridge.experiments.catch import CatchConfig, run_catch

    bench = _bench()
    t = pd.read_csv(bench.DATA)
    cell = t[(t["tool_length_m"] == 0.12) & (t["quantise"] == quantise)]
    row = cell[cell["seed"] == 300]
    assert len(row) == 1 and len(cell) == 20
    config = CatchConfig(tool_length_m=0.12, centroid_noise_px=bench.NOISE_PX, quantise=quantise)
    summary = run_catch(config, 300, figures=False)
    step = config.plasticity.delta_v_th
    assert abs(summary["v_th_final"] - float(row["v_th_final"].iloc[0])) <= step + 1e-9, summary
    errors = set(cell["learned_reach_error"].round(12))
    assert round(summary["learned_reach_error"], 12) in errors, (summary, sorted(errors))
    assert cell["trials"].min() <= summary["trials"] <= cell["trials"].max(), summary
