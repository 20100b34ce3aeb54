"""Write the figures of one benchmark run into docs/performance.md.

    python benchmarks/report.py [benchmarks/results/bench.json]

Replaces the part of docs/performance.md between ``<!-- bench:start -->`` and
``<!-- bench:end -->`` with the targets, the figures of the JSON (each beside what it
was before in the same run, and Brian2's plain runtime) and whether each target is met.
``tests/test_docs.py`` renders the committed JSON again and fails if the page differs.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_JSON = ROOT / "benchmarks" / "results" / "bench.json"
PAGE = ROOT / "docs" / "performance.md"
START, END = "<!-- bench:start -->", "<!-- bench:end -->"


def _n(x, digits: int = 1) -> str:
    if x is None:
        return "-"
    if abs(x) >= 1000:
        return f"{x:,.0f}"
    return f"{x:.{digits}f}"


def _ratio(num, den):
    """``num / den``, or None when either is missing or zero."""
    return num / den if num and den else None


def _yes(ok) -> str:
    return "-" if ok is None else ("**met**" if ok else "not met")


def _warm_runs(g) -> str:
    """What the first-run ratio is over: the faster warm run, or ``reproduce_s`` alone in a
    JSON from before the second run was measured."""
    second = g("second_reproduce_s")
    if second is None:
        return "`reproduce_s`"
    return (
        f"the faster warm run (its home's second run {_n(second, 0)} s, "
        f"`reproduce_s` {_n(g('reproduce_s'), 0)} s)"
    )


def render(fig: dict) -> str:
    """The generated block for the figures ``fig`` of ``bench.py --json``."""
    g = fig.get
    rows = []

    def row(name, target, ours, before, plain, ratio, met):
        rows.append(f"| {name} | {target} | {ours} | {before} | {plain} | {ratio} | {_yes(met)} |")

    sd, sd_base = g("single_decision_ms"), g("baseline_single_decision_ms")
    ratio = _ratio(sd_base, sd)
    row(
        "`single_decision_ms`, median, warm",
        ">= 200x plain",
        f"{_n(sd, 2)} ms (in the process)",
        f"{_n(g('single_decision_served_ms'), 2)} ms (fork server), "
        f"{_n(g('single_decision_oneoff_ms'), 2)} ms (a binary start each)",
        f"{_n(sd_base, 0)} ms",
        f"{_n(ratio, 0)}x",
        None if ratio is None else ratio >= 200,
    )
    first = g("first_reproduce_s")
    fr = g("first_reproduce_ratio")
    row(
        "`first_reproduce_s`, new home folder",
        "<= 2x a warm run",
        f"{_n(first, 0)} s (warm-up in the background)",
        f"{_n(g('first_reproduce_no_warmup_s'), 0)} s (without)",
        "-",
        f"{_n(fr, 2)}x {_warm_runs(g)}",
        None if fr is None else fr <= 2.0,
    )
    c, c_base = g("catch_experiment_s"), g("baseline_catch_experiment_s")
    cr = _ratio(c_base, c)
    row(
        "`catch_experiment_s` (10 balls, tool)",
        ">= 6x plain",
        f"{_n(c)} s (compiled steps)",
        f"{_n(g('catch_experiment_python_steps_s'))} s (Python steps)",
        f"{_n(c_base)} s",
        f"{_n(cr)}x",
        None if cr is None else cr >= 6.0,
    )
    b, floor = g("batch_decisions_per_s"), g("batch_floor_decisions_per_s")
    frac = g("batch_fraction_of_floor")
    row(
        "`batch_decisions_per_s`, best batch",
        ">= 50,000 /s and >= 0.6 of the floor",
        f"{_n(b, 0)} /s",
        "-",
        f"floor {_n(floor, 0)} /s",
        f"{_n(frac, 2)} of the floor",
        None if b is None or frac is None else (b >= 50_000 and frac >= 0.6),
    )
    mem = g("peak_memory_mb")
    row(
        f"`peak_memory_mb`, {g('peak_memory_batch', 0):,} estimates, in all",
        "< 1 GiB",
        f"{_n(mem, 0)} MB",
        "-",
        f"{_n(g('baseline_peak_memory_mb'), 0)} MB at {g('baseline_peak_memory_batch', 0):,}",
        "-",
        None if mem is None else mem < 1024,
    )
    a, a_new = g("arena_experiment_s"), g("arena_experiment_new_code_s")
    row(
        "`arena_experiment_s` (defaults)",
        "-",
        f"{_n(a)} s (code objects kept)",
        f"{_n(a_new)} s (made every run)",
        "-",
        f"{_n(_ratio(a_new, a))}x before",
        None,
    )
    r, r_base = g("reproduce_s"), g("baseline_reproduce_s")
    row(
        "`reproduce_s`, warm",
        "-",
        f"{_n(r, 0)} s",
        "-",
        f"{_n(r_base, 0)} s",
        f"{_n(_ratio(r_base, r))}x",
        None,
    )
    gp, gp_base = g("gap_experiment_s"), g("baseline_gap_experiment_s")
    row(
        "`gap_experiment_s` (defaults)",
        "-",
        f"{_n(gp)} s",
        "-",
        f"{_n(gp_base)} s",
        f"{_n(_ratio(gp_base, gp))}x",
        None,
    )
    fb, fb_base = g("first_build_s"), g("baseline_first_build_s")
    row(
        "`first_build_s`, empty build cache, first decision",
        "-",
        f"{_n(fb)} s (precompiled header)",
        f"{_n(g('first_build_no_pch_s'))} s (without)",
        f"{_n(fb_base)} s",
        "-",
        None,
    )
    agree = g("engine_agreement") or {}
    lines = [
        START,
        "<!-- generated by `python benchmarks/report.py` from benchmarks/results/bench.json; "
        "do not edit -->",
        "",
        f"One run of `python benchmarks/bench.py --json benchmarks/results/bench.json` "
        f"({_n(g('bench_wall_s'), 0)} s, {'quick' if g('quick') else 'full'} mode, engine "
        f"`{g('engine')}`, {g('machine', {}).get('cpus')} cores, Python "
        f'{g("machine", {}).get("python")}). "Before" is the same code with the new part '
        'turned off by its environment variable, in the same run; "plain" is Brian2\'s '
        "plain runtime (numpy target, `Network.run` untouched).",
        "",
        "| figure | target | ours | before | plain Brian2 | ratio | met |",
        "| --- | --- | --- | --- | --- | --- | --- |",
        *rows,
        "",
        "Throughput by batch size (decoded k within 0.1 of Eq. 1 in the fraction given):",
        "",
    ]
    batch = g("batch") or {}
    sizes = sorted(batch, key=int)
    lines += [
        "| batch | " + " | ".join(f"{int(s):,}" for s in sizes) + " |",
        "| --- | " + " | ".join("---" for _ in sizes) + " |",
        "| decisions per second | "
        + " | ".join(_n(batch[s]["decisions_per_s"], 0) for s in sizes)
        + " |",
        "| within 0.1 of Eq. 1 | "
        + " | ".join(f"{100 * batch[s].get('accuracy', float('nan')):.0f}%" for s in sizes)
        + " |",
        "",
    ]
    if agree:
        lines.append(
            f"Engine agreement on the accuracy grid ({agree.get('cases')} cases, "
            f"{' against '.join(agree.get('engines', []))}): the same winner in "
            f"{100 * agree.get('k_agreement', float('nan')):.1f}%, within one neuron in "
            f"{100 * agree.get('k_within_one_neuron', float('nan')):.1f}%, the same decision "
            f"in {100 * agree.get('decision_agreement', float('nan')):.1f}%."
        )
        lines.append("")
    lines.append(END)
    return "\n".join(lines)


def write(json_path: Path = DEFAULT_JSON, page: Path = PAGE) -> str:
    """The page with its generated block replaced by the figures of ``json_path``."""
    fig = json.loads(Path(json_path).read_text())
    text = page.read_text(encoding="utf-8")
    if START not in text or END not in text:
        raise ValueError(f"{page} has no {START} ... {END} block")
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    return head + render(fig) + tail


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    path = Path(argv[0]) if argv else DEFAULT_JSON
    new = write(path)
    tmp = PAGE.with_suffix(".md.tmp")
    tmp.write_text(new, encoding="utf-8")
    tmp.replace(PAGE)
    print(f"wrote {PAGE} from {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
