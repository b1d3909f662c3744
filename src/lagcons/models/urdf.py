"""Reading and checking a URDF's text before Pinocchio sees it.

Pinocchio's parser accepts joint types lagcons cannot use (floating, planar)
and ignores ``<mimic>`` tags; it also reports missing limits as zeros. This
module parses the XML itself, refuses what is unsupported with an error that
names the joint, and keeps the per-joint data (limits, damping, friction) as
the URDF states it (``inf`` where a limit is absent).

It also refuses degenerate input before Pinocchio (which reports it poorly or
not at all) sees it, naming the file, the element and the value: an empty or
non-UTF-8 file, a directory, a number that is not finite (origins, axes,
masses, inertias, limits, damping, friction), a movable joint with a zero
axis, ``lower > upper``, negative velocity or effort limits, negative damping
or friction.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from .._validation import plural
from ..errors import (
    InvalidArgumentError,
    RobotFileNotFoundError,
    RobotModelError,
    UnsupportedJointError,
    URDFParseError,
)

__all__ = ["SUPPORTED_JOINT_TYPES", "UrdfJoint", "UrdfSource", "read_urdf"]

SUPPORTED_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed")
_URDF_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")


@dataclass(frozen=True)
class UrdfJoint:
    """One joint as written in the URDF.

    Limits are in rad (or m), rad/s (or m/s) and N m (or N); absent limits are
    ``-inf``/``inf``. ``damping`` [N m s/rad] and ``friction`` (Coulomb) [N m]
    are 0 when absent. ``mimic`` says whether the joint has a ``<mimic>`` tag
    (lagcons refuses such a joint unless it is locked). ``axis`` is the
    ``<axis xyz>`` as written (URDF's default ``(1, 0, 0)`` when absent).
    """

    name: str
    type: str
    child: str
    lower: float
    upper: float
    velocity: float
    effort: float
    damping: float
    friction: float
    mimic: bool = False
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)


@dataclass(frozen=True)
class UrdfSource:
    """A parsed URDF: its text, where it came from, and its joints by name."""

    xml: str
    path: Path | None
    name: str
    joints: dict[str, UrdfJoint]


def _float(
    element: ET.Element | None, attribute: str, default: float, owner: str, where: str = ""
) -> float:
    """``element.get(attribute)`` as a finite float (``default`` when absent)."""
    text = None if element is None else element.get(attribute)
    if element is None or text is None:
        return default
    (value,) = _numbers(element, attribute, 1, owner, where)
    return value


def _numbers(
    element: ET.Element, attribute: str, count: int, owner: str, where: str = ""
) -> tuple[float, ...]:
    """The ``count`` finite numbers of ``<element attribute="...">`` (space separated)."""
    text = element.get(attribute, "")
    tag = f'<{element.tag} {attribute}="{text}">'
    context = f"{owner}{f' in {where}' if where else ''}"
    try:
        values = tuple(float(part) for part in text.split())
    except ValueError:
        raise URDFParseError(
            f"{context}: {tag} is not a number"
            if count == 1
            else f"{context}: {tag} is not {count} numbers",
            value=text,
            valid="a decimal number" if count == 1 else f"{count} decimal numbers",
        ) from None
    if len(values) != count:
        raise URDFParseError(
            f"{context}: {tag} has {plural(len(values), 'number')}, expected {count}",
            value=text,
            valid=f"{count} decimal numbers",
        )
    if not all(math.isfinite(v) for v in values):
        raise URDFParseError(
            f"{context}: {tag} is not finite",
            value=text,
            valid="finite decimal numbers",
        )
    return values


def _check_origin(parent: ET.Element, owner: str, where: str) -> None:
    origin = parent.find("origin")
    if origin is None:
        return
    for attribute in ("xyz", "rpy"):
        if origin.get(attribute) is not None:
            _numbers(origin, attribute, 3, owner, where)


def _check_link(link: ET.Element, where: str) -> None:
    """Finite origins, mass and inertia of one ``<link>`` (the physics is checked later)."""
    owner = f"link '{link.get('name', '')}'"
    for child in ("visual", "collision"):
        for element in link.findall(child):
            _check_origin(element, f"{owner} <{child}>", where)
    inertial = link.find("inertial")
    if inertial is None:
        return
    _check_origin(inertial, f"{owner} <inertial>", where)
    mass = inertial.find("mass")
    if mass is not None and mass.get("value") is not None:
        _numbers(mass, "value", 1, owner, where)
    inertia = inertial.find("inertia")
    if inertia is not None:
        for attribute in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
            if inertia.get(attribute) is not None:
                _numbers(inertia, attribute, 1, owner, where)


def _read_text(path_or_xml: str | os.PathLike[str]) -> tuple[str, Path | None]:
    """The URDF text and its resolved path (None for URDF text)."""
    if not isinstance(path_or_xml, (str, os.PathLike)):
        raise InvalidArgumentError(
            f"path_or_xml is a {type(path_or_xml).__name__}, not a path nor URDF text",
            value=path_or_xml,
            valid="the path of a .urdf file, or URDF text starting with '<'",
        )
    if isinstance(path_or_xml, str) and path_or_xml.lstrip().startswith("<"):
        return path_or_xml, None
    if isinstance(path_or_xml, str) and not path_or_xml.strip():
        raise RobotFileNotFoundError(
            "the URDF path is an empty string",
            value=path_or_xml,
            valid="the path of an existing .urdf file, or URDF text starting with '<'",
        )
    path = Path(path_or_xml).expanduser()
    if path.is_dir():
        inside = sorted(p.name for p in path.glob("*.urdf"))
        hint = f"; it holds {', '.join(inside[:5])}" if inside else " (with no .urdf file in it)"
        raise RobotFileNotFoundError(
            f"URDF path '{path}' is a directory, not a file{hint}",
            value=str(path),
            valid="the path of an existing .urdf file",
        )
    if not path.is_file():
        raise RobotFileNotFoundError(
            f"URDF file '{path}' does not exist",
            value=str(path),
            valid="the path of an existing .urdf file, or URDF text starting with '<'",
        )
    path = path.resolve()
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise RobotFileNotFoundError(
            f"URDF file '{path}' cannot be read: {exc.strerror or exc}",
            value=str(path),
            valid="a readable .urdf file",
        ) from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise URDFParseError(
            f"URDF file '{path}' is not UTF-8 text: byte 0x{data[exc.start]:02x} at offset "
            f"{exc.start} (is it a binary file, such as a mesh?)",
            value=str(path),
            valid="a URDF (XML) file encoded as UTF-8",
        ) from None
    if not text.strip():
        raise URDFParseError(
            f"URDF file '{path}' is empty"
            if not text
            else f"URDF file '{path}' holds only white space",
            value=str(path),
            valid="a URDF file with a <robot> element",
        )
    return text, path


def read_urdf(path_or_xml: str | Path) -> UrdfSource:
    """Read a URDF from a file path or an XML string, and check its joints.

    Parameters
    ----------
    path_or_xml:
        A path to a ``.urdf`` file, or the URDF text itself (a string whose
        first non-blank character is ``<``).

    Raises
    ------
    RobotFileNotFoundError
        The path does not exist, is empty or is a directory.
    URDFParseError
        The file is empty or not UTF-8; the text is not well-formed XML, not a
        ``<robot>``, or has a number that is malformed or not finite.
    UnsupportedJointError
        A joint is floating, planar or of an unknown type.
    RobotModelError
        A movable joint has a zero axis, ``lower > upper``, a negative
        velocity or effort limit, or negative damping or friction.
    """
    xml, path = _read_text(path_or_xml)
    where = f"'{path}'" if path is not None else "the URDF string"
    try:
        root = ET.fromstring(xml.encode("utf-8"))
    except ET.ParseError as exc:
        raise URDFParseError(
            f"{where} is not well-formed XML: {exc}", value=str(exc), valid="well-formed URDF XML"
        ) from None
    if root.tag != "robot":
        raise URDFParseError(
            f"{where}: the root element is <{root.tag}>, not <robot>",
            value=root.tag,
            valid="robot",
        )
    for link in root.findall("link"):
        _check_link(link, where)
    joints: dict[str, UrdfJoint] = {}
    for element in root.findall("joint"):
        name = element.get("name", "")
        kind = element.get("type", "")
        if kind not in SUPPORTED_JOINT_TYPES:
            why = "a floating base" if kind == "floating" else f"type '{kind}'"
            if kind not in _URDF_JOINT_TYPES:
                why = f"unknown type '{kind}'"
            raise UnsupportedJointError(
                f"joint '{name}' in {where} has {why}; lagcons supports fixed-base chains and "
                f"trees of {', '.join(SUPPORTED_JOINT_TYPES)} joints",
                value=name,
                valid=SUPPORTED_JOINT_TYPES,
            )
        joints[name] = _read_joint(element, name, kind, where)
    return UrdfSource(xml=xml, path=path, name=root.get("name", ""), joints=joints)


def _read_joint(element: ET.Element, name: str, kind: str, where: str) -> UrdfJoint:
    """One supported ``<joint>``, its numbers checked (finite, consistent, physical)."""
    owner = f"joint '{name}'"
    _check_origin(element, owner, where)
    child = element.find("child")
    limit = element.find("limit")
    dynamics = element.find("dynamics")
    axis_element = element.find("axis")
    axis = (1.0, 0.0, 0.0)
    axis_text = None if axis_element is None else axis_element.get("xyz")
    if axis_element is not None and axis_text is not None:
        x, y, z = _numbers(axis_element, "xyz", 3, owner, where)
        axis = (x, y, z)
    if kind != "fixed" and math.hypot(*axis) < 1e-12:
        raise RobotModelError(
            f'{owner} in {where} ({kind}) has a zero axis <axis xyz="{axis_text}">: it moves '
            "nothing; give the unit vector of its rotation or translation axis",
            value=axis,
            valid="a non-zero axis, such as '0 0 1'",
        )
    bounded = kind in ("revolute", "prismatic")
    lower = _float(limit, "lower", -math.inf, owner, where) if bounded else -math.inf
    upper = _float(limit, "upper", math.inf, owner, where) if bounded else math.inf
    if lower > upper:
        raise RobotModelError(
            f"{owner} in {where}: lower limit {lower:g} > upper limit {upper:g}",
            value=(lower, upper),
            valid="lower <= upper",
        )
    joint = UrdfJoint(
        name=name,
        type=kind,
        child=child.get("link", "") if child is not None else "",
        lower=lower,
        upper=upper,
        velocity=_float(limit, "velocity", math.inf, owner, where),
        effort=_float(limit, "effort", math.inf, owner, where),
        damping=_float(dynamics, "damping", 0.0, owner, where),
        friction=_float(dynamics, "friction", 0.0, owner, where),
        mimic=element.find("mimic") is not None,
        axis=axis,
    )
    for attribute, tag, value in (
        ("velocity", "limit", joint.velocity),
        ("effort", "limit", joint.effort),
        ("damping", "dynamics", joint.damping),
        ("friction", "dynamics", joint.friction),
    ):
        if value < 0:
            raise RobotModelError(
                f'{owner} in {where}: <{tag} {attribute}="{value:g}"> is negative',
                value=value,
                valid=f"{attribute} >= 0",
            )
    return joint
