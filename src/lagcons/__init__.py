"""lagcons: consensus of networked, uncertain Lagrangian systems.

Implements H. Wang, "Dynamic Feedback for Consensus of Networked Lagrangian
Systems": robot fleets loaded from any URDF (Pinocchio dynamics and an exact
Slotine-Li regressor), directed switching and delayed communication graphs,
the dynamic-feedback adaptive controller, an RK4 network simulator, figures
and MeshCat 3D playback.

Conventions used everywhere:

* robots are indexed from 0 (the paper's robot 1 is index 0);
* an edge (i, j) means robot i *receives* from robot j (j is in N_i);
* arrays are time first, then robot, then joint: ``q.shape == (T, n, m)``;
* SI units: rad, m, s, N m (N for prismatic joints).

``import lagcons`` does not import meshcat or matplotlib.
"""

from __future__ import annotations

from . import _early  # noqa: F401 - first: the `lagcons` command's signals during the imports
from .errors import *  # noqa: F403
from .errors import __all__ as _errors_all

__version__ = "0.1.0"

__all__ = ["__version__", *_errors_all]

# --- robot layer (issue 2) ---
from .models.base_parameters import BaseParameters, find_base_parameters
from .models.example_robots import EXAMPLE_ROBOTS, example_robot
from .models.paper_arms import (
    load_paper_fleet,
    paper_arm_paths,
    paper_initial_positions,
    robots_dir,
)
from .models.robot import BODY_PARAMETER_NAMES, Robot

__all__ += [
    "BODY_PARAMETER_NAMES",
    "BaseParameters",
    "EXAMPLE_ROBOTS",
    "Robot",
    "example_robot",
    "find_base_parameters",
    "load_paper_fleet",
    "paper_arm_paths",
    "paper_initial_positions",
    "robots_dir",
]
# --- graph layer (issue 3) ---
from .network.communication import (  # noqa: E402
    BernoulliLoss,
    Communication,
    GilbertElliott,
    Transmission,
)
from .network.connectivity import ConnectivityReport, check_joint_connectivity  # noqa: E402
from .network.delay_models import (  # noqa: E402
    ConstantDelay,
    DelayModel,
    FunctionDelay,
    RandomDelay,
    SinusoidalDelay,
)
from .network.delays import max_delay, validate_delays  # noqa: E402
from .network.graph import Digraph, paper_graphs, union  # noqa: E402
from .network.topology import (  # noqa: E402
    FixedTopology,
    RandomSwitching,
    SwitchingTopology,
    Topology,
    topology_from_dict,
)

__all__ += [
    "Digraph",
    "union",
    "paper_graphs",
    "Topology",
    "FixedTopology",
    "SwitchingTopology",
    "RandomSwitching",
    "topology_from_dict",
    "validate_delays",
    "max_delay",
    "DelayModel",
    "ConstantDelay",
    "SinusoidalDelay",
    "RandomDelay",
    "FunctionDelay",
    "Communication",
    "Transmission",
    "BernoulliLoss",
    "GilbertElliott",
    "ConnectivityReport",
    "check_joint_connectivity",
]
# --- controller and simulator (issue 4) ---
from .control.batched import FleetController  # noqa: E402
from .control.dynamic_feedback import DynamicFeedbackConsensus  # noqa: E402
from .control.pd import PDConsensus  # noqa: E402
from .control.protocol import Controller  # noqa: E402
from .control.static_feedback import StaticFeedbackConsensus  # noqa: E402
from .fleet import Fleet  # noqa: E402
from .sim.simulate import simulate  # noqa: E402
from .sim.stability import stability_step_limit  # noqa: E402
from .sim.trajectory import Trajectory  # noqa: E402

__all__ += [
    "Controller",
    "FleetController",
    "Fleet",
    "DynamicFeedbackConsensus",
    "StaticFeedbackConsensus",
    "PDConsensus",
    "simulate",
    "stability_step_limit",
    "Trajectory",
]
# --- 3D playback (issue 6) ---
# viz/playback imports meshcat, trimesh and zmq only inside its functions. The headless
# Chromium helpers for tests (render_screenshot, page_state) stay in lagcons.viz.browser.
from .viz.playback import LiveViewer, export_html, play  # noqa: E402

__all__ += ["export_html", "play", "LiveViewer"]
# --- scenarios, command line, figures (issue 5) ---
# plots.py (matplotlib) is imported only by save_run_figures' callers: lagcons.viz.plots.
from .scenario import (  # noqa: E402
    BuiltScenario,
    RunResult,
    Scenario,
    load_scenario,
    run_scenario,
    scenarios_dir,
    shipped_scenario,
)
from .sim.step_check import StepCheck, StepErrorWarning, check_step  # noqa: E402
from .sim.summary import format_summary, summarize  # noqa: E402

__all__ += [
    "check_step",
    "StepCheck",
    "StepErrorWarning",
    "Scenario",
    "BuiltScenario",
    "RunResult",
    "load_scenario",
    "run_scenario",
    "scenarios_dir",
    "shipped_scenario",
    "summarize",
    "format_summary",
]
# --- studies and the paper's analysis quantities (issue 12) ---
# dask, pandas and matplotlib are imported only when a study runs or is loaded.
from .study import load_run_trajectory, load_study, read_study, run_study  # noqa: E402

__all__ += ["load_run_trajectory", "load_study", "read_study", "run_study"]
# --- leaders, formations, task space (issue 21) ---
from . import motions  # noqa: E402
from .control.formation import Offsets  # noqa: E402
from .control.task_pd import TaskSpacePD  # noqa: E402
from .control.task_space import TaskSpaceDynamicFeedback  # noqa: E402
from .control.task_tracking import TaskSpaceTracking  # noqa: E402
from .control.tracking import DistributedTracking  # noqa: E402
from .errors import AssumptionWarning  # noqa: E402
from .network.leader import Leader, with_leader  # noqa: E402

__all__ += [
    "AssumptionWarning",
    "motions",
    "Leader",
    "with_leader",
    "Offsets",
    "DistributedTracking",
    "TaskSpaceDynamicFeedback",
    "TaskSpacePD",
    "TaskSpaceTracking",
]
