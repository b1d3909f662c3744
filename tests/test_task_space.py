"""Task-space consensus (issue 21): the damped pseudo-inverse, the Jacobian's rate, the two
task-space laws on identical and unlike robots, formations, leaders, their paths and their
bad inputs."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import lagcons
from lagcons import kernel
from lagcons.control.task_space import FrameKinematics, damped_pinv
from lagcons.motions import Circle, Hold
from law_scenarios import assert_runs_equal


def test_the_damped_pseudo_inverse_is_exact_when_well_conditioned_and_bounded_when_not():
    """damped_pinv is the Moore-Penrose inverse where every sigma >= sigma_0; below, its gain
    along a direction of singular value sigma is sigma / (sigma^2 + lambda_0^2 (1 -
    sigma^2 / sigma_0^2)), at most 1 / lambda_0 and 0 at sigma = 0, continuous at sigma_0."""
    rng = np.random.default_rng(0)
    J = rng.normal(size=(3, 7))
    np.testing.assert_allclose(damped_pinv(J, 0.05, 0.02), np.linalg.pinv(J), atol=1e-12)
    U, _, Vt = np.linalg.svd(rng.normal(size=(3, 3)))
    sigmas = np.concatenate([[0.0, 1e-9], np.linspace(1e-4, 0.2, 400)])
    gains = []
    for sigma in sigmas:
        Js = U @ np.diag([1.0, 0.5, sigma]) @ Vt
        gains.append(np.linalg.norm(damped_pinv(Js, 0.05, 0.02) @ U[:, 2]))
    lam2 = np.where(sigmas < 0.05, 0.02**2 * (1 - sigmas**2 / 0.05**2), 0.0)
    np.testing.assert_allclose(gains, sigmas / (sigmas**2 + lam2), atol=1e-9)
    assert max(gains) <= 1 / 0.02 and gains[0] < 1e-9
    below, above = (U @ np.diag([1.0, 0.5, s]) @ Vt for s in (0.05 - 1e-9, 0.05 + 1e-9))
    assert np.abs(damped_pinv(below, 0.05, 0.02) - damped_pinv(above, 0.05, 0.02)).max() < 1e-6
    stack = np.stack([J[:, :3], Js])
    np.testing.assert_allclose(damped_pinv(stack, 0.05, 0.02)[1], damped_pinv(Js, 0.05, 0.02))


def test_the_jacobian_rate_along_another_velocity_is_the_positions_hessian():
    """J'(q, v) zeta = (b(v + zeta) - b(v - zeta)) / 4 (b the frame's acceleration at zero
    joint acceleration) equals d/dh J(q + h v) zeta by finite differences, on a UR5."""
    ur5 = lagcons.Robot.from_example_robot_data("ur5", load_geometry=False)
    kin = FrameKinematics(ur5, "tool0", np.eye(4))
    rng = np.random.default_rng(1)
    q, v, zeta = rng.uniform(-1, 1, (3, 6))
    polar = 0.25 * (kin.bias(q, v + zeta)[:3] - kin.bias(q, v - zeta)[:3])
    h = 1e-6
    numeric = (kin.jacobian(q + h * v)[:3] @ zeta - kin.jacobian(q - h * v)[:3] @ zeta) / (2 * h)
    np.testing.assert_allclose(polar, numeric, atol=1e-8)


@pytest.fixture(scope="module")
def twins():
    """Three copies of one horizontal paper arm with a tip frame (1 m along link 2)."""
    arm = lagcons.load_paper_fleet(plane="horizontal")[0].with_frame("tip", "link2", [1.0, 0, 0])
    return [arm] * 3


RING = lagcons.Digraph.from_edges(3, [(0, 1), (1, 2), (2, 0)])
Q0 = np.array([[0.5, 1.0], [-0.5, 0.8], [0.0, 1.2]])
LAWS = {"dynamic": lambda: lagcons.TaskSpaceDynamicFeedback(3.0, 30.0, 6.0, "tip")}


@pytest.mark.slow
def test_identical_arms_that_agree_on_their_tips_agree_on_their_joints(twins):
    """Identical arms on one base with the same elbow sign have one-to-one kinematics: the
    adaptive task-space law brings the tips together, hence the joints too (to 1e-6 rad),
    and its V_i never increases (V' = -s^T K s)."""
    law = LAWS["dynamic"]()
    traj = lagcons.simulate(
        twins, law, RING, Q0, t_final=12.0, dt=0.005, record_every=20, progress=False
    )
    assert traj.agreement_space == "task" and traj.error_unit == "m"
    assert traj.agreement_error()[-1] < 1e-6
    assert np.ptp(traj.q[-1], axis=0).max() < 1e-6 and np.abs(traj.v[-1]).max() < 1e-6
    assert np.all(traj.q[:, :, 1] > 0)  # the elbows never flipped
    V = traj.lyapunov().sum(axis=1)
    assert np.all(np.diff(V) <= 1e-9 * V[0])


def test_the_jacobian_transpose_pd_brings_the_tips_together(twins):
    """The baseline (J^T PD, no gravity in the arms' plane) reaches tip agreement; with a
    stiff spring one arm may end with its elbow mirrored (task agreement does not fix the
    joints when the path leaves the one-to-one region)."""
    traj = lagcons.simulate(
        twins,
        lagcons.TaskSpacePD(50.0, 10.0, "tip"),
        RING,
        Q0,
        t_final=12.0,
        dt=0.005,
        record_every=20,
        progress=False,
    )
    assert traj.agreement_error()[-1] < 1e-6 and np.abs(traj.v[-1]).max() < 1e-5


def test_task_offsets_with_shifted_bases_give_the_shifted_run(twins):
    """Arms whose bases are translated by d_i, agreeing on p_i - d_i, run exactly as the
    same arms on one base agreeing on p_i: same joints (1e-12), tips shifted by d_i."""
    d = np.array([[0.0, 0.0, 0.0], [2.5, -1.0, 0.0], [-1.5, 2.0, 0.3]])
    bases = np.tile(np.eye(4), (3, 1, 1))
    bases[:, :3, 3] = d
    kw = dict(t_final=1.0, dt=0.005, progress=False)
    law = lagcons.TaskSpaceDynamicFeedback(3.0, 30.0, 6.0, "tip", offsets=d)
    shifted = lagcons.simulate(lagcons.Fleet(twins, base_placements=bases), law, RING, Q0, **kw)
    plain = lagcons.simulate(
        twins, lagcons.TaskSpaceDynamicFeedback(3.0, 30.0, 6.0, "tip"), RING, Q0, **kw
    )
    for name in ("q", "v", "tau", "x"):
        np.testing.assert_allclose(getattr(shifted, name), getattr(plain, name), rtol=0, atol=1e-11)
    np.testing.assert_allclose(shifted.outputs["p"], plain.outputs["p"] + d, atol=1e-12)
    np.testing.assert_allclose(shifted.agreement_error(), plain.agreement_error(), atol=1e-12)


@pytest.mark.slow
def test_a_task_space_leader_at_rest_is_reached(twins):
    """A leader at rest at p_0 (in the arms' plane) brings every tip to p_0 + d_i."""
    p0 = np.array([1.2, 0.9, 0.4])
    d = np.array([[0.0, 0.0, 0.0], [0.1, -0.1, 0.0], [-0.1, 0.1, 0.0]])
    topo = lagcons.with_leader(RING, receivers=[0, 1, 2])
    law = lagcons.TaskSpaceDynamicFeedback(3.0, 30.0, 6.0, "tip", offsets=d)
    traj = lagcons.simulate(
        twins,
        law,
        topo,
        Q0,
        t_final=15.0,
        dt=0.005,
        record_every=20,
        leader=lagcons.Leader(Hold(p0)),
        progress=False,
    )
    np.testing.assert_allclose(traj.outputs["p"][-1], p0 + d, atol=1e-5)
    assert traj.tracking_error()[-1] < 1e-5
    summary = lagcons.summarize(traj)
    assert summary["error_unit"] == "m" and summary["final_tracking_error"] < 1e-5
    assert "final tracking error (leader: rest)" in lagcons.format_summary(summary)


@pytest.mark.slow
def test_the_task_space_tracking_law_follows_a_constant_velocity_leader_exactly(twins):
    """A leader moving at constant velocity in the arms' plane: the task-space tracking law
    (known model) converges to zero error, the task-space dynamic feedback settles at a lag."""
    p0, v0 = np.array([1.2, 0.9, 0.4]), np.array([0.02, -0.01, 0.0])
    topo = lagcons.with_leader(
        lagcons.Digraph.from_edges(3, [(0, 1), (1, 0), (1, 2), (2, 1)]), [0, 1, 2]
    )
    theta = [np.array(r.parameters) for r in twins]
    leader = lagcons.Leader(lagcons.motions.ConstantVelocity(p0, v0))
    kw = dict(t_final=12.0, dt=0.005, record_every=20, leader=leader, progress=False)
    track = lagcons.TaskSpaceTracking(
        3.0, 30.0, 0.0, "tip", beta=0.1, boundary_layer=0.01, theta_hat0=theta
    )
    traj = lagcons.simulate(twins, track, topo, Q0, **kw)
    err = traj.tracking_error()
    assert err[-1] < 1e-6 and err[-1] < 1e-4 * err[0]
    np.testing.assert_allclose(traj.state("v_hat")[-1], np.tile(v0, (3, 1)), atol=1e-8)
    lagging = lagcons.TaskSpaceDynamicFeedback(3.0, 30.0, 0.0, "tip", theta_hat0=theta)
    assert lagcons.simulate(twins, lagging, topo, Q0, **kw).tracking_error()[-1] > 5e-3


@pytest.fixture(scope="module")
def unlike():
    """A UR5, a panda (fingers locked) and a paper arm with a tip: 6, 7 and 2 joints."""
    ur5 = lagcons.Robot.from_example_robot_data("ur5", load_geometry=False)
    panda = lagcons.Robot.from_example_robot_data("panda", load_geometry=False)
    arm = lagcons.load_paper_fleet()[1].with_frame("tip", "link2", [1.0, 0, 0])
    bases = np.tile(np.eye(4), (3, 1, 1))
    bases[:, :3, 3] = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.2, 0.0]]
    return lagcons.Fleet([ur5, panda, arm], base_placements=bases, physics="numpy")


def _unlike_q0():
    q0 = np.zeros((3, 7))
    q0[0, :6] = [0.3, -1.2, 1.5, -1.0, -1.5, 0.0]
    q0[1, :7] = [0.0, -0.4, 0.0, -2.2, 0.0, 1.8, 0.8]
    q0[2, :2] = [0.4, 0.9]
    return q0


@pytest.mark.parametrize(
    "make",
    [
        lambda: lagcons.TaskSpaceDynamicFeedback(
            2.0,
            10.0,
            1.0,
            ["tool0", "panda_hand", "tip"],
            offsets=[[0, 0, 0], [0.5, 0, 0], [0, 0.6, 0]],
        ),
        lambda: lagcons.TaskSpaceTracking(
            2.0, 10.0, 1.0, ["tool0", "panda_hand", "tip"], beta=0.5, boundary_layer=0.05
        ),
        lambda: lagcons.TaskSpacePD(100.0, 10.0, ["tool0", "panda_hand", "tip"]),
        lambda: lagcons.TaskSpacePD(
            100.0, 10.0, ["tool0", "panda_hand", "tip"], orientation=True, Kr=5.0
        ),
    ],
    ids=["dynamic", "tracking", "pd", "pd-orientation"],
)
def test_unlike_robots_agree_on_every_path(unlike, make):
    """A UR5, a panda and a planar arm in one fleet: the fleet form of each task-space law
    records its per-robot definition's run to 1e-12 relative (switching, delays, and a
    circling leader where the law takes one)."""
    law = make()
    g = [lagcons.Digraph.from_edges(3, [(0, 1), (1, 2)]), lagcons.Digraph.from_edges(3, [(2, 0)])]
    topo = lagcons.SwitchingTopology(g, [0.0215], [0, 1])
    kw: dict = dict(t_final=0.04, dt=0.001, delays=0.01, progress=False)
    if not getattr(law, "orientation", False):
        topo = lagcons.with_leader(topo, receivers=[0])
        kw["leader"] = lagcons.Leader(Circle([0.3, 0.3, 0.6], 0.1, 4.0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", lagcons.AssumptionWarning)  # the tracking law's
        fast = lagcons.simulate(unlike, law, topo, _unlike_q0(), **kw)
        ref = lagcons.simulate(unlike, law, topo, _unlike_q0(), backend="per_robot", **kw)
    assert fast.settings["backend"] == "numpy" and ref.settings["backend"] == "per_robot"
    assert_runs_equal(fast, ref)
    assert np.abs(fast.q[:, 2, 2:]).max() == 0.0  # the planar arm's padded joints stay 0


def test_bad_task_space_inputs_are_one_line(unlike, twins):
    """An unknown frame (its robot's frames listed), offsets of the wrong shape, damping
    above the threshold, orientation with a leader, the compiled backend: one line each."""
    run = dict(t_final=0.004, dt=0.002, progress=False)
    hand = lagcons.TaskSpacePD(1.0, 1.0, ["tool0", "hand", "tip"])
    flat = lagcons.TaskSpacePD(1.0, 1.0, "tip", offsets=np.zeros((3, 2)))
    turning = lagcons.TaskSpacePD(1.0, 1.0, "tip", orientation=True, Kr=1.0)
    still = lagcons.Leader(Hold([1.0, 1.0, 0.4]))
    led = lagcons.with_leader(RING, [0])
    pd = lagcons.TaskSpacePD(1.0, 1.0, "tip")
    cases = [
        (
            lambda: lagcons.simulate(unlike, hand, RING, _unlike_q0(), **run),
            lagcons.JointNotFoundError,
            "robot 1 \\(panda\\) has no frame 'hand'; its frames: .*panda_hand",
        ),
        (
            lambda: lagcons.simulate(twins, flat, RING, Q0, **run),
            lagcons.ControllerError,
            r"offsets has shape \(3, 2\); expected \(3, 3\)",
        ),
        (
            lambda: lagcons.TaskSpaceDynamicFeedback(3.0, 30.0, 6.0, "tip", pinv_damping=0.2),
            lagcons.ControllerError,
            "pinv_damping = 0.2 exceeds pinv_threshold = 0.05",
        ),
        (
            lambda: lagcons.simulate(twins, turning, led, Q0, leader=still, **run),
            lagcons.ControllerError,
            "a leader prescribes a position only",
        ),
        (
            lambda: lagcons.simulate(twins, pd, RING, Q0, backend="compiled", **run),
            lagcons.InvalidArgumentError,
            "no C.. form of TaskSpacePD yet",
        ),
        (
            lambda: twins[0].with_frame("tip2", "link9", [0, 0, 0]),
            lagcons.JointNotFoundError,
            "has no frame 'link9'",
        ),
    ]
    for call, error, message in cases:
        with pytest.raises(error, match=message) as info:
            call()
        assert "\n" not in str(info.value), str(info.value)


def test_the_joint_space_laws_still_refuse_unlike_robots(unlike):
    """The paper's law on robots of different dof is refused as before (task-space laws
    declare mixed_dof; joint-space laws do not)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(lagcons.DofMismatchError, match="same number of joints"):
            lagcons.simulate(
                unlike,
                lagcons.DynamicFeedbackConsensus(3.0, 30.0, 6.0),
                RING,
                _unlike_q0(),
                t_final=0.01,
                dt=0.002,
                progress=False,
            )


@pytest.mark.skipif(not kernel.available(), reason=kernel.missing() or "built")
def test_the_fleet_form_on_compiled_physics_equals_the_definition(unlike):
    """The adaptive task-space law's fleet form on the compiled kernel's frame kinematics
    (C++) records the per-robot definition's run (Pinocchio in Python) to 1e-12."""
    fleet = lagcons.Fleet(unlike.robots, base_placements=unlike.base_placements, physics="compiled")
    law = lagcons.TaskSpaceDynamicFeedback(2.0, 10.0, 1.0, ["tool0", "panda_hand", "tip"])
    kw = dict(t_final=0.03, dt=0.001, progress=False)
    fast = lagcons.simulate(fleet, law, RING, _unlike_q0(), **kw)
    ref = lagcons.simulate(unlike, law, RING, _unlike_q0(), backend="per_robot", **kw)
    assert_runs_equal(fast, ref)


@pytest.mark.slow
def test_the_run_figures_of_a_task_space_run_are_in_metres(twins, tmp_path):
    """save_run_figures on a task-space run with a leader: the convergence figure's error is
    the tips' distance [m] with the tracking error beside it, the positions figure plots
    p_i - d_i per axis with the leader dashed, the graph figure draws the leader as L."""
    import matplotlib

    matplotlib.use("Agg")
    from lagcons.viz import plots

    topo = lagcons.with_leader(RING, receivers=[0])
    law = lagcons.TaskSpaceDynamicFeedback(3.0, 30.0, 6.0, "tip")
    traj = lagcons.simulate(
        twins,
        law,
        topo,
        Q0,
        t_final=0.5,
        dt=0.005,
        progress=False,
        leader=lagcons.Leader(Circle([1.2, 0.9, 0.4], 0.1, 4.0)),
    )
    fig = plots.plot_convergence(traj)
    ax = fig.axes[0]
    assert "[m]" in ax.get_ylabel()
    labels = [line.get_label() for line in ax.get_lines()]
    assert "tracking error (from the leader)" in labels and "$10^{-3}$ m" in labels
    np.testing.assert_allclose(ax.get_lines()[0].get_ydata(), traj.agreement_error())
    fig = plots.plot_positions(traj)
    assert [a.get_ylabel() for a in fig.axes[:3]] == [f"${c}$ of $p_i - d_i$ [m]" for c in "xyz"]
    assert any(line.get_label() == "leader" for line in fig.axes[0].get_lines())
    fig = plots.plot_graphs(traj)
    assert "L" in [text.get_text() for text in fig.axes[0].texts]
    assert len(plots.save_run_figures(traj, tmp_path / "figs")) == 4
