"""Crashes inside a library loaded into the process: said when they happen, healed after.

A build whose files pass their sha256 check can still crash the process that loads it: a
fatal signal (SIGSEGV, SIGBUS, SIGILL, SIGFPE) raised in the compiled engine's
``cx_lib.so`` (:mod:`cx_bodysize.engine.inprocess`) or in the robot's stepper library
(:mod:`robot_bridge.stepper`) ends the whole Python process. A binary run as a subprocess
reports its signal in its exit status, which the engine checks; a library cannot. So each
such library carries :data:`HANDLER_C`, compiled into it:

While a call is in it
    Each entry point sets a flag (and the calling thread) on entry and clears it on return:
    two stores, no system call, on the run's own path.
A fatal signal in that thread during such a call
    The library's handler (installed when the library is armed, :func:`arm`, chained to
    whatever handler was there before: Python's ``faulthandler``, or the default) writes
    one line on stderr naming the build and the signal, ``cx_bodysize: the build KEY at
    PATH crashed with SIGSEGV in process PID; ...``, appends ``BUILD_ID PID SIGNAL`` to the
    build's crash record (``KEY.crashes`` next to the build's folder), and hands the signal
    on: the process still dies of it (a core dump, a parent that sees the signal).
    Everything it does is async-signal-safe (``write``, ``open``, ``sigaction``, ``raise``).
The next process
    At its first use of the build (:func:`verdict`: one ``stat`` of the record, once per
    process per build) a record of this very build (its ``built_at``) means it crashed: one
    line says so and the build is rebuilt, under the build's lock, once. A record of two
    builds of one key (the rebuilt one crashed too) means the library is refused: one line
    says so, and the compiled engine runs that build in a fork server (a subprocess, whose
    crash the engine reports and heals like any failing run), the robot steps in Python.

Only a signal the library's handler sees in a call makes a record: a process killed with
SIGKILL, or one that exits, or one that crashes elsewhere (in NumPy, in Python), leaves
none, so it is never taken for a crash of the build. A crash of another thread than the one
the flag names (two threads in one stepper at once) goes unrecorded too: a missed report,
never a false one. The record is only ever appended to, by the crashing process itself, so
processes sharing a build (a sweep's workers) cannot remove each other's.
"""

from __future__ import annotations

import ctypes
import os
from pathlib import Path

__all__ = [
    "HANDLER_C",
    "RECORD_SUFFIX",
    "arm",
    "build_id",
    "record_path",
    "read_record",
    "verdict",
]

#: A build's crash record is ``KEY`` + this, next to the build's folder.
RECORD_SUFFIX = ".crashes"

#: C (and C++) source of the crash handler. A library defines its exported entry points
#: with ``CX_CALL_BEGIN`` / ``CX_CALL_END`` around their bodies, and exports a function that
#: calls ``cx_crash_install(head, tail, record, build_id)``.
HANDLER_C = r"""
/* cx_bodysize.engine.crashes: a fatal signal during a call into this library says so. */
#include <signal.h>
#include <string.h>
#include <unistd.h>
#include <fcntl.h>
#include <pthread.h>

static char cx_crash_head[2048];   /* "cx_bodysize: the build KEY at PATH crashed with " */
static char cx_crash_tail[512];    /* "; its next use rebuilds it" */
static char cx_crash_record[4096]; /* the crash record's path */
static char cx_crash_id[128];      /* the build's identity (its built_at) */
static volatile sig_atomic_t cx_in_call = 0;
static pthread_t cx_caller;
static int cx_crash_armed = 0;
static const int cx_crash_signals[4] = {SIGSEGV, SIGBUS, SIGILL, SIGFPE};
static struct sigaction cx_crash_previous[4];

#define CX_CALL_BEGIN do { cx_caller = pthread_self(); cx_in_call = 1; } while (0)
#define CX_CALL_END do { cx_in_call = 0; } while (0)

static size_t cx_crash_put(char *buf, size_t at, size_t cap, const char *s)
{
    while (*s && at + 1 < cap)
        buf[at++] = *s++;
    buf[at] = 0;
    return at;
}

static size_t cx_crash_put_long(char *buf, size_t at, size_t cap, long v)
{
    char digits[24];
    int n = 0;
    if (v <= 0)
        digits[n++] = '0';
    while (v > 0 && n < 23) {
        digits[n++] = (char)('0' + v % 10);
        v /= 10;
    }
    while (n > 0 && at + 1 < cap)
        buf[at++] = digits[--n];
    buf[at] = 0;
    return at;
}

static const char *cx_crash_name(int sig)
{
    switch (sig) {
    case SIGSEGV: return "SIGSEGV";
    case SIGBUS: return "SIGBUS";
    case SIGILL: return "SIGILL";
    case SIGFPE: return "SIGFPE";
    default: return "a fatal signal";
    }
}

static void cx_crash_write(int fd, const char *s, size_t n)
{
    while (n > 0) {
        ssize_t w = write(fd, s, n);
        if (w <= 0)
            return;
        s += w;
        n -= (size_t)w;
    }
}

static void cx_crash_handler(int sig, siginfo_t *info, void *context)
{
    int k = 0;
    (void)info;
    (void)context;
    while (k < 3 && cx_crash_signals[k] != sig)
        k++;
    if (cx_in_call && pthread_equal(cx_caller, pthread_self())) {
        char line[3072];
        size_t n = 0;
        long pid = (long)getpid();
        cx_in_call = 0;
        n = cx_crash_put(line, n, sizeof line, cx_crash_head);
        n = cx_crash_put(line, n, sizeof line, cx_crash_name(sig));
        n = cx_crash_put(line, n, sizeof line, " in process ");
        n = cx_crash_put_long(line, n, sizeof line, pid);
        n = cx_crash_put(line, n, sizeof line, cx_crash_tail);
        n = cx_crash_put(line, n, sizeof line, "\n");
        cx_crash_write(2, line, n);
        int fd = open(cx_crash_record, O_WRONLY | O_CREAT | O_APPEND, 0644);
        if (fd >= 0) {
            n = 0;
            n = cx_crash_put(line, n, sizeof line, cx_crash_id);
            n = cx_crash_put(line, n, sizeof line, " ");
            n = cx_crash_put_long(line, n, sizeof line, pid);
            n = cx_crash_put(line, n, sizeof line, " ");
            n = cx_crash_put(line, n, sizeof line, cx_crash_name(sig));
            n = cx_crash_put(line, n, sizeof line, "\n");
            cx_crash_write(fd, line, n);
            close(fd);
        }
    }
    /* On to the handler that was there before (Python's faulthandler, or the default):
       pending now, delivered when this one returns. */
    sigaction(sig, &cx_crash_previous[k], NULL);
    raise(sig);
}

static int cx_crash_install(const char *head, const char *tail, const char *record,
                            const char *build_id)
{
    if (strlen(head) >= sizeof cx_crash_head || strlen(tail) >= sizeof cx_crash_tail
        || strlen(record) >= sizeof cx_crash_record || strlen(build_id) >= sizeof cx_crash_id)
        return 1;
    strcpy(cx_crash_head, head);
    strcpy(cx_crash_tail, tail);
    strcpy(cx_crash_record, record);
    strcpy(cx_crash_id, build_id);
    if (cx_crash_armed)
        return 0;
    for (int k = 0; k < 4; k++) {
        struct sigaction act;
        memset(&act, 0, sizeof act);
        act.sa_sigaction = cx_crash_handler;
        sigemptyset(&act.sa_mask);
        act.sa_flags = SA_SIGINFO | SA_ONSTACK;
        if (sigaction(cx_crash_signals[k], &act, &cx_crash_previous[k]) != 0)
            return 2;
    }
    cx_crash_armed = 1;
    return 0;
}
"""


def record_path(build: Path) -> Path:
    """The crash record of the build in folder ``build``: ``KEY.crashes`` beside it."""
    build = Path(build)
    return build.parent / (build.name + RECORD_SUFFIX)


def read_record(record: Path) -> list[tuple[str, int, str]]:
    """The crashes a record holds: (build id, process id, signal name), oldest first
    (a partly written line is left out)."""
    try:
        text = Path(record).read_text(encoding="utf-8", errors="replace")
    except OSError:
        return []
    out = []
    for line in text.splitlines(keepends=True):
        parts = line.split()
        if line.endswith("\n") and len(parts) == 3 and parts[1].isdigit():
            out.append((parts[0], int(parts[1]), parts[2]))
    return out


def build_id(value: object) -> str:
    """A build's identity in its crash record (its manifest's ``built_at``)."""
    return repr(value).replace(" ", "_") if value is not None else "unknown"


def verdict(what: str, build: Path, ident: str) -> tuple[str | None, str | None]:
    """What a process does with a build before its first call into its library.

    ``what`` names the build (``the build KEY``), ``ident`` is its :func:`build_id`.
    Returns ``(None, None)``: use it (no crash of it recorded; the usual case, one
    ``stat``); ``("rebuild", line)``: it crashed, rebuild it once; ``("refuse", line)``: it
    crashed, and so did the build before it: do not load it.
    """
    record = record_path(build)
    if not record.exists():
        return None, None
    crashes = read_record(record)
    mine = [c for c in crashes if c[0] == ident]
    builds = {c[0] for c in crashes}
    if not mine:
        if len(builds) >= 2:  # two builds of this key crashed: no third try
            last = crashes[-1]
            return "refuse", (
                f"{what} at {build} is not loaded: two of its builds crashed "
                f"(the last with {last[2]} in process {last[1]}; see {record})"
            )
        return None, None  # a rebuild of a build that crashed
    _, pid, sig = mine[-1]
    if len(builds) >= 2:
        return "refuse", (
            f"{what} at {build} crashed with {sig} in process {pid}, and so did the build "
            f"before it: it is not loaded again (see {record})"
        )
    return "rebuild", f"{what} at {build} crashed with {sig} in process {pid}; rebuilding it"


def arm(dll: ctypes.CDLL, function: str, what: str, build: Path, ident: str) -> bool:
    """Install the crash handler of a loaded library (its exported ``function``), naming
    ``what`` at ``build``; False if the library has none (an older build) or it fails."""
    try:
        install = getattr(dll, function)
    except AttributeError:
        return False
    install.argtypes = [ctypes.c_char_p] * 4
    install.restype = ctypes.c_int
    record = record_path(Path(build).resolve())
    crashed_before = any(c[0] != ident for c in read_record(record))
    tail = (
        "; it is the rebuild of a build that crashed too: it is not loaded again"
        if crashed_before
        else "; its next use rebuilds it"
    )
    head = f"cx_bodysize: {what} at {build} crashed with "
    enc = os.fsencode
    return install(head.encode(), tail.encode(), enc(str(record)), ident.encode()) == 0
