"""Registered scenarios. Importing this package registers the built-in four.

A new setting is one module that builds a :class:`Scenario` and calls
``register(name, scenario)``; import it here.
"""

from server.sim.scenarios import drone, highway, intersection, roundabout  # noqa: F401
from server.sim.scenarios.base import LaneMark, Scenario, get, names, register

__all__ = ["LaneMark", "Scenario", "get", "names", "register"]
