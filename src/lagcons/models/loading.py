"""Reading a URDF into the reduced Pinocchio model a :class:`~lagcons.models.robot.Robot` wraps.

:func:`load_reduced_model` reads the file or text, refuses what lagcons cannot simulate
(no movable joint, mimic joints left free, every joint locked), freezes the locked joints
at their positions, loads the geometry (optional; a missing mesh is a warning) and sets
gravity and the rotor inertias.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from .._validation import blame, plural
from ..errors import (
    InvalidArgumentError,
    JointNotFoundError,
    RobotModelError,
    UnsupportedJointError,
    URDFParseError,
)
from .robot_checks import finite_vector
from .urdf import UrdfJoint, UrdfSource, read_urdf

__all__ = ["LoadedModel", "load_reduced_model", "load_geometry", "locked_positions"]


@dataclass(frozen=True)
class LoadedModel:
    """The reduced model of a URDF, its geometry (or None), its movable joints' URDF data
    (in the model's order), where its meshes are searched, and the parsed source."""

    model: pin.Model
    visual: pin.GeometryModel | None
    collision: pin.GeometryModel | None
    joints: list[UrdfJoint]
    package_dirs: list[str]
    source: UrdfSource


def load_reduced_model(
    path_or_xml: str | Path,
    *,
    package_dirs: Sequence[str | Path] | None,
    locked_joints: Sequence[str] | Mapping[str, float],
    gravity: np.ndarray,
    armature: Any,
    geometry: bool,
) -> LoadedModel:
    """The reduced model of a URDF file or text (see :meth:`Robot.from_urdf`); ``geometry``:
    load the visual and collision models too."""
    source = read_urdf(path_or_xml)
    where = str(source.path) if source.path is not None else "the URDF string"
    if not any(joint.type != "fixed" for joint in source.joints.values()):
        raise RobotModelError(
            f"{where} has no movable joint "
            f"({plural(len(source.joints), 'joint')}, all fixed); lagcons needs a "
            "fixed-base arm with at least one revolute/prismatic/continuous joint",
            value=where,
            valid="a URDF with at least one revolute, prismatic or continuous joint",
        )
    try:
        if source.path is not None:
            full_model = pin.buildModelFromUrdf(str(source.path))
        else:
            full_model = pin.buildModelFromXML(source.xml)
    except Exception as exc:  # pinocchio raises bare RuntimeError/ValueError
        raise URDFParseError(
            f"Pinocchio cannot build a model from {where}: {exc}",
            value=str(exc),
            valid="a valid URDF",
        ) from None
    if package_dirs is None:
        dirs = [] if source.path is None else [str(p) for p in source.path.parents[:3]]
    else:
        dirs = [str(Path(p).expanduser()) for p in package_dirs]
    names = list(full_model.names[1:])
    with blame("locked_joints"):
        locked = locked_positions(full_model, locked_joints, names)
        if locked and len(locked) == len(names):
            raise InvalidArgumentError(
                f"locked_joints locks every joint of {where} ({', '.join(names)}); leave at "
                "least one free",
                value=sorted(locked),
                valid=f"a proper subset of {names}",
            )
    for joint_name in names:
        if source.joints[joint_name].mimic and joint_name not in locked:
            raise UnsupportedJointError(
                f"joint '{joint_name}' in {where} is a mimic joint; lagcons needs every joint "
                "independently actuated: lock it with locked_joints (or remove its <mimic>)",
                value=joint_name,
                valid="joints without <mimic>, or mimic joints listed in locked_joints",
            )
    visual, collision = None, None
    if geometry:
        visual, collision = load_geometry(full_model, source, dirs, where)
    if locked:
        reference = pin.neutral(full_model)
        for joint_name, position in locked.items():
            joint = full_model.joints[full_model.getJointId(joint_name)]
            if joint.nq == 2:
                reference[joint.idx_q : joint.idx_q + 2] = (
                    math.cos(position),
                    math.sin(position),
                )
            else:
                reference[joint.idx_q] = position
        ids = [full_model.getJointId(n) for n in locked]
        if visual is not None and collision is not None:
            model, (visual, collision) = pin.buildReducedModel(
                full_model, [visual, collision], ids, reference
            )
        else:
            model = pin.buildReducedModel(full_model, ids, reference)
    else:
        model = full_model
    model.gravity.linear = np.asarray(gravity, dtype=float)
    joints = [source.joints[n] for n in model.names[1:]]
    if armature is not None:
        with blame("armature"):
            rotor = finite_vector(
                armature,
                "armature",
                model.nv,
                "kg m^2",
                f": one rotor inertia per joint ({', '.join(model.names[1:])}), or a scalar",
            )
            if np.any(rotor < 0):
                raise InvalidArgumentError(
                    f"armature={rotor.tolist()} has negative entries",
                    value=rotor,
                    valid=">= 0 [kg m^2]",
                )
        model.armature = rotor
    return LoadedModel(model, visual, collision, joints, dirs, source)


def load_geometry(
    model: pin.Model, source: UrdfSource, dirs: list[str], where: str
) -> tuple[pin.GeometryModel | None, pin.GeometryModel | None]:
    models = []
    try:
        for kind in (pin.GeometryType.VISUAL, pin.GeometryType.COLLISION):
            if source.path is not None:
                models.append(
                    pin.buildGeomFromUrdf(model, str(source.path), kind, package_dirs=dirs)
                )
            else:
                models.append(
                    pin.buildGeomFromUrdfString(model, source.xml, kind, package_dirs=dirs)
                )
    except Exception as exc:  # a missing mesh: dynamics stay usable
        warnings.warn(
            f"{where}: geometry not loaded ({exc}); visual_model and collision_model are "
            f"None. Pass package_dirs (searched: {dirs}) to draw the robot.",
            UserWarning,
            stacklevel=4,
        )
        return None, None
    return models[0], models[1]


def locked_positions(
    model: pin.Model, locked_joints: Sequence[str] | Mapping[str, float], names: list[str]
) -> dict[str, float]:
    if isinstance(locked_joints, str):
        locked_joints = (locked_joints,)
    if isinstance(locked_joints, Mapping):
        items = list(locked_joints.items())
    else:
        items = [(n, 0.0) for n in locked_joints]
    locked: dict[str, float] = {}
    for joint_name, position in items:
        if joint_name not in names:
            raise JointNotFoundError(
                f"locked joint '{joint_name}' is not a joint of the model; its joints: "
                f"{', '.join(names)}",
                value=joint_name,
                valid=names,
            )
        try:
            if isinstance(position, (bool, str, bytes)):
                raise TypeError(position)
            value = float(position)
        except (TypeError, ValueError):
            raise InvalidArgumentError(
                f"locked joint '{joint_name}': position {position!r} is not a number",
                value=position,
                valid="a position in rad or m",
            ) from None
        if not math.isfinite(value):
            raise InvalidArgumentError(
                f"locked joint '{joint_name}': position {value} is not finite",
                value=value,
                valid="a finite position in rad or m",
            )
        locked[joint_name] = value
    return locked
