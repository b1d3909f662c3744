"""Reading and checking a URDF's text before Pinocchio sees it.

Pinocchio's parser accepts joint types lagcons cannot use (floating, planar)
and ignores ``<mimic>`` tags; it also reports missing limits as zeros. This
module parses the XML itself, refuses what is unsupported with an error that
names the joint, and keeps the per-joint data (limits, damping, friction) as
the URDF states it (``inf`` where a limit is absent).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from ..errors import RobotFileNotFoundError, UnsupportedJointError, URDFParseError

__all__ = ["SUPPORTED_JOINT_TYPES", "UrdfJoint", "UrdfSource", "read_urdf"]

SUPPORTED_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed")
_URDF_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")


@dataclass(frozen=True)
class UrdfJoint:
    """One joint as written in the URDF.

    Limits are in rad (or m), rad/s (or m/s) and N m (or N); absent limits are
    ``-inf``/``inf``. ``damping`` [N m s/rad] and ``friction`` (Coulomb) [N m]
    are 0 when absent. ``mimic`` says whether the joint has a ``<mimic>`` tag
    (lagcons refuses such a joint unless it is locked).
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


@dataclass(frozen=True)
class UrdfSource:
    """A parsed URDF: its text, where it came from, and its joints by name."""

    xml: str
    path: Path | None
    name: str
    joints: dict[str, UrdfJoint]


def _float(element: ET.Element | None, attribute: str, default: float, joint: str) -> float:
    text = None if element is None else element.get(attribute)
    if element is None or text is None:
        return default
    try:
        return float(text)
    except ValueError:
        raise URDFParseError(
            f"joint '{joint}': <{element.tag} {attribute}=\"{text}\"> is not a number",
            value=text,
            valid="a decimal number",
        ) from None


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
        The path does not exist.
    URDFParseError
        The text is not well-formed XML, or not a ``<robot>``.
    UnsupportedJointError
        A joint is floating, planar or of an unknown type.
    """
    path: Path | None
    if isinstance(path_or_xml, str) and path_or_xml.lstrip().startswith("<"):
        xml, path = path_or_xml, None
    else:
        path = Path(path_or_xml).expanduser()
        if not path.is_file():
            raise RobotFileNotFoundError(
                f"URDF file '{path}' does not exist",
                value=str(path),
                valid="the path of an existing .urdf file, or URDF text starting with '<'",
            )
        path = path.resolve()
        xml = path.read_text(encoding="utf-8", errors="replace")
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
        child = element.find("child")
        limit = element.find("limit")
        dynamics = element.find("dynamics")
        bounded = kind in ("revolute", "prismatic")
        joints[name] = UrdfJoint(
            name=name,
            type=kind,
            child=child.get("link", "") if child is not None else "",
            lower=_float(limit, "lower", -math.inf, name) if bounded else -math.inf,
            upper=_float(limit, "upper", math.inf, name) if bounded else math.inf,
            velocity=_float(limit, "velocity", math.inf, name),
            effort=_float(limit, "effort", math.inf, name),
            damping=_float(dynamics, "damping", 0.0, name),
            friction=_float(dynamics, "friction", 0.0, name),
            mimic=element.find("mimic") is not None,
        )
    return UrdfSource(xml=xml, path=path, name=root.get("name", ""), joints=joints)
