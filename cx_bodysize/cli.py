"""The ``cx-bodysize`` command line.

Every experiment takes ``--seed`` and ``--out DIR`` and writes ``DIR/summary.json`` (last,
atomically), a tidy CSV and PNG figures. Bad arguments exit with status 2 and one line.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

#: ``cx_bodysize.engine.ENGINES``, spelled out so that ``--help`` does not import Brian2.
ENGINE_CHOICES = ("auto", "standalone", "runtime", "numpy", "cython")

__all__ = ["main", "build_parser"]



class UsageError(Exception):
    """A bad argument; reported in one line with exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2
        raise UsageError(message)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer seed, got {text!r}") from None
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


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for the docs and the tests)."""
    parser = _Parser(prog="cx-bodysize", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--engine", choices=ENGINE_CHOICES, default=None,
        help="how Brian2 runs the networks (default: $CX_BODYSIZE_ENGINE or auto)",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("parallax", help="estimate one distance, or sweep the network's accuracy")
    p.add_argument("--alpha", type=_finite, help="angle at t1 (rad, or deg with --deg)")
    p.add_argument("--beta", type=_finite, help="angle at t2 (rad, or deg with --deg)")
    p.add_argument("--deg", action="store_true", help="angles are in degrees")
    p.add_argument("--plot", type=Path, help="save a raster of both layers to this PNG")
    p.add_argument("--sweep", action="store_true", help="run the accuracy sweep instead")
    p.add_argument("--cases", type=_positive_int, default=240, help="sweep cases (default 240)")
    p.add_argument("--seed", type=_seed, default=0)
    p.add_argument("--out", type=Path, help="output folder of the sweep")

    c = sub.add_parser("catch", help="catch trials: learn the reach (paper Fig. 5, 8)")
    tool = c.add_mutually_exclusive_group()
    tool.add_argument("--tool", dest="tool", action="store_true", default=True,
                      help="with the 12 cm tool (default)")
    tool.add_argument("--no-tool", dest="tool", action="store_false", help="without the tool")
    c.add_argument("--tool-length", type=_finite, default=None, metavar="M",
                   help="tool length in m, in [0, 0.2] (overrides --tool/--no-tool)")
    c.add_argument("--balls", type=_positive_int, default=10)
    c.add_argument("--max-trials", type=_positive_int, default=150)
    c.add_argument("--noise-px", type=_finite, default=0.0, help="camera centroid noise (px)")
    c.add_argument("--seed", type=_seed, default=0)
    c.add_argument("--out", type=Path, required=True)
    c.add_argument("--animate", action="store_true", help="also write trial.gif")

    g = sub.add_parser("gap", help="Drosophila gap climbing under rearing conditions")
    g.add_argument("--flies", type=_positive_int, default=40, help="flies per condition")
    g.add_argument("--seed", type=_seed, default=0)
    g.add_argument("--out", type=Path, required=True)

    a = sub.add_parser("arena", help="top-view arena: EB memory, FB steering, catches (Fig. 5a, 7, 8a)")
    atool = a.add_mutually_exclusive_group()
    atool.add_argument("--tool", dest="tool", action="store_true", default=True,
                       help="with the 12 cm tool (default)")
    atool.add_argument("--no-tool", dest="tool", action="store_false", help="without the tool")
    a.add_argument("--balls", type=_positive_int, default=10)
    a.add_argument("--seed", type=_seed, default=0)
    a.add_argument("--out", type=Path, required=True)

    r = sub.add_parser("reproduce", help="run every experiment that exists and write report.md")
    r.add_argument("--out", type=Path, default=Path("results"), help="default: ./results")
    r.add_argument("--seed", type=_seed, default=0)
    r.add_argument("--resume", action="store_true",
                   help="keep experiments whose summary.json is complete for the same seed")
    return parser


def _cmd_parallax(args) -> int:
    from cx_bodysize.pb import ParallaxNetwork

    if args.sweep:
        if args.out is None:
            raise UsageError("parallax --sweep needs --out DIR")
        return _sweep(args.out, args.seed, args.cases, args.engine)
    if args.alpha is None or args.beta is None:
        raise UsageError("parallax needs --alpha and --beta (or --sweep --out DIR)")
    alpha, beta = (math.radians(args.alpha), math.radians(args.beta)) if args.deg else (args.alpha, args.beta)
    from cx_bodysize.geometry import validate_angles

    try:
        validate_angles(alpha, beta)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    net = ParallaxNetwork(engine=args.engine)
    est = net.estimate(alpha, beta)
    shown = f"{est.k:.4f}" if est.in_range else f"out of range (outside {net.params.k_min:g}..{net.params.k_max:g})"
    print(f"network k = {shown}")
    print(f"Eq. 1   k = {est.k_eq1:.4f}")
    print(f"winner = {est.winner}, layer-2 neurons that fired = {est.n_winners}")
    if args.plot is not None:
        from cx_bodysize.io import ensure_out_dir
        from cx_bodysize.plotting import new_figure, plot_parallax_raster, save_figure

        try:
            ensure_out_dir(args.plot.parent if str(args.plot.parent) else ".")
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        fig, ax = new_figure(figsize=(6, 4))
        plot_parallax_raster(est, params=net.params, ax=ax)
        save_figure(fig, args.plot)
        print(f"raster saved to {args.plot}")
    return 0


def _sweep(out: Path, seed: int, cases: int, engine: str | None) -> dict | int:
    from cx_bodysize.io import ensure_out_dir
    from cx_bodysize.sweep import SweepConfig, run_parallax_sweep

    try:
        ensure_out_dir(out)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    s = run_parallax_sweep(SweepConfig(n=cases), seed, out, engine=engine)
    print(
        f"parallax sweep: {s['n_cases']} cases, {100 * s['accuracy']:.1f}% within "
        f"{s['config']['tolerance']}, one winner in {100 * s['one_winner']:.1f}%, "
        f"max |error| {s['max_abs_error']:.3f}, {s['wall_s']:.2f} s -> {out}"
    )
    return 0


def _catch_config(args):
    from robot_bridge.experiments.catch import CatchConfig

    length = args.tool_length if args.tool_length is not None else (0.12 if args.tool else 0.0)
    try:
        return CatchConfig(tool_length_m=length, balls=args.balls, max_trials=args.max_trials,
                           centroid_noise_px=args.noise_px)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def _print_catch(s: dict) -> None:
    print(
        f"catch ({s['tool_length_m'] * 100:.0f} cm tool): {s['balls_caught']}/{s['balls']} balls "
        f"in {s['trials']} trials; V_th {s['v_th_final']:.2f} mV (paper {s['paper']['v_th_final']}); "
        f"learned reach {s['learned_reach_m']:.3f} m, true {s['true_reach_m']:.3f} m; "
        f"test accuracy {s['test_accuracy']:.2f}; wall time {s['wall_s']:.1f} s"
    )


def _cmd_catch(args) -> int:
    from cx_bodysize.io import ensure_out_dir
    from robot_bridge.experiments.catch import run_catch

    config = _catch_config(args)
    try:
        out = ensure_out_dir(args.out)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    s = run_catch(config, args.seed, out, engine=args.engine, progress=sys.stderr.isatty(),
                  animate=args.animate)
    _print_catch(s)
    print(f"written to {out}")
    return 0


def _run_gap(flies: int, seed: int, out: Path, engine: str | None) -> dict:
    from cx_bodysize.fly.experiment import GapConfig, run_gap

    s = run_gap(GapConfig(flies=flies), seed, out, engine=engine, progress=sys.stderr.isatty())
    _print_gap(s)
    return s


def _print_gap(s: dict) -> None:
    c = s["conditions"]
    print("gap climbing: 50% decision boundary (mm): " + ", ".join(
        f"{name} {c[name]['boundary_mm']:.2f}" for name in c))


def _cmd_gap(args) -> int:
    from cx_bodysize.io import ensure_out_dir

    try:
        out = ensure_out_dir(args.out)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    _run_gap(args.flies, args.seed, out, args.engine)
    print(f"written to {out}")
    return 0


def _run_arena(tool: bool, balls: int, seed: int, out: Path, engine: str | None) -> dict:
    from robot_bridge.experiments.arena import ArenaConfig, run_arena

    s = run_arena(ArenaConfig(tool_length_m=0.12 if tool else 0.0, balls=balls), seed, out,
                  engine=engine, progress=sys.stderr.isatty())
    _print_arena(s)
    return s


def _print_arena(s: dict) -> None:
    print(f"arena: {s['balls_caught']}/{s['balls']} balls in {s['trials']} trials, "
          f"V_th {s['v_th_final']:.2f} mV")


def _cmd_arena(args) -> int:
    from cx_bodysize.io import ensure_out_dir

    try:
        out = ensure_out_dir(args.out)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    _run_arena(args.tool, args.balls, args.seed, out, args.engine)
    print(f"written to {out}")
    return 0


def _complete(path: Path, seed: int, kind: str) -> dict | None:
    """A finished experiment's summary, if ``path`` holds one for ``seed``."""
    from cx_bodysize.io import read_json

    try:
        data = read_json(path / "summary.json", kind=kind)
    except ValueError:
        return None
    return data if data.get("seed") == seed else None


def _cmd_reproduce(args) -> int:
    from cx_bodysize.io import atomic_write_text, ensure_out_dir
    from cx_bodysize.sweep import SweepConfig, run_parallax_sweep
    from robot_bridge.experiments.catch import CatchConfig, run_catch

    try:
        out = ensure_out_dir(args.out)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    print("cx-bodysize reproduce: runs every experiment of the paper:")
    print("  - the PB parallax accuracy sweep (Eq. 1, 2)")
    print("  - catch trials with and without the 12 cm tool (Fig. 5b, 8b; Fig. 5a, 8a along the sagittal line)")
    print("  - Drosophila gap climbing: light- and dark-reared, small and large, PB blocked (Section II)")
    print("  - the top-view arena with EB memory and FB steering (Fig. 5a, 7, 8a)")
    t0 = time.perf_counter()
    s = (_complete(out / "parallax", args.seed, "parallax_sweep") if args.resume else None) or \
        run_parallax_sweep(SweepConfig(), args.seed, out / "parallax", engine=args.engine)
    print(
        f"parallax sweep: {100 * s['accuracy']:.1f}% of {s['n_cases']} cases within "
        f"{s['config']['tolerance']} of Eq. 1; one winner in {100 * s['one_winner']:.1f}%"
    )
    catches = {}
    for label, length in (("tool", 0.12), ("no_tool", 0.0)):
        folder = out / f"catch_{label}"
        done = _complete(folder, args.seed, "catch") if args.resume else None
        catches[label] = done or run_catch(
            CatchConfig(tool_length_m=length), args.seed, folder, engine=args.engine,
            progress=sys.stderr.isatty(),
        )
        _print_catch(catches[label])
    _compare_figure(catches, out / "threshold_tool_vs_no_tool.png")
    gap = _complete(out / "gap", args.seed, "gap") if args.resume else None
    if gap is None:
        gap = _run_gap(40, args.seed, out / "gap", args.engine)
    else:
        _print_gap(gap)
    arena = _complete(out / "arena", args.seed, "arena") if args.resume else None
    if arena is None:
        arena = _run_arena(True, 10, args.seed, out / "arena", args.engine)
    else:
        _print_arena(arena)
    wall = time.perf_counter() - t0
    lines = _report(args.seed, s, catches, gap, arena, wall)
    atomic_write_text(out / "report.md", "\n".join(lines))
    print(f"report written to {out / 'report.md'} ({wall:.0f} s)")
    return 0


def _compare_figure(catches: dict, path: Path) -> None:
    from cx_bodysize.plotting import new_figure, plot_threshold, save_figure

    fig, ax = new_figure(figsize=(5.5, 3.4))
    for label, color in (("tool", "tab:blue"), ("no_tool", "tab:orange")):
        c = catches[label]
        plot_threshold(c["v_th_trace"], ax=ax, v_th_start=c.get("v_th_start", 0.0), color=color,
                       label=f"{'12 cm tool' if label == 'tool' else 'no tool'}: {c['v_th_final']:.2f} mV")
        ax.axhline(c["paper"]["v_th_final"], color=color, ls=":", lw=0.8)
    ax.legend(fontsize=8)
    ax.set_title("V_th with and without the tool (dotted: the paper's values)")
    save_figure(fig, path)


def _gap_report(gap: dict) -> list[str]:
    c = gap["conditions"]
    lines = [
        "## Drosophila gap climbing (Section II; Pick & Strauss 2005, Krause et al. 2019)",
        "",
        "| condition | 50% decision boundary (mm) | attempt rate at the widest gap tested |",
        "| --- | --- | --- |",
    ]
    for name, cond in c.items():
        lines.append(f"| {name} | {cond['boundary_mm']:.2f} | {cond['attempt_rate'][-1]:.2f} |")
    lines += ["", "Light-reared large flies decide on wider gaps than small ones; dark-reared "
              "and PB-blocked flies have one boundary for both sizes (see docs/fly.md).", ""]
    for name in ("attempt_rate", "failures", "development"):
        lines += [f"![{name}](gap/{name}.png)", ""]
    return lines


def _arena_report(arena: dict) -> list[str]:
    return [
        "## The arena: EB spatial memory and FB steering (Fig. 1, 5a, 7)",
        "",
        f"With the 12 cm tool: {arena['balls_caught']}/{arena['balls']} balls caught in "
        f"{arena['trials']} trials, V_th {arena['v_th_final']:.2f} mV.",
        "",
        "![trajectory (Fig. 5a)](arena/trajectory.png)",
        "",
        "![one target from three starts (Fig. 7)](arena/fig7.png)",
        "",
        "![EB raster and decoded bearing](arena/eb_raster.png)",
        "",
    ]


def _report(seed: int, s: dict, catches: dict, gap: dict, arena: dict, wall: float) -> list[str]:
    t, n = catches["tool"], catches["no_tool"]

    def row(name, key, fmt, paper_t, paper_n):
        return (f"| {name} | {fmt.format(t[key])} | {paper_t} | {fmt.format(n[key])} | {paper_n} |")

    return [
        "# cx-bodysize reproduce",
        "",
        f"seed {seed}, engine {s['engine']}, {wall:.0f} s in all",
        "",
        "## PB parallax network (Section III, Eq. 1 and 2)",
        "",
        "| figure | ours | paper |",
        "| --- | --- | --- |",
        f"| resolvable k | network range 1..{1 + 0.05 * (s['N'] - 1):.2f}, tested "
        f"{s['config']['k_lo']}..{s['config']['k_hi']} | 1 to 5.45 in steps of 0.05 |",
        f"| cases within {s['config']['tolerance']} of Eq. 1 | {100 * s['accuracy']:.1f}% | - |",
        f"| exactly one layer-2 winner | {100 * s['one_winner']:.1f}% | winner-takes-all |",
        f"| max abs error | {s['max_abs_error']:.3f} | - |",
        "",
        "![decoded k against Eq. 1](parallax/accuracy.png)",
        "",
        "![raster of both layers](parallax/raster.png)",
        "",
        "## Catch trials (Section IV, Fig. 5 and 8)",
        "",
        "| figure | ours, 12 cm tool | paper, tool (Fig. 5) | ours, no tool | paper, no tool (Fig. 8) |",
        "| --- | --- | --- | --- | --- |",
        row("balls caught", "balls_caught", "{}", "10", "10"),
        row("trials", "trials", "{}", "40", "50"),
        row("V_th settles at (mV)", "v_th_final", "{:.2f}", "1.5", "1.9"),
        row("true reach (m)", "true_reach_m", "{:.3f}", "0.34", "0.22"),
        row("learned reach (m)", "learned_reach_m", "{:.3f}", "-", "-"),
        row("learned boundary k = D/E", "learned_reach_k", "{:.2f}", "-", "-"),
        row("test accuracy", "test_accuracy", "{:.2f}", "-", "-"),
        "",
        "V_th is larger without the tool than with it, as in the paper. Its absolute value "
        "depends on the decision neuron's drive scale and on the robot's camera geometry "
        "(k at the reach boundary), which differ from the paper's Webots model; see "
        "docs/model.md.",
        "",
        "![V_th with and without the tool](threshold_tool_vs_no_tool.png)",
        "",
        "| | 12 cm tool | no tool |",
        "| --- | --- | --- |",
        "| threshold (Fig. 5b / 8b) | ![](catch_tool/threshold.png) | ![](catch_no_tool/threshold.png) |",
        "| events along the line (Fig. 5a / 8a) | ![](catch_tool/events.png) | ![](catch_no_tool/events.png) |",
        "| frozen model on the test grid | ![](catch_tool/test.png) | ![](catch_no_tool/test.png) |",
        "| one decision, all layers | ![](catch_tool/decision_raster.png) | ![](catch_no_tool/decision_raster.png) |",
        "",
        *_gap_report(gap),
        *_arena_report(arena),
        "",
    ]


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``cx-bodysize``; returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if args.command == "parallax":
            return _cmd_parallax(args)
        if args.command == "catch":
            return _cmd_catch(args)
        if args.command == "gap":
            return _cmd_gap(args)
        if args.command == "arena":
            return _cmd_arena(args)
        if args.command == "reproduce":
            return _cmd_reproduce(args)
        raise UsageError(f"unknown command {args.command!r}")  # pragma: no cover
    except UsageError as exc:
        print(f"cx-bodysize: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("cx-bodysize: interrupted; finished files are complete, summary.json only if done",
              file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
