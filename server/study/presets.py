"""Ready studies: the paper's three arms, created on start so a newcomer can try each."""

from __future__ import annotations

from server.study.config import ConditionConfig, InPersonConfig, StudyConfig

ONLINE = StudyConfig(name="demo", title="Driving with an autonomous car (demo)")

# Section 4, in person: drive the three settings 12 times each beside the Stackelberg robot,
# after practising without it (a wheel and pedals, or the keyboard).
DRIVING = StudyConfig(
    name="demo-driving",
    title="Driving beside an autonomous car (in person, demo)",
    mode="in-person",
    in_person=InPersonConfig(practice_points=40.0, practice_runs=5),
)

# Section 6: cross a drone's path 25 times with each robot, the order balanced.
DRONE = StudyConfig(
    name="demo-drone",
    title="Crossing paths with a drone (in person, demo)",
    mode="in-person",
    settings=["drone"],
    trials_per_setting=25,
    conditions=[
        ConditionConfig(name="stackelberg", planner="stackelberg"),
        ConditionConfig(name="belief-entropy", planner="belief-entropy"),
    ],
    within=["stackelberg", "belief-entropy"],
    questions=[],
    instructions=(
        "Walk back and forth across the room (or move with the arrow keys). Each time, the "
        "drone crosses your path. Keep moving safely; your score rewards making progress."
    ),
    in_person=InPersonConfig(practice_points=None, tracker=True),
)

DEMOS = (ONLINE, DRIVING, DRONE)
