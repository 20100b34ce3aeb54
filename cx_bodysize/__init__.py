"""cx_bodysize: an insect-inspired body-size learning model on Brian2.

The brain half of the project: the central complex of the fly as Brian2 networks of
Izhikevich neurons. ``robot_bridge`` is the body. See the README and ``docs/``.

The public names are imported lazily, so ``import cx_bodysize.geometry`` does not load
Brian2.
"""

from __future__ import annotations

from cx_bodysize._lazy import lazy_names

__version__ = "0.2.0"

_LAZY = {
    "parallax_angles": "cx_bodysize.geometry",
    "parallax_ratio": "cx_bodysize.geometry",
    "IzhikevichParams": "cx_bodysize.neurons",
    "class_1": "cx_bodysize.neurons",
    "class_2": "cx_bodysize.neurons",
    "current_clamp": "cx_bodysize.neurons",
    "ParallaxEstimate": "cx_bodysize.pb",
    "ParallaxNetwork": "cx_bodysize.pb",
    "ParallaxParams": "cx_bodysize.pb",
    "DecisionParams": "cx_bodysize.output",
    "DecisionNeuron": "cx_bodysize.output",
    "OutputNeurons": "cx_bodysize.output",
    "PlasticityParams": "cx_bodysize.plasticity",
    "Outcome": "cx_bodysize.plasticity",
    "BodySizeModel": "cx_bodysize.model",
    "Decision": "cx_bodysize.model",
    "DecisionBatch": "cx_bodysize.model",
    "MultiOutputModel": "cx_bodysize.model",
    "OutputModel": "cx_bodysize.model",
    "MultiDecision": "cx_bodysize.model",
    "EllipsoidBody": "cx_bodysize.eb",
    "EBParams": "cx_bodysize.eb",
    "FanShapedBody": "cx_bodysize.fb",
    "FBParams": "cx_bodysize.fb",
    "CentralComplex": "cx_bodysize.cx",
    "Experiment": "cx_bodysize.experiment",
    "Result": "cx_bodysize.experiment",
    "run_and_write": "cx_bodysize.experiment",
    "load_config": "cx_bodysize.experiment",
    "AccuracyConfig": "cx_bodysize.accuracy",
    "run_parallax_sweep": "cx_bodysize.accuracy",
    "GapConfig": "cx_bodysize.fly.experiment",
    "run_gap": "cx_bodysize.fly.experiment",
}

__all__ = sorted([*_LAZY, "import_brian2"])


def import_brian2():
    """Import Brian2 from any thread (a Dask worker's task thread, a GUI's worker thread).

    Brian2 installs a SIGINT handler when it is imported, which Python allows only in the
    main thread; off it, the handler is skipped (Ctrl-C still reaches the main thread).
    Returns the ``brian2`` module.
    """
    import sys
    import threading

    if "brian2" in sys.modules or threading.current_thread() is threading.main_thread():
        import brian2

        return brian2
    import signal

    real = signal.signal
    signal.signal = lambda *args, **kwargs: None
    try:
        import brian2
    finally:
        signal.signal = real
    return brian2


__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())
