"""Where the models of the example-robot-data package are, by name.

example-robot-data (>= 4.4) ships only the model files, under
``<site-packages>/cmeel.prefix/share/example-robot-data/robots/``; its Python
loader lives in another package (not a dependency of lagcons). This table
names the fixed-base arms lagcons can load and the joints locked by default.
"""

from __future__ import annotations

import importlib.util
import site
import sys
from dataclasses import dataclass
from pathlib import Path

from ..errors import RobotFileNotFoundError, UnknownRobotError

__all__ = ["EXAMPLE_ROBOTS", "ExampleRobot", "example_robot_data_share", "example_robot"]


@dataclass(frozen=True)
class ExampleRobot:
    """One example-robot-data model: its URDF relative to ``robots/``, joints locked by default."""

    urdf: str
    locked_joints: tuple[str, ...] = ()


EXAMPLE_ROBOTS: dict[str, ExampleRobot] = {
    "ur3": ExampleRobot("ur_description/urdf/ur3_robot.urdf"),
    "ur5": ExampleRobot("ur_description/urdf/ur5_robot.urdf"),
    "ur10": ExampleRobot("ur_description/urdf/ur10_robot.urdf"),
    "panda": ExampleRobot(
        "panda_description/urdf/panda.urdf", ("panda_finger_joint1", "panda_finger_joint2")
    ),
    "kinova": ExampleRobot("kinova_description/robots/kinova.urdf"),
    "z1": ExampleRobot("z1_description/urdf/z1.urdf"),
    "xarm7": ExampleRobot("xarm_description/urdf/xarm7.urdf"),
    "so100": ExampleRobot("so_arm_description/urdf/so100.urdf"),
    "so101": ExampleRobot("so_arm_description/urdf/so101.urdf"),
    "double_pendulum": ExampleRobot("double_pendulum_description/urdf/double_pendulum.urdf"),
}


def example_robot_data_share() -> Path:
    """The ``share`` folder holding ``example-robot-data/robots`` (the package dir for meshes)."""
    candidates = [Path(p) for p in (*site.getsitepackages(), site.getusersitepackages())]
    candidates += [Path(p) for p in sys.path if p]
    spec = importlib.util.find_spec("cmeel")
    if spec is not None and spec.submodule_search_locations:
        candidates += [Path(p).parent for p in spec.submodule_search_locations]
    for folder in candidates:
        share = folder / "cmeel.prefix" / "share"
        if (share / "example-robot-data" / "robots").is_dir():
            return share
    raise RobotFileNotFoundError(
        "the example-robot-data model files were not found (looked for "
        "cmeel.prefix/share/example-robot-data/robots in site-packages)",
        value=None,
        valid="install them with: pip install example-robot-data",
    )


def example_robot(name: str) -> tuple[Path, Path, tuple[str, ...]]:
    """Return (URDF path, package dir, default locked joints) of an example-robot-data model.

    Raises
    ------
    UnknownRobotError
        ``name`` is not in :data:`EXAMPLE_ROBOTS`; the message lists the valid names.
    """
    entry = EXAMPLE_ROBOTS.get(name)
    if entry is None:
        valid = sorted(EXAMPLE_ROBOTS)
        raise UnknownRobotError(
            f"unknown example-robot-data robot '{name}'; valid names: {', '.join(valid)}",
            value=name,
            valid=valid,
        )
    share = example_robot_data_share()
    return share / "example-robot-data" / "robots" / entry.urdf, share, entry.locked_joints
