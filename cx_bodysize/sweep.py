"""Sweeps of any registered experiment over configs and seeds, on Dask.

(The PB accuracy sweep that lived here is the ``parallax`` experiment of
:mod:`cx_bodysize.accuracy`; its old names warn and forward there.)
"""

from __future__ import annotations

import warnings

__all__: list[str] = []

_MOVED = {
    "SweepConfig": "AccuracyConfig",
    "accuracy_grid": "accuracy_grid",
    "run_parallax_sweep": "run_parallax_sweep",
}


def __getattr__(name: str):
    if name in _MOVED:
        from cx_bodysize import accuracy

        warnings.warn(
            f"cx_bodysize.sweep.{name} is deprecated; use cx_bodysize.accuracy.{_MOVED[name]}",
            DeprecationWarning,
            stacklevel=2,
        )
        return getattr(accuracy, _MOVED[name])
    raise AttributeError(f"module 'cx_bodysize.sweep' has no attribute {name!r}")
