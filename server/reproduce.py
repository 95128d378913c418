"""`influence reproduce`: every experiment of the paper with simulated participants.

From one seed, each through the code path a real study of its kind takes:

- **Section 4, online**: two studies configured as the demo study (highway,
  intersection, roundabout x 12, the Stackelberg robot) in a SQLite file,
  served by ``influence serve`` in a child process, taken over HTTP by
  ``influence bots`` of each adaptive type (memory, belief), then read back
  through the long export (``analysis.load``), as ``influence analyze`` does.
- **Section 4, in person**: simulated drivers of each adaptive type, 12
  interactions per setting beside the Stackelberg robot, through the
  simulation experiment's runner (``humans.experiment``), whose closed loop
  (``sim.episode``) and replanning robot (``planners.policy.Replanning``)
  are those of the live drives. Driver ``d`` has its own seed.
- **Section 5**: the 4 x 5 grid of ``influence simulate`` on the highway.
- **Section 6**: the drone crossing, each simulated person meeting both
  robots in a balanced order and keeping what it learned (``humans.within``);
  twice, with the text's Belief Entropy drone (eq. M4) and with the authors'
  (``belief-entropy-authors``), the same people in both.

Beside the paper's two adaptive humans, the people who learn from outcomes
take part everywhere, each one drawn from the population (``--population``,
by default the shipped, calibrated one).

Every simulated interaction runs through ``experiment.run_jobs``: in local
processes, or on a Dask cluster with ``scheduler``. Then ``analysis.claims``
sets our statistics beside the paper's (``analysis.paper_claims``).
"""

from __future__ import annotations

import secrets
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import httpx
import pandas as pd

from server.humans.experiment import (
    PEOPLE,
    Job,
    by_pair,
    default_participants,
    frozen_people,
    groups,
    human_type,
    people_of,
    run_jobs,
)
from server.humans.population import Population
from server.humans.within import Within, balanced, person_seed

# The simulated humans who learn, as the paper's participants: its two and ours, who learn
# from outcomes; the threshold learner only walks (``learners.has_radius``).
ADAPTIVE = ("memory", "belief", "outcome-learner")
WALKING = (*ADAPTIVE, "threshold-learner")
DRIVING = ("highway", "intersection", "roundabout")
DRONES = ("belief-entropy", "belief-entropy-authors")  # each met beside the Stackelberg drone


@dataclass(frozen=True)
class Sizes:
    """How many of everything: the paper's, or a quick run's."""

    bots: int  # online participants of each adaptive type
    online_trials: int  # per setting
    drivers: int  # in-person drivers of each type
    drives: int  # interactions per setting
    grid: int  # interactions per robot x human pair (section 5)
    walkers: int  # drone-study people of each type
    crossings: int  # interactions with each robot


FULL = Sizes(bots=45, online_trials=12, drivers=10, drives=12, grid=100, walkers=11,
             crossings=25)  # fmt: skip
QUICK = Sizes(bots=3, online_trials=2, drivers=3, drives=2, grid=3, walkers=4, crossings=2)


def grid_humans(population: Population, seed: int) -> tuple[list[str], dict[str, Any]]:
    """Section 5's humans, each population type as ``PEOPLE`` people, and their parameters."""
    return people_of(default_participants("highway")[1], population, PEOPLE, seed)


def _drivers(sizes: Sizes, seed: int, population: Population) -> list[Job]:
    """In person: driver ``d`` of each adaptive type, one job per setting and driver (the
    population type's driver ``d`` the same person in every setting)."""
    names, people = people_of(ADAPTIVE, population, sizes.drivers, seed)
    jobs = []
    for setting in DRIVING:
        for d in range(sizes.drivers):
            own = tuple(n for n in names if "#" not in n or n.endswith(f"#{d}"))
            mine = {n: people[n] for n in own if n in people}
            jobs.append(Job("stackelberg", own, sizes.drives, person_seed(seed, d), setting,
                            people=frozen_people(mine)))  # fmt: skip
    return jobs


def _jobs(sizes: Sizes, seed: int, population: Population) -> dict[str, list[Any]]:
    robots = default_participants("highway")[0]
    names, people = grid_humans(population, seed)
    return {
        "grid": groups(robots, names, sizes.grid, seed, "highway", people=people),
        "inperson": _drivers(sizes, seed, population),
        "drone": [
            job
            for robot in DRONES
            for h in WALKING
            for job in balanced(
                h, sizes.walkers, ("stackelberg", robot), sizes.crossings, seed, "drone", population
            )
        ],
    }


def _inperson_frame(jobs: list[Job], results: list[Any], drivers: int) -> pd.DataFrame:
    rows = []
    for k, (job, result) in enumerate(zip(jobs, results, strict=True)):
        driver = k % drivers
        for name, interactions in zip(job.humans, result, strict=True):
            human = human_type(name)
            rows += [
                {
                    "participant": f"{human}-{driver}", "population": human,
                    "setting": x.setting, "interaction": x.number, "seed": x.seed,
                    "lane_progress_m": x.metrics["lane_progress_m"],
                    "first": x.metrics["first"], "collision": int(x.metrics["collision"]),
                }
                for x in interactions
            ]  # fmt: skip
    return pd.DataFrame(rows)


def run_online(
    sizes: Sizes,
    seed: int,
    workdir: Path,
    tick: Callable[[], None] | None = None,
    population: str | None = None,
) -> pd.DataFrame:
    """The online study, served and taken over HTTP; its long export, with ``population``."""
    from analysis import load
    from server.bots import free_port, run_bots, spawn_server, wait_until_up
    from server.store.auth import create_experimenter
    from server.store.db import make_engine, migrate, session_factory, transaction
    from server.store.studies import create_study, open_study
    from server.study.config import StudyConfig
    from server.study.presets import ONLINE

    db = f"sqlite:///{workdir / 'online.db'}"
    migrate(db)
    engine = make_engine(db)
    password = secrets.token_urlsafe(16)
    with transaction(session_factory(engine)) as session:
        for h in ADAPTIVE:
            config = {**ONLINE.model_dump(mode="json"), "name": f"online-{h}",
                      "trials_per_setting": sizes.online_trials, "seed": seed}  # fmt: skip
            create_study(session, StudyConfig.model_validate(config))
            # Bots take it, paid by no code: the placeholders may stay.
            open_study(session, f"online-{h}", placeholders_ok=True)
        create_experimenter(session, "reproduce", password, admin=True)
    engine.dispose()
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    server = spawn_server(db, port)
    try:
        wait_until_up(url)
        sign_in = {"username": "reproduce", "password": password}
        token = httpx.post(f"{url}/api/admin/token", json=sign_in, timeout=60)
        token = token.raise_for_status().json()
        for h in ADAPTIVE:
            tally = run_bots(url, f"online-{h}", sizes.bots, 4, h, seed, token["token"],
                             on_trial=tick, in_order=True, population=population)  # fmt: skip
            if tally["errors"] or tally["completed"] != sizes.bots:
                raise RuntimeError(f"the {h} bots did not all complete: {tally}")
    finally:
        server.terminate()
        server.wait(timeout=60)
    frames = []
    for h in ADAPTIVE:  # the studies number their participants apart: name them by type
        own = load.trials(db, f"online-{h}")
        frames.append(
            own.assign(population=h, participant=h + "-" + own["participant"].astype(str))
        )
    return pd.concat(frames, ignore_index=True)


def run(
    out: Path,
    seed: int = 0,
    quick: bool = False,
    scheduler: str | None = None,
    processes: int | None = None,
    progress: bool = True,
    population: str | None = None,
) -> dict[str, Any]:
    """Every experiment, then claims.json, claims.html, a CSV per experiment, the figures.
    ``population``: the file the learners are drawn from (None: the shipped one)."""
    from tqdm import tqdm

    from analysis import claims, simulation
    from server.humans import population as populations

    sizes = QUICK if quick else FULL
    pop = populations.load(population)
    jobs = _jobs(sizes, seed, pop)
    flat = [j for kind in ("grid", "inperson", "drone") for j in jobs[kind]]
    online_trials = len(ADAPTIVE) * sizes.bots * len(DRIVING) * sizes.online_trials
    total = sum(j.size for j in flat) + online_trials
    walls: dict[str, float] = {}
    t0 = time.perf_counter()
    with tqdm(total=total, unit="interaction", desc="reproducing", disable=not progress) as bar:
        results = run_jobs(flat, processes, bar.update, scheduler)
        walls["simulations_s"] = time.perf_counter() - t0
        t1 = time.perf_counter()
        with tempfile.TemporaryDirectory(prefix="influence-reproduce-") as tmp:
            online = run_online(sizes, seed, Path(tmp), lambda: bar.update(1), population)
        walls["online_s"] = time.perf_counter() - t1
    n_grid, n_inperson = len(jobs["grid"]), len(jobs["inperson"])
    robots, types = default_participants("highway")
    names, _ = grid_humans(pop, seed)
    pairs = by_pair(jobs["grid"], results[:n_grid])
    records = [x for h in names for r in robots for x in pairs[(r, h)]]
    inperson = _inperson_frame(
        jobs["inperson"], results[n_grid : n_grid + n_inperson], sizes.drivers
    )
    drone_jobs: list[Within] = jobs["drone"]
    drone = pd.DataFrame(
        [
            {**row, "variant": next(r for r in job.order if r != "stackelberg")}
            for job, result in zip(drone_jobs, results[n_grid + n_inperson :], strict=True)
            for row in result
        ]
    )
    grid = simulation.frame(records)
    summary = simulation.summarize(grid, list(robots), list(types), seed, sizes.grid, 0.0)
    walls["total_s"] = time.perf_counter() - t0
    run_info = {
        "seed": seed,
        "quick": quick,
        "sizes": asdict(sizes),
        "paper_sizes": asdict(FULL),
        "scheduler": scheduler,
        "wall": {k: round(v, 1) for k, v in walls.items()},
        "drone_orders": [list(j.order) for j in drone_jobs],
        "population": str(population or populations.DEFAULT_FILE),
    }
    return claims.write(
        out,
        run_info,
        {"online": online, "inperson": inperson, "grid": grid, "drone": drone},
        summary,
        records,
    )
