"""The compiled engine's cache: the build folders, their manifests and checks, and the
temporary folders of runs.

Builds are kept in :func:`cache_dir`, one folder a build key, each with a manifest
(``manifest.json``) that records the size and sha256 of every file a run reads;
``_problem`` says why a folder cannot be used (a missing, resized or changed file). The
cache is pruned by age and size (:func:`prune_cache`), shown by :func:`cache_info`
(``cx-bodysize cache info``) and emptied by :func:`clear_cache`. What makes the builds is
:mod:`cx_bodysize.engine.build`, what runs them :mod:`cx_bodysize.engine.compiled`; this
module knows neither.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import os
import re
import shutil
import stat
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from cx_bodysize.engine import crashes, inprocess

__all__ = [
    "MAX_AGE_DAYS",
    "MAX_CACHE_MB",
    "cache_dir",
    "cache_info",
    "objects_dir",
    "clear_cache",
    "prune_cache",
    "is_plain",
]

#: Builds not used for this many days are pruned after each new build.
MAX_AGE_DAYS = 30
#: The cache is pruned to this size (MB), least recently used builds first
#: (``$CX_BODYSIZE_CACHE_MAX_MB`` overrides).
MAX_CACHE_MB = 2000
_MANIFEST = "manifest.json"
_KIND = "compiled_build"


# -- the cache --------------------------------------------------------------------------------
def cache_dir() -> Path:
    """Where builds are kept: ``$CX_BODYSIZE_CACHE_DIR``, else ``$XDG_CACHE_HOME/cx_bodysize``
    (default ``~/.cache/cx_bodysize``), with a ``standalone`` folder inside."""
    root = os.environ.get("CX_BODYSIZE_CACHE_DIR")
    if not root:
        xdg = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        root = os.path.join(xdg, "cx_bodysize")
    return Path(root) / "standalone"


def objects_dir() -> Path:
    """Where the objects builds share are kept (:mod:`cx_bodysize.engine.objcache`):
    ``objects`` beside :func:`cache_dir`."""
    return cache_dir().parent / "objects"


@contextlib.contextmanager
def _locked(path: Path, *, blocking: bool = True):
    """An exclusive advisory lock on ``path`` (created if missing), held for the block:
    yields the open lock file (a child given its descriptor holds the lock with it, after
    this process is gone).

    Non-blocking: yields False (and holds nothing) if another process holds it.
    """
    import fcntl

    with open(path, "a+") as f:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
        except BlockingIOError:
            yield False
            return
        try:
            yield f
        finally:
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)


def _builds(root: Path) -> list[Path]:
    return [e for e in root.iterdir() if e.is_dir() and "." not in e.name] if root.is_dir() else []


def _stale_build_folders(root: Path, key: str | None = None) -> list[Path]:
    pattern = f"{key}.build-*" if key else "*.build-*"
    return [p for p in root.glob(pattern) if p.is_dir()] if root.is_dir() else []


def _folder_size(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())


def _last_used(build: Path) -> float:
    marker = build / "last_used"
    return (marker if marker.exists() else build).stat().st_mtime


def cache_info() -> dict:
    """What the cache holds: its folder, each build (key, builder, batch, size, last use).

    Returns
    -------
    dict
        ``folder``, ``builds`` (list of dicts with ``key``, ``builder``, ``parts`` (the
        factories the spec names, such as a readout), ``batch``, ``size_mb``,
        ``last_used`` (Unix time, s), ``valid``), ``total_mb``,
        ``stale_build_folders``, and the objects shared between builds
        (:mod:`cx_bodysize.engine.objcache`): ``objects`` and ``objects_mb``.
    """
    root = cache_dir()
    builds = []
    for b in sorted(_builds(root)):
        entry = {"key": b.name, "size_mb": _folder_size(b) / 1e6, "last_used": _last_used(b)}
        try:
            m = _read_manifest(b / _MANIFEST)
            entry.update(
                builder=m["builder"],
                parts=_factories(m["spec"], whole=True),
                batch=m["spec"].get("batch"),
                valid=_problem(b, m) is None,
            )
        except (ValueError, KeyError):
            entry.update(builder=None, parts=[], batch=None, valid=False)
        builds.append(entry)
    objects = list(objects_dir().glob("*.o"))
    return {
        "folder": str(root),
        "builds": builds,
        "total_mb": sum(b["size_mb"] for b in builds),
        "stale_build_folders": len(_stale_build_folders(root)),
        "objects": len(objects),
        "objects_mb": sum(p.stat().st_size for p in objects if p.is_file()) / 1e6,
    }


def clear_cache() -> int:
    """Delete every build in :func:`cache_dir` (they are rebuilt on use), and the objects
    they share (:mod:`cx_bodysize.engine.objcache`); returns how many builds.

    Each build is deleted under its key's lock. Folders of builds in progress are left to
    their builders; those of killed builders (no one holds their lock) are deleted too. A
    build being made that misses an object compiles it.
    """
    root = cache_dir()
    builds = _builds(root)
    for build in builds:
        with _locked(root / f"{build.name}.lock"):
            shutil.rmtree(build, ignore_errors=True)
    for stale in _stale_build_folders(root):
        with _locked(root / f"{stale.name.split('.')[0]}.lock", blocking=False) as got:
            if got:
                shutil.rmtree(stale, ignore_errors=True)
    _remove_crash_records(root, every=True)
    shutil.rmtree(objects_dir(), ignore_errors=True)
    return len(builds)


def _remove_crash_records(root: Path, every: bool = False) -> None:
    """Remove the crash records (:mod:`cx_bodysize.engine.crashes`) of builds that are gone
    (``every``: all), each under its key's lock (not one whose build is being made)."""
    if not root.is_dir():
        return
    for record in root.glob(f"*{crashes.RECORD_SUFFIX}"):
        key = record.name[: -len(crashes.RECORD_SUFFIX)]
        if every or not (root / key).exists():
            with _locked(root / f"{key}.lock", blocking=False) as got:
                if got and (every or not (root / key).exists()):
                    record.unlink(missing_ok=True)


def prune_cache(max_age_days: float = MAX_AGE_DAYS, max_mb: float | None = None) -> int:
    """Delete builds unused for ``max_age_days`` (days), then the least recently used until
    the cache is under ``max_mb`` (MB; default :data:`MAX_CACHE_MB` or
    ``$CX_BODYSIZE_CACHE_MAX_MB``). Returns how many were deleted."""
    if max_mb is None:
        max_mb = float(os.environ.get("CX_BODYSIZE_CACHE_MAX_MB", MAX_CACHE_MB))
    root = cache_dir()
    now = time.time()
    builds = sorted(_builds(root), key=_last_used)
    sizes = {b: _folder_size(b) for b in builds}
    total = sum(sizes.values())
    removed = 0
    for b in builds:
        old = now - _last_used(b) > max_age_days * 86400
        if not old and total <= max_mb * 1e6:
            continue
        with _locked(root / f"{b.name}.lock", blocking=False) as got:
            if got:
                shutil.rmtree(b, ignore_errors=True)
                total -= sizes[b]
                removed += 1
    _remove_crash_records(root)
    return removed


# -- specs ------------------------------------------------------------------------------------
def is_plain(value: Any) -> bool:
    """Whether ``value`` is plain data (JSON numbers, strings, lists, dicts): a spec a
    compiled build can be keyed and made from."""
    try:
        json.dumps(value, allow_nan=False)
    except (TypeError, ValueError):
        return False
    return True


def _factories(spec: Any, whole: bool = False) -> list[str]:
    """Modules named by ``"factory": "pkg.module:Name"`` entries anywhere in a spec (the
    entries themselves with ``whole``)."""
    out = []
    if isinstance(spec, Mapping):
        for k, v in spec.items():
            if k == "factory" and isinstance(v, str) and ":" in v:
                out.append(v if whole else v.split(":")[0])
            else:
                out += _factories(v, whole)
    elif isinstance(spec, list):
        for v in spec:
            out += _factories(v, whole)
    return out


# -- manifests and their checks ------------------------------------------------------------
def _read_manifest(path: Path) -> dict:
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"unreadable build manifest {str(path)!r}: {exc}") from None
    if not isinstance(data, dict) or data.get("kind") != _KIND:
        raise ValueError(f"{str(path)!r} is not a compiled build manifest")
    if "manifest_sha256" in data and data["manifest_sha256"] != _manifest_digest(data):
        raise ValueError(f"build manifest {str(path)!r} is damaged (its sha256 differs)")
    return data


#: The folder of a build's static arrays (Brian2's name).
_STATIC = "static_arrays"


def _files_of(folder: Path) -> dict[str, int]:
    """The files a run reads, with their sizes: the binary, the library (if any) and the
    static arrays. The sources and objects are not read once the build is compiled."""
    files = {"main": (folder / "main").stat().st_size}
    if (folder / inprocess.LIBRARY).is_file():
        files[inprocess.LIBRARY] = (folder / inprocess.LIBRARY).stat().st_size
    static = folder / _STATIC
    if static.is_dir():
        for f in sorted(static.iterdir()):
            files[f"{_STATIC}/{f.name}"] = f.stat().st_size
    return files


def _sha256_file(path: Path) -> str:
    """The sha256 (hex) of a file's content."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(1 << 20):
            digest.update(chunk)
    return digest.hexdigest()


def _manifest_digest(manifest: dict) -> str:
    """The sha256 of a manifest's own content (all but its ``manifest_sha256``)."""
    rest = {k: v for k, v in manifest.items() if k != "manifest_sha256"}
    return hashlib.sha256(json.dumps(rest, sort_keys=True).encode()).hexdigest()


def _write_manifest(directory: Path, manifest: dict) -> None:
    """Write a build's manifest into ``directory`` (atomically), with the size and the
    sha256 of every file a run reads (``files``, ``sha256``) and its own sha256."""
    directory = Path(directory)
    files = _files_of(directory)
    manifest = {
        **manifest,
        "files": files,
        "sha256": {rel: _sha256_file(directory / rel) for rel in files},
    }
    manifest["manifest_sha256"] = _manifest_digest(manifest)
    tmp = directory / (_MANIFEST + ".tmp")
    tmp.write_text(json.dumps(manifest, indent=1))
    os.replace(tmp, directory / _MANIFEST)


#: Build folders whose files' content this process has checked: folder -> the identity
#: (inode, size, modification and change times) of each file then, and the manifest's
#: sha256. The content is hashed again only if a file changed since.
_VERIFIED: dict[str, tuple] = {}


def _problem(folder: Path, manifest: dict) -> str | None:
    """Why a build folder cannot be used (None: it can).

    Each file a run reads must have the size and the sha256 recorded at build time. The
    sizes are compared at every call (a ``stat`` per file); the content is hashed at the
    first call in a process, and again only if a file has changed since (its inode, size,
    or times), so that a file damaged at the same size is found before it is run or loaded.
    """
    files = manifest.get("files", {})
    seen = []
    for rel, size in files.items():
        try:
            st = os.stat(folder / rel)
        except OSError:
            return f"{rel} is missing"
        if not stat.S_ISREG(st.st_mode):
            return f"{rel} is not a regular file"
        if st.st_size != size:
            return f"{rel} has {st.st_size} bytes, {size} at build time"
        seen.append((rel, st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns))
    binary = folder / manifest.get("binary", "main")
    if not binary.is_file():
        return "the binary is missing"
    if not os.access(binary, os.X_OK):
        return "the binary is not executable"
    if "files" not in manifest:
        return "the manifest lists no files (an old build)"
    hashes = manifest.get("sha256")
    if not isinstance(hashes, dict) or set(hashes) != set(files):
        return "the manifest, of an older version, records no sha256 of its files"
    identity = (tuple(seen), manifest.get("manifest_sha256"), manifest.get("built_at"))
    if _VERIFIED.get(str(folder)) == identity:
        return None
    for rel in files:
        try:
            digest = _sha256_file(folder / rel)
        except OSError as exc:
            return f"{rel} cannot be read ({exc.strerror or exc})"
        if digest != hashes[rel]:
            return f"{rel}: its sha256 is not the one recorded at build time"
    _VERIFIED[str(folder)] = identity
    return None


# -- temporary run folders ---------------------------------------------------------------------
_RUN_PREFIX = "cx_run_"


def _run_roots() -> list[str]:
    roots = []
    shm = "/dev/shm"
    if os.path.isdir(shm) and os.access(shm, os.W_OK):
        roots.append(shm)
    roots.append(tempfile.gettempdir())
    return roots


@functools.lru_cache(maxsize=1)
def _clean_stale_run_folders() -> int:
    """Remove run folders left by processes that no longer exist (killed mid-run)."""
    removed = 0
    for root in _run_roots():
        for p in Path(root).glob(f"{_RUN_PREFIX}*"):
            m = re.match(rf"{_RUN_PREFIX}(\d+)_", p.name)
            alive = False
            if m:
                try:
                    os.kill(int(m.group(1)), 0)
                    alive = True
                except ProcessLookupError:
                    alive = False
                except PermissionError:
                    alive = True
            else:  # an older name without the pid: stale after an hour
                alive = time.time() - p.stat().st_mtime < 3600
            if not alive:
                shutil.rmtree(p, ignore_errors=True)
                removed += 1
    return removed


def _run_folder(need_bytes: int) -> tempfile.TemporaryDirectory:
    """A private temporary folder with room for ``need_bytes``, in shared memory if it has it."""
    tried = []
    for root in _run_roots():
        try:
            free = shutil.disk_usage(root).free
        except OSError:
            continue
        if free >= 2 * need_bytes + (1 << 20):
            return tempfile.TemporaryDirectory(prefix=f"{_RUN_PREFIX}{os.getpid()}_", dir=root)
        tried.append(f"{root} ({free} bytes free)")
    raise RuntimeError(
        f"no temporary folder has room for a compiled run's files ({2 * need_bytes + (1 << 20)} bytes "
        f"needed): {', '.join(tried)}; free some space (or set TMPDIR to a folder with room)"
    )
