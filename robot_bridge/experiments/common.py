"""What the robot's learning experiments share: the body, the balls, Eq. 3's settings.

:class:`RobotConfig` holds the fields every robot experiment has (the tool, the number of
balls, dV_th and the exploration of Eq. 3, the closed loop); ``CatchConfig`` and
``ArenaConfig`` extend it. :data:`PAPER` is the paper's figures for each body.
"""

from __future__ import annotations

import logging

import numpy as np

from cx_bodysize.model import BodySizeModel
from robot_bridge.tasks.catch import RobotConfig

__all__ = [
    "PAPER",
    "Recorder",
    "RecordsBody",
    "RobotConfig",
    "ToolFlags",
    "first_within",
    "new_model",
    "output_model",
    "paper_figures",
    "robot_nwb",
    "robot_subject",
    "v_th_series",
]

#: The paper's figures for each body (Fig. 5b with the tool, Fig. 8b without; Section IV).
PAPER = {
    "tool": {"v_th_final": 1.5, "trials": 40, "balls": 10, "reach_m": 0.34, "figure": "5b"},
    "no_tool": {"v_th_final": 1.9, "trials": 50, "balls": 10, "reach_m": 0.22, "figure": "8b"},
}


_log = logging.getLogger("robot_bridge.experiments")


class RecordsBody:
    """The mixin of a robot experiment: a run's ``config.toml`` records the body's whole
    description in a ``[body]`` table beside ``[config]`` (whose ``body`` names it), so
    that ``--config DIR/config.toml`` replays the run with the body it ran with even if
    the description file has changed since, and ``--resume`` reruns a run whose body
    differs."""

    recorded = ("body",)

    def recorded_tables(self, config) -> dict:
        """``{"body": the description of config.body}``."""
        from robot_bridge.bodies import load_body

        return {"body": load_body(config.body).document()}

    def replay(self, table, tables, where: str) -> dict:
        """The ``[config]`` table itself if the description of its ``body`` is the one
        recorded, else the table with ``body`` at the recording (``where``), after a
        warning (the body's file changed, or is gone)."""
        from robot_bridge.bodies import DEFAULT_BODY, BodyError, from_document, load_body

        table = dict(table)
        recorded = tables["body"]
        name = table.get("body", DEFAULT_BODY)
        try:
            current = load_body(name).document()
        except (BodyError, TypeError):
            current = None
        if recorded == current:
            return table
        try:
            from_document(recorded, source=f"{where} [body]")
        except BodyError as exc:
            raise ValueError(str(exc)) from None
        _log.warning(
            "%s: body %r %s; replaying with the description this file records",
            where,
            name,
            "is not found" if current is None else "has changed since this run",
        )
        table["body"] = str(where)
        return table


def paper_figures(tool_length_m: float) -> dict:
    """The paper's figures for a body: with the tool for any tool, else without."""
    return PAPER["tool" if tool_length_m > 0 else "no_tool"]


def new_model(
    config: RobotConfig,
    seed_sequence: np.random.SeedSequence,
    engine: str | None = None,
    network=None,
) -> BodySizeModel:
    """A fresh body-size model for ``config`` (V_th = 0), its exploration drawn from ``seed_sequence``."""
    return BodySizeModel(
        plasticity=config.plasticity,
        seed=np.random.default_rng(seed_sequence),
        engine=engine,
        network=network,
    )


def output_model(config, names, seed_sequence: np.random.SeedSequence, engine=None, **kw):
    """The run's :class:`~cx_bodysize.model.MultiOutputModel` of ``names``: the file
    ``config.init_model`` to go on training, else fresh neurons with ``config.plasticity``,
    their exploration drawn from ``seed_sequence`` (``kw``: the model's other arguments,
    such as ``decision_params``)."""
    from cx_bodysize.model import MultiOutputModel

    if config.init_model:
        return MultiOutputModel.load(config.init_model, names=tuple(names), engine=engine)
    return MultiOutputModel(
        tuple(names),
        plasticity=config.plasticity,
        seed=np.random.default_rng(seed_sequence),
        engine=engine,
        **kw,
    )


class Recorder:
    """A protocol's ``on_trial`` (:func:`~robot_bridge.tasks.base.run_episode`): each
    trial's ``row(before, agent.record, after)`` appended to the run's table ``log``, each
    decision kept with its scene time (``decisions``, for the NWB export), then ``then(
    before, after)`` if given; the progress ``bar`` moves once a trial, or once each time
    ``after[per]`` passes ``before[per]`` (``per="ball"``: a ball taken); with
    ``freeze_at_test``, the agent is frozen once a step's info names the test phase (the
    next decision is the test's).
    """

    def __init__(self, agent, log, row, *, bar=None, per=None, freeze_at_test=False, then=None):
        self.agent, self.log, self.row, self.bar, self.per = agent, log, row, bar, per
        self.freeze_at_test, self.then = freeze_at_test, then
        #: Each decision with its scene time (s): ``(t_decide_s, decision)``.
        self.decisions: list = []

    def __call__(self, before: dict, after: dict) -> None:
        agent = self.agent
        if agent.last_decision is not None:
            self.decisions.append((before["t_decide_s"], agent.last_decision))
        self.log.append(self.row(before, agent.record, after))
        if self.bar is not None and (self.per is None or after[self.per] > before[self.per]):
            self.bar.update(1)
        if self.then is not None:
            self.then(before, after)
        if self.freeze_at_test and after.get("phase") == "test":
            agent.freeze()


def first_within(values, true: float, tolerance: float) -> int | None:
    """The first of ``values`` (1-based) within ``tolerance`` (a fraction) of ``true``;
    None if none is."""
    return next((i + 1 for i, v in enumerate(values) if abs(v - true) <= tolerance * true), None)


def robot_subject(description: str, body=None) -> dict:
    """The NWB subject of a robot run (:class:`cx_bodysize.io.NWBContent`).

    A machine has no species and no age, so the subject gives neither (NWB's fields are an
    animal's): its description says so, and ``cx_bodysize.io.NWB_INSPECTOR_IGNORE`` names
    the two nwbinspector checks this leaves (docs/ecosystem.md). ``body`` (a
    :class:`~robot_bridge.bodies.Body`, the default body if None) names the subject
    (``darwin_op2-sim``) and is named in the description.
    """
    from robot_bridge.bodies import load_body

    body = load_body("darwin_op2" if body is None else body)
    description = description.replace("{body}", body.title)
    return {
        "subject_id": f"{body.name}-sim",
        "sex": "O",  # NWB's "other": a robot has none (the inspector requires the field)
        "description": f"{description}; a machine, not an animal: it has no species and no "
        "age, and the file gives neither",
    }


def v_th_series(rows: list[dict], column: str, description: str) -> dict:
    """An NWB time series of V_th (mV) from the trial rows' ``column``, stamped with each
    row's ``t_stop_s`` (s)."""
    return {
        "data": [r[column] for r in rows],
        "timestamps": [r["t_stop_s"] for r in rows],
        "unit": "mV",
        "description": description,
    }


class ToolFlags:
    """The mixin of an experiment with a tool: ``--tool`` (the 12 cm tool) and
    ``--no-tool`` set ``tool_length_m`` (the config's fields have flags of their own,
    ``--balls``, ``--tool-length``, ...)."""

    def add_arguments(self, parser) -> None:
        """``--tool`` and ``--no-tool``."""
        tool = parser.add_mutually_exclusive_group()
        tool.add_argument(
            "--tool", dest="tool", action="store_true", default=None, help="with the 12 cm tool"
        )
        tool.add_argument("--no-tool", dest="tool", action="store_false", help="without the tool")

    def overrides(self, args) -> dict:
        """``--tool/--no-tool`` as ``tool_length_m``."""
        tool = getattr(args, "tool", None)
        return {} if tool is None else {"tool_length_m": 0.12 if tool else 0.0}


def _nwb_cell(value):
    """A trial row's value as NWB stores it: bools, ints, floats and text as such (None,
    a success without an attempt, is left for :func:`cx_bodysize.io.write_nwb`)."""
    if value is None or isinstance(value, str):
        return value
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    return float(value)


def robot_nwb(
    rows: list[dict],
    decisions: list,
    columns: dict,
    neurons,
    n: int,
    dt_s: float,
    *,
    series: dict,
    description: str,
    body=None,
):
    """A robot run for :func:`cx_bodysize.io.write_nwb`, from its table's NWB schema.

    Parameters
    ----------
    rows : list of dict
        The trial rows, each with ``t_start_s`` and ``t_stop_s`` (s, scene time).
    decisions : list of (float, decision)
        Each decision with its scene time (s): the spikes of PB layers 1 and 2 and of the
        output ``neurons``, in session time, resolved to ``dt_s`` (s).
    columns : dict
        The trial columns written, each with its description (the experiment's schema).
    neurons : tuple of str
        The output neurons' names.
    n : int
        The PB's size N.
    series : dict
        Each V_th time series: its name -> (the rows' column, its description).
    description : str
        The subject (the robot and its brain).
    """
    from cx_bodysize.io import NWBContent, decision_units

    trials = [
        {
            "start_time": r["t_start_s"],
            "stop_time": max(r["t_stop_s"], r["t_start_s"] + 1e-3),
            **{c: _nwb_cell(r[c]) for c in columns},
        }
        for r in rows
    ]
    return NWBContent(
        trials,
        dict(columns),
        decision_units(decisions, n, tuple(neurons)),
        {name: v_th_series(rows, col, text) for name, (col, text) in series.items()},
        robot_subject(description, body),
        spike_resolution_s=dt_s,
    )
