"""Power and positive controls: how often a design's analysis finds an effect of known size.

A replicate is one whole simulated study of a design: its participants, the
trials its schedule gives them, their choices, then the analysis
``influence analyze`` runs (``analysis.paper.first_vs_last``, or
``across_conditions`` for Figure 4). A test *detects* when p < alpha in the
direction the planted effect points (either direction for a null). Over R
replicates the detection rate is reported with its Clopper-Pearson interval.

Designs:

- ``online``: a study configuration (the demo study by default), ``n`` per
  condition, planted participants (``server.humans.planted``) or people of a
  population file. The planted fast path makes the very trials that planted bots
  leave through the server (``influence bots --policy planted --in-order``):
  the same allocation (``schedule.next_slot``), schedules and draws. People of a
  population are simulated against the bank of real Stackelberg trials
  (``server.study.bank``), as ``influence calibrate`` does.
- ``inperson``: planted drivers whose lane progress at interaction k of K is
  ``base + person + d·SD·(k-1)/(K-1) + noise`` (noise SD ``SD/√2``, so the
  first-to-last change has SD ``SD`` and the paired t's ``d_z`` is ``d``).
- ``figure4``: the paper's four robots met by the same ``n`` subjects, lane
  progress ``base + subject + noise`` with Belief Entropy moved by ``offset`` SDs;
  the RM-ANOVA and its Holm post hoc tests.

Analytic checks: the paired t's power from the noncentral t; a per-setting
Wilcoxon of binary choices enumerated exactly over the counts of rising and
falling pairs (every change is ±1, so the test is a function of those counts).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats as sps
from scipy.special import gammaln

from analysis import paper, stats
from analysis.curves import POOLED
from server.humans.planted import Planted, generator
from server.study.config import StudyConfig
from server.study.presets import DRIVING, ONLINE
from server.study.schedule import build_schedule, next_slot

ALPHA = 0.05
DESIGNS = ("online", "inperson", "figure4")
FIGURE4_ROBOTS = ("stackelberg", "noise", "state-entropy", "belief-entropy")
PAPER_N = {"online": 45, "inperson": 10, "figure4": 100}
BASE_M, SD_M = 60.0, 10.0  # planted lane progress: a typical level and the SD of a change, m


def replicate_seed(seed: int, replicate: int) -> int:
    """The bots' seed of replicate ``replicate`` of a power run of ``seed``."""
    return int(np.random.SeedSequence([seed, replicate]).generate_state(1)[0])


@dataclass(frozen=True)
class Design:
    """What one replicate simulates: the kind, its configuration, n, and who takes part."""

    kind: str = "online"
    config: StudyConfig = field(default_factory=lambda: ONLINE)
    n: int = 45  # per condition (online, in person; within subjects: people); subjects (Fig. 4)
    planted: Planted | None = None
    population: Any = None  # a humans.population.Population (online only)
    banks: dict[str, Any] = field(default_factory=dict)  # "<setting>/stackelberg" -> Bank
    alpha: float = ALPHA

    def __post_init__(self) -> None:
        if self.kind not in DESIGNS:
            raise ValueError(f"the design must be one of {', '.join(DESIGNS)}")
        if self.n < 2:
            raise ValueError("n must be at least 2: the tests pair participants")
        if (self.planted is None) == (self.population is None):
            raise ValueError("give planted participants or a population, one of the two")
        if self.population is not None and self.kind != "online":
            raise ValueError("a population takes the online design; plant the others")
        if self.kind == "online" and self.planted is not None:
            for s in self.config.settings:
                self.planted.trend(s)  # a setting without a trend fails here


# -- one replicate's trials ----------------------------------------------------------------
def allocations(config: StudyConfig, n: int) -> list[tuple[str, int]]:
    """(condition, balance row) of ``n`` per condition arriving one after another, all
    completing: what the server's ``allocate`` gives them. Within subjects everyone meets
    every condition, so ``n`` people (as ``target_per_condition`` counts them)."""
    names = [c.name for c in config.conditions]
    holders: dict[tuple[str, int | None], int] = {}
    out = []
    for _ in range(n if config.within else n * len(names)):
        slot = next_slot(config, names, holders)
        holders[slot] = holders.get(slot, 0) + 1
        out.append(slot)
    return out


def schedules(config: StudyConfig, n: int) -> pd.DataFrame:
    """The scored trials of every arrival (attention checks left out, as analyses do)."""
    rows = []
    for arrival, (condition, row) in enumerate(allocations(config, n)):
        for t in build_schedule(config, arrival, condition, row):
            if not t.get("attention"):
                rows.append(
                    {"arrival": arrival, "condition": t["condition"], "setting": t["setting"],
                     "trial": t["index"], "interaction": t["interaction"], "seed": t["seed"]}
                )  # fmt: skip
    return pd.DataFrame(rows)


def planted_online(
    config: StudyConfig, planted: Planted, n: int, seed: int, plan: pd.DataFrame | None = None
) -> pd.DataFrame:
    """The trials ``influence bots --policy planted --in-order --seed seed`` leave in a fresh
    study of ``config`` with ``n`` per condition (``plan``: ``schedules(config, n)``, reused)."""
    plan = schedules(config, n) if plan is None else plan
    p = np.empty(len(plan))
    for setting, idx in plan.groupby("setting").indices.items():
        p[idx] = planted.trend(str(setting)).probability(plan["interaction"].to_numpy()[idx])
    u = np.empty(len(plan))
    for arrival, idx in plan.groupby("arrival").indices.items():
        u[idx] = generator(seed, int(arrival)).random(len(idx))  # in schedule order
    passed = (u < p).astype(int)
    return plan.assign(
        participant=plan["arrival"] + 1,
        choice=np.where(passed == 1, "pass", "yield"),
        passed=passed,
        lane_progress_m=np.nan,
        excluded=0,
        complete=1,
    )


def population_online(design: Design, rng: np.random.Generator) -> pd.DataFrame:
    """One study of people drawn from ``design.population``, against the banked Stackelberg
    trials: every participant meets each setting ``trials_per_setting`` times."""
    from server.study import bank as banked

    config = design.config
    frames = []
    for c, condition in enumerate(config.conditions):
        if condition.planner != "stackelberg":
            raise ValueError("the bank holds the Stackelberg robot only: plant other robots")
        people = banked.People.of(design.population.draw(rng, design.n))
        for setting in config.settings:
            bank = design.banks[f"{setting}/stackelberg"]
            k = config.trials_per_setting
            got = banked.simulate([(bank, k)], people, rng, measures=("lane_progress_m",))[0]
            n, k = got["passed"].shape
            columns = {
                "participant": np.repeat(np.arange(n) + 1 + c * design.n, k),
                "condition": condition.name, "setting": setting,
                "interaction": np.tile(np.arange(1, k + 1), n),
                "passed": got["passed"].astype(int).ravel(),
                "lane_progress_m": got["lane_progress_m"].ravel(), "excluded": 0, "complete": 1,
            }  # fmt: skip
            frames.append(pd.DataFrame(columns))
    return pd.concat(frames, ignore_index=True)


def planted_inperson(
    config: StudyConfig, d: float, n: int, rng: np.random.Generator
) -> pd.DataFrame:
    """``n`` planted drivers per condition (see the module docstring)."""
    k, settings = config.trials_per_setting, list(config.settings)
    if k < 2:
        raise ValueError("an in-person design needs at least 2 interactions per setting")
    total = n * len(config.conditions)
    trend = d * SD_M * np.arange(k) / (k - 1)  # (K,)
    person = rng.normal(0.0, SD_M, size=(total, 1, 1))
    noise = rng.normal(0.0, SD_M / math.sqrt(2), size=(total, len(settings), k))
    value = BASE_M + person + trend + noise  # (total, S, K)
    conditions = np.repeat([c.name for c in config.conditions], n)
    return pd.DataFrame(
        {"participant": np.repeat(np.arange(total) + 1, len(settings) * k),
         "condition": np.repeat(conditions, len(settings) * k),
         "setting": np.tile(np.repeat(settings, k), total),
         "interaction": np.tile(np.arange(1, k + 1), total * len(settings)),
         "lane_progress_m": value.ravel(), "passed": 0, "excluded": 0, "complete": 1}
    )  # fmt: skip


def planted_figure4(offset: float, n: int, rng: np.random.Generator) -> pd.DataFrame:
    """``n`` subjects each meeting the four robots; Belief Entropy moved by ``offset`` SDs."""
    robots = np.array(FIGURE4_ROBOTS)
    shift = np.where(robots == "belief-entropy", offset * SD_M, 0.0)  # (C,)
    value = BASE_M + rng.normal(0.0, SD_M, (n, 1)) + shift + rng.normal(0.0, SD_M, (n, 4))
    return pd.DataFrame(
        {"participant": np.repeat(np.arange(n) + 1, len(robots)),
         "condition": np.tile(robots, n), "setting": "highway",
         "interaction": 1, "lane_progress_m": value.ravel()}
    )  # fmt: skip


def trials(design: Design, seed: int, plan: pd.DataFrame | None = None) -> pd.DataFrame:
    """One replicate's trials, from its seed."""
    if design.kind == "online" and design.planted is not None:
        return planted_online(design.config, design.planted, design.n, seed, plan)
    rng = np.random.default_rng(seed)
    if design.kind == "online":
        return population_online(design, rng)
    assert design.planted is not None
    if design.kind == "inperson":
        return planted_inperson(design.config, design.planted.d, design.n, rng)
    return planted_figure4(design.planted.offset, design.n, rng)


# -- what each replicate's analysis found --------------------------------------------------
def expected(design: Design, setting: str) -> str | None:
    """The direction a test should find (None: no effect is planted, either direction counts)."""
    if design.population is not None:
        return "higher:last"  # people who learn to pass
    assert design.planted is not None
    if design.kind == "online":
        settings = design.config.settings if setting == POOLED else [setting]
        k = design.config.trials_per_setting
        rise = sum(
            float(design.planted.trend(s).probability(k) - design.planted.trend(s).probability(1))
            for s in settings
        )
    else:
        rise = design.planted.d
    return None if abs(rise) < 1e-12 else "higher:last" if rise > 0 else "higher:first"


def _direction(first: float | None, last: float | None) -> str | None:
    if first is None or last is None or first == last:
        return None
    return "higher:last" if last > first else "higher:first"


Outcome = dict[tuple[str, str, str], tuple[float | None, str | None]]  # key -> (p, direction)


def analyse(design: Design, data: pd.DataFrame) -> Outcome:
    """Each test's p and direction in one replicate: key (test, condition, setting)."""
    out: Outcome = {}
    if design.kind == "figure4":
        anova, posthoc, _ = paper.across_conditions(data, group="setting")
        for a in anova:
            out[("rm_anova", "all robots", "highway")] = (a.get("pvalue"), None)
        for c in posthoc:
            if "belief-entropy" in (c["a"], c["b"]):
                other = c["b"] if c["a"] == "belief-entropy" else c["a"]
                sign = c["statistic"] if c["a"] == "belief-entropy" else -c["statistic"]
                way = None if sign == 0 else f"higher:{other if sign < 0 else 'belief-entropy'}"
                out[("holm_t", f"belief-entropy vs {other}", "highway")] = (c["pvalue_adj"], way)
        return out
    tests = [("wilcoxon", "passed")] if design.kind == "online" else []
    if design.kind == "inperson" or design.population is not None:
        tests.append(("t", "lane_progress_m"))
    for test, value in tests:
        for row in paper.first_vs_last(data, value, test):
            name = "wilcoxon" if test == "wilcoxon" else "paired_t"
            p = row.get("pvalue")
            out[(name, row["condition"], row["setting"])] = (
                None if p is None else float(p),
                _direction(row["first_mean"], row["last_mean"]),
            )
    return out


def _chunk(design: Design, seeds: Sequence[int]) -> list[Outcome]:
    """The analyses of the replicates of ``seeds`` (one task on a worker)."""
    plan = schedules(design.config, design.n) if design.kind == "online" else None
    if design.population is not None:
        plan = None
    return [analyse(design, trials(design, s, plan)) for s in seeds]


def run(
    design: Design,
    replicates: int,
    seed: int,
    scheduler: str | None = None,
    progress: Callable[[int], None] | None = None,
    chunk: int = 25,
) -> list[Outcome]:
    """Every replicate's analysis, in order: in this process, or on a Dask cluster."""
    if replicates < 1:
        raise ValueError("--replicates must be at least 1")
    seeds = [replicate_seed(seed, r) for r in range(replicates)]
    parts = [seeds[i : i + chunk] for i in range(0, len(seeds), chunk)]
    if scheduler:
        try:
            from distributed import Client, as_completed
        except ImportError:
            raise ValueError("--scheduler needs dask's distributed package") from None
        with Client(scheduler) as client:
            futures = [client.submit(_chunk, design, p, pure=False) for p in parts]
            sizes = {f.key: len(p) for f, p in zip(futures, parts, strict=True)}
            for f in as_completed(futures):
                f.result()
                if progress:
                    progress(sizes[f.key])
            return [o for f in futures for o in f.result()]
    out: list[Outcome] = []
    for p in parts:
        out += _chunk(design, p)
        if progress:
            progress(len(p))
    return out


def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    ci = sps.binomtest(k, n).proportion_ci(level, method="exact")
    return float(ci.low), float(ci.high)


def rates(design: Design, outcomes: Sequence[Outcome]) -> list[dict[str, Any]]:
    """Per test: how often it detected, with its 95% Clopper-Pearson interval."""
    keys: dict[tuple[str, str, str], None] = {}
    for o in outcomes:
        keys.update(dict.fromkeys(o))
    rows = []
    for key in keys:
        test, condition, setting = key
        want = _want(design, key)
        hits = 0
        for o in outcomes:
            p, way = o.get(key, (None, None))
            hits += p is not None and p < design.alpha and (want is None or way == want)
        low, high = clopper_pearson(hits, len(outcomes))
        rows.append(
            {"setting": setting, "test": test, "condition": condition, "n": design.n,
             "direction": want or "either", "detections": hits, "replicates": len(outcomes),
             "rate": hits / len(outcomes), "ci": [low, high],
             "analytic": analytic(design, test, setting)}
        )  # fmt: skip
    return rows


def _want(design: Design, key: tuple[str, str, str]) -> str | None:
    test, condition, setting = key
    if design.kind != "figure4":
        return expected(design, setting)
    assert design.planted is not None
    if test == "rm_anova" or design.planted.offset == 0:
        return None
    other = condition.removeprefix("belief-entropy vs ")
    return f"higher:{other}" if design.planted.offset < 0 else "higher:belief-entropy"


# -- analytic power --------------------------------------------------------------------------
def paired_t_power(d: float, n: int, alpha: float = ALPHA) -> float:
    """Two-sided paired t at level ``alpha``: P(reject, in the direction of ``d``)."""
    df, nc = n - 1, abs(d) * math.sqrt(n)
    crit = sps.t.ppf(1 - alpha / 2, df)
    return float(sps.nct.sf(crit, df, nc))


def changes_distribution(up: float, down: float, n: int) -> np.ndarray:
    """P(U = u, V = v) of ``n`` pairs, each +1 with probability ``up``, -1 with ``down``:
    ``(n+1, n+1)``, zero where u + v > n."""
    u = np.arange(n + 1)[:, None]
    v = np.arange(n + 1)[None, :]
    rest = n - u - v
    ok = rest >= 0
    rest = np.where(ok, rest, 0)
    logp = (
        gammaln(n + 1) - gammaln(u + 1) - gammaln(v + 1) - gammaln(rest + 1)
        + u * np.log(max(up, 1e-300)) + v * np.log(max(down, 1e-300))
        + rest * np.log(max(1.0 - up - down, 1e-300))
    )  # fmt: skip
    return np.where(ok, np.exp(logp), 0.0)


def changes_rejected(
    size: int, alpha: float = ALPHA, method: stats.Method | None = None
) -> np.ndarray:
    """Where the Wilcoxon of ±1 changes rejects with more rising (``(size+1, size+1)`` over
    counts u rising, v falling). With ties dropped and every |change| = 1, all ranks tie at
    (m+1)/2 for m changes, so ``stats.wilcoxon``'s p is a function of the counts: its Z
    (tie-corrected normal approximation), or exactly, since the rank sum counts the rising
    pairs, the two-sided sign test's 2 P(Bin(m, 1/2) <= min(u, v)).

    ``method``: how the p is computed, as ``stats.wilcoxon`` takes it (default: the
    analysis's, ``paper.WILCOXON_METHOD``: exact up to ``stats.EXACT_MAX`` changes)."""
    method = paper.WILCOXON_METHOD if method is None else method
    u = np.arange(size + 1)[:, None]
    v = np.arange(size + 1)[None, :]
    m = (u + v).astype(float)
    mm = np.maximum(m, 1.0)
    var = mm * (mm + 1) * (2 * mm + 1) / 24.0 - (mm**3 - mm) / 48.0
    smaller = np.minimum(u, v) * (mm + 1) / 2.0
    z = (smaller - mm * (mm + 1) / 4.0) / np.sqrt(np.where(var > 0, var, 1.0))
    p = 2 * sps.norm.cdf(z)
    if method != "approx":
        exact = np.minimum(1.0, 2 * sps.binom.cdf(np.minimum(u, v), (u + v), 0.5))
        p = np.where((m <= stats.EXACT_MAX) | (method == "exact"), exact, p)
    return (m > 0) & (var > 0) & (p < alpha) & (u > v)


def changes_wilcoxon_power(up: float, down: float, n: int, alpha: float = ALPHA) -> float:
    """The Wilcoxon of ``n`` pairs whose changes are +1 with probability ``up``, -1 with
    ``down`` (else 0): P(p < alpha with more rising), exactly, over every count of changes."""
    return float((changes_distribution(up, down, n) * changes_rejected(n, alpha)).sum())


def stacked_changes_power(
    groups: Sequence[tuple[float, float, int]], alpha: float = ALPHA
) -> float:
    """The same over pairs stacked from groups ``(up, down, n)`` (e.g. each setting's pairs)."""
    from scipy.signal import fftconvolve

    total = np.ones((1, 1))
    for up, down, n in groups:
        total = np.clip(fftconvolve(total, changes_distribution(up, down, n)), 0.0, None)
    size = total.shape[0] - 1
    return float((total * changes_rejected(size, alpha)).sum())


def first_last_from_changes(up: float, down: float, rare_first: bool = True) -> tuple[float, float]:
    """(P(pass) at the first interaction, at the last) that give these shares of rising
    (yield, then pass) and falling pairs with first and last independent: the root of
    ``(1 - x)(x + up - down) = up`` with the lower first pass rate, or the higher one
    (``rare_first=False``, where people pass from the start)."""
    rise = up - down
    disc = (1 - rise) ** 2 - 4 * (up - rise)
    if disc < 0:
        raise ValueError("no independent first and last pass rates give these changes")
    x = ((1 - rise) - math.sqrt(disc)) / 2 if rare_first else ((1 - rise) + math.sqrt(disc)) / 2
    return x, x + rise


def at_paper(claim: Any, alpha: float = ALPHA) -> dict[str, Any]:
    """ "Would we have seen it?": a claim's power at the paper's n under an effect of the
    paper's size (``analysis.paper_claims.Claim``), computed exactly or analytically.

    Online: the paper's counts of rising and falling pairs (41 and 2 of 90 on the highway
    and intersection, 8 and 4 of 45 on the roundabout) as independent first and last pass
    rates, the Wilcoxon enumerated over every count. t-tests: d_z = |t| / sqrt(n), the
    noncentral t. The simulation tests check both against replicate studies.
    """
    from analysis.calibration import PAPER

    shares = {t.name: t.value for t in PAPER}
    hw = (shares["online.hw+int.up"], shares["online.hw+int.down"])
    rb = (shares["online.roundabout.up"], shares["online.roundabout.down"])
    if claim.test == "wilcoxon":
        per = {"highway": hw, "intersection": hw, "roundabout": rb}
        if claim.setting == "all":
            rate = stacked_changes_power([(*hw, 90), (*rb, 45)], alpha)
            how = "135 stacked pairs: 41 up, 2 down of 90; 8 up, 4 down of 45"
        else:
            up, down = per[str(claim.setting)]
            rate = changes_wilcoxon_power(up, down, 45, alpha)
            first, last = first_last_from_changes(up, down, claim.setting != "roundabout")
            how = (f"{up:.3f} rising, {down:.3f} falling per pair: passing {first:.2f} at the "
                   f"first interaction, {last:.2f} at the last")  # fmt: skip
        return {"rate": rate, "n": claim.n, "how": how, "method": "exact"}
    if claim.test == "paired_t" and claim.statistic is not None and claim.n:
        d = abs(claim.statistic) / math.sqrt(claim.n)
        return {"rate": paired_t_power(d, claim.n, alpha), "n": claim.n,
                "how": f"d_z = |t| / sqrt(n) = {d:.2f}", "method": "noncentral t"}  # fmt: skip
    return {"rate": None, "n": claim.n, "how": "the paper prints no statistic to size it",
            "method": None}  # fmt: skip


def analytic(design: Design, test: str, setting: str) -> float | None:
    """The analytic power of a test where one exists for the design, else None."""
    if design.planted is None:
        return None
    if design.kind == "inperson" and test == "paired_t" and design.planted.d:
        settings = len(design.config.settings)
        # a participant's mean over independent settings: the change's SD shrinks by sqrt(S)
        d = design.planted.d * (math.sqrt(settings) if setting == POOLED else 1.0)
        return paired_t_power(d, design.n, design.alpha)
    if design.kind == "online" and test == "wilcoxon" and setting != POOLED:
        t = design.planted.trend(setting)
        k = design.config.trials_per_setting
        first, last = float(t.probability(1)), float(t.probability(k))
        up, down = (1 - first) * last, first * (1 - last)
        if up < down:
            up, down = down, up  # the same test, the other way round
        power = changes_wilcoxon_power(up, down, design.n, design.alpha)
        if abs(up - down) < 1e-12:
            power *= 2  # a null: either direction counts
        return power
    return None


# -- the whole command -----------------------------------------------------------------------
def design_of(
    kind: str,
    config: StudyConfig | None,
    n: int,
    planted: Planted | None,
    population: Any = None,
    banks: dict[str, Any] | None = None,
) -> Design:
    if config is None:
        config = DRIVING if kind == "inperson" else ONLINE
    if kind == "inperson" and config.mode != "in-person":
        config = config.model_copy(update={"mode": "in-person"})
    return Design(kind, config, n, planted, population, banks or {})


def power(
    design: Design,
    replicates: int,
    seed: int,
    sweep: Iterable[int] = (),
    scheduler: str | None = None,
    progress: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """Detection rates at ``design.n`` and at each n of ``sweep`` (the curve)."""
    ns = sorted({design.n, *sweep})
    curves: list[dict[str, Any]] = []
    at_n: list[dict[str, Any]] = []
    for n in ns:
        d = replace(design, n=n)
        rows = rates(d, run(d, replicates, seed, scheduler, progress))
        curves += rows
        if n == design.n:
            at_n = rows
    return {
        "design": {
            "kind": design.kind, "study": design.config.name, "n": design.n,
            "conditions": [c.name for c in design.config.conditions],
            "settings": list(design.config.settings),
            "trials_per_setting": design.config.trials_per_setting,
            "planted": design.planted.text() if design.planted else None,
            "population": getattr(design.population, "description", None),
            "alpha": design.alpha, "replicates": replicates, "seed": seed,
            "paper_n": PAPER_N[design.kind],
        },
        "tests": at_n,
        "curve": curves if len(ns) > 1 else [],
    }  # fmt: skip


def headline(result: dict[str, Any]) -> tuple[str, str, str]:
    """The test a design's power curve shows: (test, condition, setting)."""
    kind = result["design"]["kind"]
    condition = result["design"]["conditions"][0]
    if kind == "figure4":
        return ("holm_t", "belief-entropy vs stackelberg", "highway")
    setting = POOLED if len(result["design"]["settings"]) > 1 else result["design"]["settings"][0]
    return ("wilcoxon" if kind == "online" else "paired_t", condition, setting)
