"""Write the figures of the committed benchmark runs into docs/performance.md.

    python benchmarks/report.py [benchmarks/results/bench.json]

Replaces the part of docs/performance.md between ``<!-- bench:start -->`` and
``<!-- bench:end -->`` with the targets, the figures of the JSON (each beside what it
was before in the same run, and Brian2's plain runtime) and whether each target is met;
the part between ``<!-- study:start -->`` and ``<!-- study:end -->`` with a whole study's
wall time and each body's time per decision (``benchmarks/results/study.json``, from
``benchmarks/sweep.py --study``); and the part between ``<!-- share:start -->`` and
``<!-- share:end -->`` with where a catch experiment's time goes
(``benchmarks/results/catch_share.json``, from ``benchmarks/catch_share.py``).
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
STUDY_JSON = ROOT / "benchmarks" / "results" / "study.json"
SHARE_JSON = ROOT / "benchmarks" / "results" / "catch_share.json"
SCALING_JSON = ROOT / "benchmarks" / "results" / "scaling.json"
#: Issue 33's targets for a study: its wall time on N workers at most this times the sum of
#: its tasks' own times / N; every body's time per decision at most this times Darwin-OP2's.
STUDY_TARGET, BODY_TARGET = 1.1, 2.0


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
        "<= 1.5x a warm run",
        f"{_n(first, 0)} s (warm-up in the background)",
        f"{_n(g('first_reproduce_no_warmup_s'), 0)} s (without)",
        "-",
        f"{_n(fr, 2)}x {_warm_runs(g)}",
        None if fr is None else fr <= 1.5,
    )
    c, c_base = g("catch_experiment_s"), g("baseline_catch_experiment_s")
    cr = _ratio(c_base, c)
    row(
        "`catch_experiment_s` (10 balls, tool)",
        ">= 15x plain",
        f"{_n(c)} s (compiled steps)",
        f"{_n(g('catch_experiment_python_steps_s'))} s (Python steps)",
        f"{_n(c_base)} s",
        f"{_n(cr)}x",
        None if cr is None else cr >= 15.0,
    )
    b, floor = g("batch_decisions_per_s"), g("batch_floor_decisions_per_s")
    frac = g("batch_fraction_of_floor")
    row(
        "`batch_decisions_per_s`, best batch",
        ">= 0.9 of the floor",
        f"{_n(b, 0)} /s"
        + (" (chunks in the process)" if g("batch_served_decisions_per_s") else ""),
        f"{_n(g('batch_served_decisions_per_s'), 0)} /s (in fork servers)"
        if g("batch_served_decisions_per_s")
        else "-",
        f"floor {_n(floor, 0)} /s",
        f"{_n(frac, 2)} of the floor",
        None if frac is None else frac >= 0.9,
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
    rr = _ratio(r_base, r)
    workers = g("reproduce_workers")
    row(
        "`reproduce_s`, warm",
        ">= 15x plain",
        f"{_n(r, 0)} s" + (f" ({workers} workers)" if workers else ""),
        f"{_n(g('reproduce_one_worker_s'), 0)} s (`--workers 1`)"
        if g("reproduce_one_worker_s")
        else "-",
        f"{_n(r_base, 0)} s" + (f" ({workers} workers)" if workers else ""),
        f"{_n(rr)}x",
        None if rr is None else rr >= 15.0,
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
        f"`{g('engine')}`, {g('cpu') or 'CPU not recorded'}, "
        f"{g('machine', {}).get('cpus')} cores, Python "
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


def render_study(fig: dict) -> str:
    """The study block: wall time against the sum of the tasks' times / N, per body."""
    st = fig["study"]
    tools = ", ".join(f"{100 * t:g}" for t in st["tool_length_m"])
    n_tasks = fig["workers_1"]["tasks"]
    lines = [
        "<!-- study:start -->",
        "<!-- generated by `python benchmarks/report.py` from benchmarks/results/study.json; do not edit -->",
        "",
        f"One run of `python benchmarks/sweep.py --study --runs {st['seeds']} --json "
        f"benchmarks/results/study.json` ({fig['cpu']}, 2 cores): the {st['experiment']} "
        f"experiment over {st['seeds']} seeds x the tools {tools} cm x the bodies "
        f"{', '.join(st['bodies'])} ({n_tasks} tasks), each body's builds warmed by a task of "
        "its own before the clock starts. The target (issue 33): the wall time on N workers at "
        f"most {STUDY_TARGET}x the sum of the tasks' own times / N.",
        "",
        "| workers N | wall time | tasks' times / N | ratio | met | tasks an hour per core "
        "| the rest: wall less tasks / N | of it, the tail | scheduling overhead per task |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for n in (1, 2):
        r = fig[f"workers_{n}"]
        ratio = r["wall_over_sum_per_worker"]
        lines.append(
            f"| {n} | {_n(r['wall_s'])} s | {_n(r['task_s_sum'] / n)} s | {ratio:.3f}x | "
            f"{_yes(ratio <= STUDY_TARGET)} | {_n(r['tasks_per_hour_per_core'], 0)} | "
            f"{_n(r['rest_s'])} s | {_n(r['tail_s'])} s | {r['overhead_per_task_s']:.3f} s |"
        )
    lines += ["", "<!-- study:end -->"]
    return "\n".join(lines)


def render_share(fig: dict) -> str:
    """Each body's catch experiment by part, one row a run, and its time per decision."""
    parts = (
        ("steps_s", "physics steps"),
        ("tip_path_s", "tip path (IK)"),
        ("camera_s", "camera"),
        ("brain_s", "brain"),
        ("rest_s", "the rest"),
    )
    bodies = fig["bodies"]
    repeats = len(next(iter(bodies.values()))["runs"])
    lines = [
        "<!-- share:start -->",
        "<!-- generated by `python benchmarks/report.py` from benchmarks/results/catch_share.json; do not edit -->",
        "",
        f"`python benchmarks/catch_share.py {repeats} --json benchmarks/results/catch_share.json` "
        f"({fig['cpu']}, 2 cores): the warm catch experiment of `bench.py` (the 12 cm tool, "
        "seed 0, 10 balls) on each body in turn, in one process, each part's wall time summed "
        "around its calls, one row a run (the physics steps: Chipmunk's and the compiled loop "
        "around them, a humanoid's servos or the wheeled body's arm):",
        "",
        "| body | run | wall time | " + " | ".join(label for _, label in parts) + " |",
        "| --- | --- | --- | " + " | ".join("---" for _ in parts) + " |",
    ]
    for body, b in bodies.items():
        for i, r in enumerate(b["runs"], 1):
            cells = " | ".join(f"{r[k]:.2f} s ({100 * r[k] / r['wall_s']:.0f}%)" for k, _ in parts)
            lines.append(f"| {body} | {i} | {r['wall_s']:.2f} s | {cells} |")
    lines += [
        "",
        "Each body's learning phase per decision (`learn_wall_s / trials`, the median run); the "
        f"target (issue 33): at most {BODY_TARGET:g}x Darwin-OP2's.",
        "",
        "| body | decisions a run | time per decision | against darwin_op2 | met |",
        "| --- | --- | --- | --- | --- |",
    ]
    for body, b in bodies.items():
        ratio = b["ratio_to_darwin_op2"]
        lines.append(
            f"| {body} | {b['runs'][0]['trials']} | {b['ms_per_decision']:.1f} ms | "
            f"{ratio:.2f}x | {_yes(ratio <= BODY_TARGET)} |"
        )
    for body, b in bodies.items():
        if b["ratio_to_darwin_op2"] <= BODY_TARGET:
            continue
        mid = sorted(b["runs"], key=lambda r: r["learn_wall_s"] / r["trials"])[len(b["runs"]) // 2]
        ranked = sorted(parts, key=lambda kv: -mid[kv[0]])
        (k1, l1), (k2, l2) = ranked[:2]
        lines += [
            "",
            f"{body} misses the target: {b['ratio_to_darwin_op2']:.2f}x. Its time goes to "
            f"{l1} ({100 * mid[k1] / mid['wall_s']:.0f}% of its median run) and {l2} "
            f"({100 * mid[k2] / mid['wall_s']:.0f}%), the brain "
            f"{100 * mid['brain_s'] / mid['wall_s']:.0f}%.",
        ]
    lines += ["", "<!-- share:end -->"]
    return "\n".join(lines)


def render_scaling(fig: dict) -> str:
    """The cost of a decision against N and the batch size, with what the rows show."""
    rows = fig["rows"]
    sizes = sorted(int(k.split("_")[1]) for k in rows[0] if k.startswith("batch_"))
    lines = [
        "<!-- scaling:start -->",
        "<!-- generated by `python benchmarks/report.py` from benchmarks/results/scaling.json; do not edit -->",
        "",
        "One run of `python benchmarks/scaling.py --json benchmarks/results/scaling.json --plot "
        f"docs/img/performance_scaling.png` ({fig['cpu']}, 2 cores), warm builds:",
        "",
        "| N | one decision, standalone (ms) | one decision, runtime (ms) | "
        + " | ".join(f"batch {s} (ms per estimate)" for s in sizes)
        + " |",
        "| --- " * (3 + len(sizes)) + "|",
    ]
    for r in rows:
        lines.append(
            f"| {r['n']} | {r['single_standalone_ms']:.2f} | {r['single_runtime_ms']:.1f} | "
            + " | ".join(f"{r[f'batch_{s}_ms_per_estimate']:.3f}" for s in sizes)
            + " |"
        )
    first, last = rows[0], rows[-1]
    big = sizes[-1]
    single = [r["single_standalone_ms"] for r in rows]
    n90 = next(r for r in rows if r["n"] == 90)  # the default network
    lines += [
        "",
        f"- From N = {first['n']} to {last['n']} ({last['n'] / first['n']:.1f}x the neurons), "
        f"one decision on the standalone engine goes from {single[0]:.2f} to {single[-1]:.2f} "
        f"ms ({single[-1] / single[0]:.2f}x)"
        + (
            ": its cost is mostly fixed, not arithmetic"
            if single[-1] / single[0] < 2
            else ": its cost grows with the arithmetic"
        )
        + f"; on the runtime from {first['single_runtime_ms']:.1f} to "
        f"{last['single_runtime_ms']:.1f} ms.",
        f"- In batches of {big} the cost per estimate goes from "
        f"{first[f'batch_{big}_ms_per_estimate']:.3f} to {last[f'batch_{big}_ms_per_estimate']:.3f}"
        f" ms ({last[f'batch_{big}_ms_per_estimate'] / first[f'batch_{big}_ms_per_estimate']:.1f}x),"
        " as the arithmetic (2N + 1 neurons a step) grows.",
        f"- At N = 90 a batch of {big} costs {n90[f'batch_{big}_ms_per_estimate']:.3f} ms an "
        f"estimate against {n90['single_standalone_ms']:.2f} ms for a single decision.",
        "",
        "<!-- scaling:end -->",
    ]
    return "\n".join(lines)


def _replace(text: str, start: str, end: str, block: str, page: Path) -> str:
    if start not in text or end not in text:
        raise ValueError(f"{page} has no {start} ... {end} block")
    head, rest = text.split(start, 1)
    _, tail = rest.split(end, 1)
    return head + block + tail


def write(json_path: Path = DEFAULT_JSON, page: Path = PAGE) -> str:
    """The page with its generated blocks replaced by the figures of ``json_path`` (and of
    the study's and the catch share's JSON, for the blocks the page has)."""
    fig = json.loads(Path(json_path).read_text())
    text = _replace(page.read_text(encoding="utf-8"), START, END, render(fig), page)
    for json_file, start, end, draw in (
        (STUDY_JSON, "<!-- study:start -->", "<!-- study:end -->", render_study),
        (SHARE_JSON, "<!-- share:start -->", "<!-- share:end -->", render_share),
        (SCALING_JSON, "<!-- scaling:start -->", "<!-- scaling:end -->", render_scaling),
    ):
        if start in text:
            block = draw(json.loads(json_file.read_text()))
            text = _replace(text, start, end, block, page)
    return text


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
