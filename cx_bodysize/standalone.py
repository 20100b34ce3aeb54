"""Deprecated: the compiled engine is :mod:`cx_bodysize.engine.compiled` (and batching
:mod:`cx_bodysize.engine.batching`). These names stay for a while and warn."""

from __future__ import annotations

import warnings

_MOVED = {
    "SIZES": "cx_bodysize.engine.batching",
    "plan_chunks": "cx_bodysize.engine.batching",
    "chunk_cost": "cx_bodysize.engine.batching",
    "parallel_map": "cx_bodysize.engine.batching",
    "cache_dir": "cx_bodysize.engine.compiled",
    "clear_cache": "cx_bodysize.engine.compiled",
    "available": "cx_bodysize.engine.select:compiler_available",
    "missing_tools": "cx_bodysize.engine.select",
}

__all__: list[str] = []


def __getattr__(name: str):
    import importlib

    target = _MOVED.get(name)
    if target is None:
        raise AttributeError(f"module 'cx_bodysize.standalone' has no attribute {name!r}")
    module, _, attr = target.partition(":")
    warnings.warn(
        f"cx_bodysize.standalone.{name} is deprecated; use {module}.{attr or name}",
        DeprecationWarning,
        stacklevel=2,
    )
    return getattr(importlib.import_module(module), attr or name)
