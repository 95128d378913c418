"""Registered scenarios: every module of this package that calls ``register``.

A new setting is one module here that builds a :class:`Scenario` (data only)
and calls ``register(name, scenario)``; it is found and imported on start,
in the order of the modules' names.
"""

import importlib
import pkgutil

from server.sim.scenarios.base import LaneMark, Scenario, get, names, register

for _module in sorted(m.name for m in pkgutil.iter_modules(__path__)):
    importlib.import_module(f"{__name__}.{_module}")

__all__ = ["LaneMark", "Scenario", "get", "names", "register"]
