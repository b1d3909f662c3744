"""Duck-typed stand-ins for lagcons.Robot and Trajectory, for the playback tests only.

The lead swaps these for the real classes at merge; playback.py does not import this file.
"""

from __future__ import annotations

import os
import sysconfig
import tempfile
from types import SimpleNamespace

import numpy as np
import pinocchio as pin

ROBOTS_DIR = os.path.join(
    sysconfig.get_paths()["purelib"], "cmeel.prefix", "share", "example-robot-data", "robots"
)
PACKAGE_DIR = os.path.dirname(os.path.dirname(ROBOTS_DIR))  # package:// URIs resolve here
UR_URDF = {
    name: os.path.join(ROBOTS_DIR, "ur_description", "urdf", f"{name}_robot.urdf")
    for name in ("ur3", "ur5", "ur10")
}

TWO_LINK_URDF = """<?xml version="1.0"?>
<robot name="two_link">
  <link name="base"><visual><geometry><box size="0.2 0.2 0.1"/></geometry></visual></link>
  <link name="link1">
    <inertial><origin xyz="0.5 0 0"/><mass value="1"/>
      <inertia ixx="0.01" iyy="0.12" izz="0.12" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.5 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.04" length="1.0"/></geometry></visual>
  </link>
  <link name="link2">
    <inertial><origin xyz="0.6 0 0"/><mass value="2"/>
      <inertia ixx="0.01" iyy="0.25" izz="0.25" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.4 0 0"/><geometry><box size="0.8 0.06 0.06"/></geometry></visual>
  </link>
  <link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="link1"/>
    <origin xyz="0 0 0.05"/><axis xyz="0 1 0"/>
    <limit lower="-6" upper="6" effort="100" velocity="10"/>
  </joint>
  <joint name="j2" type="revolute"><parent link="link1"/><child link="link2"/>
    <origin xyz="1 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-6" upper="6" effort="100" velocity="10"/>
  </joint>
  <joint name="tip_joint" type="fixed"><parent link="link2"/><child link="tip"/>
    <origin xyz="0.8 0 0"/></joint>
</robot>
"""


class FakeRobot:
    """The attributes playback uses of lagcons.Robot."""

    def __init__(self, name: str, model, visual_model, collision_model) -> None:
        self.name = name
        self.model = model
        self.dof = model.nv
        self.visual_model = visual_model
        self.collision_model = collision_model

    def to_pinocchio_q(self, q: np.ndarray) -> np.ndarray:
        """(m,) -> (nq,); these models have nq == nv."""
        return np.asarray(q, dtype=float)


def two_link(name: str = "two_link", *, geometry: bool = True) -> FakeRobot:
    """The planar 2-link arm (joint axes along y); without geometry it has no visual model."""
    with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as fh:
        fh.write(TWO_LINK_URDF)
    try:
        model, collision, visual = pin.buildModelsFromUrdf(fh.name)
    finally:
        os.unlink(fh.name)
    if not geometry:
        return FakeRobot(name, model, None, None)
    return FakeRobot(name, model, visual, collision)


def ur(kind: str = "ur5", name: str | None = None) -> FakeRobot:
    """A UR arm from example-robot-data, with its DAE visual meshes."""
    model, collision, visual = pin.buildModelsFromUrdf(UR_URDF[kind], PACKAGE_DIR)
    return FakeRobot(name or kind, model, visual, collision)


#: three graphs on 6 robots (edge (i, j): i receives from j)
GRAPH_EDGES = (
    [(1, 0), (2, 1), (0, 2)],  # a cycle 0 -> 1 -> 2 -> 0
    [(3, 2), (2, 3), (4, 3)],  # a bidirectional pair 2 <-> 3, and 3 -> 4
    [(5, 4), (0, 5), (1, 5), (4, 0)],
)


def adjacency(n: int, graphs=GRAPH_EDGES) -> np.ndarray:
    """(K, n, n) adjacency matrices of ``graphs``, edges with an index >= n dropped."""
    adj = np.zeros((len(graphs), n, n))
    for k, edges in enumerate(graphs):
        for i, j in edges:
            if i < n and j < n:
                adj[k, i, j] = 1.0
    return adj


def trajectory(n: int, m: int, *, duration: float = 6.0, dt: float = 0.01, period: float = 2.0):
    """q = a sin(w t + phase); the graph switches 0, 1, 2, 0, ... every ``period`` s."""
    t = np.arange(int(round(duration / dt)) + 1) * dt
    phase = np.arange(n)[:, None] * 0.7 + np.arange(m)[None, :] * 0.3
    q = 0.6 * np.sin(1.3 * t[:, None, None] + phase[None])
    q[:, :, 0] -= 0.9  # the 2-link arms lean up (rotation about +y)
    graph_index = (np.floor(t / period + 1e-9).astype(int)) % len(GRAPH_EDGES)
    return SimpleNamespace(
        t=t,
        q=q,
        graph_index=graph_index,
        graph_adjacency=adjacency(n),
        robot_names=np.array([f"r{i}" for i in range(n)]),
    )


def active_edges(traj, time: float) -> set[tuple[int, int]]:
    """Edges (i, j) of the graph holding at ``time`` [s] (sample at or before)."""
    k = int(np.searchsorted(traj.t, time + 1e-9, side="right") - 1)
    a = traj.graph_adjacency[traj.graph_index[k]]
    return {(int(i), int(j)) for i, j in zip(*np.nonzero(a > 0), strict=False) if i != j}
