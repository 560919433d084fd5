"""jaxplan: real-time multi-objective trajectory re-planning for the ABB IRB 120, in JAX.

Public names (a contract: code outside the repository calls them):
    irb120, Robot            the robot model (``jaxplan.robot``)
    fk, ik                   kinematics (``jaxplan.kinematics``)
    clearance, Obstacles     envelope-obstacle signed distance (``jaxplan.envelope``)
Submodules: robot, kinematics, geometry, envelope, dynamics, trajectory, objectives,
prediction, moo, planner, realtime, scenarios, sim, provenance, cli.
"""

from jaxplan import _env

_env.configure_xla_flags()

from jaxplan import dynamics, envelope, geometry, kinematics, robot  # noqa: E402
from jaxplan.envelope import Obstacles, clearance  # noqa: E402
from jaxplan.kinematics import fk, ik  # noqa: E402
from jaxplan.robot import Robot, irb120  # noqa: E402

__version__ = "0.1.0"
