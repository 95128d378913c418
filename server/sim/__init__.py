"""Vectorised simulation core: dynamics, geometry, scenarios, rewards, rollouts.

Pure numpy; nothing here does I/O or imports the web or SQL layers.
Joint world states have shape ``(..., 2, 4)``: agent ``ROBOT`` (0) and agent
``HUMAN`` (1), each ``(x, y, heading, speed)`` for a car or ``(x, y, vx, vy)``
for a point mass (the drone and the walking person).
"""

from server.sim.agents import HUMAN, ROBOT, AgentSpec

__all__ = ["HUMAN", "ROBOT", "AgentSpec"]
