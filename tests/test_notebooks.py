"""The notebooks: saved clean and thin, and every one executes from a fresh clone in time.

Each notebook runs in its own temporary working folder on a kernel of this interpreter
(``sys.executable``, so a fresh ``.venv`` tests itself, whatever kernels the machine has
installed), with matplotlib's inline backend, as in Jupyter.
"""

from __future__ import annotations

import ast
import json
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


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=_ids(NOTEBOOKS))
def test_notebook_executes_within_the_time_limit(path, kernel_name, tmp_path):
    nb = nbformat.read(path, as_version=4)
    before = set((ROOT / "notebooks").iterdir())
    t0 = time.perf_counter()
    _execute(nb, kernel_name, tmp_path)
    wall = time.perf_counter() - t0
    print(f"{path.name}: {wall:.1f} s")
    assert wall <= TIME_LIMIT_S, f"{path.name} took {wall:.0f} s (limit {TIME_LIMIT_S:.0f} s)"
    errors = [
        o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"
    ]
    assert not errors
    assert set((ROOT / "notebooks").iterdir()) == before, "a notebook wrote into the repository"
