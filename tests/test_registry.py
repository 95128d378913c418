"""Scenarios, planners, simulated humans and bot policies are named one way."""

from __future__ import annotations

import pytest

from server import bots, humans, planners
from server.registry import UnknownName
from server.sim import scenarios

KINDS = {
    "scenario": (scenarios.get, scenarios.names),
    "planner": (planners.get, planners.names),
    "simulated human": (humans.get, humans.names),
    "bot policy": (bots.POLICIES.get, bots.POLICIES.names),
}


@pytest.mark.parametrize("kind", list(KINDS))
def test_an_unknown_name_raises_the_same_error_listing_what_is_registered(kind):
    get, names = KINDS[kind]
    registered = names()
    assert len(registered) >= 3
    with pytest.raises(UnknownName) as caught:
        get("no-such-name")
    assert str(caught.value) == f"unknown {kind} 'no-such-name'; registered: " + ", ".join(
        registered
    )
    # It is a ValueError (a configuration validator reports it as a field error) and a
    # LookupError (what a failed look-up is).
    assert isinstance(caught.value, ValueError) and isinstance(caught.value, LookupError)


def test_a_taken_name_refuses_a_different_item_and_accepts_the_same_one_again():
    yielding = bots.POLICIES.get("always-yield")
    assert bots.register_policy("always-yield", yielding) is yielding
    with pytest.raises(ValueError, match="a different bot policy is already registered"):
        bots.register_policy("always-yield", lambda clip, rng: "pass")
    memory = humans.get("memory")
    with pytest.raises(ValueError, match="a different simulated human is already registered"):
        humans.register("memory", humans.get("belief"))
    assert humans.get("memory") is memory
    with pytest.raises(ValueError, match="a different planner is already registered"):
        planners.register("noise", planners.get("stackelberg"))


def test_the_bots_refuse_an_unknown_policy_before_any_request():
    with pytest.raises(UnknownName, match="unknown bot policy 'nobody'; registered: always-yield"):
        bots.run_bots("http://127.0.0.1:9", "demo", 1, 1, policy="nobody")
