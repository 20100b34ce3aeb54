"""A compiled network kept loaded: the build's binary as a fork server.

Most of a single compiled decision was not the simulation but starting the binary (loading
it, its libraries and its static arrays, page faults) and Brian2's set-up before the run
(``benchmarks/bench.py``: ``single_decision_oneoff_ms`` against ``single_decision_ms``).
Brian2 has no way to keep a standalone network loaded
between runs (brian-team/brian2#251), so a build made by this engine carries one more mode:

``main --results_dir DIR --cx-serve``
    The binary does everything up to the run once (arrays allocated, static arrays read,
    synapses made, the network assembled), then serves requests from its standard input,
    one line each: the request's number, the results folder, then the run's ``name=value``
    arguments, separated by tabs, one request at a time. A child is forked *before* its
    request arrives, so the fork falls between requests, not in them. The child reads the
    request, sets the arguments, runs and writes its results exactly as a one-off run would
    after the same set-up, answers ``cx-done NUMBER 0`` itself and leaves without the exit's
    clean-up (``cx_served_end``); the server, which only waits, answers
    ``cx-done NUMBER STATUS`` for a child that did not (it failed or died) and then forks the
    next child. Every run starts from the server's untouched state, so the results are those
    of a one-off run, bit for bit (``tests/test_serve.py``). An answer whose number is not the
    request's is a failure (never a result).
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
import signal
import subprocess
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

__all__ = [
    "SERVE_FLAG",
    "SERVE_MAX_BATCH",
    "OUTPUT_FILE",
    "patch_main",
    "serving_enabled",
    "ServerPool",
]

_log = logging.getLogger(__name__)
T = TypeVar("T")

#: The binary's command-line flag of the serving mode.
SERVE_FLAG = "--cx-serve"
#: The file of a served run's standard output and error, in its results folder.
OUTPUT_FILE = "cx_output.txt"
_DONE = "cx-done"
_ANSWER = re.compile(rf"{_DONE} (-?\d+) (-?\d+)\n")
#: Builds of larger batches are not served: their run is long beside the start-up saved
#: (under 1% at 4096 estimates), and a parked server would hold the batch's memory. (The
#: built sizes, `batching.SIZES`, are all served.)
SERVE_MAX_BATCH = 256

_SERVE_CPP = r"""
#include <unistd.h>
#include <fcntl.h>
#include <errno.h>
#include <sys/mman.h>
#include <sys/wait.h>
#include <signal.h>
#ifdef __linux__
#include <sys/prctl.h>
#endif
#include <cstdio>
#include <sstream>

// cx_bodysize: the fork server (cx_bodysize/engine/serve.py). cx_serve returns in a forked
// child with ``args`` and the results folder of one request; it never returns in the server.
// The child is forked before its request arrives (the fork falls between requests), and it
// answers itself at the end of main (cx_served_end), before its exit; the server answers for
// a child that did not (it failed, or died).
struct cx_shared_t { volatile long answered; volatile long id; };
static cx_shared_t* cx_shared = nullptr;
static int cx_answer_fd = -1;
static const int cx_end_of_input = 111;

static bool cx_read_line(std::string& line)
{
    line.clear();
    char buf[4096];
    for (;;)
    {
        ssize_t n = read(0, buf, sizeof buf);
        if (n < 0 && errno == EINTR)
            continue;
        if (n <= 0)
            return false;
        line.append(buf, n);
        if (line.back() == '\n')
        {
            line.pop_back();
            return true;
        }
    }
}

static void cx_answer(int fd, long id, int code)
{
    char msg[64];
    int n = snprintf(msg, sizeof msg, "%(done)s %%ld %%d\n", id, code);
    for (int off = 0; off < n;)
    {
        ssize_t w = write(fd, msg + off, n - off);
        if (w < 0 && errno == EINTR)
            continue;
        if (w <= 0)
            return;
        off += w;
    }
}

static void cx_serve(std::vector<std::string>& args)
{
    if (args.empty() || args[0] != "%(flag)s")
        return;
    void* shared = mmap(NULL, sizeof(cx_shared_t), PROT_READ | PROT_WRITE,
                        MAP_SHARED | MAP_ANONYMOUS, -1, 0);
    if (shared == MAP_FAILED)
        _exit(3);
    cx_shared = (cx_shared_t*)shared;
    std::cout.flush();
    fflush(stdout);
    for (;;)
    {
        cx_shared->answered = 0;
        cx_shared->id = -1;
        pid_t server = getpid();
        pid_t pid = fork();
        if (pid == 0)
        {
#ifdef __linux__
            prctl(PR_SET_PDEATHSIG, SIGKILL);  // a child never outlives its server
#endif
            if (getppid() != server)
                _exit(cx_end_of_input);
            std::string line;
            if (!cx_read_line(line))
                _exit(cx_end_of_input);
            std::vector<std::string> fields;
            std::stringstream ss(line);
            std::string field;
            while (std::getline(ss, field, '\t'))
                fields.push_back(field);
            if (fields.size() < 2)
                _exit(2);
            cx_shared->id = atol(fields[0].c_str());
            cx_answer_fd = dup(1);
            std::string out = fields[1] + "%(output)s";
            int fd = open(out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
            if (fd >= 0)
            {
                dup2(fd, 1);
                dup2(fd, 2);
                close(fd);
            }
            brian::results_dir = fields[1];
            args.assign(fields.begin() + 2, fields.end());
            return;
        }
        if (pid < 0)
            _exit(4);
        int status = 0, code = -1;
        if (waitpid(pid, &status, 0) == pid)
            code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
        if (code == cx_end_of_input && cx_shared->id < 0)
            _exit(0);
        if (!cx_shared->answered)
            cx_answer(1, cx_shared->id, code);
    }
}

// In place of a served child's brian_end(): write the results (as brian_end does), answer,
// and leave without freeing the arrays or the exit's clean-up.
static void cx_served_end()
{
    if (cx_answer_fd < 0)
        return;
    _write_arrays();
    std::cout.flush();
    fflush(stdout);
    fflush(stderr);
    cx_answer(cx_answer_fd, cx_shared->id, 0);
    cx_shared->answered = 1;
    _exit(0);
}
"""


def patch_main(main_cpp: Path) -> bool:
    """Add the serving mode to a generated ``main.cpp``; False (file untouched) if it cannot.

    The server's state is everything ``main`` does before it sets the command line's
    arguments, which Brian2 does just before the run: the first hook goes there. The second
    replaces a served child's ``brian_end()`` (write the results, free the arrays) with
    writing the results and answering.
    """
    text = main_cpp.read_text()
    call, end = "set_from_command_line(args);", "brian_end();"
    if text.count(call) != 1 or text.count(end) != 1 or "int main(" not in text:
        return False
    head = text.index("int main(")
    code = _SERVE_CPP % {"flag": SERVE_FLAG, "output": OUTPUT_FILE, "done": _DONE}
    text = text[:head] + code + "\n" + text[head:]
    text = text.replace(call, "cx_serve(args);\n        " + call)
    text = text.replace(end, "cx_served_end();\n        " + end)
    main_cpp.write_text(text)
    return True


def serving_enabled() -> bool:
    """False when ``$CX_BODYSIZE_SERVE`` is ``0`` (every run a one-off run of the binary)."""
    return os.environ.get("CX_BODYSIZE_SERVE", "1").strip() != "0"


class _Server:
    """One server process of a build, with its own run folder (inputs and results)."""

    def __init__(self, binary: Path, cwd: Path, folder: tempfile.TemporaryDirectory) -> None:
        self.folder = folder
        self.path = folder.name + os.sep
        try:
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
        except BaseException:
            folder.cleanup()
            raise
        self.requests = 0

    def request(self, args: list[str]) -> int:
        """Run once with results in this server's folder; the child's exit status. Raises
        OSError if the server is gone or answers anything but this request's number and a
        status."""
        if any("\t" in a or "\n" in a for a in [self.path, *args]):
            raise OSError("a run argument holds a tab or a newline")
        self.requests += 1
        number = self.requests
        self.proc.stdin.write("\t".join([str(number), self.path, *args]) + "\n")
        self.proc.stdin.flush()
        answer = self.proc.stdout.readline()
        match = _ANSWER.fullmatch(answer)
        if match is None or int(match.group(1)) != number:
            raise OSError(f"the server answered {answer!r} to request {number}")
        return int(match.group(2))

    def kill(self) -> None:
        if self.proc.poll() is None:  # the server and its child (its group: a new session)
            with contextlib.suppress(OSError):
                os.killpg(self.proc.pid, signal.SIGKILL)
        with contextlib.suppress(OSError):
            self.proc.kill()
        with contextlib.suppress(OSError, ValueError):
            self.proc.stdin.close()
            self.proc.stdout.close()
        self.proc.wait()
        self.folder.cleanup()

    def close(self) -> None:
        with contextlib.suppress(OSError, ValueError):
            self.proc.stdin.close()
        try:
            self.proc.wait(timeout=2)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        with contextlib.suppress(OSError, ValueError):
            self.proc.stdout.close()
        self.folder.cleanup()


class ServerPool:
    """The servers of one build: one per run at a time, started when first needed.

    ``make_folder()`` gives a new server its private run folder (a
    ``tempfile.TemporaryDirectory``, removed with the server). :meth:`run` returns what
    its ``results`` callback makes of the run, or None when serving is not possible (the
    caller then runs the binary once, the old way); after a failure the pool stays off.
    """

    def __init__(
        self, binary: Path, cwd: Path, make_folder: Callable[[], tempfile.TemporaryDirectory]
    ) -> None:
        self.binary, self.cwd = Path(binary), Path(cwd)
        self.make_folder = make_folder
        self._idle: list[_Server] = []
        self._lock = threading.Lock()
        self.failed: str | None = None
        self.started = 0

    def has_idle(self) -> bool:
        """Whether a started server is waiting (the next run needs no new one)."""
        return bool(self._idle) and self.failed is None

    def run(self, inputs: Callable[[str], list[str]], results: Callable[[str, int], T]) -> T | None:
        """One served run.

        ``inputs(folder)`` writes the run's input files into the server's run folder and
        returns the Brian2 ``name=value`` arguments; after the run, ``results(folder,
        status)`` reads (and removes) its results, before any other run can use the folder.
        Returns what ``results`` returns, or None if the run could not be served (then run
        it once). An exception of either callback ends the server and propagates.
        """
        if self.failed is not None or not serving_enabled():
            return None
        with self._lock:
            server = self._idle.pop() if self._idle else None
        try:
            if server is None:
                server = _Server(self.binary, self.cwd, self.make_folder())
                self.started += 1
            args = inputs(server.path)
            code = server.request(args)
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
        try:
            out = results(server.path, code)
        except BaseException:
            server.kill()
            raise
        with self._lock:
            self._idle.append(server)
        return out

    def close(self) -> None:
        """End every idle server (a busy one ends when its run does and it is dropped)."""
        with self._lock:
            servers, self._idle = self._idle, []
        for server in servers:
            server.close()

    def __del__(self) -> None:  # pragma: no cover - interpreter shutdown
        with contextlib.suppress(Exception):
            self.close()
