"""Scenario files: one TOML file describes one run (fleet, graphs, switching, delays, gains).

A scenario is read and validated by :func:`load_scenario` before anything is
loaded or simulated: unknown keys are refused with the nearest valid key
suggested, and every error is a :class:`~lagcons.errors.ScenarioError` naming
the file, the key and the value. :meth:`Scenario.build` then loads the robots
and returns what :func:`lagcons.simulate` needs; :func:`run_scenario` (used by
the ``lagcons`` command) runs it and writes its outputs into a folder.

The format (every key optional unless marked; lengths in m, angles in rad,
times in s; an angle may be written as a string such as ``"-2*pi/3"``)::

    name = "paper_switching"          # default: the file's stem
    description = "..."
    t_final = 20.0                    # required, > 0
    dt = 0.005                        # required, > 0 (RK4 step)
    record_every = 1                  # record one step in this many
    step_check = "error"              # or "warn", "off" (RK4 step limit)
    check_step = false                # true: run again at dt/2 and report the difference
                                      #   (lagcons.sim.step_check); or a window [s]: [0, window]
    gravity = [0.0, 0.0, -9.81]       # [m/s^2], in every robot's base frame
    delays = 1.0                      # scalar on every edge, or an (n, n) matrix T_ij, or
                                      #   a table: a delay model on every edge and/or per
                                      #   edge (lagcons.scenario.network_keys)
    control_period = 0.005            # sampled-data control: tau held over h [s]

    [communication]                   # sampled, lossy links (lagcons.scenario.network_keys)
    period = 0.05                     # robot j sends xi_j every period [s] (offset, jitter,
    loss = { kind = "bernoulli", p = 0.1 }        #   seed; loss: or "gilbert_elliott")

    [controller]                      # required
    kind = "dynamic_feedback"         # the paper's law (default), "static_feedback" or "pd"
    alpha = 3.0                       # dynamic/static feedback: [1/s]
    K = 30.0                          #   scalar, (m, m) matrix, or one per robot [N m s/rad]
    Gamma = 6.0                       #   scalar, (p, p) matrix, or one per robot
    theta_hat0 = "zeros"              #   or "nominal"
    # kind = "pd" takes instead:
    # Kp = 50.0                       #   [N m/rad], scalar, (m, m) matrix, or one per robot
    # Kd = 20.0                       #   [N m s/rad], same forms
    # gravity = "none"                #   compensation: "none", "nominal" (the file's robots
    #                                 #   without perturb) or "exact" (the plant robots)

    [[robots]]                        # one table per robot (or per `count` copies)
    paper_arm = 0                     # exactly one of paper_arm, example, urdf
    # example = "ur5"                 #   an example-robot-data name
    # urdf = "arm.urdf"               #   a path relative to this file
    name = "arm0"
    q0 = ["pi/6", "pi/3"]             # default zeros; with count > 1, one list per copy
    v0 = [0.0, 0.0]
    base = { xyz = [0, 0, 0], rpy = [0, 0, 0] }   # placement in the 3D scene
    count = 1                         # copies of this robot
    spacing = [1.0, 0, 0]             # copy k's base is xyz + k * spacing
    perturb = { spread = 0.1, seed = 1 }          # link masses/inertias scaled (copy k: seed + k)
    locked_joints = ["finger"]        # or a table name -> position
    parameterization = "base"         # or "full"
    armature = 0.05                   # rotor inertia per joint [kg m^2], scalar or one per joint
    plane = "horizontal"              # paper_arm only: the paper's form (3 parameters), or
                                      #   "vertical" (default; the gravity variant, 6)
    structural_zeros = ["link2.mcy"]  # full parameters zero by construction (dropped from the base)
    basis = "structural"              # the basis [controller] Gamma is written in: "structural"
                                      #   (lagcons's base parameters) or "slotine_li" (the textbook
                                      #   a1, a2, a3 of the horizontal paper arms)

    [topology]                        # required
    kind = "random"                   # "fixed", "schedule" or "random"
    paper = true                      # the paper's three graphs (lagcons.paper_graphs())
    period = 0.05                     # random: interval length [s] ...
    dwell = [0.02, 0.08]              # ... or random dwell times in [T_D, T_0)
    seed = 0
    switch_times = [1.0, 2.0]         # schedule: t_1 < t_2 < ...
    sequence = [0, 1, 2]              # schedule: graph on [t_k, t_k+1), t_0 = 0

    [[topology.graphs]]               # when paper is not set; fixed: exactly one
    edges = [[1, 0], [2, 0]]          # (i, j): robot i receives from robot j (0-based)
    weights = 1.0                     # or one per edge
    # adjacency = [[0, 0], [1, 0]]    # instead of edges

    [[pushes]]                        # external torques on the plant
    robot = 0
    start = 5.0
    stop = 6.0
    torque = [2.0, 0.0]               # [N m], shape (m,) of that robot

Leaders, formations and task space (issue 21)::

    [leader]                          # a prescribed motion that never listens (vertex n)
    motion = "circle"                 # "rest", "constant_velocity", "sine", "smooth_step",
                                      #   "circle" or "samples" (lagcons.motions), and its
    center = [0.0, 0.0, 0.5]          #   parameters: rest: position; constant_velocity:
    radius = 0.1                      #   start, velocity; sine: center, amplitude, period,
    period = 8.0                      #   phase; smooth_step: start, stop, t0, duration;
                                      #   circle: center, radius, period, normal, phase;
                                      #   samples: times, positions (a quintic spline)
    receivers = [0, 3]                # required: the robots that hear it (edges (i, n))
    weight = 1.0                      # w_{i,n} of those edges
    graphs = [0, 2]                   # the graphs that carry them (default: every graph)
    name = "leader"
    # with a leader, an (n, n) delays matrix is (n + 1, n + 1): the leader is vertex n

    [controller]
    kind = "distributed_tracking"     # Mei, Ren and Ma (joint space; needs a leader): alpha,
    beta = 1.0                        #   K, Gamma, theta_hat0, beta [rad/s^2] (> the leader's
    boundary_layer = 0.01             #   acceleration bound), boundary_layer (default 0)
    # kind = "task_dynamic_feedback"  # the paper's law in task space: alpha, K, Gamma,
    #                                 #   theta_hat0, frame, reference_gain, null_space_damping,
    #                                 #   pinv_threshold, pinv_damping
    # kind = "task_tracking"          # the tracking law in task space: those, beta, boundary_layer
    # kind = "task_pd"                # J^T PD: Kp [N/m], Kd, gravity, frame, orientation, Kr
    frame = "tool0"                   # task kinds: the frame every robot agrees on ...

    [[robots]]
    frame = "panda_hand_tcp"          # ... or this robot's (task kinds take robots of any dof)
    tool = { name = "tip", parent = "link2", xyz = [1.0, 0, 0] }   # add a frame (and use it)
    offset = [0.5, 0.0, 0.0]          # the formation offset: m numbers [rad] (joint kinds),
                                      #   3 [m] (task kinds); default 0
"""

from .parse import (
    BuiltScenario,
    Push,
    RobotSpec,
    Scenario,
    load_scenario,
    scenarios_dir,
    shipped_scenario,
)
from .run import RunResult, run_scenario

__all__ = [
    "Scenario",
    "RobotSpec",
    "Push",
    "BuiltScenario",
    "load_scenario",
    "scenarios_dir",
    "shipped_scenario",
    "run_scenario",
    "RunResult",
]
