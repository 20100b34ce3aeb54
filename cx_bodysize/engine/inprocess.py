"""A compiled network loaded into the Python process: the build as a shared library.

A served run (:mod:`cx_bodysize.engine.serve`) still costs a fork, a pipe's round trip and
the run's files: about 0.5 ms, against 0.12 ms of simulation for a single decision. Brian2
cannot keep a standalone network loaded between runs (brian-team/brian2#251), so every
build also links its code, with a second entry point, into ``cx_lib.so``, which
:class:`Library` loads with :mod:`ctypes`:

``cx_lib_setup(prefix)``
    Everything the binary's ``main`` does before it sets the command line's arguments
    (arrays allocated, static arrays read from ``prefix + "static_arrays/"``, synapses
    made, the network assembled), then a snapshot of the network's whole state.
``cx_lib_reset()``
    Restores the snapshot: every array and dynamic array of Brian2's generated code, its
    clocks, its networks' time, its spike queues (Brian2's own ``_full_state`` /
    ``_restore_from_full_state``) and its random generators. ``cx_lib_input(k)`` is then
    the array of input ``k``, to be filled in place.
``cx_lib_run()``
    What ``main`` does after setting the arguments: the run and its ``after_run`` code.
    ``cx_lib_output(k, &size)`` is then monitor array ``k``'s data.

So every run starts from the state a one-off run of the binary starts from, and gives its
spikes bit for bit (``tests/test_serve.py`` compares the three ways to run). The state is
known from the build's own ``objects.h``: a declaration of a kind this module does not know
how to snapshot means no library for that build (:func:`write_source` returns False), and
the build runs in a server instead. A library that cannot be loaded or set up, a run that
fails, or ``CX_BODYSIZE_IN_PROCESS=0``, likewise: the next way down is the fork server,
then a one-off run. Runs of one library are serialised (its state is global); the GIL is
released while it runs. Every build has a library, the chunks of a batch too: two chunks
at once run on two loaded copies of their build's library (:func:`copy_of`: a second file,
a second state), one per thread, with no fork, no pipe and no files.
"""

from __future__ import annotations

import atexit
import ctypes
import os
import re
import shutil
import tempfile
import threading
from pathlib import Path

import numpy as np

from cx_bodysize.engine import crashes

__all__ = [
    "LIBRARY",
    "SOURCE",
    "Library",
    "copy_of",
    "in_process_enabled",
    "write_source",
    "link_rule",
]

#: The library's file name in a build folder.
LIBRARY = "cx_lib.so"
#: Its generated source.
SOURCE = "cx_lib.cpp"
_EXPORT = 'extern "C" __attribute__((visibility("default")))'

_ARRAY = re.compile(r"^extern (\w+) \*(_array_\w+);$")
_NUM = re.compile(r"^extern const int _num_(_array_\w+);$")
_STATIC = re.compile(
    r"^extern (\w+) \*(_static_array_\w+);$|^extern const int _num__static_array_\w+;$"
)
_VECTOR = re.compile(r"^extern std::vector<\s*(\w+)\s*> (_dynamic_array_\w+);$")
_VECTOR2D = re.compile(r"^extern DynamicArray2D<\s*(\w+)\s*> (_dynamic_array_\w+);$")
_OBJECT = re.compile(r"^extern (Clock|Network|SynapticPathway) (\w+);$")
_KNOWN = (
    re.compile(r"^extern std::string results_dir;$"),
    re.compile(r"^extern std::vector< RandomGenerator > _random_generators;$"),
)


def in_process_enabled() -> bool:
    """False when ``$CX_BODYSIZE_IN_PROCESS`` is ``0`` (runs go to a server)."""
    return os.environ.get("CX_BODYSIZE_IN_PROCESS", "1").strip() != "0"


def _state(objects_h: str) -> dict | None:
    """What a snapshot must hold, from ``objects.h``; None for any declaration unknown."""
    state = {"arrays": {}, "vectors": [], "vectors2d": [], "objects": []}
    sizes = set()
    for raw in objects_h.splitlines():
        line = raw.strip()
        if not line.startswith("extern "):
            continue
        if m := _ARRAY.match(line):
            state["arrays"][m.group(2)] = m.group(1)
        elif m := _NUM.match(line):
            sizes.add(m.group(1))
        elif _STATIC.match(line) or any(k.match(line) for k in _KNOWN):
            continue  # read-only, or not state of a run
        elif m := _VECTOR.match(line):
            state["vectors"].append(m.group(2))
        elif m := _VECTOR2D.match(line):
            state["vectors2d"].append(m.group(2))
        elif m := _OBJECT.match(line):
            state["objects"].append((m.group(1), m.group(2)))
        else:
            return None
    if set(state["arrays"]) != sizes:
        return None
    return state


def _main_parts(main_cpp: str) -> tuple[str, str, str] | None:
    """``main.cpp`` split into what comes before ``main``, the set-up statements (from
    ``brian_start()`` to the arguments) and the run statements (after the arguments, to
    the end of ``main``'s block); None if it does not have the shape Brian2 2.x writes."""
    head_at = main_cpp.find("int main(")
    start = main_cpp.find("brian_start();", head_at)
    serve = main_cpp.find("cx_serve(args);", start)
    args = main_cpp.find("set_from_command_line(args);", start)
    if min(head_at, start, args) < 0 or main_cpp.count("set_from_command_line(args);") != 1:
        return None
    block = main_cpp.find("{", start)
    opening = main_cpp[block + 1 : block + 200].lstrip()
    if not opening.startswith("using namespace brian;"):
        return None
    depth = 0
    for end in range(block, len(main_cpp)):
        depth += {"{": 1, "}": -1}.get(main_cpp[end], 0)
        if depth == 0:
            break
    else:
        return None
    setup = main_cpp[block + 1 : serve if 0 <= serve < args else args]
    run = main_cpp[args + len("set_from_command_line(args);") : end]
    if re.search(r"\bargs\b", setup + run):
        return None  # the command line is used beyond setting the arguments
    return main_cpp[:head_at], setup, run


def write_source(directory: Path, inputs: list[str], outputs: list[str]) -> bool:
    """Write ``cx_lib.cpp`` for the build in ``directory`` and make its static arrays
    readable from any working directory; False (nothing changed) if it cannot.

    ``inputs`` and ``outputs`` are the C names of the run's input arrays (``_array_...``)
    and of the monitors' dynamic arrays (``_dynamic_array_...``), in the order
    :class:`Library` indexes them.
    """
    directory = Path(directory)
    objects_h = (directory / "objects.h").read_text()
    objects_cpp_path = directory / "objects.cpp"
    objects_cpp = objects_cpp_path.read_text()
    state = _state(objects_h)
    parts = _main_parts((directory / "main.cpp").read_text())
    opens = objects_cpp.count('.open("static_arrays/')
    report = 'std::cout << "Error opening static array'
    if (
        state is None
        or parts is None
        or opens != objects_cpp.count("static_arrays/")
        or opens != objects_cpp.count(report)
    ):
        return False
    if not set(inputs) <= set(state["arrays"]) or not set(outputs) <= set(state["vectors"]):
        return False
    prefix, setup, run = parts
    arrays, vectors = state["arrays"], state["vectors"]
    save, restore, decls = [], [], []
    for name, ctype in arrays.items():
        decls.append(f"static {ctype} *s{name} = nullptr;")
        save.append(
            f"s{name} = new {ctype}[_num_{name}]; "
            f"std::memcpy(s{name}, {name}, sizeof({ctype}) * _num_{name});"
        )
        restore.append(f"std::memcpy({name}, s{name}, sizeof({ctype}) * _num_{name});")
    for name in vectors + state["vectors2d"]:
        decls.append(f"static decltype(brian::{name}) s{name};")
        save.append(f"s{name} = {name};")
        restore.append(f"{name} = s{name};")
    for kind, name in state["objects"]:
        if kind == "Clock":
            decls.append(f"static Clock s_{name};")
            save.append(f"s_{name} = {name};")
            restore.append(f"{name} = s_{name};")
        elif kind == "Network":
            decls.append(f"static double s_{name}_t = 0.0;")
            save.append(f"s_{name}_t = {name}.t;")
            restore.append(f"{name}.t = s_{name}_t;")
        else:  # SynapticPathway: its spike queues
            decls.append(
                f"static std::vector< std::pair<int, std::vector< std::vector<int32_t> > > > s_{name};"
            )
            save.append(f"for (auto q : {name}.queue) s_{name}.push_back(q->_full_state());")
            restore.append(
                f"for (size_t k = 0; k < {name}.queue.size(); k++) "
                f"{name}.queue[k]->_restore_from_full_state(s_{name}[k]);"
            )
    decls.append("static std::vector< RandomGenerator > s_random_generators;")
    save.append("s_random_generators = _random_generators;")
    restore.append("_random_generators = s_random_generators;")
    restore.append("Network::_globally_stopped = false;")
    restore.append("Network::_globally_running = false;")
    in_table = ", ".join(f"(void*){n}" for n in inputs) or "nullptr"
    in_bytes = ", ".join(f"(long)(sizeof({arrays[n]}) * _num_{n})" for n in inputs) or "0"
    out_data = "\n".join(
        f"        case {k}: *size = (long){n}.size(); return {n}.empty() ? nullptr : (void*)&{n}[0];"
        for k, n in enumerate(outputs)
    )
    indent = "\n    "
    text = f"""// Generated by cx_bodysize.engine.inprocess: this build's main.cpp as a library.
#include <cstring>
{crashes.HANDLER_C}
{prefix}
namespace brian {{ extern std::string cx_static_prefix; extern int cx_load_errors; }}
using namespace brian;
namespace {{
{chr(10).join(decls)}

void cx_snapshot()
{{
    {indent.join(save)}
}}

void cx_restore()
{{
    {indent.join(restore)}
}}
}}

static int cx_setup(const char *prefix)
{{
    brian::cx_static_prefix = prefix;
    brian_start();
    if (brian::cx_load_errors)
        return 1;
    {{
{setup}
    }}
    cx_snapshot();
    return 0;
}}

{_EXPORT} int cx_lib_setup(const char *prefix)
{{
    CX_CALL_BEGIN;
    int failed = cx_setup(prefix);
    CX_CALL_END;
    return failed;
}}

{_EXPORT} void cx_lib_reset()
{{
    CX_CALL_BEGIN;
    cx_restore();
    CX_CALL_END;
}}

{_EXPORT} int cx_lib_crash_report(const char *head, const char *tail, const char *record, const char *id)
{{
    return cx_crash_install(head, tail, record, id);  // cx_bodysize.engine.crashes
}}

{_EXPORT} void *cx_lib_input(int k)
{{
    void *table[] = {{{in_table}}};
    return (k >= 0 && k < {len(inputs)}) ? table[k] : nullptr;
}}

{_EXPORT} long cx_lib_input_bytes(int k)
{{
    long table[] = {{{in_bytes}}};
    return (k >= 0 && k < {len(inputs)}) ? table[k] : -1;
}}

static int cx_run()
{{
    {{
{run}
    }}
    return 0;
}}

{_EXPORT} int cx_lib_run()
{{
    CX_CALL_BEGIN;
    int failed = cx_run();
    CX_CALL_END;
    return failed;
}}

{_EXPORT} void *cx_lib_output(int k, long *size)
{{
    switch (k)
    {{
{out_data}
        default: *size = -1; return nullptr;
    }}
}}
"""
    (directory / SOURCE).write_text(text)
    # The library reads the static arrays from its build folder, and counts those it could
    # not read (the binary reports them on its output, which the engine checks; a library's
    # set-up fails instead).
    objects_cpp = objects_cpp.replace(
        '.open("static_arrays/', '.open(brian::cx_static_prefix + "static_arrays/'
    ).replace(report, "brian::cx_load_errors++, " + report)
    objects_cpp_path.write_text(
        objects_cpp.replace(
            "namespace brian {",
            "namespace brian {\n"
            "std::string cx_static_prefix;  // cx_bodysize.engine.inprocess\n"
            "int cx_load_errors = 0;\n",
            1,
        )
    )
    return True


def link_rule() -> str:
    """The makefile rule that links the library from the build's objects but ``main.o``."""
    return (
        f"\n{LIBRARY}: $(filter-out main.o,$(OBJS)) {SOURCE[:-4]}.o\n"
        f"\t$(CXX) -shared $^ -o $@ $(LFLAGS)\n"
    )


_LIBRARIES: dict[tuple[int, int], Library] = {}
_LOADING = threading.Lock()


_LINKS: dict[int, str] = {}  # by process id: its folder of unique names (made when needed)
_LINKING = threading.Lock()


def _unique_name(path: Path) -> Path:
    """A name of its own for the library file at ``path``, to ``dlopen`` it by.

    The dynamic loader gives back an object already loaded under the same name, without
    looking at the file. A build that is rebuilt in place (a damaged one) has a new library
    file under the old name, and loading it by that name would return the old library, whose
    state is already set up: wrong spikes, silently. A symbolic link named after the file's
    identity (device, inode, modification time, size), in a folder of this process's own,
    is a new name for every new file; the old library stays mapped, so its inode is not
    reused while this process lives.
    """
    st = os.stat(path)
    with _LINKING:
        link = _own_folder() / f"{_identity(st)}.so"
        if not link.is_symlink():
            link.symlink_to(Path(path).resolve())
    return link


def _identity(st: os.stat_result) -> str:
    return f"{st.st_dev}-{st.st_ino}-{st.st_mtime_ns}-{st.st_size}"


def _own_folder() -> Path:
    """This process's folder of library names and copies (call with ``_LINKING`` held)."""
    folder = _LINKS.get(os.getpid())  # a forked child makes its own
    if folder is None:
        folder = _LINKS[os.getpid()] = tempfile.mkdtemp(prefix="cx_lib_")
        atexit.register(_remove_links, os.getpid())
    return Path(folder)


def copy_of(path: Path, k: int) -> Path:
    """Copy ``k`` (>= 1) of the library file at ``path``: a file of its own in this
    process's folder, to load a second state of the same build.

    The dynamic loader maps a file once, whatever name it is opened by (it compares the
    file's device and inode too), and a library's state is global: two runs at once need
    two files. The copy is named after the file's identity, as ``_unique_name``'s
    links are, so a build rebuilt in place gets new copies.
    """
    st = os.stat(path)
    with _LINKING:
        dest = _own_folder() / f"{_identity(st)}-copy{int(k)}.so"
        if not dest.is_file():
            part = dest.with_name(dest.name + ".part")
            shutil.copyfile(path, part)
            os.replace(part, dest)
    return dest


def _remove_links(pid: int) -> None:
    """At exit: remove process ``pid``'s folder of names, if this is that process."""
    if pid == os.getpid() and pid in _LINKS:
        shutil.rmtree(_LINKS.pop(pid), ignore_errors=True)


class Library:
    """A loaded build: :meth:`run` sets the inputs, runs, and returns the monitors' arrays.

    Use :meth:`load`: the dynamic loader gives a file loaded twice the same global state,
    so each file is set up once per process and shared. Raises OSError if the library
    cannot be loaded or set up.
    """

    @classmethod
    def load(
        cls,
        path: Path,
        build: Path,
        inputs: list[tuple[str, int]],
        outputs: list[str],
        crash: tuple[str, str] | None = None,
    ) -> Library:
        """The library in ``path`` (set up from ``build``'s static arrays), loaded once.

        ``crash``: what the build is called and its identity, for its crash handler
        (:func:`cx_bodysize.engine.crashes.arm`), armed before the set-up runs."""
        try:
            st = os.stat(path)
        except OSError as exc:
            raise OSError(f"{path}: {exc}") from None
        key = (st.st_dev, st.st_ino)
        with _LOADING:
            library = _LIBRARIES.get(key)
            if library is None:
                library = _LIBRARIES[key] = cls(path, build, inputs, outputs, crash)
        if library.inputs != list(inputs) or library.outputs != list(outputs):
            raise OSError(f"{path} is loaded with other inputs or outputs")
        return library

    def __init__(
        self,
        path: Path,
        build: Path,
        inputs: list[tuple[str, int]],
        outputs: list[str],
        crash: tuple[str, str] | None = None,
    ):
        self.path = Path(path)
        self.crash = crash
        self._dll = ctypes.CDLL(str(_unique_name(self.path)), mode=os.RTLD_LOCAL | os.RTLD_NOW)
        if crash is not None:  # a fatal signal in a call says so, and is recorded
            crashes.arm(self._dll, "cx_lib_crash_report", crash[0], build, crash[1])
        self._dll.cx_lib_setup.argtypes = [ctypes.c_char_p]
        self._dll.cx_lib_setup.restype = ctypes.c_int
        self._dll.cx_lib_input.argtypes = [ctypes.c_int]
        self._dll.cx_lib_input.restype = ctypes.c_void_p
        self._dll.cx_lib_output.argtypes = [ctypes.c_int, ctypes.POINTER(ctypes.c_long)]
        self._dll.cx_lib_output.restype = ctypes.c_void_p
        self._dll.cx_lib_run.restype = ctypes.c_int
        self._dll.cx_lib_reset.restype = None
        self._dll.cx_lib_input_bytes.argtypes = [ctypes.c_int]
        self._dll.cx_lib_input_bytes.restype = ctypes.c_long
        self.inputs = list(inputs)  # (dtype name, size) of each input, in the library's order
        self.outputs = list(outputs)  # dtype name of each output
        self._lock = threading.Lock()
        with self._lock:
            if self._dll.cx_lib_setup((str(build) + os.sep).encode()) != 0:
                raise OSError(f"{path}: the network's set-up failed")
        for k, (dtype, size) in enumerate(self.inputs):
            have = self._dll.cx_lib_input_bytes(k)
            if have != size * np.dtype(dtype).itemsize:
                raise OSError(f"{path}: input {k} holds {have} bytes, not {size} {dtype}")
        self._size = ctypes.c_long()

    @property
    def busy(self) -> bool:
        """Whether a run of this library is in progress (in another thread)."""
        return self._lock.locked()

    def run(self, values: list[np.ndarray]) -> list[np.ndarray]:
        """One run with the input arrays ``values`` (each of its input's dtype and size):
        copies of the output arrays. Raises OSError if the library reports a failure."""
        with self._lock:
            self._dll.cx_lib_reset()
            for k, ((dtype, size), v) in enumerate(zip(self.inputs, values, strict=True)):
                if v.dtype != np.dtype(dtype) or v.shape != (size,) or not v.flags.c_contiguous:
                    raise ValueError(f"input {k} must be {size} {dtype}, got {v.shape} {v.dtype}")
                ptr = self._dll.cx_lib_input(k)
                if not ptr:
                    raise OSError(f"{self.path}: no input {k}")
                ctypes.memmove(ptr, v.ctypes.data, v.nbytes)
            if self._dll.cx_lib_run() != 0:
                raise OSError(f"{self.path}: the run did not end")
            out = []
            for k, dtype in enumerate(self.outputs):
                ptr = self._dll.cx_lib_output(k, ctypes.byref(self._size))
                n = self._size.value
                if n < 0:
                    raise OSError(f"{self.path}: no output {k}")
                if n == 0:
                    out.append(np.zeros(0, dtype=dtype))
                    continue
                item = np.dtype(dtype).itemsize
                buf = (ctypes.c_char * (n * item)).from_address(ptr)
                out.append(np.frombuffer(buf, dtype=dtype).copy())
            return out
