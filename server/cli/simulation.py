"""``influence simulate``, ``reproduce``, ``replay``, ``train-bc``, ``scenarios`` and ``audit``:
the model run without participants."""

from __future__ import annotations

import argparse
import json
import sys

from server.cli.common import DEFAULT_URL, Choices, Subparsers, names, scenario_names, sessions


def _cmd_simulate(args: argparse.Namespace) -> int:
    import time
    from pathlib import Path

    from tqdm import tqdm

    from analysis import simulation
    from server.humans import population
    from server.humans.experiment import check, default_participants, people_of, run_all

    setting = args.setting
    default_robots, default_humans = default_participants(setting)  # unknown settings fail here
    robots = names(args.robots) if args.robots else list(default_robots)
    types = names(args.humans) if args.humans else list(default_humans)
    if not robots or not types:
        raise ValueError("name at least one robot (--robots) and one human (--humans)")
    if args.people < 1:
        raise ValueError("--people must be at least 1")
    if args.sweep:
        return _simulate_sweep(args)
    check(robots, types, args.interactions, setting)  # before any population is drawn
    pop = population.load(args.population)
    people, persons = people_of(types, pop, args.people, args.seed)
    study = args.study or f"simulation-{setting}-seed{args.seed}"
    if args.db:
        from sqlalchemy import select

        from server.store.models import Study

        factory = sessions(args.db)  # migrated once, here
        with factory() as session:  # refuse before hours of work, not after
            if session.scalar(select(Study.id).where(Study.name == study)) is not None:
                raise ValueError(f"a study named {study!r} exists already; choose --study NAME")
    total = len(robots) * len(people) * args.interactions
    t0 = time.perf_counter()
    with tqdm(total=total, unit="interaction", desc="simulating", disable=args.quiet) as bar:
        records = run_all(
            robots, people, args.interactions, args.seed, args.processes, bar.update, setting,
            scheduler=args.scheduler, people=persons,
        )  # fmt: skip
    wall = time.perf_counter() - t0
    data = simulation.frame(records)
    results = simulation.summarize(data, robots, types, args.seed, args.interactions, wall, setting)
    results["population"] = {"file": str(args.population or population.DEFAULT_FILE),
                             "people": args.people if persons else 0}  # fmt: skip
    if args.db:
        from server.store.db import transaction
        from server.store.simulations import store_run

        with transaction(factory) as session:
            store_run(session, study, robots, people, args.interactions, args.seed, records,
                      persons)  # fmt: skip
        results["study"] = study
    paths = simulation.write(results, records, Path(args.out or f"out/{study}"))
    if args.json:
        print(paths["results"].read_text(encoding="utf-8"), end="")
    else:
        for p in results["pairs"]:
            print(
                f"{p['human']:>12} x {p['robot']:<15} lane progress "
                f"{p['lane_progress_m_mean']:6.2f} m (SE {p['lane_progress_m_se'] or 0:.2f})"
            )
        for a in results["anova"]:
            print(f"{a['human']:>12}: {a.get('apa') or a['note']}")
        print(f"wrote {paths['report']} ({wall:.0f} s)")
    return 0


def _simulate_sweep(args: argparse.Namespace) -> int:
    import time
    from pathlib import Path

    from tqdm import tqdm

    from analysis import sweep
    from analysis.report import json_ready

    axes = sweep.parse(args.sweep)
    grid = sweep.cells(axes)
    from server.humans.experiment import default_participants

    car, foot = default_participants("highway"), default_participants("drone")
    per_cell = (len(car[0]) * len(car[1]) * args.interactions
                + len(foot[0]) * len(foot[1]) * args.drone_interactions)  # fmt: skip
    t0 = time.perf_counter()
    with tqdm(total=len(grid) * per_cell, unit="interaction", desc="sweeping",
              disable=args.quiet) as bar:  # fmt: skip
        cells = sweep.run(
            axes, args.interactions, args.seed, args.processes, bar.update, args.scheduler,
            args.drone_interactions,
        )  # fmt: skip
    wall = time.perf_counter() - t0
    out = Path(args.out or f"out/sweep-seed{args.seed}")
    paths = sweep.write(cells, axes, out)
    results = json_ready(
        {
            "sweep": cells, "axes": axes, "interactions": args.interactions,
            "drone_interactions": args.drone_interactions, "seed": args.seed,
            "wall_s": round(wall, 1),
        }
    )  # fmt: skip
    path = out / "results.json"
    path.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    if args.json:
        print(path.read_text(encoding="utf-8"), end="")
    else:
        for c in cells:
            shares = ", ".join(
                f"{k} {c[k]['share']:.2f}"
                for k in sweep.CLAIMS
                if c.get(k, {}).get("share") is not None
            )
            params = " ".join(f"{k}={c[k]}" for k in axes)
            print(f"{params}: {shares}")
        print(f"wrote {path} and {len(paths)} maps and tables ({wall:.0f} s)")
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from pathlib import Path

    from server.reproduce import run

    if args.render_only:
        from analysis.claims import render

        result = render(Path(args.out))
        print(f"wrote {Path(args.out) / 'claims.html'} from the CSVs there")
        return 0
    result = run(Path(args.out), args.seed, args.quick, args.scheduler, args.processes,
                 progress=not args.quiet, population=args.population)  # fmt: skip
    width = max((len(o["population"]) for c in result["claims"] for o in c["ours"]), default=0)
    for c in result["claims"]:
        for o in c["ours"]:
            agree = o["agree"]
            print(f"{c['id']:<24}{o['population']:<{width + 2}}direction {agree['direction']!s:<6} "
                  f"significance {agree['significance']!s:<6}{o.get('n_note') or ''}")  # fmt: skip
    print(f"wrote {Path(args.out) / 'claims.html'} ({result['run']['wall']['total_s']} s)")
    return 0


def _cmd_replay(args: argparse.Namespace) -> int:
    from server.humans.experiment import run_all
    from server.store.replay import replay

    def simulate(robots, humans, interactions, seed, setting, people=None):  # type: ignore[no-untyped-def]
        return run_all(robots, humans, interactions, seed, args.processes, setting=setting,
                       people=people)  # fmt: skip

    with sessions(args.db)() as session:
        result = replay(session, args.study, args.participant, simulate)
    if args.json:
        print(json.dumps(result))
    else:
        kinds = ", ".join(f"{n} {k}" for k, n in result["by_kind"].items() if n)
        print(f"{result['checked']} trials re-simulated ({kinds or 'none'}), "
              f"{len(result['differences'])} differ")  # fmt: skip
        for d in result["differences"]:
            print(f"  participant {d['participant']} trial {d['trial']} ({d['kind']}): "
                  f"{', '.join(d['fields'])}")  # fmt: skip
    return 0 if not result["differences"] else 1


def _cmd_train_bc(args: argparse.Namespace) -> int:
    from server.humans import training

    if bool(args.synthetic) == bool(args.study):
        raise ValueError("give either --db URL --study NAME or --synthetic")
    if args.synthetic:
        policy = training.from_synthetic(args.interactions)
    else:
        from server.store.trajectories import complete_drives

        with sessions(args.db)() as session:
            drives = complete_drives(session, args.study, args.setting)
        source = f"study {args.study}"
        policy = training.from_drives(drives, args.interactions, args.setting, source)
    policy.save(args.out)
    print(f"wrote {args.out}: {policy.meta['samples']} samples from {policy.meta['source']}")
    return 0


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from server.registry import UnknownName
    from server.sim import scenarios

    if args.name:
        try:
            print(json.dumps(scenarios.get(args.name).to_dict(), indent=2))
        except UnknownName as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        return 0
    for name in scenarios.names():
        print(f"{name:<13}{scenarios.get(name).title}")
    return 0


def _cmd_audit(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from server import planners
    from server.sim import scenarios
    from server.study.audit import AIMS, audit

    settings = [args.setting] if args.setting else scenarios.names()
    names = planners.names() if args.planner == "all" else [args.planner]  # argparse checked
    params = {} if args.rewards is None else {"rewards": args.rewards}
    total = len(settings) * len(names) * args.seeds
    with tqdm(total=total, unit="start", desc="auditing", disable=args.json or args.quiet) as bar:
        rows = audit(settings, names, args.seeds, params, args.processes, bar.update)
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    keys = list(AIMS)
    print(f"{'setting':<13}{'planner':<15}" + "".join(f"{k:>20}" for k in keys))
    for row in rows:
        cells = "".join(f"{row[k]:>20.3f}" for k in keys)
        print(f"{row['setting']:<13}{row['planner']:<15}{cells}")
    print("aims: " + ", ".join(f"{k} {op} {v}" for k, (op, v) in AIMS.items()))
    return 0


def _planner_names() -> list[str]:
    from server import planners

    return planners.names()


def register(sub: Subparsers) -> None:
    sim = sub.add_parser(
        "simulate", help="the paper's simulation experiment: every robot with every human"
    )
    sim.add_argument(
        "--setting",
        default="highway",
        choices=Choices(scenario_names),
        metavar="SETTING",
        help="a registered scenario: highway (section 5) or drone (section 6), or another",
    )
    sim.add_argument("--robots", help="comma-separated (default: the paper's for the setting)")
    sim.add_argument("--humans", help="comma-separated (default: the paper's for the setting)")
    sim.add_argument("--interactions", type=int, default=100)
    sim.add_argument(
        "--sweep",
        action="append",
        metavar="NAME=V1,V2",
        help="run the claims over a grid of planner/human parameters (repeatable)",
    )
    sim.add_argument(
        "--drone-interactions", type=int, default=25, help="sweep: drone interactions per pair"
    )
    sim.add_argument("--scheduler", help="a Dask scheduler (tcp://HOST:PORT) to run pairs on")
    sim.add_argument(
        "--population",
        help="population file of the people who learn from outcomes (default: the shipped one)",
    )
    sim.add_argument(
        "--people", type=int, default=10,
        help="people of each population type (outcome-learner, threshold-learner; default 10)",
    )  # fmt: skip
    sim.add_argument("--seed", type=int, default=0)
    sim.add_argument("--db", help="also store the run as a study in this database")
    sim.add_argument("--study", help="the study's name (default simulation-seed<SEED>)")
    sim.add_argument("--out", help="directory for results.json and figures (default out/<study>)")
    sim.add_argument("--processes", type=int, help="worker processes (default: every core)")
    sim.add_argument("--json", action="store_true", help="print results.json")
    sim.add_argument("--quiet", action="store_true", help="no progress bar")
    sim.set_defaults(func=_cmd_simulate)

    rpr = sub.add_parser(
        "reproduce",
        help="every experiment of the paper with simulated participants: claims.json, .html",
        description="Run the paper's experiments (sections 4, 5, 6) with simulated "
        "participants, each through the code path a real study takes, and set every claim's "
        "statistic beside ours: claims.json, claims.html, a CSV per experiment, figures.",
    )
    rpr.add_argument("--seed", type=int, default=0)
    rpr.add_argument("--quick", action="store_true", help="small n (minutes, not the paper's)")
    rpr.add_argument("--scheduler", help="a Dask scheduler (tcp://HOST:PORT) for the simulations")
    rpr.add_argument("--processes", type=int, help="worker processes (default: every core)")
    rpr.add_argument("--out", required=True, help="directory for claims.json, claims.html, CSVs")
    rpr.add_argument("--quiet", action="store_true", help="no progress bar")
    rpr.add_argument(
        "--population",
        help="population file the learners are drawn from (default: the shipped one)",
    )
    rpr.add_argument(
        "--render-only",
        action="store_true",
        help="run nothing: compute claims.json and claims.html again from --out's CSVs",
    )
    rpr.set_defaults(func=_cmd_reproduce)

    rep = sub.add_parser("replay", help="re-simulate stored trials and report any that differ")
    rep.add_argument("--db", default=DEFAULT_URL, help="database URL")
    rep.add_argument("--study", required=True)
    rep.add_argument("--participant", type=int)
    rep.add_argument("--json", action="store_true")
    rep.add_argument("--processes", type=int, help="for a simulation run: worker processes")
    rep.set_defaults(func=_cmd_replay)

    bc = sub.add_parser("train-bc", help="fit a Behavior Cloning human on stored driving")
    bc.add_argument("--db", default=DEFAULT_URL, help="database URL (with --study)")
    bc.add_argument("--study", help="a study with stored trajectories (in-person or simulated)")
    bc.add_argument("--synthetic", action="store_true", help="the shipped SYNTHETIC set instead")
    bc.add_argument("--interactions", default="first:4", help="first:N or last:N per participant")
    bc.add_argument(
        "--setting", default="highway", choices=Choices(scenario_names), metavar="SETTING"
    )
    bc.add_argument("--out", required=True, help="model file to write (JSON)")
    bc.set_defaults(func=_cmd_train_bc)

    scen = sub.add_parser("scenarios", help="list the registered scenarios, or print one as JSON")
    scen.add_argument(
        "name", nargs="?", help="print this scenario's geometry and parameters as JSON"
    )
    scen.set_defaults(func=_cmd_scenarios)

    aud = sub.add_parser(
        "audit", help="is each setting a real interaction? conflict, reactions, who went first"
    )
    aud.add_argument(
        "--setting",
        choices=Choices(scenario_names),
        metavar="SETTING",
        help="one setting (default: every registered one)",
    )
    aud.add_argument(
        "--planner",
        default="stackelberg",
        choices=Choices(_planner_names, "all"),
        metavar="PLANNER",
        help="a planner, or all (default stackelberg)",
    )
    aud.add_argument(
        "--seeds", type=int, default=200, help="seeded starts per setting (default 200)"
    )
    aud.add_argument(
        "--rewards", help="plan with this reward set: paper, authors (default: each setting's own)"
    )
    aud.add_argument("--processes", type=int, help="worker processes (default: every core)")
    aud.add_argument("--json", action="store_true", help="print one JSON object per row")
    aud.add_argument("--quiet", action="store_true", help="no progress bar")
    aud.set_defaults(func=_cmd_audit)
