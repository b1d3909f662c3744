"""The compiled kernel (``lagcons._kernel``, C++ on Pinocchio): is it built, and why not.

The kernel is optional: ``pip install -e .`` builds it with a C++17 compiler
(``setup.py``, sources in ``src/kernel/``); without one the install still
succeeds and lagcons runs everything on numpy. This module is the one place that
imports it: :func:`available`, :func:`missing` (what is missing, for messages),
:func:`warn_fallback` (said once per process) and :func:`module` (the extension).
"""

from __future__ import annotations

import os
import warnings
from typing import Any

__all__ = [
    "CompiledKernelUnavailable",
    "available",
    "missing",
    "module",
    "warn_fallback",
    "default_threads",
]

_module: Any = None
_import_error: str | None = None
try:
    import pinocchio as _pin  # noqa: F401  (loads libpinocchio_default before the kernel)

    from . import _kernel as _module  # type: ignore[attr-defined,no-redef]
except ImportError as exc:  # not built (install without a compiler, LAGCONS_BUILD_KERNEL=0)
    _import_error = f"{type(exc).__name__}: {exc}"


class CompiledKernelUnavailable(UserWarning):
    """The compiled kernel is not built: lagcons runs on numpy."""


_warned = False


def available() -> bool:
    """Whether the compiled kernel was built and imports."""
    return _module is not None


def missing() -> str:
    """Why the compiled kernel is unavailable, naming the missing piece ('' when built)."""
    if _module is not None:
        return ""
    return (
        "the compiled kernel lagcons._kernel is not built or does not import "
        f"({_import_error}); reinstall lagcons with a C++17 compiler "
        "(pip install -e . builds it against the installed pin, with pybind11 and "
        "cmeel-eigen as build requirements; LAGCONS_BUILD_KERNEL=0 skips it)"
    )


def module() -> Any:
    """The extension module; RuntimeError naming what is missing when it is not built."""
    if _module is None:
        raise RuntimeError(missing())
    return _module


def warn_fallback() -> None:
    """Say once per process that lagcons runs on numpy, and why."""
    global _warned
    if _warned:
        return
    _warned = True
    warnings.warn(
        f"lagcons runs on its numpy kernel: {missing()}",
        CompiledKernelUnavailable,
        stacklevel=4,
    )


def default_threads() -> int:
    """The machine's cores available to this process."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)
