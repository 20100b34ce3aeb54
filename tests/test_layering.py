"""The brain never imports the body: cx_bodysize (but its command line) loads no pymunk."""

import subprocess
import sys


def test_brain_modules_do_not_import_the_body():
    code = (
        "import sys, cx_bodysize, cx_bodysize.model, cx_bodysize.sweep, cx_bodysize.plotting;"
        "bad = [m for m in ('pymunk', 'robot_bridge') if m in sys.modules];"
        "print(bad); sys.exit(1 if bad else 0)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stdout + r.stderr


def test_geometry_does_not_load_brian2():
    code = "import sys, cx_bodysize.geometry; sys.exit('brian2' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0
