"""The library's exceptions.

Every error raised on bad input is a :class:`LagconsError`. Each carries the
offending value (``value``) and a description of what would have been valid
(``valid``), so that callers can report or act on them programmatically, and
its message names both.

Input errors also derive from :class:`ValueError` (or :class:`FileNotFoundError`
for missing files) so that generic ``except ValueError`` code keeps working.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "LagconsError",
    "InvalidArgumentError",
    "ShapeError",
    "RobotModelError",
    "RobotFileNotFoundError",
    "URDFParseError",
    "UnknownRobotError",
    "UnsupportedJointError",
    "JointNotFoundError",
    "InertiaError",
    "GraphError",
    "TopologyError",
    "DelayError",
    "ConnectivityError",
    "ControllerError",
    "StepSizeError",
    "DofMismatchError",
    "SimulationDiverged",
    "ScenarioError",
    "TrajectoryFileError",
    "PlaybackError",
    "OutputError",
    "ClusterError",
]


class LagconsError(Exception):
    """Base class of every error raised by lagcons.

    Attributes
    ----------
    value:
        The offending value (may be ``None`` when there is no single value).
    valid:
        What would have been accepted, in words or as a collection.
    argument:
        When one call takes several inputs, the name of the one at fault
        (``"locked_joints"``, ``"armature"``, ``"K"``...), else ``None``. Callers
        that relay the error (scenario files) use it to name the right key.
    """

    argument: str | None = None

    def __init__(self, message: str, *, value: Any = None, valid: Any = None) -> None:
        super().__init__(message)
        self.message = message
        self.value = value
        self.valid = valid


class InvalidArgumentError(LagconsError, ValueError):
    """An argument has a value outside what is accepted."""


class ShapeError(InvalidArgumentError):
    """An array has the wrong shape; ``valid`` is the expected shape."""


class RobotModelError(LagconsError, ValueError):
    """A robot model cannot be used as a fixed-base, fully actuated Lagrangian system."""


class RobotFileNotFoundError(RobotModelError, FileNotFoundError):
    """A URDF (or a mesh directory) does not exist."""


class URDFParseError(RobotModelError):
    """A URDF is not well-formed XML or not a valid URDF."""


class UnknownRobotError(RobotModelError):
    """An example-robot-data name is unknown; ``valid`` lists the known names."""


class UnsupportedJointError(RobotModelError):
    """A joint type lagcons does not support (floating, planar, spherical, mimic...)."""


class JointNotFoundError(RobotModelError):
    """A joint name is not in the model; ``valid`` lists the joint names."""


class InertiaError(RobotModelError):
    """A link's inertia makes the mass matrix singular or not positive definite."""


class GraphError(LagconsError, ValueError):
    """A graph (adjacency matrix, edge list) is not valid."""


class TopologyError(LagconsError, ValueError):
    """A topology (switching schedule, random switching) is not valid."""


class DelayError(LagconsError, ValueError):
    """Communication delays are not valid."""


class ConnectivityError(LagconsError, ValueError):
    """A graph property that needs a directed spanning tree was asked of a graph without one."""


class ControllerError(LagconsError, ValueError):
    """Controller gains are not valid (not positive, not SPD, or of the wrong size)."""


class StepSizeError(LagconsError, ValueError):
    """The integration step is above the explicit RK4 stability limit."""


class DofMismatchError(LagconsError, ValueError):
    """Robots of one fleet have different numbers of joints."""


class SimulationDiverged(LagconsError, RuntimeError):  # noqa: N818 (name fixed by the API)
    """A simulation produced non-finite or exploding values.

    Attributes ``time`` [s] and ``robot`` (0-based index) say when and where.
    """

    def __init__(self, message: str, *, time: float, robot: int | None, value: Any = None) -> None:
        super().__init__(message, value=value, valid="finite states")
        self.time = time
        self.robot = robot


class ScenarioError(LagconsError, ValueError):
    """A scenario file is not valid; ``file`` and ``key`` say where."""

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        key: str | None = None,
        value: Any = None,
        valid: Any = None,
    ) -> None:
        where = ": ".join(part for part in (file, f"key '{key}'" if key else None) if part)
        super().__init__(f"{where}: {message}" if where else message, value=value, valid=valid)
        self.file = file
        self.key = key


class TrajectoryFileError(LagconsError, ValueError):
    """A saved trajectory file cannot be read."""


class PlaybackError(LagconsError, RuntimeError):
    """3D playback failed at run time: no browser found, or a viewer server that did not start."""


class OutputError(InvalidArgumentError):
    """An output path cannot be written: it is a file, a link or under a file, a folder
    holding files lagcons did not write (without ``force``), or not writable."""


class ClusterError(LagconsError, RuntimeError):
    """A study could not use its Dask cluster: no scheduler at the address, or workers lost."""


class AssumptionWarning(UserWarning):  # a warning, not an error: outside __all__
    """A run outside a law's assumptions (a directed or switching graph where its proof
    needs a fixed undirected one, delays it does not cover): it runs, without the law's
    guarantee. The law's docstring lists its assumptions."""
