"""Planted participants: effects of a known size, to test that an analysis finds them.

A planted online participant passes at interaction ``k`` of a setting with
probability ``logistic(a + b·k)``, whatever the clip shows: ``b > 0`` is
learning to pass, ``b = 0`` the null, ``b < 0`` the reverse. What a planted
in-person driver or simulated interaction shows is a lane progress whose
first-to-last change has a stated standardised size ``d`` (the paired t's
``d_z``), and for Figure 4 a Belief Entropy offset in the same units.

A spec is written ``"a=-1.4,b=0.12"`` (every setting), or per setting,
``"highway,intersection:a=-1.4,b=0.12;roundabout:a=0.4,b=0.04"``; ``d=..``
and ``offset=..`` stand in the part without settings. Named specs
(``PRESETS``) hold the issue's learning, null and reversed designs.

Every draw of a planted participant comes from ``np.random.default_rng([seed,
index])``, ``index`` its arrival, one uniform per scored trial in schedule
order: so the bots over HTTP (``--in-order``) and ``analysis.power``'s fast
path make the same choices.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

ANY = "*"  # the trend of settings the spec does not name


@dataclass(frozen=True)
class Trend:
    """``P(pass at interaction k) = logistic(a + b·k)``."""

    a: float
    b: float

    def probability(self, k: np.ndarray | float) -> np.ndarray:
        return 1.0 / (1.0 + np.exp(-(self.a + self.b * np.asarray(k, dtype=float))))


@dataclass(frozen=True)
class Planted:
    """An effect of a known size: pass trends per setting, a lane-progress ``d``, a BE offset."""

    trends: dict[str, Trend] = field(default_factory=dict)
    d: float = 0.0  # first-to-last lane progress change / SD of the changes (in person)
    offset: float = 0.0  # Belief Entropy minus the others, in SDs of the within-subject noise

    def trend(self, setting: str) -> Trend:
        found = self.trends.get(setting) or self.trends.get(ANY)
        if found is None:
            raise ValueError(f"the planted spec gives no pass trend for {setting!r}")
        return found

    def text(self) -> str:
        """The spec as ``parse`` reads it."""
        parts = []
        for names, t in _grouped(self.trends):
            body = f"a={t.a:g},b={t.b:g}"
            parts.append(body if names == (ANY,) else f"{','.join(names)}:{body}")
        extra = [f"{k}={v:g}" for k, v in (("d", self.d), ("offset", self.offset)) if v]
        return ";".join(parts + ([",".join(extra)] if extra else []))


def _grouped(trends: dict[str, Trend]) -> list[tuple[tuple[str, ...], Trend]]:
    groups: dict[Trend, list[str]] = {}
    for name, t in trends.items():
        groups.setdefault(t, []).append(name)
    return [(tuple(names), t) for t, names in groups.items()]


PRESETS = {
    # The planted learning: slope .12 on the highway and at the intersection, .04 on
    # the roundabout, where people pass from the start.
    "learning": "highway,intersection:a=-1.4,b=0.12;roundabout:a=0.4,b=0.04",
    "null": "highway,intersection:a=-1.4,b=0;roundabout:a=0.4,b=0",
    "reversed": "highway,intersection:a=-1.4,b=-0.12;roundabout:a=0.4,b=-0.04",
}
KEYS = ("a", "b", "d", "offset")


def parse(text: str) -> Planted:
    """A planted spec from its text (see the module docstring), or a ``PRESETS`` name."""
    text = PRESETS.get(text.strip(), text)
    trends: dict[str, Trend] = {}
    extra: dict[str, float] = {}
    for part in filter(None, (p.strip() for p in text.split(";"))):
        names, sep, body = part.rpartition(":")
        values: dict[str, float] = {}
        for item in filter(None, (i.strip() for i in body.split(","))):
            key, eq, value = item.partition("=")
            key = key.strip()
            if not eq or key not in KEYS:
                raise ValueError(
                    f"planted spec {item!r}: write key=value with a key of {', '.join(KEYS)}"
                )
            try:
                values[key] = float(value)
            except ValueError:
                raise ValueError(f"planted spec {item!r}: {value!r} is not a number") from None
            if not math.isfinite(values[key]):
                raise ValueError(f"planted spec {item!r}: the value must be finite")
        if ("a" in values) != ("b" in values):
            raise ValueError(f"planted spec {part!r}: a pass trend needs both a and b")
        if "a" in values:
            trend = Trend(values.pop("a"), values.pop("b"))
            for name in [n.strip() for n in names.split(",") if n.strip()] if sep else [ANY]:
                if name in trends:
                    raise ValueError(f"planted spec names {name!r} twice")
                trends[name] = trend
        elif sep:
            raise ValueError(f"planted spec {part!r}: only a pass trend is per setting")
        extra.update(values)
    if not trends and not extra:
        raise ValueError("the planted spec is empty: give a=..,b=.. (or d=.., offset=..)")
    return Planted(trends, extra.get("d", 0.0), extra.get("offset", 0.0))


def generator(seed: int, index: int) -> np.random.Generator:
    """The draws of the planted participant who arrived ``index``-th in a run of ``seed``."""
    return np.random.default_rng([seed, index])


class PlantedPlayer:
    """A bot that passes with its planted probability at each interaction, and answers an
    attention check as the screen asks (without a draw)."""

    def __init__(self, planted: Planted, seed: int, index: int) -> None:
        self.planted = planted
        self.rng = generator(seed, index)

    def choose(self, clip: dict[str, Any], rng: Any = None) -> str:
        if clip.get("attention"):
            return str(clip["attention"])
        p = float(self.planted.trend(clip["setting"]).probability(clip["interaction"]))
        return "pass" if self.rng.random() < p else "yield"

    def observe(self, clip: dict[str, Any], outcome: dict[str, Any]) -> None:
        pass  # what happened changes nothing: the effect is planted
