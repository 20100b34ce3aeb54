"""The parts of the generated documentation pages, and who owns them: the experiments.

``python docs/generate.py`` writes the results pages (``docs/reproduction.md``, the measured
sections of ``docs/fly.md``, ``docs/central_complex.md`` and ``docs/robot.md``) and their
figures from a ``cx-bodysize reproduce`` folder and the sweep tables of ``docs/data/``. It
only assembles them. Each experiment names, in ``docs_report`` (an attribute of
:class:`~cx_bodysize.experiment.Experiment`), its *report module*: a module beside it
(``robot_bridge/experiments/catch_report.py``, ``cx_bodysize/fly/report.py``, ...) that holds
``SECTIONS``, a tuple of :class:`PageSection`, and ``FIGURES``, a tuple of
:class:`PageFigure`. The generator collects them (:func:`report_parts`), gives each what it
reads (:class:`PageInputs`) and writes the pages and the figures.

Why a module of its own, named by a string rather than imported: a report reads pandas
tables, draws with matplotlib and reads its experiment's defaults (``GapConfig()``,
``FINDINGS``). Imported by its experiment, it would cost every ``import cx_bodysize`` and
``import robot_bridge`` that time, and make an import cycle (``tests/test_layering.py``
counts imports inside functions too); named by a string (as
``cx_bodysize.experiment`` names its built-in experiments), it is imported by the
documentation's generator alone. The formatting the reports share is
:mod:`cx_bodysize.report_format`.

A section belongs to one of two kinds of page:

* a page generated whole (``reproduction.md``): after the page's head, its sections in the
  order of their ``PageSection.order``, by convention the experiment's own ``order`` (10 the
  parallax network, 20 the catch trials, 25 the plan, 27 the robot's gap, 40 the fly, 50
  the arena) and 90 and up for what closes the page;
* a hand-written page (``fly.md``, ``robot.md``, ``central_complex.md``): a section with a
  ``PageSection.title`` replaces the page's section ``## TITLE`` up to its next heading
  of that level, and the rest of the page stays as written.
"""

from __future__ import annotations

import importlib
import json
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = [
    "MADE_BY",
    "TUNING_SEEDS",
    "MissingResults",
    "PageFigure",
    "PageInputs",
    "PageSection",
    "k_per_mV",
    "report_parts",
]

#: The seeds the robot's loop settings and Eq. 3's step were chosen on (docs/model.md,
#: "Closed loop"); the pages' sweep tables use none of them.
TUNING_SEEDS = "0-9"
#: The tables of ``docs/data/`` that no sweep makes, and the command that does.
MADE_BY = {
    "vth_boundary": "python benchmarks/vth_boundary.py",
    # the record of Eq. 3's step's choice, made on the body of then (docs/model.md)
    "eq3_step_choice": "git show a1c8941:docs/data/eq3_step_tuning.csv > docs/data/eq3_step_choice.csv",
}


class MissingResults(FileNotFoundError):
    """A run or a table the pages need is not there (the message says how to make it)."""


class PageInputs:
    """What the sections and figures read, each file read once.

    Parameters
    ----------
    results : path-like
        A ``cx-bodysize reproduce`` folder (seed 0).
    data : path-like
        The folder of the sweep tables, ``docs/data/`` (``NAME.csv``).
    sweep_files : path-like
        The folder of the sweeps' definitions, ``sweeps/`` (``NAME.toml``).
    sweeps : path-like, optional
        A folder of sweep outputs: a table there (``NAME/results.csv``) is copied into
        ``data`` before it is read.
    """

    def __init__(self, results, data, sweep_files, sweeps=None) -> None:
        self.results = Path(results)
        self.data = Path(data)
        self.sweep_files = Path(sweep_files)
        self.sweeps = None if sweeps is None else Path(sweeps)
        self._summaries: dict[str, dict] = {}
        self._tables: dict[str, Any] = {}

    def summary(self, run: str) -> dict:
        """The ``summary.json`` of the reproduce run ``run`` (its sub-folder), as plain values.

        Raises
        ------
        MissingResults
            If the run is not there.
        """
        if run not in self._summaries:
            path = self.results / run / "summary.json"
            if not path.is_file():
                raise MissingResults(
                    f"{path} is missing: run `cx-bodysize reproduce --out {self.results}` first"
                )
            self._summaries[run] = json.loads(path.read_text())
        return self._summaries[run]

    def table(self, name: str):
        """The table ``NAME.csv`` of ``data`` as a ``pandas.DataFrame``; a sweep's table is
        first copied from ``sweeps/NAME/results.csv`` if that is there.

        Raises
        ------
        MissingResults
            If the table is not there, saying which command makes it.
        """
        if name not in self._tables:
            import pandas as pd

            path = self.data / f"{name}.csv"
            if name not in MADE_BY:
                self.data.mkdir(exist_ok=True)
                made = None if self.sweeps is None else self.sweeps / name / "results.csv"
                if made is not None and made.is_file():
                    from cx_bodysize.io import atomic_write_bytes

                    atomic_write_bytes(path, made.read_bytes())
            if not path.is_file():
                how = (
                    f"`{MADE_BY[name]}` first"
                    if name in MADE_BY
                    else f"`cx-bodysize sweep --file sweeps/{name}.toml --out sweeps/{name}` "
                    "and `python docs/generate.py --sweeps sweeps`"
                )
                raise MissingResults(f"{path} is missing: run {how}")
            self._tables[name] = pd.read_csv(path)
        return self._tables[name]

    def sweep_base(self, name: str) -> dict:
        """The ``[base]`` settings of ``sweeps/NAME.toml``: the runs behind ``NAME.csv``."""
        import tomllib

        return tomllib.loads((self.sweep_files / f"{name}.toml").read_text()).get("base", {})


@dataclass(frozen=True)
class PageSection:
    """One section of a generated page, owned by an experiment's report module.

    Attributes
    ----------
    page : str
        The page's file name in ``docs/`` (``"reproduction.md"``).
    render : callable
        ``render(inputs)``: the section's Markdown lines, its heading first, from a
        :class:`PageInputs`.
    order : int
        Where it goes on a page generated whole (the module docstring gives the convention).
    title : str
        On a hand-written page: the title of the section it replaces (its heading without
        the hashes); ``""`` on a page generated whole.
    """

    page: str
    render: Callable[[PageInputs], list[str]]
    order: int = 100
    title: str = ""


@dataclass(frozen=True)
class PageFigure:
    """A figure of ``docs/img/`` that the pages show, owned by an experiment's report module.

    Attributes
    ----------
    name : str
        Its file name in ``docs/img/``.
    copy_of : str
        A file of the reproduce folder (``"plan/thresholds.png"``) copied as it is, or
        ``""`` for a figure drawn by ``draw``.
    draw : callable or None
        ``draw(inputs, path)`` draws it into the file ``path`` from a :class:`PageInputs`.
    """

    name: str
    copy_of: str = ""
    draw: Callable[[PageInputs, Path], None] | None = None


def report_parts(experiments: Iterable) -> tuple[list[PageSection], list[PageFigure]]:
    """The sections and figures of the report modules of ``experiments`` (those with a
    ``docs_report``), in the experiments' order."""
    sections: list[PageSection] = []
    figures: list[PageFigure] = []
    for exp in experiments:
        if getattr(exp, "docs_report", ""):
            module = importlib.import_module(exp.docs_report)
            sections += getattr(module, "SECTIONS", ())
            figures += getattr(module, "FIGURES", ())
    return sections, figures


def k_per_mV(table) -> float:
    """How far the decision boundary moves in k per mV of V_th, from ``table``, the
    ``docs/data/vth_boundary.csv`` of ``python benchmarks/vth_boundary.py``: the
    least-squares slope of the compiled engine's boundary over the V_th at which it lies
    inside the grid (the boundary neither at every k nor at none)."""
    import numpy as np

    k = table["boundary_k_compiled"].astype(float)
    inside = np.isfinite(k) & (k < k.max())
    return float(-np.polyfit(table["v_th_mV"][inside].astype(float), k[inside], 1)[0])
