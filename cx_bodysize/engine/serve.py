"""A compiled network kept loaded: the build's binary as a fork server.

Most of a single compiled decision was not the simulation but starting the binary (loading
it, its libraries and its static arrays, page faults) and Brian2's set-up before the run
(``benchmarks/bench.py``: ``single_decision_oneoff_ms`` against ``single_decision_ms``).
Brian2 has no way to keep a standalone network loaded
between runs (brian-team/brian2#251), so a build made by this engine carries one more mode:

``main --results_dir DIR --cx-serve``
    The binary does everything up to the run once (arrays allocated, static arrays read,
    synapses made, the network assembled), then reads requests from its standard input,
    one line each: the results folder, then the run's ``name=value`` arguments, separated by
    tabs. For each, it forks; the child sets the arguments, runs, writes its results and
    exits, exactly as a one-off run would after the same set-up; the parent waits and
    answers ``cx-done STATUS``. Every run starts from the parent's untouched state, so the
    results are those of a one-off run, bit for bit (``tests/test_serve.py``).
    The child's standard output and error go to ``cx_output.txt`` in its results folder:
    Brian2's binaries report problems there, and any output is a failure, as for a one-off
    run. End of input ends the server.

:func:`patch_main` adds the mode to the generated ``main.cpp`` at build time (and says
whether it could); :class:`ServerPool` keeps the servers of one build, one per run at a
time (two threads running chunks side by side get two servers). A server that cannot
start, dies or answers wrongly is not an error: the run falls back to a one-off run of the
binary, and the pool stops serving that build. ``CX_BODYSIZE_SERVE=0`` turns serving off.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import subprocess
import threading
from pathlib import Path

__all__ = [
    "SERVE_FLAG",
    "SERVE_MAX_BATCH",
    "OUTPUT_FILE",
    "patch_main",
    "serving_enabled",
    "ServerPool",
]

_log = logging.getLogger(__name__)

#: The binary's command-line flag of the serving mode.
SERVE_FLAG = "--cx-serve"
#: The file of a served run's standard output and error, in its results folder.
OUTPUT_FILE = "cx_output.txt"
_DONE = "cx-done"
#: Builds of larger batches are not served: their run is long beside the start-up saved
#: (under 1% at 4096 estimates), and a parked server would hold the batch's memory.
SERVE_MAX_BATCH = 256

_SERVE_CPP = r"""
#include <unistd.h>
#include <fcntl.h>
#include <sys/wait.h>
#include <cstdio>
#include <sstream>

// cx_bodysize: the fork server (cx_bodysize/engine/serve.py). Returns in a forked child
// with ``args`` and the results folder of one request; never returns in the server.
static void cx_serve(std::vector<std::string>& args)
{
    if (args.empty() || args[0] != "%(flag)s")
        return;
    std::string line;
    while (std::getline(std::cin, line))
    {
        std::vector<std::string> fields;
        std::stringstream ss(line);
        std::string field;
        while (std::getline(ss, field, '\t'))
            fields.push_back(field);
        int code = -1;
        if (!fields.empty())
        {
            std::cout.flush();
            fflush(stdout);
            pid_t pid = fork();
            if (pid == 0)
            {
                std::string out = fields[0] + "%(output)s";
                int fd = open(out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
                if (fd >= 0)
                {
                    dup2(fd, 1);
                    dup2(fd, 2);
                    close(fd);
                }
                brian::results_dir = fields[0];
                args.assign(fields.begin() + 1, fields.end());
                return;
            }
            if (pid > 0)
            {
                int status = 0;
                if (waitpid(pid, &status, 0) == pid)
                    code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
            }
        }
        std::cout << "%(done)s " << code << std::endl;
    }
    _exit(0);
}
"""


def patch_main(main_cpp: Path) -> bool:
    """Add the serving mode to a generated ``main.cpp``; False (file untouched) if it cannot.

    The server's state is everything ``main`` does before it sets the command line's
    arguments, which Brian2 does just before the run: the hook goes there.
    """
    text = main_cpp.read_text()
    call = "set_from_command_line(args);"
    if text.count(call) != 1 or "int main(" not in text:
        return False
    head = text.index("int main(")
    code = _SERVE_CPP % {"flag": SERVE_FLAG, "output": OUTPUT_FILE, "done": _DONE}
    text = text[:head] + code + "\n" + text[head:]
    text = text.replace(call, "cx_serve(args);\n        " + call)
    main_cpp.write_text(text)
    return True


def serving_enabled() -> bool:
    """False when ``$CX_BODYSIZE_SERVE`` is ``0`` (every run a one-off run of the binary)."""
    return os.environ.get("CX_BODYSIZE_SERVE", "1").strip() != "0"


class _Server:
    """One server process of a build."""

    def __init__(self, binary: Path, cwd: Path) -> None:
        self.proc = subprocess.Popen(
            [str(binary), "--results_dir", str(cwd / "results") + os.sep, SERVE_FLAG],
            cwd=cwd,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
            bufsize=1,
            # Not in the caller's process group: a Ctrl-C on the terminal interrupts the
            # caller (which then drops this server), not a run in flight.
            start_new_session=True,
        )

    def request(self, results_dir: str, args: list[str]) -> int:
        """Run once; the child's exit status. Raises OSError if the server is gone."""
        if any("\t" in a or "\n" in a for a in [results_dir, *args]):
            raise OSError("a run argument holds a tab or a newline")
        self.proc.stdin.write("\t".join([results_dir, *args]) + "\n")
        self.proc.stdin.flush()
        answer = self.proc.stdout.readline()
        match = re.fullmatch(rf"{_DONE} (-?\d+)\n", answer)
        if match is None:
            raise OSError(f"the server answered {answer!r}")
        return int(match.group(1))

    def kill(self) -> None:
        with contextlib.suppress(OSError):
            self.proc.kill()
        with contextlib.suppress(OSError, ValueError):
            self.proc.stdin.close()
            self.proc.stdout.close()
        self.proc.wait()

    def close(self) -> None:
        with contextlib.suppress(OSError, ValueError):
            self.proc.stdin.close()
        try:
            self.proc.wait(timeout=2)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


class ServerPool:
    """The servers of one build: one per run at a time, started when first needed.

    :meth:`run` returns the child's exit status, or None when serving is not possible (the
    caller then runs the binary once, the old way); after a failure the pool stays off.
    """

    def __init__(self, binary: Path, cwd: Path) -> None:
        self.binary, self.cwd = Path(binary), Path(cwd)
        self._idle: list[_Server] = []
        self._lock = threading.Lock()
        self.failed: str | None = None
        self.started = 0

    def has_idle(self) -> bool:
        """Whether a started server is waiting (the next run needs no new one)."""
        return bool(self._idle) and self.failed is None

    def run(self, results_dir: str, args: list[str]) -> int | None:
        """One run with results in ``results_dir`` and Brian2 ``name=value`` ``args``: the
        child's exit status, or None if it could not be served (then run it once)."""
        if self.failed is not None or not serving_enabled():
            return None
        with self._lock:
            server = self._idle.pop() if self._idle else None
        try:
            if server is None:
                server = _Server(self.binary, self.cwd)
                self.started += 1
            code = server.request(results_dir, args)
        except (OSError, ValueError) as exc:
            self.failed = str(exc)
            _log.warning("serving %s failed (%s): running the binary once a run", self.binary, exc)
            if server is not None:
                server.kill()
            return None
        except BaseException:  # interrupted mid-request: its answer would be read by the next
            if server is not None:
                server.kill()
            raise
        with self._lock:
            self._idle.append(server)
        return code

    def close(self) -> None:
        """End every idle server (a busy one ends when its run does and it is dropped)."""
        with self._lock:
            servers, self._idle = self._idle, []
        for server in servers:
            server.close()

    def __del__(self) -> None:  # pragma: no cover - interpreter shutdown
        with contextlib.suppress(Exception):
            self.close()
