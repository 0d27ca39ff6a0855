"""The compiled 2 kHz path and the choice between it and the Python reference.

``kernels.py`` (numba) holds the biped's estimator + controller tick and the simulated motor
drivers, ``cassie_kernels.py`` Cassie's leg kinematics, estimator and walking torques; the Python
modules they mirror (``estimator.py``, ``controller.py``, ``backend.py``, ``cassie_kinematics.py``,
``cassie_estimator.py``, ``cassie_controller.py``) stay the reference they are tested against.  Every class with both paths takes ``implementation``:

| value | meaning |
|---|---|
| ``"compiled"`` | ``robot_host.compiled.kernels`` (the default) |
| ``"python"`` | the Python reference |
| ``None`` | the environment variable ``HCNAV_2KHZ`` (``compiled`` or ``python``), else ``"compiled"`` |

This module imports no numba: asking for the compiled path where it cannot load raises
``CompiledPathUnavailable`` naming the cause and the way to run the reference.
"""

from __future__ import annotations

import contextlib
import importlib
import os

IMPLEMENTATIONS = ("compiled", "python")
IMPLEMENTATION_ENV = "HCNAV_2KHZ"


class CompiledPathUnavailable(RuntimeError):
    """The compiled 2 kHz path was asked for but ``robot_host.compiled.kernels`` cannot be loaded."""


def resolve_implementation(implementation: str | None = None) -> str:
    """"compiled" or "python": the argument, else $HCNAV_2KHZ, else "compiled"."""
    name = implementation if implementation is not None else os.environ.get(IMPLEMENTATION_ENV, "compiled")
    if name not in IMPLEMENTATIONS:
        source = "implementation" if implementation is not None else f"${IMPLEMENTATION_ENV}"
        raise ValueError(f"{source} must be one of {IMPLEMENTATIONS}, got {name!r}")
    return name


def load_kernels(implementation: str | None = None):
    """The ``kernels`` module for the compiled path, None for the Python reference."""
    if resolve_implementation(implementation) == "python":
        return None
    try:
        return importlib.import_module("robot_host.compiled.kernels")
    except ImportError as exc:
        raise CompiledPathUnavailable(
            f"the compiled 2 kHz path needs robot_host.compiled.kernels, which failed to load ({exc}); "
            f"install numba or run the Python reference with {IMPLEMENTATION_ENV}=python") from exc


@contextlib.contextmanager
def default_implementation(implementation: str):
    """Within the block, ``implementation=None`` means ``implementation`` ($HCNAV_2KHZ set)."""
    resolve_implementation(implementation)
    before = os.environ.get(IMPLEMENTATION_ENV)
    os.environ[IMPLEMENTATION_ENV] = implementation
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(IMPLEMENTATION_ENV, None)
        else:
            os.environ[IMPLEMENTATION_ENV] = before
