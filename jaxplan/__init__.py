"""jaxplan: real-time multi-objective trajectory re-planning for the ABB IRB 120, in JAX.

An implementation of "Simultaneous obstacle prediction and real-time adaptive trajectory planning
for robotic manipulators in dynamic environments" (the paper).

Public names (a contract: code outside the repository calls them):
    irb120, Robot            the robot model (``jaxplan.robot``)
    fk, ik                   kinematics (``jaxplan.kinematics``)
    clearance, Obstacles     envelope-obstacle signed distance (``jaxplan.envelope``)
    enable_compile_cache     persist XLA compilations on disk (every CLI command calls it)
Submodules imported here: robot, kinematics, geometry, envelope, dynamics. Import the others
where needed: trajectory, min_jerk, brake, objectives, prediction, moo, planner, realtime, scenarios, sim,
metrics, provenance, cli.

Importing jaxplan has one intended effect: :func:`jaxplan._env.configure_xla_flags` adds an XLA
CPU flag to ``XLA_FLAGS`` (see :mod:`jaxplan._env`). It must run before JAX starts its backend,
so it runs here, before any submodule imports jax; import jaxplan before running JAX code.
"""

from jaxplan import _env

_env.configure_xla_flags()

from jaxplan import dynamics, envelope, geometry, kinematics, robot  # noqa: E402
from jaxplan.envelope import Obstacles, clearance  # noqa: E402
from jaxplan.kinematics import fk, ik  # noqa: E402
from jaxplan.robot import Robot, irb120  # noqa: E402

enable_compile_cache = _env.enable_compile_cache

__version__ = "0.1.0"

__all__ = [
    "irb120", "Robot", "fk", "ik", "clearance", "Obstacles", "enable_compile_cache",
    "robot", "kinematics", "geometry", "envelope", "dynamics",
]
