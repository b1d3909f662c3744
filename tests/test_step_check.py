"""The step-doubling estimate (lagcons.sim.step_check): on a linear closed loop whose RK4
error constant is known in closed form, in summaries, the scenario key and the CLI."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
from scipy.linalg import expm

import lagcons
from lagcons.sim.step_check import STEP_TOLERANCE, StepErrorWarning, check_step

MASS = 1.0  # [kg]
KP, KD = 4.0, 1.0  # [N/m], [N s/m]
SLIDER = f"""<robot name="slider">
  <link name="base"/>
  <link name="cart">
    <inertial><origin xyz="0 0 0"/><mass value="{MASS}"/>
      <inertia ixx="1e-3" iyy="1e-3" izz="1e-3" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="x" type="prismatic"><parent link="base"/><child link="cart"/>
    <axis xyz="1 0 0"/><limit lower="-10" upper="10" effort="100" velocity="10"/></joint>
</robot>"""
Q0 = np.array([[1.0], [-0.5]])  # [m]


@pytest.fixture(scope="module")
def sliders() -> list[lagcons.Robot]:
    """Two 1 kg carts on prismatic joints without gravity: under PD consensus a linear loop."""
    return [
        lagcons.Robot.from_urdf(SLIDER, name=f"cart{i}", gravity=(0, 0, 0), load_geometry=False)
        for i in range(2)
    ]


def _linear_loop() -> np.ndarray:
    """A of x' = A x, x = (q_0, q_1, v_0, v_1): m q'' = -Kd q' - Kp L q on the graph 0 <-> 1."""
    lap = np.array([[1.0, -1.0], [-1.0, 1.0]])
    return np.block([[np.zeros((2, 2)), np.eye(2)], [-KP * lap / MASS, -KD * np.eye(2) / MASS]])


def _run(sliders: list[lagcons.Robot], dt: float, t_final: float, **kw: object) -> object:
    graph = lagcons.Digraph.from_edges(2, [(0, 1), (1, 0)])
    return check_step(
        sliders,
        lagcons.PDConsensus(KP, KD),
        graph,
        Q0,
        t_final=t_final,
        dt=dt,
        backend="numpy",
        **kw,  # type: ignore[arg-type]
    )


def test_estimate_matches_the_rk4_error_constant_of_a_linear_loop(sliders):
    """max |q(h) - q(h/2)| equals (15/16) h^4 max_t |t/120 [A^5 e^(At) x0]_q| (RK4's error)."""
    A = _linear_loop()
    x0 = np.concatenate([Q0[:, 0], np.zeros(2)])
    h, t_final = 0.05, 4.0
    check = _run(sliders, h, t_final, warn=False)
    # RK4's one-step map is the 4th-degree Taylor polynomial of e^(Ah): after t/h steps its
    # error is -(t h^4 / 120) A^5 e^(At) x0 to leading order
    ts = np.arange(0.0, t_final + 1e-9, h)
    lead = np.array(
        [abs(t / 120 * (np.linalg.matrix_power(A, 5) @ expm(A * t) @ x0)[:2]).max() for t in ts]
    )
    predicted = (1 - 1 / 16) * h**4 * lead.max()
    assert check.max_q_difference == pytest.approx(predicted, rel=0.05)
    assert check.at_time == pytest.approx(ts[lead.argmax()], abs=2 * h)
    assert check.error_estimate == pytest.approx(h**4 * lead.max(), rel=0.05)


def test_estimate_falls_like_dt_to_the_fourth(sliders):
    """Halving dt divides the step-doubling difference by ~16 (RK4 is 4th order)."""
    coarse = _run(sliders, 0.05, 4.0, warn=False)
    fine = _run(sliders, 0.025, 4.0, warn=False)
    assert coarse.max_q_difference / fine.max_q_difference == pytest.approx(16.0, rel=0.1)


def test_a_leading_window_and_a_given_trajectory(sliders):
    """window limits both runs to [0, window]; a given trajectory is compared, not rerun."""
    graph = lagcons.Digraph.from_edges(2, [(0, 1), (1, 0)])
    ctrl = lagcons.PDConsensus(KP, KD)
    traj = lagcons.simulate(sliders, ctrl, graph, Q0, t_final=4.0, dt=0.05, progress=False)
    whole = _run(sliders, 0.05, 4.0, warn=False)
    given = check_step(
        sliders, ctrl, graph, Q0, t_final=4.0, dt=0.05, trajectory=traj, warn=False, window=1.0
    )
    assert given.window == 1.0 and not given.whole_run and whole.whole_run
    assert given.at_time <= 1.0 + 1e-12
    assert given.max_q_difference <= whole.max_q_difference
    with pytest.raises(lagcons.InvalidArgumentError, match="dt = 0.05 s, not dt = 0.1 s"):
        check_step(sliders, ctrl, graph, Q0, t_final=4.0, dt=0.1, trajectory=traj)
    with pytest.raises(lagcons.InvalidArgumentError, match="window = -1"):
        check_step(sliders, ctrl, graph, Q0, t_final=4.0, dt=0.05, window=-1.0)


def test_a_coarse_step_warns_and_names_a_finer_one(sliders):
    """Above the tolerance: a StepErrorWarning with the difference and a step that would do."""
    with pytest.warns(StepErrorWarning, match=r"try dt <= [0-9.e-]+ s") as caught:
        check = _run(sliders, 0.2, 4.0)
    assert not check.ok and check.max_q_difference > STEP_TOLERANCE
    assert check.suggested_dt is not None and check.suggested_dt < 0.2
    assert f"{check.max_q_difference:.3g}" in str(caught[0].message)
    # the suggested step meets the tolerance here (the loop is in RK4's asymptotic range)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert _run(sliders, check.suggested_dt, 4.0).ok


def test_summary_carries_the_check_and_both_headline_numbers(sliders):
    """summarize(step_check=) adds the difference and each headline number at dt and dt/2."""
    graph = lagcons.Digraph.from_edges(2, [(0, 1), (1, 0)])
    traj = lagcons.simulate(
        sliders, lagcons.PDConsensus(KP, KD), graph, Q0, t_final=4.0, dt=0.05, progress=False
    )
    check = _run(sliders, 0.05, 4.0, warn=False)
    summary = lagcons.summarize(traj, step_check=check)
    json.dumps(summary)  # JSON-compatible
    got = summary["step_check"]
    assert got["max_q_difference"] == check.max_q_difference and got["dt_half"] == 0.025
    a, b = got["headline"]["final_consensus_error"]
    assert a == pytest.approx(float(traj.consensus_error()[-1]))
    assert math.isclose(a, b, rel_tol=1e-3)
    text = lagcons.format_summary(summary)
    assert "step check: max abs(q(dt) - q(dt/2))" in text and "dt vs dt/2" in text
    assert "step_check" not in lagcons.summarize(traj)


def test_scenario_key_check_step(scenario_file):
    """check_step = true / a window is read; other values are refused naming the key."""
    from conftest import SHORT_SCENARIO

    assert lagcons.load_scenario(scenario_file()).check_step is False

    def with_key(value: str) -> lagcons.Scenario:
        text = SHORT_SCENARIO.replace('name = "short"', f'name = "short"\ncheck_step = {value}')
        return lagcons.load_scenario(scenario_file(text))

    assert with_key("true").check_step is True
    assert with_key("0.5").check_step == 0.5
    with pytest.raises(lagcons.ScenarioError, match="check_step.*'yes' is not true, false"):
        with_key('"yes"')
    with pytest.raises(lagcons.ScenarioError, match="check_step.*-1.0 is not true, false"):
        with_key("-1.0")


def test_cli_run_check_step_writes_it_into_the_summary(scenario_file, tmp_path, capsys):
    """lagcons run --check-step adds step_check to summary.json and summary.txt."""
    from lagcons.cli import main

    out = tmp_path / "out"
    assert main(["run", str(scenario_file()), "--out", str(out), "--quiet", "--check-step"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["step_check"]["whole_run"] is True
    assert summary["step_check"]["dt"] == 0.005
    assert "dt vs dt/2" in (out / "summary.txt").read_text()
    assert (
        main(
            [
                "run",
                str(scenario_file()),
                "--out",
                str(tmp_path / "w"),
                "--quiet",
                "--check-step",
                "0.3",
            ]
        )
        == 0
    )
    check = json.loads((tmp_path / "w" / "summary.json").read_text())["step_check"]
    assert check["window"] == 0.3 and check["whole_run"] is False
