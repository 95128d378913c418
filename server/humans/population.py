"""Populations of simulated people: a distribution for each parameter, one draw per person.

A population file (JSON) says how the people who learn from outcomes
(``server.humans.learners``) differ: each parameter of ``Person`` has a
distribution, and each simulated participant is one draw, so 45 bots are 45
different people. ``influence calibrate`` writes such a file (fitted to the
paper's aggregates, or to a pilot study's data) with the posterior draws of
its fitted hyper-parameters beside it; the platform ships one
(``server/humans/data/population.json``, made by the command and seed it
names), which is what ``--population`` means when it is left out.

Distributions: ``fixed`` (``value``), ``beta`` (``mean``, ``concentration``: the
Beta(mean c, (1 - mean) c) of a probability), ``lognormal`` (``median``,
``sigma``: log-normal with that median and log-sd), ``uniform`` (``low``,
``high``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

DEFAULT_FILE = Path(__file__).parent / "data" / "population.json"
MAX_FILE_BYTES = 5_000_000


@dataclass(frozen=True)
class Person:
    """One simulated person's parameters (see ``server.humans.learners`` for their use).

    m0 : prior probability that the robot gives way to a human who insists.
    kappa : strength of that prior, in experienced passes.
    beta : choice sensitivity, per point (a choice 10 points better is e^(10 beta) times
        likelier).
    recency : the weight each earlier outcome keeps when a new one comes (1: nothing is
        forgotten); the prior does not fade.
    loss : the points a pass is expected to earn if the robot does not give way.
    spread : the threshold learner's sd of the robot's yield radius from one crossing to
        the next, metres.
    """

    m0: float
    kappa: float
    beta: float
    recency: float
    loss: float
    spread: float

    def __post_init__(self) -> None:
        problems = []
        if not 0.0 < self.m0 < 1.0:
            problems.append("m0 must be in (0, 1)")
        if not self.kappa > 0:
            problems.append("kappa must be positive")
        if not self.beta > 0:
            problems.append("beta must be positive")
        if not 0.0 < self.recency <= 1.0:
            problems.append("recency must be in (0, 1]")
        if not self.spread > 0:
            problems.append("spread must be positive")
        if problems:
            raise ValueError("; ".join(problems))

    def to_dict(self) -> dict[str, float]:
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Person:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown person parameters: {', '.join(unknown)}")
        return cls(**{k: float(v) for k, v in data.items()})


PARAMETERS = tuple(f.name for f in fields(Person))


class Distribution(BaseModel):
    """How one parameter varies between people."""

    model_config = ConfigDict(extra="forbid")

    kind: Literal["fixed", "beta", "lognormal", "uniform"]
    value: float | None = None
    mean: float | None = None
    concentration: float | None = Field(default=None, gt=0)
    median: float | None = Field(default=None, gt=0)
    sigma: float | None = Field(default=None, ge=0)
    low: float | None = None
    high: float | None = None

    @model_validator(mode="after")
    def _complete(self) -> Distribution:
        needs = {
            "fixed": ("value",),
            "beta": ("mean", "concentration"),
            "lognormal": ("median", "sigma"),
            "uniform": ("low", "high"),
        }[self.kind]
        missing = [n for n in needs if getattr(self, n) is None]
        if missing:
            raise ValueError(f"a {self.kind} distribution needs {', '.join(missing)}")
        if self.kind == "beta" and not 0.0 < float(self.mean or 0) < 1.0:
            raise ValueError("a beta distribution's mean must be in (0, 1)")
        if self.kind == "uniform" and not float(self.low or 0) < float(self.high or 0):
            raise ValueError("a uniform distribution needs low < high")
        return self

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` draws ``(n,)``."""
        if self.kind == "fixed":
            return np.full(n, float(self.value))  # type: ignore[arg-type]
        if self.kind == "beta":
            m, c = float(self.mean), float(self.concentration)  # type: ignore[arg-type]
            return rng.beta(m * c, (1.0 - m) * c, size=n)
        if self.kind == "lognormal":
            med, s = float(self.median), float(self.sigma)  # type: ignore[arg-type]
            return med * np.exp(s * rng.standard_normal(n))
        return rng.uniform(float(self.low), float(self.high), size=n)  # type: ignore[arg-type]

    def typical(self) -> float:
        """The parameter of a typical person: the value, mean, median or midpoint."""
        if self.kind == "fixed":
            return float(self.value)  # type: ignore[arg-type]
        if self.kind == "beta":
            return float(self.mean)  # type: ignore[arg-type]
        if self.kind == "lognormal":
            return float(self.median)  # type: ignore[arg-type]
        return 0.5 * (float(self.low) + float(self.high))  # type: ignore[arg-type]


class Population(BaseModel):
    """A population file: a distribution per parameter, where it came from, its fit."""

    model_config = ConfigDict(extra="forbid")

    format: Literal[1] = 1
    description: str = Field(default="", max_length=2000)
    parameters: dict[str, Distribution]
    made_by: dict[str, Any] = Field(default_factory=dict)
    # Posterior draws of the fitted hyper-parameters ("m0.mean", "kappa.median", ...).
    posterior: dict[str, list[float]] = Field(default_factory=dict)
    fit: dict[str, Any] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _every_parameter(self) -> Population:
        missing = [p for p in PARAMETERS if p not in self.parameters]
        unknown = sorted(set(self.parameters) - set(PARAMETERS))
        if missing or unknown:
            raise ValueError(
                f"a population gives a distribution for each of {', '.join(PARAMETERS)}"
                + (f"; missing: {', '.join(missing)}" if missing else "")
                + (f"; unknown: {', '.join(unknown)}" if unknown else "")
            )
        lengths = {len(v) for v in self.posterior.values()}
        if len(lengths) > 1:
            raise ValueError("every posterior entry needs the same number of draws")
        for key, draws in self.posterior.items():
            if draws:  # each key must name a hyper-parameter this population has
                self.with_hyper({key: draws[0]})
        self.typical()  # a typical person must be a valid one
        return self

    def draw(self, rng: np.random.Generator, n: int) -> list[Person]:
        """``n`` people, each parameter drawn independently, in ``PARAMETERS`` order."""
        columns = {p: self.parameters[p].draw(rng, n) for p in PARAMETERS}
        # A draw outside a parameter's range (a lognormal recency above 1, say) is clipped
        # to it: the file's author chose the distribution, the person must still be valid.
        columns["m0"] = np.clip(columns["m0"], 1e-6, 1.0 - 1e-6)
        columns["recency"] = np.clip(columns["recency"], 1e-6, 1.0)
        return [Person(**{p: float(columns[p][i]) for p in PARAMETERS}) for i in range(n)]

    def typical(self) -> Person:
        """The person at every distribution's centre (see ``Distribution.typical``)."""
        return Person(**{p: self.parameters[p].typical() for p in PARAMETERS})

    def with_hyper(self, values: dict[str, float]) -> Population:
        """This population with hyper-parameters set, keyed ``"<parameter>.<field>"``."""
        params = {k: v.model_copy() for k, v in self.parameters.items()}
        for key, value in values.items():
            name, _, attr = key.partition(".")
            if name not in params or attr not in Distribution.model_fields or attr == "kind":
                raise ValueError(f"no hyper-parameter {key!r} in this population")
            params[name] = Distribution.model_validate(
                {**params[name].model_dump(exclude_none=True), attr: float(value)}
            )
        return self.model_copy(update={"parameters": params, "posterior": {}})

    def posterior_draws(self) -> list[Population]:
        """One population per posterior draw of the fitted hyper-parameters (none: [self])."""
        if not self.posterior:
            return [self]
        n = len(next(iter(self.posterior.values())))
        return [self.with_hyper({k: v[i] for k, v in self.posterior.items()}) for i in range(n)]

    def save(self, path: str | Path) -> None:
        Path(path).write_text(
            self.model_dump_json(indent=2, exclude_none=True) + "\n", encoding="utf-8"
        )


def load(path: str | Path | None = None) -> Population:
    """A population file (None: the shipped default), with a message a person can act on."""
    path = DEFAULT_FILE if path is None else Path(path)
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise ValueError(f"cannot read the population file {path}: {exc.strerror}") from None
    if size > MAX_FILE_BYTES:
        raise ValueError(f"{path} is {size} bytes; a population file is at most {MAX_FILE_BYTES}")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path} is not JSON: {exc}") from None
    try:
        return Population.model_validate(data)
    except ValueError as exc:
        raise ValueError(f"{path} is not a population file: {exc}") from None
