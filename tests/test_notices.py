"""Build notices: the first run of a new network shape says what it builds, how long that
usually takes and when it is done, in a log and on stderr (terminal or not)."""

from __future__ import annotations

import logging
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cx_bodysize.engine import compiled

REQUEST = {"builder": "cx_bodysize.pb:build_network", "spec": {"batch": 4}, "env": {}}


@pytest.fixture
def fake_build(tmp_path, monkeypatch):
    """A cache of its own, and a build child that writes a manifest at once (no compiler)."""
    monkeypatch.setenv("CX_BODYSIZE_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("CX_BODYSIZE_QUIET", raising=False)
    calls = []

    def run(args, **kwargs):
        calls.append(args)
        time.sleep(0.3)
        work = Path(args[-1])
        (work / "main").write_text("#!/bin/sh\n")
        (work / "main").chmod(0o755)
        # with the files' sizes and sha256, as a real build writes it
        compiled._write_manifest(work, {"kind": compiled._KIND, "binary": "main"})
        if "--install" in args:  # a background build's child moves its build into place
            work.rename(args[args.index("--install") + 1])
        return subprocess.CompletedProcess(args, 0, "", "")

    monkeypatch.setattr(compiled.subprocess, "run", run)
    return calls


def _messages(caplog) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.name.startswith("cx_bodysize")]


def test_a_first_build_is_announced_and_its_end_too(fake_build, caplog, capsys):
    assert not sys.stderr.isatty()  # as in Jupyter, a pipe or a log: the notice shows all the same
    with caplog.at_level(logging.INFO, logger="cx_bodysize"):
        compiled._ensure_built("k1", REQUEST)
    start, done = _messages(caplog)
    assert "building the compiled network cx_bodysize.pb:build_network (batch 4)" in start
    assert "usually 10 to 60 s" in start  # no build on this machine yet
    assert done.startswith("built the compiled network cx_bodysize.pb:build_network (batch 4) in")
    err = capsys.readouterr().err.splitlines()
    assert err == [f"cx_bodysize: {start}", f"cx_bodysize: {done}"]
    assert len(fake_build) == 1


def test_the_next_build_quotes_this_machines_builds(fake_build, caplog):
    compiled._ensure_built("k1", REQUEST)
    with caplog.at_level(logging.INFO, logger="cx_bodysize"):
        compiled._ensure_built("k2", REQUEST)
        compiled._ensure_built("k2", REQUEST)  # built: nothing to say
    start, _ = _messages(caplog)
    assert re.search(r"usually about 0\.[2-9] s here \(median of 1 earlier builds\)", start)
    assert len(fake_build) == 2


def test_quiet_keeps_the_log_record_and_drops_the_line(fake_build, caplog, capsys, monkeypatch):
    monkeypatch.setenv("CX_BODYSIZE_QUIET", "1")
    with caplog.at_level(logging.INFO, logger="cx_bodysize"):
        compiled._ensure_built("k1", REQUEST)
    assert len(_messages(caplog)) == 2
    assert capsys.readouterr().err == ""


def test_a_handler_on_stderr_says_it_once(fake_build, capsys):
    logger = logging.getLogger("cx_bodysize")
    handler = logging.StreamHandler(sys.stderr)
    before = logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    try:
        compiled._ensure_built("k1", REQUEST)
    finally:
        logger.removeHandler(handler)
        logger.setLevel(before)
    err = capsys.readouterr().err
    assert err.count("building the compiled network") == 1
    assert "cx_bodysize: building" not in err


def test_a_background_build_says_nothing_on_stderr(fake_build, capsys):
    compiled._ensure_built("k1", REQUEST, background=True)
    assert capsys.readouterr().err == ""


def test_a_rebuild_after_damage_says_so_off_a_terminal_too(fake_build, capsys):
    _, manifest = compiled._ensure_built("k1", REQUEST)
    capsys.readouterr()
    compiled._ensure_built("k1", REQUEST, broken_built_at=manifest.get("built_at"), rebuild=True)
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("cx_bodysize: rebuilding the compiled network")
    assert err[1].startswith("cx_bodysize: built the compiled network")
    assert len(fake_build) == 2
