"""The notebooks: saved clean and thin, and every one executes from a fresh clone in time.

They execute as the site's tutorials: one nitpicky Sphinx build (``docs/conf.py``, myst-nb)
runs each in a temporary working folder on a kernel of this interpreter
(``sys.executable``, so a fresh ``.venv`` tests itself, whatever kernels the machine has
installed), with matplotlib's inline backend, as in Jupyter.
"""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
TIME_LIMIT_S = 180.0  # the limit per notebook
KERNEL = "cx-bodysize-tests"


def _ids(paths):
    return [p.stem for p in paths]


@pytest.fixture(scope="module")
def kernel_name(tmp_path_factory, monkeypatch_module):
    """A kernelspec for this very interpreter, in a private Jupyter data folder."""
    root = tmp_path_factory.mktemp("jupyter")
    spec = root / "kernels" / KERNEL
    spec.mkdir(parents=True)
    (spec / "kernel.json").write_text(
        json.dumps(
            {
                "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
                "display_name": "cx_bodysize tests",
                "language": "python",
                # The suite runs with MPLBACKEND=Agg; notebooks draw as Jupyter draws them.
                "env": {"MPLBACKEND": "module://matplotlib_inline.backend_inline"},
            }
        )
    )
    monkeypatch_module.setenv("JUPYTER_PATH", str(root))
    monkeypatch_module.setenv("JUPYTER_RUNTIME_DIR", str(root / "runtime"))
    return KERNEL


@pytest.fixture(scope="module")
def monkeypatch_module():
    with pytest.MonkeyPatch.context() as mp:
        yield mp


def _execute(nb, kernel: str, cwd: Path, timeout_s: float = 300.0):
    client = NotebookClient(
        nb, timeout=int(timeout_s), kernel_name=kernel, resources={"metadata": {"path": str(cwd)}}
    )
    client.execute()
    return nb


def test_there_are_notebooks():
    assert [p.name[:3] for p in NOTEBOOKS][:4] == ["01_", "02_", "03_", "04_"]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=_ids(NOTEBOOKS))
def test_notebook_is_saved_clean_and_thin(path):
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    first = nb.cells[0]
    assert first.cell_type == "markdown" and first.source.startswith("# "), (
        "a title cell comes first"
    )
    assert "Fig." in first.source or "Section" in first.source, (
        "say which figure of the paper it shows"
    )
    code = [c for c in nb.cells if c.cell_type == "code"]
    for cell in code:
        assert cell.outputs == [], f"{path.name}: saved with outputs"
        assert cell.execution_count is None, f"{path.name}: saved with execution counts"
    source = "\n".join(c.source for c in code)
    tree = ast.parse(
        "\n".join(line for line in source.splitlines() if not line.startswith(("%", "!")))
    )
    defined = [n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef | ast.ClassDef)]
    assert not defined, f"{path.name} defines {defined}: model code belongs in the packages"
    imported = {
        (n.module or "").split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)
    }
    imported |= {
        a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names
    }
    assert imported & {"cx_bodysize", "robot_bridge"}, f"{path.name} does not use the packages"


@pytest.mark.slow
def test_kernel_is_this_interpreter_with_the_inline_backend(kernel_name, tmp_path):
    nb = nbformat.v4.new_notebook()
    nb.cells.append(
        nbformat.v4.new_code_cell(
            "import sys, matplotlib\nprint(sys.executable)\nprint(matplotlib.get_backend())"
        )
    )
    _execute(nb, kernel_name, tmp_path, timeout_s=60)
    lines = nb.cells[0].outputs[0]["text"].split()
    assert Path(lines[0]).resolve() == Path(sys.executable).resolve()
    assert "inline" in lines[1]


def test_every_notebook_is_a_tutorial_of_the_site():
    """``docs/tutorials/`` links each notebook (the site's build executes it there)."""
    tutorials = ROOT / "docs" / "tutorials"
    linked = {p.name: p for p in tutorials.glob("*.ipynb")}
    assert sorted(linked) == [p.name for p in NOTEBOOKS], "docs/tutorials/ and notebooks/ differ"
    for name, link in linked.items():
        assert link.is_symlink() and link.resolve() == (ROOT / "notebooks" / name).resolve(), (
            f"docs/tutorials/{name} is not a link to notebooks/{name}"
        )
    index = (tutorials / "index.md").read_text(encoding="utf-8")
    for path in NOTEBOOKS:
        assert f"<{path.stem}>" in index, f"docs/tutorials/index.md does not list {path.stem}"


@pytest.fixture(scope="module")
def executed_site(tmp_path_factory):
    """The site built as a user builds it (nitpicky, warnings are errors), every notebook
    executed by myst-nb: one build runs each notebook once, for all the checks below."""
    out = tmp_path_factory.mktemp("site")
    before = set((ROOT / "notebooks").iterdir())
    cmd = [
        sys.executable,
        *("-m", "sphinx", "-n", "-W", "--keep-going", "-q", "-b", "html"),
        *("-d", str(out / "doctrees"), str(ROOT / "docs"), str(out / "html")),
    ]
    env = {**os.environ, "CX_BODYSIZE_DOCS_EXECUTE": "force"}
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env, check=False)
    wall = time.perf_counter() - t0
    assert r.returncode == 0, f"the executed site failed or warned:\n{r.stdout}\n{r.stderr}"
    assert set((ROOT / "notebooks").iterdir()) == before, "a notebook wrote into the repository"
    print(f"site with executed tutorials: {wall:.0f} s")
    return out


@pytest.mark.slow
def test_tutorials_execute_in_the_site_within_the_time_limit(executed_site):
    """Each notebook ran without an error in the site's build, within the time limit, on a
    kernel of this interpreter; its page shows what it printed and drew."""
    report = json.loads((executed_site / "html" / "nb_execution.json").read_text())
    kernel = json.loads(
        (
            executed_site / "doctrees" / "jupyter" / "kernels" / "cx-bodysize-docs" / "kernel.json"
        ).read_text()
    )
    assert Path(kernel["argv"][0]).resolve() == Path(sys.executable).resolve()
    problems = []
    for path in NOTEBOOKS:
        entry = report.get(f"tutorials/{path.stem}")
        if entry is None:
            problems.append(f"{path.name}: not executed")
            continue
        print(f"{path.name}: {entry['runtime']:.1f} s")
        if not entry["succeeded"]:
            problems.append(f"{path.name}: failed: {entry['error']}")
        elif entry["runtime"] > TIME_LIMIT_S:
            problems.append(f"{path.name} took {entry['runtime']:.0f} s (limit {TIME_LIMIT_S:.0f})")
        page = (executed_site / "html" / "tutorials" / f"{path.stem}.html").read_text("utf-8")
        if 'class="cell_output' not in page:
            problems.append(f"{path.name}: its page shows no outputs")
        if "<img" not in page:
            problems.append(f"{path.name}: its page shows no figure")
        if "Traceback" in page or 'class="output traceback' in page:
            problems.append(f"{path.name}: its page shows a traceback")
    assert not problems, "\n".join(problems)
