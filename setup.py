"""Builds lagcons's optional compiled kernel ``lagcons._kernel`` (C++ sources in src/kernel/:
fleet.cpp, the one translation unit that includes Pinocchio; loop.cpp; bindings.cpp, the
pybind11 glue); the rest of the package is pure Python (pyproject.toml). A failed build
leaves lagcons on its numpy kernel: ``Extension(optional=True)`` lets the install succeed,
and lagcons warns once at run time.
``LAGCONS_BUILD_KERNEL=0`` skips the build."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from setuptools import setup


def _cmeel_prefixes() -> list[Path]:
    """The cmeel.prefix folders on sys.path (pin's headers and libraries; cmeel-eigen's)."""
    seen: list[Path] = []
    for entry in sys.path:
        prefix = Path(entry) / "cmeel.prefix"
        if prefix.is_dir() and prefix not in seen:
            seen.append(prefix)
    return seen


def _extensions() -> list:
    if os.environ.get("LAGCONS_BUILD_KERNEL", "1") == "0":
        print("lagcons: LAGCONS_BUILD_KERNEL=0, the compiled kernel is not built", file=sys.stderr)
        return []
    try:
        from pybind11.setup_helpers import Pybind11Extension
    except ImportError:
        print("lagcons: pybind11 is missing, the compiled kernel is not built", file=sys.stderr)
        return []
    prefixes = _cmeel_prefixes()
    includes = ["src/kernel"] + [str(p / "include") for p in prefixes]
    includes += [str(p / "include" / "eigen3") for p in prefixes]
    libdirs = [str(p / "lib") for p in prefixes]
    return [
        Pybind11Extension(
            "lagcons._kernel",
            ["src/kernel/fleet.cpp", "src/kernel/loop.cpp", "src/kernel/bindings.cpp"],
            depends=[str(p) for p in sorted(Path("src/kernel").glob("*.hpp"))],
            include_dirs=includes,
            library_dirs=libdirs,
            libraries=["pinocchio_default", "boost_serialization"],
            # the definitions pinocchio's CMake target brings (../shared notes)
            define_macros=[
                ("BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", None),
                ("BOOST_MPL_LIMIT_LIST_SIZE", "30"),
                ("BOOST_MPL_LIMIT_VECTOR_SIZE", "30"),
                ("BOOST_FUSION_INVOKE_MAX_ARITY", "12"),
                ("PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION", None),
                ("NDEBUG", None),  # no Eigen/Pinocchio argument checks in the inner loop
            ],
            # no -ffast-math, no FMA contraction: the arithmetic must match numpy's.
            # -O3: GCC 12 at -O2 makes Pinocchio code compiled here about half as fast
            # (measured on the regressor and aba; -O3 changes no arithmetic).
            # -pthread: robots split across the kernel's own thread pool (pool.hpp)
            extra_compile_args=["-O3", "-ffp-contract=off", "-w", "-pthread"],
            extra_link_args=["-pthread"],
            cxx_std=17,
            optional=True,
        )
    ]


setup(ext_modules=_extensions())
