"""The snapshot: 70 cases of what the model does, each as a digest of its numbers.

48 online trials (every planner in every setting, 3 seeds: the clip and both outcomes)
and 22 simulated interactions (the highway's four robots with two simulated humans, two
interactions each; the drone's two robots with three humans, one each). A refactor that
changes none of the model leaves every digest as it was (``tests/test_snapshot.py``).
When the model changes on purpose, write the snapshot again and say why in the commit:

    python -m tests.snapshot  # writes tests/data/snapshot-70.json (or the file named)
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
from pathlib import Path
from typing import Any

import server  # noqa: F401  (the processor pins before numpy computes anything)
from server.humans.experiment import run_all
from server.study.trial import CHOICES, TrialSpec, run_trials

FILE = Path(__file__).parent / "data" / "snapshot-70.json"
# Named, not scenarios.names(): a test may register a scenario of its own in the process.
SETTINGS = ("drone", "highway", "intersection", "roundabout")
PLANNERS = ("stackelberg", "noise", "state-entropy", "belief-entropy")
SIMULATED = (
    ("highway", PLANNERS, ("stackelberg", "memory"), 2),
    ("drone", ("stackelberg", "belief-entropy"), ("stackelberg", "memory", "threshold-learner"), 1),
)


def _digest(*parts: Any) -> str:
    h = hashlib.sha256()
    for part in parts:
        if hasattr(part, "dtype"):  # a numpy array (numpy is imported after server's pins)
            h.update(part.astype(float, order="C").tobytes())
        else:
            h.update(json.dumps(part, sort_keys=True, default=float).encode())
    return h.hexdigest()


def cases() -> dict[str, str]:
    """Every case's name and digest."""
    out = {}
    specs = [
        TrialSpec(setting, planner, {}, seed, None)
        for setting in SETTINGS
        for planner in PLANNERS
        for seed in (1, 2, 3)
    ]
    for spec, (clip, outcomes) in zip(specs, run_trials(specs), strict=True):
        parts: list[Any] = [clip.states, clip.controls, clip.memory]
        for choice in CHOICES:
            o = outcomes[choice]
            parts += [o.states, o.controls, o.metrics, o.robot_memory_after]
        out[f"trial/{spec.setting}/{spec.planner}/{spec.seed}"] = _digest(*parts)
    for setting, robots, humans, interactions in SIMULATED:
        for x in run_all(robots, humans, interactions, seed=7, processes=1, setting=setting):
            name = f"simulated/{setting}/{x.robot}/{x.human}/{x.number}"
            out[name] = _digest(dataclasses.asdict(x))
    return out


if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else FILE  # elsewhere, to compare
    found = cases()
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(found, indent=1, sort_keys=True) + "\n")
    print(f"wrote {len(found)} cases to {out}")
