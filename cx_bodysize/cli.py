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

__all__ = ["main", "build_parser"]

#: What ``reproduce`` cannot run yet, and the issue that builds it.
NOT_YET_BUILT = (
    ("catch trials with and without the tool (paper Fig. 5, 7, 8)", "the closed-loop issue"),
    ("Drosophila gap climbing", "the gap-climbing issue"),
    ("the top-view arena (EB, FB)", "the central-complex issue"),
)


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
        "--engine", choices=["auto", "numpy", "cython"], default=None,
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

    r = sub.add_parser("reproduce", help="run every experiment that exists and write report.md")
    r.add_argument("--out", type=Path, default=Path("results"), help="default: ./results")
    r.add_argument("--seed", type=_seed, default=0)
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


def _cmd_reproduce(args) -> int:
    from cx_bodysize.io import atomic_write_text, ensure_out_dir
    from cx_bodysize.sweep import SweepConfig, run_parallax_sweep

    try:
        out = ensure_out_dir(args.out)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    print("cx-bodysize reproduce: runs what exists so far, namely")
    print("  - the PB parallax accuracy sweep (Eq. 1, 2)")
    print("Not built yet, so not run (nothing is faked):")
    for what, where in NOT_YET_BUILT:
        print(f"  - {what}: waits for {where}")
    t0 = time.perf_counter()
    s = run_parallax_sweep(SweepConfig(), args.seed, out / "parallax", engine=args.engine)
    wall = time.perf_counter() - t0
    print(
        f"parallax sweep: {100 * s['accuracy']:.1f}% of {s['n_cases']} cases within "
        f"{s['config']['tolerance']} of Eq. 1; one winner in {100 * s['one_winner']:.1f}%"
    )
    lines = [
        "# cx-bodysize reproduce",
        "",
        f"seed {args.seed}, engine {s['engine']}, {wall:.1f} s",
        "",
        "## PB parallax network (Section III, Eq. 1 and 2)",
        "",
        "| figure | ours | paper |",
        "| --- | --- | --- |",
        f"| resolvable k | {s['config']['k_lo']}..{s['config']['k_hi']} tested, network "
        f"range 1..{1 + 0.05 * (s['N'] - 1):.2f} | 1 to 5.45 in steps of 0.05 |",
        f"| cases within {s['config']['tolerance']} of Eq. 1 | {100 * s['accuracy']:.1f}% | - |",
        f"| exactly one layer-2 winner | {100 * s['one_winner']:.1f}% | winner-takes-all |",
        f"| max abs error | {s['max_abs_error']:.3f} | - |",
        "",
        "![decoded k against Eq. 1](parallax/accuracy.png)",
        "",
        "![raster of both layers](parallax/raster.png)",
        "",
        "## Not yet reproduced",
        "",
        *[f"- {what}: waits for {where}." for what, where in NOT_YET_BUILT],
        "",
    ]
    atomic_write_text(out / "report.md", "\n".join(lines))
    print(f"report written to {out / 'report.md'}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``cx-bodysize``; returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if args.command == "parallax":
            return _cmd_parallax(args)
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
