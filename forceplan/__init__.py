"""forceplan: force control for industrial robots whose controllers are closed.

The project's top-level folders are its architecture (`service/` the controller daemon,
`adapters/` the wires, `sim_robot/` the simulated closed robot, `configs/` the robot model and
experiment files). They install under this one namespace, `forceplan.service`,
`forceplan.adapters`, `forceplan.sim_robot`: the entries of this folder are relative links to
them, so the checkout, an editable install and a wheel all import the same names.
"""

from pathlib import Path

__version__ = "0.2.0"

CONFIGS = Path(__file__).parent / "configs"
"""The shipped robot model and experiment files (package data in a wheel)."""
