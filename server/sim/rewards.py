"""The paper's rewards, per step, over batches.

Driving (eqs. U1, U2): ``r_R = -v_H - 10 * collision`` and
``r_H = v_H - 10 * off_road_H - 100 * collision``, with ``v_H`` the human
car's signed speed (positive forward). Drone (eqs. U2_1, U2_2):
``r_R = v_R - 10 * collision`` and ``r_H = v_H - 100 * collision``, each
velocity taken along that agent's crossing direction (negative when
reversing).
"""

from __future__ import annotations

import numpy as np

COLLISION_ROBOT = 10.0
COLLISION_HUMAN = 100.0
OFF_ROAD_HUMAN = 10.0


def driving_rewards(
    human_speed: np.ndarray, collision: np.ndarray, human_off_road: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per-step ``(r_R, r_H)``, each shaped like the broadcast of the inputs ``(...)``."""
    v = np.asarray(human_speed, dtype=float)
    c = np.asarray(collision, dtype=float)
    off = np.asarray(human_off_road, dtype=float)
    return -v - COLLISION_ROBOT * c, v - OFF_ROAD_HUMAN * off - COLLISION_HUMAN * c


def drone_rewards(
    robot_forward_velocity: np.ndarray, human_forward_velocity: np.ndarray, collision: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per-step ``(r_R, r_H)`` of the drone crossing, shaped ``(...)``."""
    c = np.asarray(collision, dtype=float)
    return (
        np.asarray(robot_forward_velocity, dtype=float) - COLLISION_ROBOT * c,
        np.asarray(human_forward_velocity, dtype=float) - COLLISION_HUMAN * c,
    )
