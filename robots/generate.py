"""Generate the six planar two-link arms of the paper's simulations (URDF, via yourdfpy).

Arm 0 is the Slotine-Li arm (Applied Nonlinear Control, example 9.2):
m1 = 1 kg, l1 = 1 m, lc1 = 0.5 m, I1 = 0.12 kg m^2, me = 2 kg, lce = 0.6 m,
Ie = 0.25 kg m^2, delta_e = 30 deg. Arms 1..5 vary masses, lengths and
inertias within about +-30 %, so that the fleet is heterogeneous.

Geometry: the base link is a pedestal; joint1 sits on its top, joint2 at the
end of link 1 (distance l1). Both joint axes are +y (horizontal), the links
extend along +x at q = 0, so the arm moves in the x-z plane and gravity
(0, 0, -9.81) acts in the plane of motion. Link 2's centre of mass is at
distance lce from joint2, at angle delta_e from the link's axis (towards +z
at q = 0). Rotational inertias are about each centre of mass; only Iyy (the
in-plane one) affects the dynamics, Ixx and Izz are chosen physically
consistent (a slender rod along x). Joints are revolute with limits
[-2 pi, 2 pi] rad (wide enough for the paper's initial positions, |q| <= 2 pi / 3),
effort 200 N m, velocity 10 rad/s, no friction.

The paper's form (``horizontal_2link_{k}.urdf``, the same table with
delta_e = 0): the classical 3-parameter arm. Both joint axes are +z
(vertical), the links extend along +x at q = 0 on a short pedestal, so the
arm moves in a horizontal plane and gravity (0, 0, -9.81) exerts no torque;
each link's centre of mass lies on the link's axis (c_y = 0), which
``lagcons.load_paper_fleet()`` declares as the structural zeros
``link1.mcy``, ``link2.mcy``: three base parameters per arm.

Run ``python robots/generate.py``: it writes ``robots/*.urdf`` (next to this
script) and identical copies in ``src/lagcons/models/robots/`` (package data), and
prints the parameter table of ``robots/README.md``.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yourdfpy as ud

HERE = Path(__file__).resolve().parent
OUTPUT_DIRS = (HERE, HERE.parent / "src" / "lagcons" / "models" / "robots")

LINK_RADIUS = 0.03  # m, visual only
PEDESTAL_SIDE = 0.12  # m, visual only
ARM_OFFSET_Y = 0.1  # m: the arm moves in front of its pedestal


@dataclass(frozen=True)
class ArmParameters:
    """Parameters of one planar two-link arm (SI units, angles in degrees)."""

    m1: float  # link 1 mass [kg]
    l1: float  # link 1 length [m]
    lc1: float  # joint1 -> link 1 centre of mass [m]
    i1: float  # link 1 inertia about its centre of mass, about the joint axis [kg m^2]
    me: float  # link 2 (with end effector) mass [kg]
    l2: float  # link 2 length, visual only [m]
    lce: float  # joint2 -> link 2 centre of mass [m]
    ie: float  # link 2 inertia about its centre of mass, about the joint axis [kg m^2]
    delta_e: float  # angle of link 2's centre of mass from its axis [deg]


ARMS = (
    ArmParameters(
        m1=1.00, l1=1.00, lc1=0.50, i1=0.12, me=2.0, l2=1.00, lce=0.60, ie=0.25, delta_e=30
    ),
    ArmParameters(
        m1=1.20, l1=0.90, lc1=0.45, i1=0.10, me=1.6, l2=0.90, lce=0.55, ie=0.21, delta_e=25
    ),
    ArmParameters(
        m1=0.80, l1=1.10, lc1=0.60, i1=0.15, me=2.4, l2=1.10, lce=0.70, ie=0.30, delta_e=35
    ),
    ArmParameters(
        m1=1.10, l1=1.20, lc1=0.55, i1=0.14, me=1.8, l2=0.80, lce=0.50, ie=0.20, delta_e=20
    ),
    ArmParameters(
        m1=0.90, l1=0.80, lc1=0.40, i1=0.09, me=2.5, l2=1.00, lce=0.65, ie=0.32, delta_e=38
    ),
    ArmParameters(
        m1=1.30, l1=1.05, lc1=0.50, i1=0.16, me=1.5, l2=1.20, lce=0.75, ie=0.28, delta_e=30
    ),
)


HORIZONTAL_PEDESTAL = 0.3  # m, visual only: the horizontal arms' pedestal height
HORIZONTAL_RADIUS = 0.05  # m, visual only: thicker links, readable from a fleet-wide camera


def file_name(index: int, plane: str = "vertical") -> str:
    """File name of arm ``index`` (0-based) in the ``"vertical"`` or ``"horizontal"`` set."""
    return f"{'planar' if plane == 'vertical' else 'horizontal'}_2link_{index}.urdf"


def _pose(xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)) -> np.ndarray:
    """A 4x4 homogeneous transform from a translation [m] and roll-pitch-yaw [rad]."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    out = np.eye(4)
    out[:3, :3] = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    out[:3, 3] = xyz
    return out


def _material(name: str, rgba) -> ud.Material:
    return ud.Material(name=name, color=ud.Color(rgba=np.array(rgba, dtype=float)))


def _rod_along_x(
    name: str, length: float, material: ud.Material, radius: float = LINK_RADIUS
) -> ud.Visual:
    """A cylinder from x = 0 to x = length (a cylinder's own axis is z)."""
    return ud.Visual(
        name=name,
        origin=_pose((length / 2, 0, 0), (0, math.pi / 2, 0)),
        geometry=ud.Geometry(cylinder=ud.Cylinder(radius=radius, length=length)),
        material=material,
    )


def _hub(name: str, material: ud.Material) -> ud.Visual:
    """A short cylinder along the joint axis (y)."""
    return ud.Visual(
        name=name,
        origin=_pose(rpy=(math.pi / 2, 0, 0)),
        geometry=ud.Geometry(
            cylinder=ud.Cylinder(radius=1.6 * LINK_RADIUS, length=4 * LINK_RADIUS)
        ),
        material=material,
    )


def _rod_inertia(mass: float, inertia_in_plane: float, com: tuple) -> ud.Inertial:
    """Inertia about the centre of mass: Iyy (in-plane) as given, a slender rod along x."""
    tensor = np.diag([0.05 * inertia_in_plane, inertia_in_plane, inertia_in_plane])
    return ud.Inertial(origin=_pose(com), mass=mass, inertia=tensor)


def build(index: int, arm: ArmParameters) -> ud.URDF:
    """The URDF of one arm."""
    grey = _material("grey", (0.6, 0.6, 0.62, 1.0))
    blue = _material("blue", (0.2, 0.4, 0.8, 1.0))
    orange = _material("orange", (0.95, 0.55, 0.15, 1.0))
    height = arm.l1 + arm.l2 + 0.2  # pedestal tall enough for the arm to hang down
    base = ud.Link(
        name="base_link",
        visuals=[
            ud.Visual(
                name="pedestal",
                origin=_pose((0, 0, height / 2)),
                geometry=ud.Geometry(
                    box=ud.Box(size=np.array([PEDESTAL_SIDE, PEDESTAL_SIDE, height]))
                ),
                material=grey,
            ),
            ud.Visual(
                name="shoulder_mount",
                origin=_pose((0, ARM_OFFSET_Y / 2, height), (math.pi / 2, 0, 0)),
                geometry=ud.Geometry(cylinder=ud.Cylinder(radius=LINK_RADIUS, length=ARM_OFFSET_Y)),
                material=grey,
            ),
        ],
    )
    delta = math.radians(arm.delta_e)
    link1 = ud.Link(
        name="link1",
        inertial=_rod_inertia(arm.m1, arm.i1, (arm.lc1, 0.0, 0.0)),
        visuals=[_hub("hub1", grey), _rod_along_x("rod1", arm.l1, blue)],
    )
    com2 = (arm.lce * math.cos(delta), 0.0, arm.lce * math.sin(delta))
    link2 = ud.Link(
        name="link2",
        inertial=_rod_inertia(arm.me, arm.ie, com2),
        visuals=[
            _hub("hub2", grey),
            _rod_along_x("rod2", arm.l2, orange),
            ud.Visual(
                name="end_effector",
                origin=_pose(com2),
                geometry=ud.Geometry(sphere=ud.Sphere(radius=2.2 * LINK_RADIUS)),
                material=orange,
            ),
        ],
    )
    limit = ud.Limit(effort=200.0, velocity=10.0, lower=-2 * math.pi, upper=2 * math.pi)
    axis = np.array([0.0, 1.0, 0.0])
    joints = [
        ud.Joint(
            name="joint1",
            type="revolute",
            parent="base_link",
            child="link1",
            origin=_pose((0, ARM_OFFSET_Y, height)),
            axis=axis,
            limit=limit,
        ),
        ud.Joint(
            name="joint2",
            type="revolute",
            parent="link1",
            child="link2",
            origin=_pose((arm.l1, 0, 0)),
            axis=axis,
            limit=limit,
        ),
    ]
    robot = ud.Robot(name=f"planar_2link_{index}", links=[base, link1, link2], joints=joints)
    return ud.URDF(robot=robot, build_scene_graph=False, load_meshes=False)


def build_horizontal(index: int, arm: ArmParameters) -> ud.URDF:
    """The URDF of one arm in the paper's form: horizontal plane, centres of mass on the axes."""
    grey = _material("grey", (0.6, 0.6, 0.62, 1.0))
    blue = _material("blue", (0.2, 0.4, 0.8, 1.0))
    orange = _material("orange", (0.95, 0.55, 0.15, 1.0))
    height = HORIZONTAL_PEDESTAL
    base = ud.Link(
        name="base_link",
        visuals=[
            ud.Visual(
                name="pedestal",
                origin=_pose((0, 0, height / 2)),
                geometry=ud.Geometry(
                    box=ud.Box(size=np.array([PEDESTAL_SIDE, PEDESTAL_SIDE, height]))
                ),
                material=grey,
            )
        ],
    )

    def hub(name: str) -> ud.Visual:
        return ud.Visual(
            name=name,
            geometry=ud.Geometry(
                cylinder=ud.Cylinder(radius=1.6 * HORIZONTAL_RADIUS, length=3 * HORIZONTAL_RADIUS)
            ),
            material=grey,
        )

    link1 = ud.Link(
        name="link1",
        inertial=_rod_inertia(arm.m1, arm.i1, (arm.lc1, 0.0, 0.0)),
        visuals=[hub("hub1"), _rod_along_x("rod1", arm.l1, blue, HORIZONTAL_RADIUS)],
    )
    com2 = (arm.lce, 0.0, 0.0)
    link2 = ud.Link(
        name="link2",
        inertial=_rod_inertia(arm.me, arm.ie, com2),
        visuals=[
            hub("hub2"),
            _rod_along_x("rod2", arm.l2, orange, HORIZONTAL_RADIUS),
            ud.Visual(
                name="end_effector",
                origin=_pose(com2),
                geometry=ud.Geometry(sphere=ud.Sphere(radius=1.8 * HORIZONTAL_RADIUS)),
                material=orange,
            ),
        ],
    )
    limit = ud.Limit(effort=200.0, velocity=10.0, lower=-2 * math.pi, upper=2 * math.pi)
    axis = np.array([0.0, 0.0, 1.0])
    joints = [
        ud.Joint(
            name="joint1",
            type="revolute",
            parent="base_link",
            child="link1",
            origin=_pose((0, 0, height + 2 * HORIZONTAL_RADIUS)),
            axis=axis,
            limit=limit,
        ),
        ud.Joint(
            name="joint2",
            type="revolute",
            parent="link1",
            child="link2",
            origin=_pose((arm.l1, 0, 0)),
            axis=axis,
            limit=limit,
        ),
    ]
    robot = ud.Robot(name=f"horizontal_2link_{index}", links=[base, link1, link2], joints=joints)
    return ud.URDF(robot=robot, build_scene_graph=False, load_meshes=False)


def urdf_text(index: int, arm: ArmParameters, plane: str = "vertical") -> str:
    """The indented URDF text of one arm (``plane`` "vertical" or "horizontal"), as written."""
    urdf = build(index, arm) if plane == "vertical" else build_horizontal(index, arm)
    tree = ET.fromstring(urdf.write_xml_string())
    ET.indent(tree, space="  ")
    return '<?xml version="1.0"?>\n' + ET.tostring(tree, encoding="unicode") + "\n"


def table() -> str:
    """The Markdown parameter table of robots/README.md."""
    head = (
        "| file | m1 [kg] | l1 [m] | lc1 [m] | I1 [kg m^2] | me [kg] | l2 [m] | lce [m] "
        "| Ie [kg m^2] | delta_e [deg] |"
    )
    rows = [head, "|" + "---|" * 10]
    for k, a in enumerate(ARMS):
        values = (a.m1, a.l1, a.lc1, a.i1, a.me, a.l2, a.lce, a.ie, a.delta_e)
        rows.append(f"| `{file_name(k)}` | " + " | ".join(f"{x:g}" for x in values) + " |")
    return "\n".join(rows)


def main() -> None:
    """Write every arm's URDF into each output directory and print the table."""
    for k, arm in enumerate(ARMS):
        for plane in ("vertical", "horizontal"):
            text = urdf_text(k, arm, plane)
            for folder in OUTPUT_DIRS:
                folder.mkdir(parents=True, exist_ok=True)
                (folder / file_name(k, plane)).write_text(text)
    print(table())


if __name__ == "__main__":
    main()
