"""Topologies: right-continuous schedules, reproducible uniform random switching."""

import numpy as np
import pytest
from scipy import stats

import lagcons
from lagcons import Digraph, FixedTopology, RandomSwitching, SwitchingTopology


@pytest.fixture
def graphs():
    return lagcons.paper_graphs()


def test_fixed_topology_is_constant(graphs):
    """A fixed topology returns its graph at every time and never switches."""
    top = FixedTopology(graphs[0])
    assert top.n == 6 and top.graphs == (graphs[0],)
    assert top.graph_at(0.0) is graphs[0] and top.index_at(1e6) == 0
    assert top.switch_times(10.0).size == 0
    assert top.index_sequence(10.0).tolist() == [0]


def test_schedule_is_right_continuous(graphs):
    """sequence[k] holds on [t_k, t_{k+1}); at a switch instant the new graph holds."""
    top = SwitchingTopology(graphs, [1.0, 2.5], [2, 0, 1])
    assert [top.index_at(t) for t in (0.0, 0.999, 1.0, 2.4, 2.5, 100.0)] == [2, 2, 0, 0, 1, 1]
    assert top.graph_at(1.0) is graphs[0]
    np.testing.assert_array_equal(top.switch_times(2.5), [1.0])  # strictly before t_end
    np.testing.assert_array_equal(top.switch_times(3.0), [1.0, 2.5])
    assert top.index_sequence(2.5).tolist() == [2, 0]
    assert top.index_sequence(0.5).tolist() == [2]


def test_schedule_accepts_a_leading_zero(graphs):
    """switch_times may include t_0 = 0 when sequence has the same length."""
    a = SwitchingTopology(graphs, [0.0, 1.0], [1, 2])
    b = SwitchingTopology(graphs, [1.0], [1, 2])
    assert a.to_dict() == b.to_dict()


@pytest.mark.parametrize(
    ("times", "sequence", "match"),
    [
        ([1.0, 1.0], [0, 1, 2], r"not increasing: t_1 = 1.0 s, t_2 = 1.0 s"),
        ([2.0, 1.0], [0, 1, 2], "not increasing"),
        ([-1.0], [0, 1], r"t_1 = -1.0 s is not finite and > 0"),
        ([np.nan], [0, 1], "not finite"),
        ([1.0], [0], r"1 graph index for 1 switch instant t_1"),
        ([1.0], [0, 3], r"sequence\[1\] = 3 is not a graph index 0..2"),
        ([1.0], [0, 1.5], r"sequence\[1\] = 1.5"),
    ],
)
def test_bad_schedule_raises_topology_error(graphs, times, sequence, match):
    """Bad switch times or sequences give a TopologyError naming the entry."""
    with pytest.raises(lagcons.TopologyError, match=match):
        SwitchingTopology(graphs, times, sequence)


def test_bad_graph_lists_raise_topology_error(graphs):
    """Empty lists, non-graphs and graphs of different sizes are rejected."""
    with pytest.raises(lagcons.TopologyError, match="empty"):
        RandomSwitching([])
    with pytest.raises(lagcons.TopologyError, match=r"graphs\[1\] has 3 vertices"):
        RandomSwitching([graphs[0], Digraph.from_edges(3, [])])
    with pytest.raises(lagcons.TopologyError, match="not a lagcons.Digraph"):
        FixedTopology(np.zeros((2, 2)))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"period": 0.0}, "period = 0.0"),
        ({"period": -1}, "period = -1"),
        ({"period": float("inf")}, "period = inf"),
        ({"seed": -1}, "seed = -1"),
        ({"seed": 1.5}, "seed = 1.5"),
        ({"dwell": (0.1, 0.05)}, "T_D = 0.1 s is not < T_0 = 0.05 s"),
        ({"dwell": (0.0, 0.05)}, "dwell T_D = 0.0"),
        ({"dwell": 0.1}, "not a pair"),
    ],
)
def test_bad_random_switching_arguments(graphs, kwargs, match):
    """Each bad period, seed or dwell gives a TopologyError naming it."""
    with pytest.raises(lagcons.TopologyError, match=match):
        RandomSwitching(graphs, **kwargs)


def test_negative_time_and_bad_horizon_rejected(graphs):
    """index_at(t < 0) and t_end <= 0 raise TopologyError."""
    top = RandomSwitching(graphs)
    with pytest.raises(lagcons.TopologyError, match="negative"):
        top.index_at(-0.1)
    with pytest.raises(lagcons.TopologyError, match="t_end = 0"):
        top.switch_times(0)


def test_random_switching_is_uniform(graphs):
    """Graph indices are uniform: chi-square test on 60,000 draws with a fixed seed."""
    seq = RandomSwitching(graphs, period=0.001, seed=7).index_sequence(60.0)
    counts = np.bincount(seq, minlength=3)
    assert stats.chisquare(counts).pvalue > 1e-3
    # successive draws are independent: pairs are uniform over the 9 combinations
    pairs = np.bincount(3 * seq[:-1] + seq[1:], minlength=9)
    assert stats.chisquare(pairs).pvalue > 1e-3


def test_random_dwell_is_uniform_in_bounds(graphs):
    """With dwell=(T_D, T_0), interval lengths are uniform on [T_D, T_0) (KS test)."""
    top = RandomSwitching(graphs, seed=3, dwell=(0.02, 0.08))
    lengths = np.diff(np.concatenate(([0.0], top.switch_times(200.0))))
    assert lengths.min() >= 0.02 and lengths.max() < 0.08
    assert stats.kstest(lengths, stats.uniform(0.02, 0.06).cdf).pvalue > 1e-3


@pytest.mark.parametrize("dwell", [None, (0.01, 0.09)])
def test_random_switching_ignores_the_query_pattern(graphs, dwell):
    """Forward, backward and random queries, and any t_end, give the same schedule."""
    kw = {"period": 0.01, "seed": 11, "dwell": dwell}
    times = np.random.default_rng(0).uniform(0, 100, 500)
    forward = RandomSwitching(graphs, **kw)
    a = [forward.index_at(t) for t in np.sort(times)]
    backward = RandomSwitching(graphs, **kw)
    b = [backward.index_at(t) for t in np.sort(times)[::-1]][::-1]
    assert a == b
    # the same values from the precomputed schedule, queried on a fresh object
    fresh = RandomSwitching(graphs, **kw)
    sw = fresh.switch_times(120.0)
    seq = fresh.index_sequence(120.0)
    assert [int(seq[np.searchsorted(sw, t, side="right")]) for t in np.sort(times)] == a
    # a shorter horizon is a prefix of a longer one
    short = RandomSwitching(graphs, **kw)
    k = short.switch_times(30.0).size
    np.testing.assert_array_equal(short.switch_times(30.0), sw[:k])
    np.testing.assert_array_equal(short.index_sequence(30.0), seq[: k + 1])


def test_random_switching_is_right_continuous_at_its_switches(graphs):
    """At each switch instant the interval starting there holds; just before, the previous."""
    for dwell in (None, (0.01, 0.09)):
        top = RandomSwitching(graphs, period=0.05, seed=5, dwell=dwell)
        sw = top.switch_times(50.0)
        seq = top.index_sequence(50.0)
        for k in (0, 1, 100, 4095, 4096, len(sw) - 1):
            if k < len(sw):
                assert top.index_at(sw[k]) == seq[k + 1]
                assert top.index_at(np.nextafter(sw[k], 0)) == seq[k]


def test_fixed_period_switches_at_multiples(graphs):
    """Without dwell, the switch instants are k * period, strictly inside (0, t_end)."""
    sw = RandomSwitching(graphs, period=0.05).switch_times(20.0)
    assert sw.size == 399
    np.testing.assert_array_equal(sw, np.arange(1, 400) * 0.05)


def test_seed_changes_the_schedule_and_dwell_keeps_the_sequence(graphs):
    """Different seeds differ; the graph sequence is the same with and without dwell."""
    a = RandomSwitching(graphs, seed=0).index_sequence(10.0)
    b = RandomSwitching(graphs, seed=1).index_sequence(10.0)
    assert not np.array_equal(a, b)
    c = RandomSwitching(graphs, seed=0, dwell=(0.04, 0.06)).index_sequence(10.0)
    m = min(a.size, c.size)
    np.testing.assert_array_equal(a[:m], c[:m])


def test_large_schedules_are_vectorised(graphs):
    """60 s at 1 ms: 59,999 switches and 60,000 read-only int64 indices."""
    top = RandomSwitching(graphs, period=0.001)
    seq = top.index_sequence(60.0)
    assert seq.dtype == np.int64 and seq.shape == (60000,) and not seq.flags.writeable
    assert not top.switch_times(60.0).flags.writeable


@pytest.mark.parametrize(
    "make",
    [
        lambda g: FixedTopology(g[0]),
        lambda g: SwitchingTopology(g, [0.5, 1.0], [0, 1, 2]),
        lambda g: RandomSwitching(g, period=0.02, seed=4),
        lambda g: RandomSwitching(g, seed=4, dwell=(0.01, 0.03)),
    ],
)
def test_to_dict_round_trips_and_describe_is_one_line(graphs, make):
    """topology_from_dict(to_dict()) rebuilds the same schedule; describe() is one line."""
    top = make(graphs)
    again = lagcons.topology_from_dict(top.to_dict())
    assert type(again) is type(top) and again.graphs == top.graphs
    np.testing.assert_array_equal(again.switch_times(5.0), top.switch_times(5.0))
    np.testing.assert_array_equal(again.index_sequence(5.0), top.index_sequence(5.0))
    text = top.describe()
    assert "\n" not in text and "6 robots" in text


def test_topology_from_dict_rejects_unknown_kind():
    """An unknown kind or a missing key gives a TopologyError."""
    with pytest.raises(lagcons.TopologyError, match="unknown topology kind 'ring'"):
        lagcons.topology_from_dict({"kind": "ring"})
    g = lagcons.paper_graphs()[0].to_dict()
    with pytest.raises(lagcons.TopologyError, match="incomplete random"):
        lagcons.topology_from_dict({"kind": "random", "graphs": [g]})


# ---------------------------------------------------------------- switching bounds (issue 10)
def test_max_switches_and_min_dwell_bound_the_schedule(graphs):
    """max_switches and min_dwell bound what switch_times generates, for each topology kind."""
    fixed = FixedTopology(graphs[0])
    assert fixed.max_switches(1e12) == 0 and fixed.min_dwell() == float("inf")
    periodic = RandomSwitching(graphs, period=0.05)
    assert periodic.max_switches(1.0) >= periodic.switch_times(1.0).size == 19
    assert periodic.min_dwell() == 0.05
    dwell = RandomSwitching(graphs, dwell=(0.02, 0.08), seed=3)
    times = dwell.switch_times(10.0)
    assert dwell.max_switches(10.0) >= times.size and dwell.min_dwell() == 0.02
    assert np.diff(times).min() >= 0.02
    schedule = SwitchingTopology(graphs, [1.0, 1.5, 4.0, 4.01], [0, 1, 2, 0, 1])
    assert schedule.max_switches(4.0) == 2 and schedule.max_switches(100.0) == 4
    assert schedule.min_dwell(4.0) == pytest.approx(0.5)
    assert schedule.min_dwell() == pytest.approx(0.01)
    assert schedule.min_dwell(0.5) == float("inf")


def test_max_switches_is_o1_for_absurd_horizons(graphs):
    """The bound needs no generation: 1e300 s with a 1e-300 s period gives a number at once."""
    assert RandomSwitching(graphs, period=1e-300).max_switches(1e300) >= 10**18
    assert RandomSwitching(graphs, period=1e-9).max_switches(0.01) == pytest.approx(1e7, abs=1)


@pytest.mark.parametrize(
    ("kwargs", "t_end"),
    [({"period": 1e-9}, 1.0), ({"period": 0.05}, 1e7), ({"dwell": (0.02, 0.08)}, 1e6)],
)
def test_too_many_switches_raise_instead_of_hanging(graphs, kwargs, t_end):
    """More than MAX_SWITCHES instants: switch_times, index_sequence and the check refuse."""
    top = RandomSwitching(graphs, **kwargs)
    for call in (top.switch_times, top.index_sequence):
        with pytest.raises(lagcons.TopologyError, match="MAX_SWITCHES = 10,000,000") as info:
            call(t_end)
        assert "switch instants" in str(info.value) and "horizon of at most" in str(info.value)
    with pytest.raises(lagcons.TopologyError, match="more than lagcons generates"):
        lagcons.check_joint_connectivity(top, t_end)


def test_cap_is_a_module_constant(graphs, monkeypatch):
    """MAX_SWITCHES can be lowered; the count and a horizon that fits are in the message."""
    monkeypatch.setattr(lagcons.network.topology, "MAX_SWITCHES", 100)
    top = RandomSwitching(graphs, period=0.05)
    assert top.switch_times(5.0).size == 99
    with pytest.raises(lagcons.TopologyError, match=r"holds up to 200 switch.*at most 5 s"):
        top.switch_times(10.0)
    dwell = RandomSwitching(graphs, dwell=(0.02, 0.08))
    with pytest.raises(lagcons.TopologyError, match="holds about"):
        dwell.switch_times(10_000.0)  # caught when generation passes the cap


def test_index_at_far_in_the_future(graphs):
    """index_at(1e12) is immediate with a period and refused (not hung) with random dwell."""
    periodic = RandomSwitching(graphs, period=0.05, seed=4)
    k = 20_000_000_000_000  # the interval [k period, (k + 1) period) holds t = 1e12 + 0.025
    block = np.random.default_rng(np.random.SeedSequence(4, spawn_key=(k // 4096,)))
    assert periodic.index_at(1e12 + 0.025) == block.integers(0, 3, size=4096)[k % 4096]
    assert periodic.index_at(1.0) == periodic.index_sequence(1.01)[-1]  # near blocks still agree
    with pytest.raises(lagcons.TopologyError, match=r"about 2e\+13 switch"):
        RandomSwitching(graphs, dwell=(0.02, 0.08)).index_at(1e12)


def test_sparse_blocks_keep_the_reproducibility_contract(graphs):
    """Asking far blocks first does not change the schedule (block b depends on seed and b)."""
    a = RandomSwitching(graphs, dwell=(0.01, 0.03), seed=9)
    b = RandomSwitching(graphs, dwell=(0.01, 0.03), seed=9)
    b.index_at(150.0)  # blocks generated out of order of use
    np.testing.assert_array_equal(a.switch_times(200.0), b.switch_times(200.0))
    np.testing.assert_array_equal(a.index_sequence(200.0), b.index_sequence(200.0))
    c = RandomSwitching(graphs, period=0.01, seed=9)
    d = RandomSwitching(graphs, period=0.01, seed=9)
    d.index_at(100.0)
    np.testing.assert_array_equal(c.index_sequence(120.0), d.index_sequence(120.0))


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda g: SwitchingTopology(g, [1.0 + 1j], [0, 1]), "switch_times.*complex"),
        (lambda g: SwitchingTopology(g, ["soon"], [0, 1]), "'soon' is not a number"),
        (lambda g: RandomSwitching(g, period=True), r"period = True \(bool\)"),
        (lambda g: RandomSwitching(g, period="0.05"), r"period = '0.05' \(str\)"),
        (lambda g: RandomSwitching(g, dwell=(0.01, 1j)), "dwell T_0 = 1j"),
    ],
)
def test_non_real_topology_arguments(graphs, make, match):
    """Complex, boolean or string times and periods are refused, naming the argument."""
    with pytest.raises(lagcons.TopologyError, match=match):
        make(graphs)


def test_errors_name_their_argument(graphs):
    """Topology errors carry the argument at fault (scenario files report that key)."""
    cases = [
        (lambda: SwitchingTopology(graphs, [2.0, 1.0], [0, 1, 2]), "switch_times"),
        (lambda: SwitchingTopology(graphs, [1.0], [0, 5]), "sequence"),
        (lambda: RandomSwitching(graphs, dwell=(0.1, 0.05)), "dwell"),
        (lambda: RandomSwitching(graphs, period=-1.0), "period"),
        (lambda: RandomSwitching(graphs, seed=-2), "seed"),
        (lambda: RandomSwitching([]), "graphs"),
    ]
    for make, argument in cases:
        with pytest.raises(lagcons.TopologyError) as info:
            make()
        assert info.value.argument == argument


def test_nan_time_is_not_called_negative(graphs):
    """index_at(nan) says the time is not a number, not that it is negative."""
    with pytest.raises(lagcons.TopologyError, match="not a number >= 0"):
        RandomSwitching(graphs).index_at(float("nan"))
