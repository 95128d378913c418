"""The model's numbers reproduce from their seeds: the 70 cases of ``tests/snapshot.py``
give the digests stored in ``tests/data/snapshot-70.json`` (written when the model last
changed on purpose), so a refactor that should change nothing changes nothing."""

from __future__ import annotations

import json

from tests.snapshot import FILE, cases


def test_the_70_cases_of_trials_and_simulations_give_the_stored_digests():
    stored = json.loads(FILE.read_text())
    assert len(stored) == 70
    found = cases()
    assert found.keys() == stored.keys()
    changed = sorted(name for name in stored if found[name] != stored[name])
    assert changed == [], f"{len(changed)} of 70 cases changed, e.g. {changed[:5]}"
