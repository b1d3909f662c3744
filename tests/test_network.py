"""Networks as they are (issue 20): time-varying delays, sampled and lossy communication,
sampled-data control, each against a case whose answer is known. (That every law runs
them equally on every backend: tests/test_laws.py, the network scenarios.)"""

from __future__ import annotations

import numpy as np
import pytest

import lagcons
from lagcons import kernel
from lagcons.network.communication import (
    BernoulliLoss,
    Communication,
    GilbertElliott,
    Transmission,
)
from lagcons.network.delay_models import (
    ConstantDelay,
    FunctionDelay,
    RandomDelay,
    SinusoidalDelay,
)

BACKENDS = ["numpy", pytest.param("compiled", marks=pytest.mark.skipif(
    not kernel.available(), reason=kernel.missing() or "built"))]  # fmt: skip
Q0 = lagcons.paper_initial_positions()
MASS = """<robot name="mass"><link name="base"/><link name="cart"><inertial>
<origin xyz="0 0 0"/><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0"
izz="0.01"/></inertial></link><joint name="slide" type="prismatic"><parent link="base"/>
<child link="cart"/><axis xyz="1 0 0"/><limit lower="-10" upper="10" effort="100"
velocity="10"/></joint></robot>"""
#: an undirected ring of four: adjacency eigenvalues 2, 0, 0, -2
RING4 = [(0, 1), (1, 0), (1, 2), (2, 1), (2, 3), (3, 2), (3, 0), (0, 3)]
KP, KD = 5.0, 4.0


def _paper(**kw):
    fleet = lagcons.load_paper_fleet(plane="horizontal")
    topo = lagcons.RandomSwitching(lagcons.paper_graphs(), period=0.05, seed=0)
    ctrl = lagcons.DynamicFeedbackConsensus(3.0, 30.0, 6.0)
    options = dict(t_final=1.0, dt=0.005, progress=False)
    options.update(kw)
    return lagcons.simulate(fleet, ctrl, topo, Q0, **options)


# -- time-varying delays -----------------------------------------------------------------
@pytest.mark.parametrize("backend", BACKENDS)
def test_a_varying_model_that_is_constant_is_the_constant_path(backend):
    """A user's delay function that happens to be constant (per-edge interpolation at
    t - T(t) every stage) records the constant-delay run to 1e-12."""
    const = _paper(delays=0.3, backend=backend)
    f = FunctionDelay(lambda t: np.full(np.shape(t), 0.3), upper=0.3, rate=0.5, lower=0.3)
    varying = _paper(delays=f, backend=backend)
    for name in ("q", "v", "tau", "y", "x"):
        a, b = getattr(varying, name), getattr(const, name)
        assert np.abs(a - b).max() <= 1e-12 * np.abs(b).max(), name
    assert varying.settings["delay_model"].startswith("<lambda>(t)")


def test_delay_models_bounds_and_paths():
    """Sinusoidal and random models stay within [lower, upper] with |T'| below their rate
    bound; a random path is reproducible per seed and differs per edge."""
    t = np.linspace(0, 20, 20001)
    for model in (SinusoidalDelay(0.5, 0.3, 4.0, 1.0), RandomDelay(0.5, 0.3, 1.2, seed=3)):
        T = model(t)
        assert T.min() >= model.lower - 1e-12 and T.max() <= model.upper + 1e-12
        assert np.abs(np.diff(T) / np.diff(t)).max() <= model.rate * (1 + 1e-6)
        assert T.max() - T.min() > 0.4  # it does vary
    r = RandomDelay(0.5, 0.3, 1.2, seed=3)
    np.testing.assert_array_equal(
        r.for_edge(1, 2)(t), RandomDelay(0.5, 0.3, 1.2, 3).for_edge(1, 2)(t)
    )
    assert np.abs(r.for_edge(1, 2)(t) - r.for_edge(2, 1)(t)).max() > 0.1
    assert np.abs(r.for_edge(1, 2)(t) - RandomDelay(0.5, 0.3, 1.2, 4).for_edge(1, 2)(t)).max() > 0.1


def test_bad_delays_are_one_line_naming_the_value():
    """A negative delay, an amplitude above the mean, a rate bound >= 1 (unless reordering is
    asked for), a function outside its bounds, a delay below dt, an edge that is not one."""
    with pytest.raises(lagcons.DelayError, match=r"T = -1 must be >= 0"):
        ConstantDelay(-1.0)
    with pytest.raises(lagcons.DelayError, match=r"amplitude 0.6 s > mean 0.5 s"):
        SinusoidalDelay(0.5, 0.6, 1.0)
    with pytest.raises(lagcons.DelayError, match=r"rate \|T'\| can reach 1.88 >= 1.*out_of_order"):
        SinusoidalDelay(0.5, 0.3, 1.0)
    assert SinusoidalDelay(0.5, 0.3, 1.0, out_of_order=True).rate > 1
    with pytest.raises(lagcons.DelayError, match=r"rate \|T'\| can reach 2"):
        FunctionDelay(np.cos, upper=1.0, rate=2.0)
    bad = FunctionDelay(lambda t: 0.5 - t, upper=1.0, rate=0.9, lower=0.1)
    with pytest.raises(lagcons.DelayError, match=r"on edge \(\d, \d\) gives T\(0.5\d* s\) = -"):
        _paper(delays=bad, t_final=0.6)
    with pytest.raises(
        lagcons.DelayError, match=r"edge \(\d, \d\) can be 0.002 s.*shorter than dt"
    ):
        _paper(delays=SinusoidalDelay(0.1, 0.098, 50.0))
    with pytest.raises(lagcons.DelayError, match=r"edge \(0, 0\), which no graph of the topology"):
        _paper(delays={(0, 0): 0.1})


def _rightmost_root(m: float, kd: float, a: float, b: float, T: float) -> complex:
    """The rightmost root of m s^2 + kd s + a + b exp(-s T) = 0 (Newton from a grid of
    starting points in Re > -8, 0 <= Im <= 60: the quasi-polynomial's roots, by itself)."""
    found: list[complex] = []
    with np.errstate(all="ignore"):
        for re in np.linspace(-8, 3, 23):
            for im in np.linspace(0, 60, 61):
                s = complex(re, im)
                for _ in range(60):
                    e = np.exp(-s * T)
                    step = (m * s * s + kd * s + a + b * e) / (2 * m * s + kd - b * T * e)
                    s -= step
                    if not np.isfinite(s) or abs(step) < 1e-14 * max(1.0, abs(s)):
                        break
                if np.isfinite(s) and abs(m * s * s + kd * s + a + b * np.exp(-s * T)) < 1e-9:
                    found.append(s)
    return max(found, key=lambda z: z.real)


def _decay_rate(traj, after: float) -> float:
    """The slope of log(consensus error) through its local maxima after ``after`` [s]."""
    err, t = traj.consensus_error(), traj.t
    k = np.flatnonzero((err[1:-1] > err[:-2]) & (err[1:-1] >= err[2:])) + 1
    k = k[t[k] > after]
    return float(np.polyfit(t[k], np.log(err[k]), 1)[0])


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_linear_delayed_network_decays_at_its_rightmost_root(backend):
    """Four 1-dof masses under PD on an undirected ring with a uniform delay T: the
    disagreement mode of eigenvalue -2 obeys s^2 + Kd s + 2 Kp (1 + e^{-sT}) = 0; the
    simulated consensus error decays at the real part of its rightmost root (to 1 %),
    and the network loses stability where that root crosses the imaginary axis."""
    mass = lagcons.Robot.from_urdf(MASS, name="mass", load_geometry=False)
    ring = lagcons.Digraph.from_edges(4, RING4)
    pd = lagcons.PDConsensus(KP, KD)
    q0 = np.array([[1.0], [-0.5], [0.3], [-0.2]])
    kw = dict(dt=0.002, progress=False, backend=backend)
    for T in (0.3, 0.6):
        root = _rightmost_root(1.0, KD, 2 * KP, 2 * KP, T)
        assert root.real > -2.0  # it, not a delay-free mode (Re = -2), sets the rate
        traj = lagcons.simulate([mass] * 4, pd, ring, q0, t_final=20.0, delays=T, **kw)
        assert _decay_rate(traj, 5.0) == pytest.approx(root.real, rel=0.01)
    # the crossing: bisect T for Re(root) = 0, then simulate on both sides of it
    lo, hi = 0.6, 2.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _rightmost_root(1.0, KD, 2 * KP, 2 * KP, mid).real < 0 else (lo, mid)
    T_star = 0.5 * (lo + hi)
    stable = lagcons.simulate([mass] * 4, pd, ring, q0, t_final=40.0, delays=0.9 * T_star, **kw)
    unstable = lagcons.simulate([mass] * 4, pd, ring, q0, t_final=40.0, delays=1.1 * T_star, **kw)
    assert _decay_rate(stable, 10.0) < 0 < _decay_rate(unstable, 10.0)


# -- sampled and lossy communication ---------------------------------------------------------
@pytest.mark.parametrize("backend", BACKENDS)
def test_sampled_communication_converges_to_continuous_at_first_order(backend):
    """Transmitting every P, the run approaches the continuous one as P -> 0, the error
    halving with P (first order: a zero-order hold; measured 2.01, 2.01 from P = 10 ms,
    the same at dt/2)."""
    cont = _paper(backend=backend, dt=0.0025)
    errors = []
    for P in (0.01, 0.005, 0.0025):
        run = _paper(communication=Communication(Transmission(P)), backend=backend, dt=0.0025)
        errors.append(np.abs(run.q - cont.q).max())
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert all(1.9 < r < 2.1 for r in ratios), (errors, ratios)


@pytest.mark.parametrize("backend", BACKENDS)
def test_messages_on_the_step_grid_need_no_extra_steps(backend):
    """A period that is a multiple of dt with zero offsets and delays adds no RK4 step; an
    offset off the grid adds one cut per instant (steps counted in the settings)."""
    plain = _paper(backend=backend)
    grid = _paper(communication=Communication(Transmission(0.01)), backend=backend)
    off = _paper(communication=Communication(Transmission(0.01, offset=0.0013)), backend=backend)
    assert grid.settings["rk4_steps"] == plain.settings["rk4_steps"]
    assert off.settings["rk4_steps"] > plain.settings["rk4_steps"] + 90


@pytest.mark.parametrize("backend", BACKENDS)
def test_loss_zero_is_the_lossless_run_and_counts_follow_p(backend):
    """p = 0 records the lossless sampled run bit for bit; with p = 0.3 the messages lost on
    each edge stay within a binomial 5-sigma band and the overall rate within 3 sigma; a
    seed reproduces the drops, another seed changes them."""
    tx = Transmission(0.005)
    lossless = _paper(communication=Communication(tx), backend=backend)
    zero = _paper(communication=Communication(tx, loss=BernoulliLoss(0.0)), backend=backend)
    for name in ("q", "v", "tau", "x"):
        np.testing.assert_array_equal(getattr(zero, name), getattr(lossless, name))
    runs = [
        _paper(communication=Communication(tx, loss=BernoulliLoss(0.3, seed=s)), backend=backend)
        for s in (7, 7, 8)
    ]
    c = runs[0].settings["communication"]
    sent, lost = np.array(c["sent"]), np.array(c["lost"])
    assert sent.sum() > 500 and np.all(lost <= sent)
    active = sent > 0
    sigma = np.sqrt(sent * 0.3 * 0.7)
    assert np.all(np.abs(lost - 0.3 * sent)[active] <= 5 * sigma[active] + 1)
    assert abs(lost.sum() - 0.3 * sent.sum()) <= 3 * np.sqrt(sent.sum() * 0.21)
    assert runs[1].settings["communication"]["lost"] == c["lost"]
    np.testing.assert_array_equal(runs[0].q, runs[1].q)
    assert runs[2].settings["communication"]["lost"] != c["lost"]
    assert np.abs(runs[0].q - lossless.q).max() > 1e-6  # the losses mattered


def test_gilbert_elliott_losses_come_in_bursts():
    """The two-state channel loses its long-run rate of messages, in bursts: a loss is far
    likelier after a loss than on average."""
    ge = GilbertElliott(0.05, 0.2, loss_good=0.0, loss_bad=0.9, seed=2)
    lost = ge.lost((0, 1), 200_000)
    assert lost.mean() == pytest.approx(ge.loss_rate, abs=0.01)
    after_loss = lost[1:][lost[:-1]].mean()
    assert after_loss > 3 * lost.mean()


def test_received_holds_the_latest_message_sent():
    """The recorded 'received' value of an edge is its sender's signal at the send time of
    the latest message arrived (a zero-order hold of the delayed samples)."""
    comm = Communication(Transmission(0.02))
    run = _paper(communication=comm, delays=0.05, t_final=0.5, dt=0.0025)
    c = run.settings["communication"]
    i = next(i for i, nb in enumerate(c["in_neighbours"]) if nb)
    j = c["in_neighbours"][i][0]
    for k in range(40, run.t.size, 17):
        t = run.t[k]
        # the latest send s with s + 0.05 <= t whose edge was active at s: the last of them
        sends = [s for s in np.arange(0, t, 0.02) if s + 0.05 <= t + 1e-12]
        held = run.outputs["received"][k, i, 0]
        candidates = [run.y[np.argmin(np.abs(run.t - s)), j] for s in sends] + [run.y[0, j]]
        assert min(np.abs(held - cand).max() for cand in candidates) < 1e-12


def test_bad_communication_is_one_line_naming_the_robot_or_edge():
    """A period below dt, a probability outside [0, 1], a jitter above the period, a loss
    on an edge that is not one: one line each, naming the value."""
    with pytest.raises(lagcons.DelayError, match="robot 0 transmits every 0.001 s, less than"):
        _paper(communication=Communication(Transmission(0.001)))
    with pytest.raises(lagcons.DelayError, match=r"p = 1.5 is not a probability"):
        BernoulliLoss(1.5)
    with pytest.raises(lagcons.DelayError, match=r"jitter = 0.02 s must be >= 0 and below"):
        Transmission(0.01, jitter=0.02)
    with pytest.raises(lagcons.DelayError, match=r"loss names edge \(0, 0\)"):
        _paper(communication=Communication(Transmission(0.01), loss={(0, 0): BernoulliLoss(0.1)}))
    with pytest.raises(lagcons.DelayError, match=r"transmission lists 2 robots for a fleet of 6"):
        _paper(communication=Communication([Transmission(0.01)] * 2))


# -- sampled-data control -------------------------------------------------------------------
@pytest.mark.parametrize("backend", BACKENDS)
def test_sampled_data_control_holds_tau_and_converges_at_first_order(backend):
    """With h = dt the sampled-data run approaches the continuous one at first order in dt;
    the recorded torque is constant between samples and jumps at them."""
    errors = []
    for dt in (0.002, 0.001, 0.0005):
        cont = _paper(dt=dt, backend=backend)
        sampled = _paper(dt=dt, control_period=dt, backend=backend)
        errors.append(np.abs(sampled.q - cont.q).max())
    assert 1.8 < errors[0] / errors[1] < 2.2 and 1.8 < errors[1] / errors[2] < 2.2, errors
    held = _paper(dt=0.001, control_period=0.005, backend=backend)
    steps = np.abs(np.diff(held.tau, axis=0)).max(axis=(1, 2))  # between samples k, k + 1
    at_sample = np.isclose(np.round(held.t[1:] / 0.005) * 0.005, held.t[1:], atol=1e-9)
    at_sample[-1] = False  # t_final: the run ends there, no sample is taken
    assert steps[~at_sample].max() == 0.0 and steps[at_sample].min() > 0.0
    with pytest.raises(lagcons.InvalidArgumentError, match="control_period = 0.001 s is shorter"):
        _paper(dt=0.002, control_period=0.001)
