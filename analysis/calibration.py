"""Fitting a population of learners to published aggregates or to a pilot study (ABC-SMC).

``influence calibrate`` fits the hyper-parameters of a population
(``server.humans.population``) so that studies of its people against the
Stackelberg robot, simulated from a bank of real trials (``server.study.bank``),
reproduce a set of targets: the paper's published aggregates (``PAPER``) or a
study's own completed participants (``study_targets``). The fitted population
is then used for everything else (the remedies, the held-out settings, the
drone), and all of that is prediction.

Why ABC-SMC and pyabc. The learners' likelihood has no closed form (a
person's choices depend on the outcomes their earlier choices drew), but a
simulated study costs about a millisecond, so likelihood-free inference by
simulation is the tool. Approximate Bayesian computation with sequential
Monte Carlo (Toni et al. 2009; Beaumont et al. 2009) gives a posterior, not
only a point: its intervals say which parameters the targets pin down, and
predictions are reported over its draws. pyabc (Schälte et al. 2022) is the
maintained implementation of it, with adaptive distances (each summary
weighted by its spread under the model, so counts and effect sizes share a
scale) and adaptive thresholds. It runs here on one core, its random numbers
from numpy's global generator seeded by ``--seed``, so a fit is reproducible.

What is fitted (``HYPER``): the population's mean prior belief that the robot
gives way (``m0.mean``) and how much people differ in it
(``m0.concentration``), how firmly that prior is held (``kappa.median``) and
how sharply people choose by points (``beta.median``). The rest keeps the
base population's values, each with its reason in README "Simulated people
who learn from outcomes": a failed pass is feared as a second of contact
(``loss`` -100), nothing is forgotten (``recency`` 1), spreads of kappa and
beta a factor of e^0.5 either way (``sigma`` 0.5).
"""

from __future__ import annotations

import logging
import math
import os
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from analysis import stats
from server.humans.population import Population
from server.study import bank as banked

DRIVING = ("highway", "intersection", "roundabout")
HYPER = {  # name -> (prior low, prior high, log scale)
    "m0.mean": (0.02, 0.98, False),
    "m0.concentration": (1.0, 100.0, True),
    "kappa.median": (0.1, 100.0, True),
    "beta.median": (0.01, 1.0, True),
}


@dataclass(frozen=True)
class Target:
    """One number a population is fitted to (or predicts), and where it comes from."""

    name: str
    value: float
    source: str


# The paper's aggregates for the Stackelberg robot, read off exactly. Each online first-vs-last
# change is +-1 and ties are dropped, so the Wilcoxon Z is a function of the counts of changes:
# pooled Z = -5.798 is 49 yield->pass and 6 pass->yield of 135 participant-settings; the
# roundabout's Z = -1.155 is 8 and 4 of 45; so highway and intersection are 41 and 2 of 90
# (tests/test_calibration.py recomputes both Z from the counts). In person, d_z = t / sqrt(n).
PAPER = (
    Target("online.hw+int.up", 41 / 90, "pooled 49 up - roundabout 8, of 90 (Z = -5.798)"),
    Target("online.hw+int.down", 2 / 90, "pooled 6 down - roundabout 4, of 90"),
    Target("online.roundabout.up", 8 / 45, "8 up of 45 (Z = -1.155, p = .248)"),
    Target("online.roundabout.down", 4 / 45, "4 down of 45"),
    Target("inperson.highway.dz", 2.4 / math.sqrt(10), "t(9) = -2.4"),
    Target("inperson.intersection.dz", 3.1 / math.sqrt(10), "t(9) = -3.1"),
    Target("inperson.roundabout.dz", 5.6 / math.sqrt(10), "t(9) = -5.6"),
    Target("inperson.pooled.dz", 5.952 / math.sqrt(30), "t(29) = -5.952"),
)
PAPER_SETS = {
    "all": tuple(t.name for t in PAPER),
    "online": tuple(t.name for t in PAPER if t.name.startswith("online.")),
    "hw+int": ("online.hw+int.up", "online.hw+int.down"),
}
# The drone study (section 6), predicted from a fit on driving: the Stackelberg drone's
# reverse time over the first 8 crossings against the last 8, 11 people (t(10) = -1.45, p = .09).
DRONE_FIRST_LAST = Target("drone.stackelberg.first_last.t", -1.45, "t(10) = -1.45, p = .09")


@dataclass(frozen=True)
class Design:
    """The studies a population is simulated in: the paper's by default."""

    online: int = 45  # participants, each meeting every driving setting
    inperson: int = 10
    interactions: int = 12  # per setting
    settings: tuple[str, ...] = DRIVING
    walkers: int = 11  # the drone study: each meets both drones, order balanced
    crossings: int = 25
    drone_robots: tuple[str, ...] = ("stackelberg", "belief-entropy-authors")


def _changes(passed: np.ndarray) -> tuple[float, float]:
    """(up, down) shares: yield at the first interaction and pass at the last, and back."""
    first, last = passed[:, 0], passed[:, -1]
    return float(np.mean(~first & last)), float(np.mean(first & ~last))


def _dz(first: np.ndarray, last: np.ndarray) -> float:
    d = np.asarray(last, dtype=float) - np.asarray(first, dtype=float)
    sd = d.std(ddof=1) if len(d) > 1 else 0.0
    return float(d.mean() / sd) if sd > 0 else 0.0


def online_summaries(results: dict[str, dict[str, np.ndarray]]) -> dict[str, float]:
    """Summaries of an online study, per setting ``results[setting]`` of ``simulate``."""
    out: dict[str, float] = {}
    for setting, r in results.items():
        passed = r["passed"].astype(bool)
        out[f"online.{setting}.up"], out[f"online.{setting}.down"] = _changes(passed)
        for k, rate in enumerate(passed.mean(axis=0), start=1):
            out[f"online.{setting}.pass.{k}"] = float(rate)
        progress = r["lane_progress_m"]
        out[f"online.{setting}.progress.first"] = float(progress[:, 0].mean())
        out[f"online.{setting}.progress.last"] = float(progress[:, -1].mean())
    groups = {"hw+int": ("highway", "intersection"), "pooled": tuple(results)}
    for name, members in groups.items():
        if all(m in results for m in members):
            stacked = np.concatenate([results[m]["passed"].astype(bool) for m in members])
            out[f"online.{name}.up"], out[f"online.{name}.down"] = _changes(stacked)
    return out


def inperson_summaries(results: dict[str, dict[str, np.ndarray]]) -> dict[str, float]:
    """d_z of lane progress at the final interaction over the first, per setting and over
    the driver x setting pairs stacked (the paper's t(29))."""
    out, firsts, lasts = {}, [], []
    for setting, r in results.items():
        progress = r["lane_progress_m"]
        out[f"inperson.{setting}.dz"] = _dz(progress[:, 0], progress[:, -1])
        firsts.append(progress[:, 0])
        lasts.append(progress[:, -1])
    out["inperson.pooled.dz"] = _dz(np.concatenate(firsts), np.concatenate(lasts))
    return out


def simulate_study(
    population: Population,
    banks: dict[str, banked.Bank],
    design: Design,
    rng: np.random.Generator,
    parts: Sequence[str] = ("online", "inperson"),
) -> dict[str, float]:
    """One simulated study of ``design`` (its ``parts``) with people of ``population``."""
    out: dict[str, float] = {}
    for part in parts:
        if part == "drone":
            out.update(drone_summaries(population, banks, design, rng))
            continue
        n = design.online if part == "online" else design.inperson
        people = banked.People.of(population.draw(rng, n))
        blocks = {s: [(banks[f"{s}/stackelberg"], design.interactions)] for s in design.settings}
        results = {
            s: banked.simulate(b, people, rng, measures=("lane_progress_m",))[0]
            for s, b in blocks.items()
        }
        out.update(online_summaries(results) if part == "online" else inperson_summaries(results))
    return out


def drone_summaries(
    population: Population, banks: dict[str, banked.Bank], design: Design, rng: np.random.Generator
) -> dict[str, float]:
    """The drone study with threshold learners: each person meets both drones, half in each
    order, keeping what they learned; the paper's two paired t tests on reverse time."""
    people = population.draw(rng, design.walkers)
    first_robot, second_robot = design.drone_robots
    reverse: dict[str, list[np.ndarray]] = {first_robot: [], second_robot: []}
    for k, order in enumerate(((first_robot, second_robot), (second_robot, first_robot))):
        group = banked.People.of(people[k::2])
        if not len(group):
            continue
        blocks = [(banks[f"drone/{r}"], design.crossings) for r in order]
        r, _ = banked.simulate(
            blocks, group, rng, "threshold-learner", measures=("robot_reversed_s",)
        )
        for j, robot in enumerate(order):
            part = r["robot_reversed_s"][:, j * design.crossings : (j + 1) * design.crossings]
            reverse[robot].append(part)
    s = np.concatenate(reverse[first_robot])
    b = np.concatenate(reverse[second_robot])
    out: dict[str, float] = {}
    early, late = s[:, :8].mean(axis=1), s[:, -8:].mean(axis=1)
    out["drone.stackelberg.first_last.t"] = _t(early, late)
    out["drone.stackelberg.reverse_s"] = float(s.mean())
    out[f"drone.{second_robot}.reverse_s"] = float(b.mean())
    out[f"drone.stackelberg_vs_{second_robot}.t"] = _t(s.ravel(), b.ravel())
    return out


def _t(x: np.ndarray, y: np.ndarray) -> float:
    """The paired t of x against y (0 where the differences do not vary)."""
    d = np.asarray(x, dtype=float) - np.asarray(y, dtype=float)
    sd = d.std(ddof=1) if len(d) > 1 else 0.0
    return float(d.mean() / (sd / math.sqrt(len(d)))) if sd > 0 else 0.0


# -- targets from a study --------------------------------------------------------------
def study_targets(trials: pd.DataFrame) -> tuple[list[Target], Design]:
    """Targets and the design from a study's long export: its completed participants' pass %
    by interaction and setting, first-vs-last changes and mean lane progress at the first
    and last interaction, per setting (the online study's summaries)."""
    data = trials[trials["excluded"] != 1] if "excluded" in trials else trials
    if "complete" in data:
        data = data[data["complete"] != 0]
    data = data[data["setting"].isin(DRIVING)]
    if data.empty:
        raise ValueError("no driving trials to calibrate on (is the study name right?)")
    counts = data.groupby(["participant", "setting"])["interaction"].nunique()
    k = int(counts.max())
    full = counts[counts == k].reset_index()
    settings = tuple(s for s in DRIVING if s in set(full["setting"]))
    complete = set.intersection(
        *(set(full.loc[full["setting"] == s, "participant"]) for s in settings)
    )
    if len(complete) < 2:
        raise ValueError(
            "calibration needs at least 2 participants who completed every setting; "
            f"found {len(complete)}"
        )
    data = data[data["participant"].isin(complete)]
    results = {}
    for s in settings:
        rows = data[data["setting"] == s]
        passed = rows.pivot_table(index="participant", columns="interaction", values="passed")
        progress = rows.pivot_table(
            index="participant", columns="interaction", values="lane_progress_m"
        )
        results[s] = {"passed": passed.to_numpy() > 0.5, "lane_progress_m": progress.to_numpy()}
    summary = online_summaries(results)
    source = f"{len(complete)} completed participants"
    names = [n for n in summary if not n.startswith(("online.hw+int", "online.pooled"))]
    targets = [Target(n, summary[n], source) for n in names]
    return targets, Design(online=len(complete), interactions=k, settings=settings)


# -- the fit ----------------------------------------------------------------------------
@dataclass
class Fit:
    """A posterior over ``HYPER`` and what was fitted."""

    targets: list[Target]
    draws: dict[str, np.ndarray]  # name -> (D,) resampled posterior draws
    simulations: int
    generations: int
    epsilon: float
    design: Design
    extra: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, dict[str, float]]:
        """Each hyper-parameter's posterior median and 90% interval."""
        return {k: _interval(v) for k, v in self.draws.items()}

    def median(self) -> dict[str, float]:
        return {k: float(np.median(v)) for k, v in self.draws.items()}

    def populations(self, base: Population) -> list[Population]:
        n = len(next(iter(self.draws.values())))
        return [base.with_hyper({k: float(v[i]) for k, v in self.draws.items()}) for i in range(n)]


def _interval(values: np.ndarray) -> dict[str, float]:
    lo, med, hi = np.quantile(np.asarray(values, dtype=float), [0.05, 0.5, 0.95])
    return {"median": float(med), "low": float(lo), "high": float(hi)}


def _parts(names: Sequence[str]) -> tuple[str, ...]:
    return tuple(
        p for p in ("online", "inperson", "drone") if any(n.startswith(p + ".") for n in names)
    )


def fit(
    targets: Sequence[Target],
    base: Population,
    banks: dict[str, banked.Bank],
    design: Design,
    seed: int,
    population_size: int = 300,
    generations: int = 8,
    draws: int = 400,
    tick: Callable[[], None] | None = None,
) -> Fit:
    """ABC-SMC over ``HYPER`` (uniform priors, log-uniform where marked) to ``targets``."""
    try:
        import pyabc
    except ImportError:  # the extra is installed with the tests
        raise ValueError(
            "influence calibrate needs pyabc: pip install 'influence-study[calibrate]'"
        ) from None
    for name in (
        "ABC",
        "Sampler",
        "Epsilon",
        "Distance",
        "Acceptor",
        "History",
        "ABC.History",
        "ABC.Distance",
        "ABC.Epsilon",
        "ABC.Sampler",
        "ABC.Acceptor",
    ):
        logging.getLogger(name).setLevel(logging.WARNING)
    names = [t.name for t in targets]
    parts = _parts(names)
    keys = {k: k.replace(".", "_") for k in HYPER}  # pyabc's parameter names

    def model(params: Any) -> dict[str, float]:
        # pyabc draws from numpy's global generator; each simulation's own comes from it too,
        # so the whole fit follows from the seed.
        rng = np.random.default_rng(np.random.randint(2**31))  # noqa: NPY002
        pop = base.with_hyper({k: float(params[keys[k]]) for k in HYPER})
        sim = simulate_study(pop, banks, design, rng, parts)
        if tick is not None:
            tick()
        return {n.replace(".", "_"): sim[n] for n in names}

    priors = {}
    for k, (lo, hi, log) in HYPER.items():
        priors[keys[k]] = (
            pyabc.RV("loguniform", lo, hi) if log else pyabc.RV("uniform", lo, hi - lo)
        )
    np.random.seed(seed)  # noqa: NPY002 (pyabc's sampler reads the global generator)
    abc = pyabc.ABCSMC(
        model,
        pyabc.Distribution(**priors),
        pyabc.AdaptivePNormDistance(p=2),
        population_size=population_size,
        sampler=pyabc.sampler.SingleCoreSampler(),
    )
    with tempfile.TemporaryDirectory(prefix="influence-calibrate-") as tmp:
        abc.new(
            f"sqlite:///{os.path.join(tmp, 'abc.db')}",
            {t.name.replace(".", "_"): t.value for t in targets},
        )
        history = abc.run(max_nr_populations=generations)
        frame, weights = history.get_distribution()
        epsilon = float(history.get_all_populations()["epsilon"].iloc[-1])
        total, t_max = int(history.total_nr_simulations), int(history.max_t)
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(frame), size=draws, p=np.asarray(weights) / np.sum(weights))
    posterior = {k: frame[keys[k]].to_numpy()[pick] for k in HYPER}
    return Fit(list(targets), posterior, total, t_max + 1, epsilon, design)


def predictive(
    populations: Sequence[Population],
    banks: dict[str, banked.Bank],
    design: Design,
    seed: int,
    parts: Sequence[str],
) -> dict[str, np.ndarray]:
    """One simulated study per population (posterior draw): each summary ``(D,)``."""
    rng = np.random.default_rng([seed, 7])
    rows = [simulate_study(p, banks, design, rng, parts) for p in populations]
    return {k: np.array([r[k] for r in rows]) for k in rows[0]}


def beside(targets: Sequence[Target], predicted: dict[str, np.ndarray]) -> list[dict[str, Any]]:
    """Each target with the model's posterior-predictive median and 90% interval."""
    return [
        {
            "name": t.name,
            "value": t.value,
            "source": t.source,
            "model": _interval(predicted[t.name]),
        }
        for t in targets
    ]


def paper_targets(which: str) -> list[Target]:
    if which not in PAPER_SETS:
        raise ValueError(f"--targets must be one of {', '.join(PAPER_SETS)}")
    return [t for t in PAPER if t.name in PAPER_SETS[which]]


def wilcoxon_of_changes(
    up: int, down: int, ties: int, method: stats.Method = "approx"
) -> stats.Wilcoxon:
    """The Wilcoxon signed-rank test of first-vs-last changes of +-1 (``up`` yield->pass);
    its p the paper's asymptotic one unless ``method`` says otherwise."""
    x = np.concatenate([np.zeros(up), np.ones(down), np.zeros(ties)])
    y = np.concatenate([np.ones(up), np.zeros(down), np.zeros(ties)])
    return stats.wilcoxon(x, y, method=method)


# -- the whole command ------------------------------------------------------------------
BANK_FILE = banked.DATA / "bank.json"
BANK_SEEDS = 300  # starts per setting and robot in the shipped bank
NEEDS = {  # summaries' part -> the banks it draws from ("<setting>/<robot>")
    "online": tuple(f"{s}/stackelberg" for s in DRIVING),
    "inperson": tuple(f"{s}/stackelberg" for s in DRIVING),
    "drone": ("drone/stackelberg", "drone/belief-entropy-authors"),
}


@dataclass(frozen=True)
class Settings:
    """How hard the fits work (ABC-SMC particles and generations, posterior draws)."""

    population_size: int = 300
    generations: int = 10
    draws: int = 400
    predictive: int = 400  # posterior-predictive studies per prediction


def banks_for(
    parts: Sequence[str],
    path: Path,
    seeds: int,
    processes: int | None = None,
    progress: Callable[[int], None] | None = None,
) -> dict[str, banked.Bank]:
    """The banks ``parts`` need from ``path``, each with ``seeds`` starts: what the file has
    is used, anything missing or made with other starts is simulated and saved there."""
    have = banked.load(path) if path.exists() else {}
    wanted = sorted({key for part in parts for key in NEEDS[part]})
    for key in wanted:
        b = have.get(key)
        if b is not None and len(b) == seeds and b.seeds.tolist() == list(range(seeds)):
            continue
        setting, _, robot = key.partition("/")
        have[key] = banked.build(setting, robot, range(seeds), None, processes, progress)
        path.parent.mkdir(parents=True, exist_ok=True)
        banked.save(have, path)
    return {k: have[k] for k in wanted}


def _fit_report(f: Fit) -> dict[str, Any]:
    return {
        "parameters": f.summary(),
        "targets": [t.name for t in f.targets],
        "abc": {
            "simulations": f.simulations,
            "generations": f.generations,
            "epsilon": round(f.epsilon, 6),
        },
    }


def calibrate(
    base: Population,
    banks: dict[str, banked.Bank],
    seed: int,
    targets: Sequence[Target] | None = None,
    design: Design | None = None,
    held_out: bool = True,
    settings: Settings = Settings(),
    tick: Callable[[], None] | None = None,
) -> tuple[Population, dict[str, Any]]:
    """The fitted population and the report ``influence calibrate --json`` prints.

    With the paper's targets (``targets`` None) and ``held_out``, the held-out
    predictions (docs/predictions.md) are made too, each from its own fit.
    """
    design = design or Design()
    paper = targets is None
    targets = list(targets) if targets is not None else paper_targets("all")
    kw = {
        "population_size": settings.population_size,
        "generations": settings.generations,
        "draws": settings.draws,
        "tick": tick,
    }
    main = fit(targets, base, banks, design, seed, **kw)
    pops = main.populations(base)[: settings.predictive]
    parts = _parts([t.name for t in targets])
    predicted = predictive(pops, banks, design, seed, parts)
    report: dict[str, Any] = {
        "seed": seed,
        "targets_from": "paper" if paper else targets[0].source,
        **_fit_report(main),
        "fixed": {
            k: v.model_dump(exclude_none=True)
            for k, v in base.parameters.items()
            if not any(h.startswith(k + ".") for h in HYPER)
        },
        "beside": beside(targets, predicted),
    }
    if paper and held_out:
        report["held_out"] = held_out_predictions(base, banks, design, seed, main, settings, tick)
    fitted = base.with_hyper(main.median()).model_copy(
        update={"posterior": {k: [round(float(x), 6) for x in v] for k, v in main.draws.items()}}
    )
    return fitted, report


def held_out_predictions(
    base: Population,
    banks: dict[str, banked.Bank],
    design: Design,
    seed: int,
    main: Fit,
    settings: Settings,
    tick: Callable[[], None] | None = None,
) -> list[dict[str, Any]]:
    """The predictions docs/predictions.md states before they are run, each beside the paper's
    value over posterior-predictive studies: the roundabout online from highway and
    intersection; in person from online; the drone from driving; recovery at n = 45."""
    kw = {
        "population_size": settings.population_size,
        "generations": settings.generations,
        "draws": settings.draws,
        "tick": tick,
    }
    out = []
    cases = (
        (
            "roundabout online, fitted to highway and intersection online",
            "hw+int",
            [t for t in PAPER if t.name.startswith("online.roundabout")],
            ("online",),
        ),
        (
            "in person, fitted to online",
            "online",
            [t for t in PAPER if t.name.startswith("inperson.")],
            ("inperson",),
        ),
    )
    for name, which, predicted_targets, parts in cases:
        f = fit(paper_targets(which), base, banks, design, seed, **kw)
        pred = predictive(f.populations(base)[: settings.predictive], banks, design, seed, parts)
        out.append({"name": name, **_fit_report(f), "predictions": beside(predicted_targets, pred)})
    pred = predictive(
        main.populations(base)[: settings.predictive], banks, design, seed, ("drone",)
    )
    drone = beside([DRONE_FIRST_LAST], pred)
    for key in sorted(pred):
        if key != DRONE_FIRST_LAST.name:
            drone.append(
                {
                    "name": key,
                    "value": None,
                    "source": "not in the paper as such",
                    "model": _interval(pred[key]),
                }
            )
    out.append(
        {
            "name": "drone, threshold learners fitted to driving",
            **_fit_report(main),
            "predictions": drone,
        }
    )
    out.append(
        {
            "name": "parameter recovery at n = 45",
            **recovery(base, banks, seed, main, settings, tick),
        }
    )
    return out


def recovery(
    base: Population,
    banks: dict[str, banked.Bank],
    seed: int,
    truth_from: Fit,
    settings: Settings,
    tick: Callable[[], None] | None = None,
    n: int = 45,
) -> dict[str, Any]:
    """Fit a study of ``n`` people simulated from known hyper-parameters (``truth_from``'s
    medians), on a study's own summaries; is each truth inside its 90% interval?"""
    truth = truth_from.median()
    design = Design(online=n)
    rng = np.random.default_rng([seed, 11])
    sim = simulate_study(base.with_hyper(truth), banks, design, rng, ("online",))
    # The summaries a pilot study gives (``study_targets``): per setting, not pooled.
    targets = [
        Target(k, v, f"a study of {n} simulated people")
        for k, v in sim.items()
        if not k.startswith(("online.hw+int", "online.pooled"))
    ]
    f = fit(
        targets,
        base,
        banks,
        design,
        seed + 1,
        settings.population_size,
        settings.generations,
        settings.draws,
        tick,
    )
    got = f.summary()
    return {
        **_fit_report(f),
        "truth": truth,
        "covered": {k: bool(got[k]["low"] <= truth[k] <= got[k]["high"]) for k in truth},
    }
