"""The cx-bodysize command line.

Every registered experiment is a command (parallax, catch, gap, arena, and any experiment
another package registers through the entry-point group cx_bodysize.experiments): it takes
--config FILE, --seed N, --out DIR, --resume, --force and --set KEY=VALUE, and writes
DIR/config.toml, its tables, its figures and, last, DIR/summary.json. reproduce runs them
all and writes report.md; sweep runs one over many seeds and configs; cache looks after
the compiled builds. Bad arguments exit with status 2 and one line.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import time
from pathlib import Path

__all__ = ["main", "build_parser"]


class UsageError(Exception):
    """A bad argument; reported in one line with exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2
        raise UsageError(message)


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a non-negative integer seed, got {text!r}"
        ) from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer seed, got {text!r}")
    return value


def _finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def _setting(text: str) -> tuple[str, object]:
    """``KEY=VALUE``, the value read as TOML (a number, a list, true/false, a quoted string),
    else as a plain string."""
    import tomllib

    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key.strip(), value


def shipped_configs() -> dict[str, Path]:
    """The configs shipped with the package (``configs/*.toml``, package data): name -> path."""
    from importlib.resources import files

    folder = files("cx_bodysize") / "configs"
    if not folder.is_dir():
        return {}
    return {
        p.name[: -len(".toml")]: Path(str(p)) for p in folder.iterdir() if p.name.endswith(".toml")
    }


def config_path(text: str) -> Path:
    """A ``--config`` value: a TOML file's path, or the name of a shipped config
    (``catch_tool``: ``configs/catch_tool.toml``, found wherever the command runs)."""
    path = Path(text)
    if path.exists() or path.suffix == ".toml" or "/" in text or os.sep in text:
        return path
    shipped = shipped_configs()
    if text in shipped:
        return shipped[text]
    raise argparse.ArgumentTypeError(
        f"no config file {text!r}, and no shipped config of that name (shipped: "
        f"{', '.join(sorted(shipped)) or 'none'})"
    )


def _workers(text: str) -> int:
    from cx_bodysize.sweep import max_workers

    most = max_workers()
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of workers, got {text!r}") from None
    if not 1 <= value <= most:
        raise argparse.ArgumentTypeError(
            f"expected workers >= 1 and <= {most} (4 x the cores), got {text!r}"
        )
    return value


def _out_dir(text: str) -> Path:
    if not text.strip():
        raise argparse.ArgumentTypeError("expected a folder, got an empty path ('')")
    return Path(text)


def _add_common(p: argparse.ArgumentParser, *, out_required: bool = False) -> None:
    p.add_argument(
        "--config",
        type=config_path,
        metavar="FILE",
        help="a TOML config file (a results folder's config.toml, ...) or the name of a "
        "shipped one (catch_tool, catch_no_tool, ...: configs/*.toml)",
    )
    p.add_argument(
        "--seed",
        type=_seed,
        default=None,
        help="the run's seed, an integer >= 0 (default: the file's, else 0)",
    )
    p.add_argument(
        "--out",
        type=_out_dir,
        required=out_required,
        metavar="DIR",
        help="output folder: config.toml, the tables, the figures and summary.json",
    )
    p.add_argument(
        "--set",
        dest="settings",
        type=_setting,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="change one config field (dotted for nested ones, e.g. loop.give_up_steps=4); repeatable",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="keep a finished run in DIR made with the same config and seed whose files are "
        "those its summary.json records (else rerun it, saying which file or setting differs)",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="write into a folder that holds another experiment's run, after moving its files "
        "into DIR/replaced_KIND/",
    )
    p.add_argument(
        "--no-figures", dest="figures", action="store_false", help="skip the PNG figures"
    )
    p.add_argument(
        "--nwb",
        action="store_true",
        help="also write run.nwb (trials, spikes, V_th; the nwb extra)",
    )


#: The scalar config field types a flag is derived for.
_FLAG_TYPES = {"int": int, "float": float, "str": str, "bool": bool}


def field_doc(cls, name: str) -> str:
    """A config field's entry in its class's numpydoc ``Attributes`` (the class or a base
    that documents it): its description's first paragraph and its type and unit; "" if
    none."""
    import inspect
    import re

    for klass in cls.__mro__:
        lines = (inspect.getdoc(klass) or "").splitlines()
        for i, line in enumerate(lines):
            m = re.match(r"^([\w, ]+) : (.*)$", line)
            if not m or name not in [n.strip() for n in m.group(1).split(",")]:
                continue
            text = []
            for more in lines[i + 1 :]:
                if not more.startswith(" ") or not more.strip():
                    break
                text.append(more.strip())
            kind = m.group(2).strip()
            return f"{' '.join(text)} [{kind}]" if text else f"[{kind}]"
    return ""


def _metavar(name: str, kind: type) -> str:
    if name == "body":  # a robot's body: a shipped name or a description file
        return "NAME|PATH"
    for suffix in ("_m", "_px", "_ms", "_mm", "_s"):
        if name.endswith(suffix):
            return suffix[1:].upper()
    return {int: "N", str: "TEXT"}.get(kind, "X")


def config_flags(exp) -> list[tuple[list[str], dict]]:
    """The options derived from an experiment's config: one ``--field-name`` for every
    scalar field of its ``config_type`` (int, float, str or bool), with the aliases the
    experiment names in ``flag_aliases``; each help text gives the field's doc and the
    default read from the experiment's default config."""
    import dataclasses

    default = exp.default_config()
    aliases = getattr(exp, "flag_aliases", {})
    # (flag name, dotted key, the class that documents it, its default): the scalar
    # fields, and the keys a config moved into a table (``renamed``), by their old names.
    fields = [
        (f.name, f.name, f.type, exp.config_type, getattr(default, f.name))
        for f in dataclasses.fields(exp.config_type)
    ]
    for old, new in (getattr(exp.config_type, "renamed", None) or {}).items():
        table, leaf = new.split(".")
        node = getattr(default, table)
        hint = {f.name: f.type for f in dataclasses.fields(node)}[leaf]
        fields.append((old, new, hint, type(node), getattr(node, leaf)))
    out = []
    for name, key, hint, owner, value in fields:
        kind = _FLAG_TYPES.get(hint if isinstance(hint, str) else getattr(hint, "__name__", ""))
        if kind is None:
            continue
        doc = field_doc(owner, key.rsplit(".", 1)[-1])
        names = [f"--{name.replace('_', '-')}", *aliases.get(name, ())]
        kw = {"dest": f"cfg__{key}", "default": None}
        if kind is bool:
            kw.update(
                action=argparse.BooleanOptionalAction,
                help=f"{doc} (config field {key}; default {value})".replace("%", "%%"),
            )
        else:
            shown = repr(value) if kind is str else value
            kw.update(
                type=_finite if kind is float else kind,
                metavar=_metavar(name, kind),
                help=f"{doc} (config field {key}; default {shown})".replace("%", "%%"),
            )
        out.append((names, kw))
    return out


def _add_config_flags(p: argparse.ArgumentParser, exp) -> None:
    """The options of :func:`config_flags` that the experiment does not define itself."""
    taken = set(p._option_string_actions)
    for names, kw in config_flags(exp):
        names = [n for n in names if n not in taken]
        if names:
            p.add_argument(*names, **kw)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for the docs and the tests); one command per experiment."""
    from cx_bodysize import experiment
    from cx_bodysize.engine import engine_names

    parser = _Parser(prog="cx-bodysize", description=__doc__.split("\n\n")[1].replace("\n", " "))
    parser.add_argument(
        "--engine",
        choices=engine_names(),
        default=None,
        help="how Brian2 runs the networks (default: $CX_BODYSIZE_ENGINE or auto)",
    )
    parser.add_argument(
        "-q", "--quiet", action="store_true", help="no progress bars or build notices"
    )
    sub = parser.add_subparsers(
        dest="command", required=True, parser_class=_Parser, metavar="COMMAND"
    )
    for exp in experiment.experiments():
        p = sub.add_parser(exp.name, help=exp.title, description=f"{exp.name}: {exp.title}.")
        _add_common(p)
        exp.add_arguments(p)
        _add_config_flags(p, exp)
        if exp.name == "parallax":
            p.add_argument(
                "--alpha",
                type=_finite,
                help="one estimate: the angle at t1 (rad, or deg with --deg)",
            )
            p.add_argument(
                "--beta",
                type=_finite,
                help="one estimate: the angle at t2 (rad, or deg with --deg)",
            )
            p.add_argument("--deg", action="store_true", help="--alpha and --beta are in degrees")
            p.add_argument(
                "--plot",
                type=Path,
                metavar="PNG",
                help="one estimate: save a raster of both layers",
            )
            p.add_argument(
                "--sweep",
                action="store_true",
                help="run the accuracy experiment (the default without --alpha and --beta)",
            )

    r = sub.add_parser(
        "reproduce",
        help="run every experiment of the paper and write report.md",
        description="Run every registered experiment's paper runs and write DIR/report.md.",
    )
    r.add_argument(
        "--out",
        type=_out_dir,
        default=Path("results"),
        metavar="DIR",
        help="output folder (default: ./results)",
    )
    r.add_argument("--seed", type=_seed, default=0, help="the seed of every run (default 0)")
    r.add_argument(
        "--resume",
        action="store_true",
        help="keep experiments that finished before with the same config and seed",
    )
    r.add_argument(
        "--workers",
        type=_workers,
        default=None,
        metavar="N",
        help="runs at once, each in a process of its own (default: the cores this process "
        "may use; 1: one after another in this process); the files are the same",
    )

    from cx_bodysize.sweep import add_parser as add_sweep

    add_sweep(sub)

    c = sub.add_parser(
        "cache",
        help="the compiled builds: info, clear or prune",
        description="Show, clear or prune the cache of compiled (cpp_standalone) builds.",
    )
    c.add_argument("action", choices=("info", "clear", "prune"), help="what to do")
    return parser


def _quiet(args) -> bool:
    return bool(getattr(args, "quiet", False)) or os.environ.get("CX_BODYSIZE_QUIET", "") == "1"


def _progress(args) -> bool:
    return sys.stderr.isatty() and not _quiet(args)


def _config_of(exp, args):
    """The config and seed of an experiment command: defaults < --config < options < --set."""
    from cx_bodysize import experiment
    from cx_bodysize.validation import ParamError, replace

    seed = 0
    config = exp.default_config()
    if args.config is not None:
        _, file_seed, config = experiment.load_config(args.config, exp)
        if file_seed is not None:
            seed = file_seed
    flags = {
        key[len("cfg__") :]: value
        for key, value in vars(args).items()
        if key.startswith("cfg__") and value is not None
    }
    changes = {**exp.overrides(args), **flags, **dict(args.settings)}
    if changes:
        try:
            config = replace(config, changes, source="the command line")
        except ParamError as exc:
            raise UsageError(str(exc)) from None
    if args.seed is not None:
        seed = args.seed
    return config, seed


def _cmd_estimate(args) -> int:
    from cx_bodysize.geometry import validate_angles
    from cx_bodysize.pb import ParallaxNetwork

    if args.alpha is None or args.beta is None:
        raise UsageError(
            "parallax needs both --alpha and --beta for one estimate (or --out DIR for the sweep)"
        )
    if getattr(args, "nwb", False):
        raise UsageError(
            "--nwb writes a run's run.nwb: use it with the sweep (--sweep --out DIR), not with "
            "one estimate (--alpha, --beta)"
        )
    if args.plot is not None and args.plot.suffix.lower() != ".png":
        raise UsageError(f"--plot saves a PNG: give a path ending in .png, got {str(args.plot)!r}")
    if args.deg:  # checked in the unit given, so that the message echoes it
        for name, v in (("--alpha", args.alpha), ("--beta", args.beta)):
            if not 0 < v < 180:
                raise UsageError(f"{name} must lie in (0, 180) deg, got {v:g} deg")
        if args.beta <= args.alpha:
            raise UsageError(
                f"beta must exceed alpha (the target's angle grows as the viewpoint nears it), "
                f"got --alpha {args.alpha:g} deg, --beta {args.beta:g} deg"
            )
    alpha, beta = (
        (math.radians(args.alpha), math.radians(args.beta)) if args.deg else (args.alpha, args.beta)
    )
    try:
        validate_angles(alpha, beta)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if args.plot is not None:
        from cx_bodysize.io import check_writable_file

        check_writable_file(args.plot, what="--plot")
    net = ParallaxNetwork(engine=args.engine)
    est = net.estimate(alpha, beta)
    shown = (
        f"{est.k:.4f}"
        if est.in_range
        else f"out of range (outside {net.params.k_min:g}..{net.params.k_max:g})"
    )
    print(f"network k = {shown}")
    print(f"Eq. 1   k = {est.k_eq1:.4f}")
    print(f"winner = {est.winner}, layer-2 neurons that fired = {est.n_winners}")
    if args.plot is not None:
        from cx_bodysize.plotting import new_figure, plot_parallax_raster, save_figure

        fig, ax = new_figure(figsize=(6, 4))
        plot_parallax_raster(est, params=net.params, ax=ax)
        save_figure(fig, args.plot)
        print(f"raster saved to {args.plot}")
    return 0


def _cmd_experiment(args) -> int:
    from cx_bodysize import experiment

    exp = experiment.get(args.command)
    if (
        exp.name == "parallax"
        and not args.sweep
        and (args.alpha is not None or args.beta is not None or args.plot is not None)
    ):
        return _cmd_estimate(args)
    if args.out is None:
        raise UsageError(f"{exp.name} needs --out DIR (where its results go)")
    config, seed = _config_of(exp, args)
    inputs = {"animate": True} if getattr(args, "animate", False) else None
    result = experiment.run_and_write(
        exp,
        config,
        seed,
        args.out,
        engine=args.engine,
        resume=args.resume,
        force=args.force,
        figures=args.figures,
        progress=_progress(args),
        say=print,
        inputs=inputs,
        nwb=args.nwb,
    )
    print(exp.headline(result) + f" ({result.summary.get('wall_s', math.nan):.1f} s)")
    print(f"written to {args.out}")
    return 0


def _cmd_reproduce(args) -> int:
    from cx_bodysize import __version__, experiment, warmup
    from cx_bodysize.io import atomic_write_text, ensure_out_dir

    out = ensure_out_dir(args.out)
    exps = experiment.experiments()
    print("cx-bodysize reproduce: runs every experiment of the paper:")
    for exp in exps:
        print(f"  - {exp.title}")
    t0 = time.perf_counter()
    # Compile ahead what the later experiments need, on the other core (cx_bodysize.warmup).
    warming = warmup.start(
        [(exp, config) for exp in exps for _, config in exp.reproduce_runs()], args.engine
    )
    try:
        sections, engine = _reproduce_all(args, exps, out)
    finally:
        warmup.stop(warming)
    wall = time.perf_counter() - t0
    lines = [
        "# cx-bodysize reproduce",
        "",
        f"seed {args.seed}, engine {engine}, cx_bodysize {__version__}, {wall:.0f} s in all",
        "",
        *sections,
        "## Not reproduced",
        "",
        "- Fig. 9, the real Darwin-OP: there is no hardware here.",
        "",
    ]
    atomic_write_text(out / "report.md", "\n".join(lines))
    print(f"report written to {out / 'report.md'} ({wall:.0f} s)")
    return 0


def _cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def _reproduce_all(args, exps, out) -> tuple[list[str], str | None]:
    """Every experiment's reproduce runs and report sections; (sections, engine).

    With more than one worker the runs are made first, each in a worker process
    (:func:`_run_in_workers`); each report then reads its runs back as kept ones (their
    summaries, checked against their files as ``--resume`` checks them). Every run's files
    are those of a run in this process: each run draws from its own seed only.
    """
    from cx_bodysize import experiment

    runs = [(exp, folder, config) for exp in exps for folder, config in exp.reproduce_runs()]
    workers = min(args.workers or _cores(), len(runs))
    made = _run_in_workers(args, runs, out, workers) if workers > 1 else set()
    sections: list[str] = []
    engine = None
    for exp in exps:
        results = {}
        for folder, config in exp.reproduce_runs():
            ours = folder in made
            r = experiment.run_and_write(
                exp,
                config,
                args.seed,
                out / folder,
                engine=args.engine,
                resume=args.resume or ours,
                progress=_progress(args),
                say=None if ours else print,
            )
            results[folder] = r
            engine = engine or r.summary.get("engine")
            if not (ours and r.resumed):  # a worker's run was told when it ended
                print(_told(exp, r))
        try:
            sections += exp.report(results, out)
        except KeyError as missing:  # a kept summary without a field the report needs: rerun
            print(f"{exp.name}: a kept summary lacks {missing}; running it again")
            for folder, config in exp.reproduce_runs():
                results[folder] = experiment.run_and_write(
                    exp,
                    config,
                    args.seed,
                    out / folder,
                    engine=args.engine,
                    progress=_progress(args),
                )
            sections += exp.report(results, out)
    return sections, engine


def _told(exp, r) -> str:
    """A run's headline line in ``reproduce``'s output."""
    return exp.headline(r) + (
        " (kept from before)" if r.resumed else f" ({r.summary['wall_s']:.1f} s)"
    )


def _run_in_workers(args, runs, out, workers: int) -> set[str]:
    """Make ``runs`` (experiment, folder, config) in ``workers`` new processes; the folders
    made. Each line of a run is printed when it ends. The first failure ends the others
    (their folders keep no ``summary.json``) and is raised here; so is a worker that died."""
    import multiprocessing
    from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    # The robot experiments, the longest, are registered last: submitted first, so that the
    # short runs fill in at the end.
    todo = list(reversed(runs))
    pool = ProcessPoolExecutor(
        workers, mp_context=multiprocessing.get_context("spawn"), initializer=_worker_init
    )
    futures = {
        pool.submit(
            _reproduce_run,
            type(exp).__module__,
            exp.name,
            config,
            args.seed,
            str(out / folder),
            args.engine,
            args.resume,
        ): folder
        for exp, folder, config in todo
    }
    print(f"reproduce: {len(todo)} runs on {workers} workers")
    pending, finished = set(futures), set()
    try:
        while pending:
            done, pending = wait(pending, return_when=FIRST_EXCEPTION)
            for f in done:
                try:
                    lines = f.result()
                except BrokenProcessPool:
                    cut = sorted(futures[g] for g in futures if g not in finished)
                    raise RuntimeError(
                        "reproduce: a worker process died (a crash, or killed); the runs "
                        f"not finished: {', '.join(map(repr, cut))}; rerun with --resume to "
                        "keep the others, or with --workers 1"
                    ) from None
                finished.add(f)
                print("\n".join(lines))
    except BaseException:
        for process in list(getattr(pool, "_processes", {}).values()):
            process.terminate()  # the others' runs, cut: no summary.json is written
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)
    return set(futures.values())


def _worker_init() -> None:
    """A reproduce worker's start: SIGINT ends it (``_interruptible``)."""
    _interruptible()


def _reproduce_run(module, name, config, seed, folder, engine, resume) -> list[str]:
    """One run of ``reproduce`` in a worker process; the lines to print."""
    import importlib

    from cx_bodysize import experiment

    importlib.import_module(module)  # registers experiments not found by entry points
    lines: list[str] = []
    r = experiment.run_and_write(
        name, config, seed, folder, engine=engine, resume=resume, say=lines.append
    )
    return [*lines, _told(experiment.get(name), r)]


def _cmd_cache(args) -> int:
    from cx_bodysize.engine import compiled

    if args.action == "clear":
        print(f"removed {compiled.clear_cache()} builds from {compiled.cache_dir()}")
    elif args.action == "prune":
        print(f"pruned {compiled.prune_cache()} builds from {compiled.cache_dir()}")
    else:
        info = compiled.cache_info()
        print(
            f"{info['folder']}: {len(info['builds'])} builds, {info['total_mb']:.1f} MB, "
            f"{info['stale_build_folders']} stale build folders; {info['objects']} objects "
            f"shared between builds, {info['objects_mb']:.1f} MB"
        )
        for b in info["builds"]:
            age_days = (time.time() - b["last_used"]) / 86400
            parts = "".join(f" + {f.rsplit(':', 1)[-1]}" for f in b["parts"])
            print(
                f"  {b['key']}  {b['builder'] or '?'}{parts}  batch {b['batch']}  "
                f"{b['size_mb']:.1f} MB  "
                f"used {age_days:.1f} days ago{'' if b['valid'] else '  (damaged: rebuilt on use)'}"
            )
    return 0


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def _terminate(signum, frame):  # pragma: no cover - needs a signal
    raise KeyboardInterrupt


def _interruptible() -> None:
    """Let SIGINT end the command in one line (``KeyboardInterrupt`` below), whatever the
    parent did with it.

    A process whose parent ignores SIGINT (``nohup``, a background job of a script) starts
    with SIGINT ignored, and the handler Brian2 installs at its import then calls that
    SIG_IGN as a function: a TypeError and Brian2's "unexpected error" banner. Brian2's
    handler would also only stop a network run in progress, and the run would go on from
    a cut simulation. So Brian2 is imported first and its handler replaced by ours.
    """
    from cx_bodysize import import_brian2

    import_brian2()
    signal.signal(signal.SIGINT, _terminate)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``cx-bodysize``; returns the exit status."""
    previous = signal.signal(signal.SIGTERM, _terminate) if argv is None else None
    previous_int = signal.getsignal(signal.SIGINT) if argv is None else None
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if argv is None and args.command != "cache":
            _interruptible()
        if _quiet(args):
            os.environ["CX_BODYSIZE_QUIET"] = "1"
        if args.engine is not None:
            from cx_bodysize.engine import resolve_engine

            resolve_engine(args.engine)  # a clear error before any work
        if args.command == "reproduce":
            return _cmd_reproduce(args)
        if args.command == "cache":
            return _cmd_cache(args)
        if args.command == "sweep":
            from cx_bodysize.sweep import command

            return command(args)
        return _cmd_experiment(args)
    except UsageError as exc:
        print(f"cx-bodysize: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except (ValueError, OSError) as exc:
        print(f"cx-bodysize: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except RuntimeError as exc:  # a failed compiled build, a damaged cache, a full disk
        print(f"cx-bodysize: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(
            "cx-bodysize: interrupted; the files written are complete, summary.json only where a run "
            "finished (rerun with --resume to keep those)",
            file=sys.stderr,
        )
        return 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        if previous_int is not None:
            signal.signal(signal.SIGINT, previous_int)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
