"""The shared objects' keys against the objects: does one key ever stand for two objects?

    python benchmarks/objcache_keys.py [FOLDER]

For every build in FOLDER (default: this machine's build cache,
``cx_bodysize.engine.cache.cache_dir()``), each translation unit's key is computed as a build
computes it (``cx_bodysize.engine.objcache``), beside the sha256 of the object that build
compiled. Prints how many objects, keys and distinct objects there are, and how many keys
stand for more than one object (there must be none: such a key would give a build another
build's object). Also how many keys there would be with the whole ``objects.h`` in them.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cx_bodysize.engine import objcache  # noqa: E402


def survey(folder: Path) -> dict:
    """The figures above, for the builds in ``folder``."""
    objects = defaultdict(set)
    whole = set()
    n = 0
    for build in sorted(p for p in folder.iterdir() if (p / "manifest.json").is_file()):
        env = json.loads((build / "manifest.json").read_text()).get("env", {})
        toolchain = objcache.toolchain(env)
        text = (build / "makefile").read_text()
        flags = objcache._flags(text)
        for src in objcache._units(build, text):
            obj = build / (src[: -len(".cpp")] + ".o")
            if not obj.is_file():
                continue
            n += 1
            key = objcache._key(build / src, build, flags, toolchain)
            objects[key].add(hashlib.sha256(obj.read_bytes()).hexdigest())
            whole.add(_whole_key(build / src, build, flags, toolchain))
    contents = set().union(*objects.values()) if objects else set()
    return {
        "objects": n,
        "keys": len(objects),
        "keys_with_the_whole_objects_h": len(whole),
        "distinct_objects": len(contents),
        "keys_with_two_objects": sum(len(v) > 1 for v in objects.values()),
    }


def _whole_key(source: Path, root: Path, flags: str, toolchain: str) -> str:
    h = hashlib.sha256((toolchain + flags).encode())
    h.update(source.read_bytes())
    for header in objcache._headers(source, root, objcache._forced(flags)):
        h.update(header.read_bytes())
    return h.hexdigest()


def main(argv: list[str] | None = None) -> int:
    from cx_bodysize.engine.cache import cache_dir

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", nargs="?", type=Path, default=None)
    args = ap.parse_args(argv)
    figures = survey(args.folder or cache_dir())
    print(json.dumps(figures, indent=1))
    return 1 if figures["keys_with_two_objects"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
