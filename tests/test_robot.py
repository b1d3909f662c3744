"""The robot layer: dynamics, the Slotine-Li regressor, parameterisations, bad input."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import lagcons
from lagcons import Robot

REPO = Path(__file__).resolve().parents[1]
PAPER_URDFS = sorted((REPO / "robots").glob("*.urdf"))
EXAMPLE_NAMES = ["ur3", "ur5", "ur10", "panda", "kinova", "z1", "xarm7", "so100"]
CASES = [p.name for p in PAPER_URDFS] + EXAMPLE_NAMES
_CACHE: dict[tuple, Robot] = {}


def load(case: str, **options) -> Robot:
    """Load a test robot once per option set (geometry skipped: dynamics only)."""
    key = (case, tuple(sorted(options.items())))
    if key not in _CACHE:
        if case.endswith(".urdf"):
            _CACHE[key] = Robot.from_urdf(REPO / "robots" / case, load_geometry=False, **options)
        else:
            _CACHE[key] = Robot.from_example_robot_data(case, load_geometry=False, **options)
    return _CACHE[key]


def random_state(robot: Robot, seed: int) -> tuple[np.ndarray, ...]:
    """q within the joint range, v, zeta, zeta_dot standard normal."""
    rng = np.random.default_rng(seed)
    low = np.clip(robot.lower_limits, -math.pi, math.pi)
    high = np.clip(robot.upper_limits, -math.pi, math.pi)
    q = rng.uniform(low, high)
    v, zeta, zeta_dot = rng.standard_normal((3, robot.dof))
    return q, v, zeta, zeta_dot


def pinocchio_reference(robot: Robot, q, v, zeta, zeta_dot) -> np.ndarray:
    """M zeta_dot + C(q, v) zeta + g + D v + F_c tanh(v / v_f), from Pinocchio's own calls."""
    qp = robot.to_pinocchio_q(q)
    upper = pin.crba(robot.model, robot.data, qp)  # includes the armature
    mass = np.triu(upper) + np.triu(upper, 1).T
    coriolis = pin.computeCoriolisMatrix(robot.model, robot.data, qp, v)
    gravity = pin.computeGeneralizedGravity(robot.model, robot.data, qp)
    friction = robot.damping * v + robot.coulomb_friction * np.tanh(v / robot.friction_velocity)
    return mass @ zeta_dot + coriolis @ zeta + gravity + friction


def assert_close_relative(actual, expected, rtol=1e-9):
    """Equal to rtol relative to the largest entry of expected."""
    scale = max(1.0, float(np.max(np.abs(expected))))
    assert np.max(np.abs(np.asarray(actual) - expected)) <= rtol * scale


# ---------------------------------------------------------------- properties per robot
@pytest.mark.parametrize("case", CASES)
def test_mass_matrix_symmetric_positive_definite(case):
    """M(q) is symmetric with positive eigenvalues at random states."""
    robot = load(case)
    for seed in range(3):
        mass = robot.mass_matrix(random_state(robot, seed)[0])
        assert mass.shape == (robot.dof, robot.dof)
        assert np.array_equal(mass, mass.T)
        assert np.linalg.eigvalsh(mass)[0] > 0


@pytest.mark.parametrize("case", CASES)
def test_regressor_matches_pinocchio(case):
    """Y theta equals M zeta_dot + C zeta + g (+ friction) from crba, computeCoriolisMatrix."""
    robot = load(case)
    for seed in range(3):
        state = random_state(robot, seed)
        y = robot.regressor(*state)
        assert y.shape == (robot.dof, robot.n_parameters)
        assert_close_relative(y @ robot.parameters, pinocchio_reference(robot, *state))


@pytest.mark.parametrize("case", CASES)
def test_skew_symmetry(case):
    """dM/dt - 2C is skew-symmetric, dM/dt by central differences along v."""
    robot = load(case)
    for seed in range(2):
        q, v, _, _ = random_state(robot, seed)
        h = 1e-6
        mass_dot = (robot.mass_matrix(q + h * v) - robot.mass_matrix(q - h * v)) / (2 * h)
        n = mass_dot - 2 * robot.coriolis_matrix(q, v)
        scale = max(1.0, float(np.max(np.abs(mass_dot))))
        assert np.max(np.abs(n + n.T)) < 1e-6 * scale


@pytest.mark.parametrize("case", CASES)
def test_forward_inverse_dynamics_are_inverse(case):
    """forward_dynamics(q, v, inverse_dynamics(q, v, a)) returns a."""
    robot = load(case)
    for seed in range(2):
        q, v, a, _ = random_state(robot, seed)
        tau = robot.inverse_dynamics(q, v, a)
        assert_close_relative(robot.forward_dynamics(q, v, tau), a, rtol=1e-8)
        assert_close_relative(robot._forward_dynamics_unchecked(q, v, tau), a, rtol=1e-8)


@pytest.mark.parametrize("case", CASES)
def test_base_and_full_give_same_torques(case):
    """The base and full parameterisations give identical torques, and Y_full = Y_base B."""
    base = load(case)
    full = load(case, parameterization="full")
    assert base.parameterization == "base" and full.parameterization == "full"
    assert base.n_parameters <= full.n_parameters == base.n_full_parameters
    for seed in range(2):
        state = random_state(base, seed)
        y_base, y_full = base.regressor(*state), full.regressor(*state)
        assert_close_relative(y_base @ base.parameters, y_full @ full.parameters)
        assert_close_relative(y_base @ base.full_to_base, y_full)
    assert np.allclose(base.full_to_base @ full.parameters, base.parameters)


@pytest.mark.parametrize("case", CASES)
def test_base_has_no_zero_columns(case):
    """No base-regressor column vanishes over random states; the base form has full rank."""
    robot = load(case)
    stacked = np.vstack([robot.regressor(*random_state(robot, s)) for s in range(20)])
    assert np.all(np.max(np.abs(stacked), axis=0) > 1e-12)
    assert np.linalg.matrix_rank(stacked) == robot.n_parameters


@pytest.mark.parametrize("case", CASES)
def test_unchecked_regressor_writes_out(case):
    """_regressor_unchecked with out= fills it with the same Y as regressor."""
    robot = load(case)
    state = random_state(robot, 5)
    out = np.empty((robot.dof, robot.n_parameters))
    result = robot._regressor_unchecked(*state, out=out)
    assert result is out
    assert np.array_equal(out, robot.regressor(*state))


@pytest.mark.parametrize("case", CASES)
def test_pinocchio_coordinates_round_trip(case):
    """from_pinocchio_q(to_pinocchio_q(q)) == q for q in (-pi, pi)."""
    robot = load(case)
    q = random_state(robot, 1)[0]
    q_pin = robot.to_pinocchio_q(q)
    assert q_pin.shape == (robot.model.nq,)
    assert np.allclose(robot.from_pinocchio_q(q_pin), q, atol=1e-12)


def test_continuous_joint_is_periodic():
    """Kinova's continuous joints: q and q + 2 pi give the same dynamics."""
    robot = load("kinova")
    assert robot.model.nq == 9 and robot.dof == 6 and len(robot.continuous_joints) == 3
    shift = np.zeros(robot.dof)
    shift[[robot.joint_names.index(n) for n in robot.continuous_joints]] = 2 * math.pi
    q, v, zeta, zeta_dot = random_state(robot, 3)
    assert np.allclose(robot.mass_matrix(q), robot.mass_matrix(q + shift), atol=1e-12)
    assert np.allclose(
        robot.regressor(q, v, zeta, zeta_dot),
        robot.regressor(q + shift, v, zeta, zeta_dot),
        atol=1e-10,
    )
    assert np.allclose(
        robot.forward_dynamics(q, v, zeta), robot.forward_dynamics(q + shift, v, zeta)
    )


# ---------------------------------------------------------------- paper arms, joint terms
def test_paper_arm_base_parameter_counts():
    """A planar 2R arm has 6 base parameters with gravity in its plane, 4 without."""
    vertical = Robot.from_urdf(lagcons.paper_arm_paths()[0], load_geometry=False)
    horizontal = Robot.from_urdf(
        lagcons.paper_arm_paths()[0], gravity=(0, -9.81, 0), load_geometry=False
    )
    assert (vertical.n_parameters, horizontal.n_parameters) == (6, 4)
    assert np.allclose(horizontal.gravity_torque(np.array([0.3, -1.0])), 0.0)


def test_paper_form_arm_is_the_classical_three_parameter_model():
    """The horizontal arm: 3 columns, Y theta = M zeta' + C zeta + g (Pinocchio's C), classical."""
    fleet = lagcons.load_paper_fleet(plane="horizontal")
    arm = fleet[0]
    assert arm.n_parameters == 3 and arm.structural_zeros == ("link1.mcy", "link2.mcy")
    for seed in range(4):
        q, v, zeta, zeta_dot = random_state(arm, seed)
        y = arm.regressor(q, v, zeta, zeta_dot)
        assert y.shape == (2, 3)
        expected = (
            arm.mass_matrix(q) @ zeta_dot + arm.coriolis_matrix(q, v) @ zeta + arm.gravity_torque(q)
        )
        assert_close_relative(y @ arm.parameters, expected, rtol=1e-12)
        assert_close_relative(pinocchio_reference(arm, q, v, zeta, zeta_dot), expected)
    m1, l1, lc1, i1, me, lce, ie = 1.0, 1.0, 0.5, 0.12, 2.0, 0.6, 0.25  # the Slotine-Li arm
    classical = [i1 + m1 * lc1**2 + me * l1**2, me * lce, ie + me * lce**2]
    np.testing.assert_allclose(arm.parameters, classical, rtol=1e-12)
    assert np.allclose(arm.gravity_torque(np.array([0.3, -1.0])), 0.0)


def test_same_structure_robots_share_the_base_parameters():
    """The six arms of each form (different lengths and inertias) share columns and names."""
    for plane, size in (("horizontal", 3), ("vertical", 6)):
        fleet = lagcons.load_paper_fleet(plane=plane)
        assert {r.parameter_names for r in fleet} == {fleet[0].parameter_names}
        assert all(r.n_parameters == size for r in fleet)
        assert all(np.array_equal(r.layout.columns, fleet[0].layout.columns) for r in fleet)
    ur5 = load("ur5")
    scaled = ur5.with_parameters_scaled([0.5, 2.0, 1.3, 0.7, 1.1, 0.9])
    assert scaled.parameter_names == ur5.parameter_names


def test_structural_zeros_are_checked():
    """A structural zero must name a full parameter whose model value is 0, else a clear error."""
    path = lagcons.paper_arm_paths()[0]  # link 2's centre of mass is off its axis: mcz != 0
    with pytest.raises(lagcons.InvalidArgumentError, match=r"link2.mcz = .* not a structural zero"):
        Robot.from_urdf(path, structural_zeros=["link2.mcz"], load_geometry=False)
    with pytest.raises(lagcons.InvalidArgumentError, match="'link9.m', not a full parameter"):
        Robot.from_urdf(path, structural_zeros=["link9.m"], load_geometry=False)
    with pytest.raises(lagcons.InvalidArgumentError, match="not a list"):
        Robot.from_urdf(path, structural_zeros="link2.mcy", load_geometry=False)
    with pytest.raises(lagcons.InvalidArgumentError, match="'sideways'"):
        lagcons.paper_arm_paths("sideways")  # type: ignore[arg-type]
    four = Robot.from_urdf(
        lagcons.paper_arm_paths("horizontal")[0], load_geometry=False
    )  # without the declaration link2.mcy stays a (structurally zero) base parameter
    assert four.n_parameters == 4 and "link2.mcy" in four.parameter_names


def test_slotine_li_arm_matches_its_closed_form():
    """Arm 0's M equals the Slotine-Li closed form (a1 + 2 a3 cos q2 + 2 a4 sin q2 ...)."""
    robot = load("planar_2link_0.urdf")
    m1, l1, lc1, i1, me, lce, ie, de = 1.0, 1.0, 0.5, 0.12, 2.0, 0.6, 0.25, math.radians(30)
    a1 = i1 + m1 * lc1**2 + ie + me * lce**2 + me * l1**2
    a2 = ie + me * lce**2
    a3, a4 = me * l1 * lce * math.cos(de), me * l1 * lce * math.sin(de)
    q2 = 0.7
    h12 = a2 + a3 * math.cos(q2) + a4 * math.sin(q2)
    expected = np.array([[a1 + 2 * a3 * math.cos(q2) + 2 * a4 * math.sin(q2), h12], [h12, a2]])
    assert np.allclose(robot.mass_matrix(np.array([0.4, q2])), expected, atol=1e-12)


def test_paper_fleet_and_package_copies():
    """load_paper_fleet gives six 2-DOF arms; the package URDFs equal robots/'s."""
    paths = lagcons.paper_arm_paths("horizontal") + lagcons.paper_arm_paths()
    assert [p.name for p in paths] == [p.name for p in PAPER_URDFS]
    for packaged, top in zip(paths, PAPER_URDFS, strict=True):
        assert packaged.read_bytes() == top.read_bytes()
    fleet = lagcons.load_paper_fleet()
    assert [r.dof for r in fleet] == [2] * 6
    assert all(r.joint_names == ("joint1", "joint2") for r in fleet)
    assert len({tuple(np.round(r.parameters, 9)) for r in fleet}) == 6
    assert all(r.visual_model is not None and r.visual_model.ngeoms > 0 for r in fleet)


def test_generator_output_is_current(monkeypatch):
    """robots/generate.py regenerates exactly the committed URDFs and their README table."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("generate", REPO / "robots" / "generate.py")
    generate = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "generate", generate)  # dataclasses look it up
    spec.loader.exec_module(generate)
    for k, arm in enumerate(generate.ARMS):
        for plane in ("vertical", "horizontal"):
            text = generate.urdf_text(k, arm, plane)
            assert (REPO / "robots" / generate.file_name(k, plane)).read_text() == text
    assert generate.table() in (REPO / "robots" / "README.md").read_text()


def test_joint_terms_all_and_armature():
    """joint_terms='all' with armature: identity holds and the true joint terms are recovered."""
    robot = load("ur5", joint_terms="all", armature=0.05, parameterization="full")
    assert robot.n_full_parameters == 60 + 3 * 6
    for seed in range(2):
        state = random_state(robot, seed)
        assert_close_relative(
            robot.regressor(*state) @ robot.parameters, pinocchio_reference(robot, *state)
        )
    index = robot.parameter_names.index("wrist_3_joint.armature")
    assert robot.parameters[index] == 0.05
    base = load("ur5", joint_terms="all", armature=0.05)
    state = random_state(base, 9)
    assert_close_relative(
        base.regressor(*state) @ base.parameters, pinocchio_reference(base, *state)
    )


def test_coulomb_friction_is_smooth_sign():
    """xarm7's URDF friction enters as F_c tanh(v / v_f) in inverse dynamics and regressor."""
    robot = load("xarm7")
    assert np.all(robot.coulomb_friction > 0)
    q, v, a, _ = random_state(robot, 0)
    qp = robot.to_pinocchio_q(q)
    expected = pin.rnea(robot.model, robot.data, qp, v, a) + robot.damping * v
    expected += robot.coulomb_friction * np.tanh(v / robot.friction_velocity)
    assert_close_relative(robot.inverse_dynamics(q, v, a), expected)


def test_coulomb_friction_refused_or_ignored_on_request():
    """coulomb_friction='refuse' raises naming a joint; 'ignore' warns and zeroes it."""
    with pytest.raises(lagcons.RobotModelError, match="joint1"):
        Robot.from_example_robot_data("xarm7", load_geometry=False, coulomb_friction="refuse")
    with pytest.warns(UserWarning, match="ignored"):
        robot = Robot.from_example_robot_data(
            "xarm7", load_geometry=False, coulomb_friction="ignore"
        )
    assert np.all(robot.coulomb_friction == 0)


# ---------------------------------------------------------------- uncertainty
def test_scaled_parameters_reproducible_and_consistent():
    """with_parameters_scaled: seed-reproducible, different, nominal kept, identity holds."""
    nominal = load("ur5")
    a = nominal.with_parameters_scaled(seed=3, spread=0.2)
    b = nominal.with_parameters_scaled(seed=3, spread=0.2)
    c = nominal.with_parameters_scaled(seed=4, spread=0.2)
    assert np.array_equal(a.parameters, b.parameters)
    assert not np.allclose(a.parameters, nominal.parameters)
    assert not np.allclose(a.parameters, c.parameters)
    assert np.array_equal(a.nominal_parameters, nominal.parameters)
    assert a.parameter_names == nominal.parameter_names
    masses = [a.model.inertias[j].mass / nominal.model.inertias[j].mass for j in range(1, 7)]
    assert all(0.8 <= s <= 1.2 for s in masses)
    state = random_state(a, 2)
    assert_close_relative(a.regressor(*state) @ a.parameters, pinocchio_reference(a, *state))
    doubled = nominal.with_parameters_scaled(2.0)
    assert np.allclose(doubled.parameters, 2 * nominal.parameters)


def test_min_eigenvalue_estimate():
    """mass_matrix_min_eigenvalue is positive and below M's smallest eigenvalue at q = 0."""
    robot = load("planar_2link_0.urdf")
    estimate = robot.mass_matrix_min_eigenvalue(n_samples=32, seed=1)
    assert 0 < estimate <= np.linalg.eigvalsh(robot.mass_matrix(np.zeros(2)))[0] + 1e-15


def test_arrays_handed_out_are_read_only():
    """parameters, limits and joint terms cannot be modified by callers."""
    robot = load("ur5")
    for array in (robot.parameters, robot.nominal_parameters, robot.lower_limits, robot.damping):
        with pytest.raises(ValueError):
            array[0] = 1.0


def test_limits_and_names():
    """Joint names, limits (inf where absent) and link names come from the URDF."""
    kinova = load("kinova")
    continuous = [kinova.joint_names.index(n) for n in kinova.continuous_joints]
    assert np.all(np.isinf(kinova.lower_limits[continuous]))
    panda = load("panda")
    assert panda.dof == 7 and "panda_finger_joint1" not in panda.joint_names
    assert panda.effort_limits[0] == 87.0
    arm = load("planar_2link_0.urdf")
    assert arm.link_names == ("link1", "link2")
    assert np.allclose(arm.upper_limits, 2 * math.pi)


# ---------------------------------------------------------------- bad input
ARM_XML = (REPO / "robots" / "planar_2link_0.urdf").read_text()  # the vertical Slotine-Li arm


def test_missing_file():
    """A missing URDF path raises RobotFileNotFoundError."""
    with pytest.raises(lagcons.RobotFileNotFoundError, match="does not exist"):
        Robot.from_urdf("/nonexistent/arm.urdf")


def test_malformed_xml():
    """Malformed XML raises URDFParseError."""
    with pytest.raises(lagcons.URDFParseError, match="not well-formed"):
        Robot.from_urdf("<robot name='x'><link name='a'></robot>")


def test_unknown_example_robot_lists_valid_names():
    """An unknown example-robot-data name lists the valid ones."""
    with pytest.raises(lagcons.UnknownRobotError, match="ur5") as info:
        Robot.from_example_robot_data("ur6")
    assert "panda" in info.value.valid


def test_unknown_locked_joint_lists_joints():
    """An unknown locked joint lists the model's joints."""
    with pytest.raises(lagcons.JointNotFoundError, match="joint1, joint2"):
        Robot.from_urdf(ARM_XML, locked_joints=["elbow"], load_geometry=False)


def test_locked_joint_at_position():
    """Locking joint2 at a position leaves a 1-DOF arm whose gravity torque reflects it."""
    robot = Robot.from_urdf(ARM_XML, locked_joints={"joint2": 0.5}, load_geometry=False)
    assert robot.dof == 1 and robot.joint_names == ("joint1",)
    full = load("planar_2link_0.urdf")
    assert np.isclose(
        robot.gravity_torque(np.array([0.3]))[0], full.gravity_torque(np.array([0.3, 0.5]))[0]
    )


def test_singular_inertia_names_the_link():
    """A massless, inertia-free link 2 makes M singular: the error names link2."""
    xml = ARM_XML.replace('<mass value="2.0" />', '<mass value="0.0" />')
    xml = xml.replace(
        'ixx="0.0125" ixy="0.0" ixz="0.0" iyy="0.25" iyz="0.0" izz="0.25"',
        'ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"',
    )
    assert xml != ARM_XML
    with pytest.raises(lagcons.InertiaError, match="link2"):
        Robot.from_urdf(xml, load_geometry=False)


def test_unphysical_inertia_names_the_link():
    """An inertia violating the triangle inequality is refused, naming the link."""
    xml = ARM_XML.replace('iyy="0.12" iyz="0.0" izz="0.12"', 'iyy="0.12" iyz="0.0" izz="5.0"')
    with pytest.raises(lagcons.InertiaError, match="link1"):
        Robot.from_urdf(xml, load_geometry=False)


@pytest.mark.parametrize("kind", ["floating", "planar"])
def test_unsupported_joint_type(kind):
    """A floating or planar joint is refused, naming the joint."""
    xml = ARM_XML.replace(
        '<joint name="joint2" type="revolute">', f'<joint name="joint2" type="{kind}">'
    )
    with pytest.raises(lagcons.UnsupportedJointError, match="joint2"):
        Robot.from_urdf(xml)


def test_mimic_joint_refused_unless_locked():
    """An unlocked mimic joint is refused naming it; locked, the model loads."""
    xml = ARM_XML.replace(
        '<child link="link2" />', '<child link="link2" /><mimic joint="joint1" />'
    )
    assert xml != ARM_XML
    with pytest.raises(lagcons.UnsupportedJointError, match="joint2.*mimic"):
        Robot.from_urdf(xml, load_geometry=False)
    assert Robot.from_urdf(xml, locked_joints=["joint2"], load_geometry=False).dof == 1


@pytest.mark.parametrize("method", ["mass_matrix", "gravity_torque"])
def test_wrong_shape_of_q(method):
    """q of the wrong shape raises ShapeError naming the expected shape."""
    robot = load("planar_2link_0.urdf")
    with pytest.raises(lagcons.ShapeError, match=r"expected \(2,\)"):
        getattr(robot, method)(np.zeros(3))


def test_wrong_shape_of_v():
    """v of the wrong shape in regressor raises ShapeError."""
    robot = load("planar_2link_0.urdf")
    with pytest.raises(lagcons.ShapeError, match=r"v has shape \(2, 1\)"):
        robot.regressor(np.zeros(2), np.zeros((2, 1)), np.zeros(2), np.zeros(2))


def test_bad_options():
    """An unknown parameterisation or a bad gravity vector is refused."""
    with pytest.raises(lagcons.InvalidArgumentError, match="'base', 'full'"):
        Robot.from_urdf(ARM_XML, parameterization="minimal")
    with pytest.raises(lagcons.ShapeError, match="gravity"):
        Robot.from_urdf(ARM_XML, gravity=(0, -9.81))


def test_missing_meshes_warn_and_keep_dynamics():
    """Missing meshes give a UserWarning and no geometry, but the dynamics load."""
    path, _, _ = lagcons.example_robot("ur5")
    with pytest.warns(UserWarning, match="geometry not loaded"):
        robot = Robot.from_urdf(path, package_dirs=["/nonexistent"])
    assert robot.visual_model is None and robot.collision_model is None
    assert robot.dof == 6


# ---------------------------------------------------------------- degenerate URDFs (issue 10)
FIXED_ONLY = """<robot name="statue">
  <link name="base"/>
  <link name="body">
    <inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
  </link>
  <joint name="weld" type="fixed"><parent link="base"/><child link="body"/></joint>
</robot>
"""


def write_urdf(tmp_path: Path, text: str | bytes, name: str = "arm.urdf") -> Path:
    """Write URDF text (or raw bytes) to a file in tmp_path."""
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return path


def test_urdf_with_only_fixed_joints_is_refused_naming_the_file(tmp_path):
    """A URDF without a movable joint is a RobotModelError naming the file, not an IndexError."""
    path = write_urdf(tmp_path, FIXED_ONLY)
    with pytest.raises(lagcons.RobotModelError, match="no movable joint") as info:
        Robot.from_urdf(path, load_geometry=False)
    assert str(path) in str(info.value) and "revolute/prismatic/continuous" in str(info.value)
    link_only = '<robot name="r"><link name="a"/></robot>'
    with pytest.raises(lagcons.RobotModelError, match=r"no movable joint \(0 joints"):
        Robot.from_urdf(link_only, load_geometry=False)


def test_zero_axis_is_blamed_on_the_joint_not_on_mass():
    """<axis xyz="0 0 0"> on a revolute joint names the joint and its axis."""
    xml = ARM_XML.replace('<axis xyz="0.0 1.0 0.0" />', '<axis xyz="0 0 0" />', 1)
    with pytest.raises(lagcons.RobotModelError, match="joint 'joint1'.*zero axis") as info:
        Robot.from_urdf(xml, load_geometry=False)
    assert not isinstance(info.value, lagcons.InertiaError)
    assert 'xyz="0 0 0"' in str(info.value)


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ('<axis xyz="0.0 1.0 0.0" />', '<axis xyz="0 nan 0" />', r"joint 'joint1'.*not finite"),
        ('<axis xyz="0.0 1.0 0.0" />', '<axis xyz="0 1" />', r"has 2 numbers, expected 3"),
        ('<origin xyz="1.0 0.0 0.0"', '<origin xyz="nan 0.0 0.0"', r"joint 'joint2'.*origin"),
        ('rpy="0.0 0.0 0.0" />\n    <axis', 'rpy="0 inf 0" />\n    <axis', r"joint 'joint1'.*rpy"),
        ('<mass value="2.0" />', '<mass value="nan" />', r"link 'link2'.*mass.*not finite"),
        ('ixx="0.0125"', 'ixx="inf"', r"link 'link2'.*ixx=\"inf\""),
        ('<origin xyz="0.5 0.0 0.0" rpy="0.0 0.0 0.0" />', '<origin xyz="nan 0 0" />', "link1"),
        ('upper="6.283185307179586"', 'upper="nan"', r"joint 'joint1'.*upper"),
        ('lower="-6.283185307179586"', 'lower="-inf"', r"joint 'joint1'.*lower=\"-inf\""),
        ('velocity="10.0"', 'velocity="abc"', r"velocity=\"abc\"> is not a number"),
    ],
)
def test_non_finite_or_malformed_numbers_name_the_element(old, new, match):
    """NaN/inf or malformed numbers (axes, origins, inertias, limits) name the element and value."""
    xml = ARM_XML.replace(old, new, 1)
    assert xml != ARM_XML
    with pytest.raises(lagcons.URDFParseError, match=match):
        Robot.from_urdf(xml, load_geometry=False)


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ('lower="-6.283185307179586"', 'lower="7.0"', r"joint 'joint1'.*lower limit 7 > upper"),
        ('velocity="10.0"', 'velocity="-1"', r"joint 'joint1'.*velocity=\"-1\"> is negative"),
        ('effort="200.0"', 'effort="-5"', r"effort=\"-5\"> is negative"),
        ("</joint>", '<dynamics damping="-0.5"/></joint>', r"damping=\"-0.5\"> is negative"),
        ("</joint>", '<dynamics friction="-1"/></joint>', r"friction=\"-1\"> is negative"),
    ],
)
def test_inconsistent_limits_and_negative_friction_are_refused(old, new, match):
    """lower > upper, negative velocity/effort limits, damping or friction name the joint."""
    xml = ARM_XML.replace(old, new, 1)
    assert xml != ARM_XML
    with pytest.raises(lagcons.RobotModelError, match=match):
        Robot.from_urdf(xml, load_geometry=False)


def test_locking_every_joint_is_refused():
    """locked_joints listing every joint is refused, naming the joints and the argument."""
    with pytest.raises(lagcons.InvalidArgumentError, match="locks every joint") as info:
        Robot.from_urdf(ARM_XML, locked_joints=["joint1", "joint2"], load_geometry=False)
    assert info.value.argument == "locked_joints"


def test_bad_files_name_the_file(tmp_path):
    """An empty file, a non-UTF-8 file, blank text and a directory each name the path."""
    empty = write_urdf(tmp_path, "", "empty.urdf")
    with pytest.raises(lagcons.URDFParseError, match="is empty") as info:
        Robot.from_urdf(empty)
    assert str(empty) in str(info.value)
    binary = write_urdf(tmp_path, b"<robot name='x'>\xff\xfe</robot>", "binary.urdf")
    with pytest.raises(lagcons.URDFParseError, match=r"not UTF-8 text: byte 0xff at offset 16"):
        Robot.from_urdf(binary)
    folder = tmp_path / "arms"
    folder.mkdir()
    write_urdf(folder, ARM_XML, "inside.urdf")
    with pytest.raises(lagcons.RobotFileNotFoundError, match="is a directory.*inside.urdf"):
        Robot.from_urdf(folder)
    with pytest.raises(lagcons.RobotFileNotFoundError, match="empty string"):
        Robot.from_urdf("  ")
    with pytest.raises(lagcons.InvalidArgumentError, match="not a path nor URDF text"):
        Robot.from_urdf(42)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("value", "match"),
    [
        (np.array([0.1, 0.2]) + 1j, "complex"),
        ([True, False], "boolean"),
        (["a", "b"], r"q\[0\] = 'a' is not a number"),
        ([0.1, None], r"q\[1\] = None is not a number"),
        ([0.1, np.nan], r"q\[1\] is nan"),
    ],
)
def test_non_real_joint_vectors_are_refused(value, match):
    """Complex, boolean, string, object or NaN q is refused naming q and its dtype or entry."""
    robot = load("planar_2link_0.urdf")
    with pytest.raises(lagcons.InvalidArgumentError, match=match):
        robot.mass_matrix(value)


def test_bad_robot_options_name_the_argument():
    """Complex gravity, inf friction_velocity, a bad armature and a bad seed are refused."""
    with pytest.raises(lagcons.InvalidArgumentError, match="gravity.*complex") as info:
        Robot.from_urdf(ARM_XML, gravity=(0, 0, -9.81j), load_geometry=False)
    assert info.value.argument == "gravity"
    with pytest.raises(lagcons.InvalidArgumentError, match="friction_velocity = inf"):
        Robot.from_urdf(ARM_XML, friction_velocity=float("inf"), load_geometry=False)
    with pytest.raises(lagcons.ShapeError, match=r"armature has shape \(3,\).*joint1") as info:
        Robot.from_urdf(ARM_XML, armature=[0.1, 0.1, 0.1], load_geometry=False)
    assert info.value.argument == "armature"
    with pytest.raises(lagcons.InvalidArgumentError, match="seed=-1"):
        load("planar_2link_0.urdf").with_parameters_scaled(seed=-1)
