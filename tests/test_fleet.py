"""The fleet API (issue 19): batched physics equal to Pinocchio called robot by robot, on
both physics (numpy, compiled), for fleets of one model, of several, and of different dof."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import lagcons
from lagcons import kernel

PHYSICS = ["numpy", pytest.param("compiled", marks=pytest.mark.skipif(
    not kernel.available(), reason=kernel.missing() or "built"))]  # fmt: skip
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@pytest.fixture(scope="module")
def arms():
    ur5 = lagcons.Robot.from_example_robot_data("ur5", load_geometry=False)
    panda = lagcons.Robot.from_example_robot_data("panda", load_geometry=False)
    return {"ur5": ur5, "panda": panda}


def _robots(kind, arms, fleet):
    from test_simulator import _modified_arm

    if kind == "ur5":
        return [arms["ur5"], arms["ur5"].with_parameters_scaled(seed=1), arms["ur5"]]
    if kind == "panda":
        return [arms["panda"]] * 2
    if kind == "mixed":  # the 2-link arms with friction, armature, a continuous joint
        return [
            fleet[0],
            _modified_arm(1, "damped", damping=0.3, friction=0.2),
            _modified_arm(3, "continuous", continuous=True),
            _modified_arm(4, "armature", armature=0.05),
        ]
    return [arms["panda"], arms["ur5"], fleet[2]]  # dofs 7, 6, 2


def _placements(n):
    out = np.tile(np.eye(4), (n, 1, 1))
    for i in range(n):
        c, s = np.cos(0.7 * i), np.sin(0.7 * i)
        out[i, :3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
        out[i, :3, 3] = [i, -0.5 * i, 0.1]
    return out


@pytest.mark.parametrize("physics", PHYSICS)
@pytest.mark.parametrize("kind", ["ur5", "panda", "mixed", "different-dof"])
def test_batched_physics_equals_pinocchio_robot_by_robot(arms, fleet, kind, physics):
    """M, M^-1 b, g, C v, friction, inverse and forward dynamics, the kinetic energy,
    Y theta and Y^T s of the Slotine-Li regressor, frame placements, Jacobians and J' v of
    every robot equal Pinocchio's (and Robot's) per-robot answers; padded entries are 0."""
    robots = _robots(kind, arms, fleet)
    n = len(robots)
    f = lagcons.Fleet(robots, physics=physics, base_placements=_placements(n))
    assert f.physics == physics and f.uniform == (kind != "different-dof")
    rng = np.random.default_rng(3)
    q, v, zeta, zd, a, b, s = (rng.uniform(-1, 1, (n, f.m)) * f.mask for _ in range(7))
    theta = rng.uniform(-1, 1, f.n_theta)
    M, g, Cv = f.mass_matrix(q), f.gravity(q), f.coriolis(q, v)
    sol, fr = f.mass_solve(q, b), f.friction(v)
    tau_id, acc = f.inverse_dynamics(q, v, a), f.forward_dynamics(q, v, b)
    energy = f.kinetic_energy(q, v)
    y_theta, y_s = f.slotine_li(q, v, zeta, zd, theta, s)
    only_theta = f.slotine_li(q, v, zeta, zd, theta, None)
    frames = [r.model.frames[r.model.nframes - 1].name for r in robots]
    T, J = f.frame_placements(q, frames), f.frame_jacobians(q, frames)
    bias = f.frame_bias_accelerations(q, v, frames)
    for i, r in enumerate(robots):
        d = r.dof
        qi, vi = q[i, :d], v[i, :d]
        Mi = r.mass_matrix(qi)
        rtol = dict(rtol=1e-11, atol=1e-11)
        np.testing.assert_allclose(M[i, :d, :d], Mi, **rtol)
        np.testing.assert_allclose(g[i, :d], r.gravity_torque(qi), **rtol)
        np.testing.assert_allclose(Cv[i, :d], r.coriolis_matrix(qi, vi) @ vi, **rtol)
        np.testing.assert_allclose(sol[i, :d], np.linalg.solve(Mi, b[i, :d]), **rtol)
        np.testing.assert_allclose(fr[i, :d], r.friction_torque(vi), **rtol)
        np.testing.assert_allclose(tau_id[i, :d], r.inverse_dynamics(qi, vi, a[i, :d]), **rtol)
        np.testing.assert_allclose(acc[i, :d], r.forward_dynamics(qi, vi, b[i, :d]), **rtol)
        np.testing.assert_allclose(energy[i], 0.5 * vi @ Mi @ vi, **rtol)
        Y = r.regressor(qi, vi, zeta[i, :d], zd[i, :d])
        th = f.theta_of(theta, i)
        np.testing.assert_allclose(y_theta[i, :d], Y @ th, **rtol)
        np.testing.assert_allclose(f.theta_of(y_s, i), Y.T @ s[i, :d], **rtol)
        np.testing.assert_array_equal(only_theta[0], y_theta)
        assert only_theta[1] is None
        # frames: Pinocchio's, moved by the base placement
        fid = r.model.getFrameId(frames[i])
        qp = r.to_pinocchio_q(qi)
        data = r.model.createData()
        pin.framesForwardKinematics(r.model, data, qp)
        np.testing.assert_allclose(T[i], _placements(n)[i] @ data.oMf[fid].homogeneous, **rtol)
        R = _placements(n)[i, :3, :3]
        Jl = pin.computeFrameJacobian(r.model, data, qp, fid, LWA)
        np.testing.assert_allclose(J[i, :3, :d], R @ Jl[:3], **rtol)
        np.testing.assert_allclose(J[i, 3:, :d], R @ Jl[3:], **rtol)
        pin.forwardKinematics(r.model, data, qp, vi, np.zeros(d))
        acc_f = pin.getFrameClassicalAcceleration(r.model, data, fid, LWA).vector
        np.testing.assert_allclose(bias[i, :3], R @ acc_f[:3], **rtol)
        for arr in (M[i, d:], M[i, :, d:], g[i, d:], acc[i, d:], y_theta[i, d:], J[i, :, d:]):
            assert not np.any(arr)


@pytest.mark.parametrize("physics", PHYSICS)
def test_frame_jacobians_are_the_derivative_of_the_placements(arms, fleet, physics):
    """The world-frame Jacobian's linear rows are d p / d q of the frame's world position
    (central differences), placements applied: an independent check of both."""
    robots = _robots("different-dof", arms, fleet)
    f = lagcons.Fleet(robots, physics=physics, base_placements=_placements(3))
    q = np.random.default_rng(4).uniform(-1, 1, (3, f.m)) * f.mask
    frames = [r.model.frames[r.model.nframes - 1].name for r in robots]
    J = f.frame_jacobians(q, frames)
    h = 1e-6
    for c in range(f.m):
        dq = np.zeros_like(q)
        dq[:, c] = h
        dp = (f.frame_placements(q + dq, frames) - f.frame_placements(q - dq, frames))[:, :3, 3]
        np.testing.assert_allclose(J[:, :3, c] * f.mask[:, c : c + 1], dp / (2 * h), atol=1e-8)


def test_fleet_layout_and_bad_inputs(arms, fleet):
    """The padded layout (dofs, mask, theta offsets) and one-line errors for an empty
    fleet, a non-robot, an unknown physics, bad placements, an unknown frame."""
    f = lagcons.Fleet([arms["panda"], fleet[0]], physics="numpy")
    assert (f.m, f.dofs.tolist(), f.uniform) == (7, [7, 2], False)
    assert f.mask.sum(axis=1).tolist() == [7, 2]
    assert f.theta_offsets.tolist() == [0, arms["panda"].n_parameters, f.n_theta]
    assert repr(f) == "Fleet(2 robots, dof=[7, 2], physics='numpy')"
    with pytest.raises(lagcons.InvalidArgumentError, match="the fleet is empty"):
        lagcons.Fleet([])
    with pytest.raises(lagcons.InvalidArgumentError, match=r"robots\[1\] is a str"):
        lagcons.Fleet([fleet[0], "arm"])
    with pytest.raises(lagcons.InvalidArgumentError, match="physics='gpu' is not one of"):
        lagcons.Fleet(fleet, physics="gpu")
    with pytest.raises(lagcons.ShapeError, match="base_placements"):
        lagcons.Fleet(fleet, base_placements=np.eye(4))
    with pytest.raises(lagcons.JointNotFoundError, match="robot 1 .*no frame 'tool0'; its frames"):
        f.frame_placements(np.zeros((2, 7)), ["panda_hand", "tool0"])
    with pytest.raises(lagcons.ShapeError, match=r"q0 has shape \(2, 2\)"):
        f.joint_array(np.zeros((2, 2)), "q0")


def test_different_dof_fleets_are_refused_by_joint_space_laws(arms, fleet, paper_topology):
    """A fleet of different dof is one line naming every robot's dof for a joint-space law."""
    robots = [arms["ur5"], fleet[0]]
    ctrl = lagcons.DynamicFeedbackConsensus(3.0, 30.0, 6.0)
    graph = lagcons.Digraph.from_edges(2, [(0, 1), (1, 0)])
    with pytest.raises(lagcons.DofMismatchError, match=r"0: ur5 \(6\), 1: arm0 \(2\)"):
        lagcons.simulate(robots, ctrl, graph, np.zeros((2, 6)), t_final=0.01, dt=0.001)
