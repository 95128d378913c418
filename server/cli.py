"""The ``influence`` command line."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from server import __version__

DEFAULT_URL = "sqlite:///influence.db"


def _cmd_demo(args: argparse.Namespace) -> int:
    from server.sim.demo import run_demo

    rows = run_demo(seed=args.seed)
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"One simulated interaction per scenario (seed {args.seed}); the robot cruises,")
    print("the human drives its route at 90% of its top speed.\n")
    header = (
        f"{'scenario':<13}{'progress m':>11}{'progress px':>12}{'first':>7}"
        f"{'collision':>10}{'min gap m':>10}{'reversed s':>11}"
    )
    print(header)
    print("-" * len(header))
    for r in rows:
        print(
            f"{r['scenario']:<13}{r['lane_progress_m']:>11.2f}{r['lane_progress_px']:>12.1f}"
            f"{r['first']:>7}{'yes' if r['collision'] else 'no':>10}"
            f"{r['min_distance_m']:>10.2f}{r['robot_reversed_s']:>11.1f}"
        )
    return 0


def _cmd_serve(args: argparse.Namespace) -> int:
    import os

    import uvicorn
    from pydantic import ValidationError

    from server.api.app import create_app, prepare
    from server.api.limits import UVICORN
    from server.settings import from_arguments

    try:
        settings = from_arguments(args)
    except ValidationError as exc:
        for e in exc.errors():
            field = ".".join(str(p) for p in e["loc"])
            print(f"error: {field}: {e['msg']}", file=sys.stderr)
        return 2
    if settings.workers > 1 and settings.db.startswith("sqlite"):
        print(
            "error: --workers > 1 needs PostgreSQL (--db postgresql+psycopg://...): SQLite "
            "allows one writer at a time and its file cannot be shared safely by many servers",
            file=sys.stderr,
        )
        return 2
    base = f"http://{settings.host}:{settings.port}"
    print(
        f"influence-study {__version__} serving {_without_password(settings.db)} with "
        f"{settings.workers} worker(s)"
    )
    print(f"demo study participant link: {base}/s/demo")
    prolific = "PROLIFIC_PID={{%PROLIFIC_PID%}}&STUDY_ID={{%STUDY_ID%}}&SESSION_ID={{%SESSION_ID%}}"
    print(f"  Prolific: {base}/s/demo?{prolific}")
    print(f"in-person demos: {base}/s/demo-driving (drive live), {base}/s/demo-drone (a drone)")
    print(f"experimenter pages: {base}/admin (accounts: influence admin create)")
    sys.stdout.flush()
    server = {
        "host": settings.host, "port": settings.port, "log_level": settings.log_level,
        "forwarded_allow_ips": settings.forwarded_allow_ips, **UVICORN,
    }  # fmt: skip
    if settings.workers == 1:
        app = create_app(settings.db, settings=settings, trial_processes=True)
        uvicorn.run(app, **server)
        return 0
    from server.study.precompute import shared_directory

    prepare(settings.db)  # once, before the workers start
    with shared_directory(settings.trial_dir) as trial_dir:  # the workers' simulated trials
        settings = settings.model_copy(update={"trial_dir": trial_dir})
        os.environ.update(settings.environment())  # each worker reads the same settings
        uvicorn.run("server.api.app:app_from_env", factory=True, workers=settings.workers, **server)
    return 0


def _without_password(url: str) -> str:
    """The database URL as it may be printed (a log must not carry the password)."""
    from sqlalchemy.engine import make_url

    try:
        return make_url(url).render_as_string(hide_password=True)
    except Exception:  # an unparsable URL fails loudly at connect time instead
        return "(database URL)"


def _sessions(url: str):  # type: ignore[no-untyped-def]
    from server.store.db import make_engine, migrate, session_factory

    migrate(url)
    return session_factory(make_engine(url))


def _cmd_admin(args: argparse.Namespace) -> int:
    import getpass
    from datetime import UTC, datetime

    from server.store.auth import create_experimenter, revoke_all
    from server.store.db import transaction

    if args.admin_action == "revoke":
        with transaction(_sessions(args.db)) as session:
            n = revoke_all(session, args.username, datetime.now(UTC))
        print(f"revoked {n} token(s) of {args.username!r}")
        return 0
    if args.password_stdin:
        password = sys.stdin.readline().rstrip("\n")
    else:
        password = getpass.getpass(f"password for {args.username}: ")
    with transaction(_sessions(args.db)) as session:
        create_experimenter(session, args.username, password, admin=args.admin)
    kind = "admin" if args.admin else "experimenter"
    print(f"{kind} {args.username!r} created")
    return 0


def _cmd_study(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from server.store import audit, deletion, roles, studies
    from server.store.db import transaction
    from server.study.config import StudyConfig, validation_errors

    factory = _sessions(args.db)
    actor = audit.command_line()
    with transaction(factory) as session:
        if args.action == "list":
            for s in studies.list_studies(session):
                print(f"{s.name:<24} v{s.version:<3} {s.state}")
            return 0
        if args.action in ("create", "update"):
            try:
                config = StudyConfig.model_validate_json(open(args.config).read())
            except ValidationError as exc:
                for e in validation_errors(exc):
                    print(f"error: {e['field'] or 'config'}: {e['message']}", file=sys.stderr)
                return 2
            if args.action == "create":
                study = studies.create_study(session, config, actor)
                if args.owner:
                    roles.set_role(session, study, args.owner, "owner", actor)
            else:
                study = studies.update_study(session, args.name or config.name, config, actor)
        elif args.action in ("open", "pause", "close"):
            state = {"open": "open", "pause": "paused", "close": "closed"}[args.action]
            study = studies.set_state(session, args.name, state, actor)
        elif args.action == "collaborators":
            study = studies.get_study(session, args.name)
            if args.add:
                username, _, role = args.add.partition("=")
                roles.set_role(session, study, username, role or "viewer", actor)
            if args.remove:
                roles.remove(session, study, args.remove, actor)
            print(json.dumps(roles.collaborators(session, study), indent=2))
            return 0
        elif args.action == "audit":
            study = studies.get_study(session, args.name)
            print(json.dumps(audit.entries(session, study.id), indent=2))
            return 0
        elif args.action == "delete-participant":
            if not args.yes:
                print(
                    "error: deleting a participant's data cannot be undone; add --yes to confirm",
                    file=sys.stderr,
                )
                return 2
            removed = deletion.delete_participant(
                session, args.name, external_id=args.external_id, token=args.token, actor=actor
            )
            print(json.dumps(removed))
            return 0
        else:
            study = studies.get_study(session, args.name)
        config = studies.study_config(study).model_dump(mode="json")
        print(json.dumps({"name": study.name, "version": study.version, "state": study.state,
                          "config": config}, indent=2))  # fmt: skip
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from pathlib import Path

    from server.store import audit, studies
    from server.store.db import transaction
    from server.store.exports import ROWS, stream

    factory = _sessions(args.db)
    tables = list(ROWS) if args.table == "all" else [args.table]
    out = Path(args.out)
    if args.raw_ids:
        with transaction(factory) as session:
            study = studies.get_study(session, args.study)
            audit.record(session, audit.command_line(), study.id, "raw-ids-exported",
                         table=args.table)  # fmt: skip
    if len(tables) > 1:
        out.mkdir(parents=True, exist_ok=True)
    for table in tables:
        path = out / f"{args.study}-{table}.{args.format}" if len(tables) > 1 else out
        with factory() as session, open(path, "w", newline="") as f:
            for chunk in stream(session, args.study, table, args.format, raw_ids=args.raw_ids):
                f.write(chunk)
        print(f"wrote {path}")
    return 0


def _cmd_bots(args: argparse.Namespace) -> int:
    import os

    from server.bots import run_bots

    token = args.token or os.environ.get("INFLUENCE_TOKEN")
    result = run_bots(args.url, args.study, args.n, args.concurrency, args.policy, args.seed,
                      token, args.watch, in_order=args.in_order)  # fmt: skip
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key:<16}{value}")
    return 0 if result["errors"] == 0 else 1


def _cmd_replay(args: argparse.Namespace) -> int:
    from server.humans.experiment import run_all
    from server.store.replay import replay

    def simulate(robots, humans, interactions, seed, setting):  # type: ignore[no-untyped-def]
        return run_all(robots, humans, interactions, seed, args.processes, setting=setting)

    with _sessions(args.db)() as session:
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


def _cmd_analyze(args: argparse.Namespace) -> int:
    from pathlib import Path

    from analysis import load, paper, report
    from analysis.examples import examples
    from server.sim import scenarios

    if bool(args.trials) == bool(args.study):
        raise ValueError("give either --db URL --study NAME or --trials FILE.csv")
    checks = args.include_attention_checks
    if args.trials:
        trials = load.from_csv(args.trials, attention=checks)
        title = f"Analysis of {Path(args.trials).name}"
    else:
        trials = load.trials(args.db, args.study, attention=checks)
        title = f"Analysis of study {args.study}"
    if trials.empty:
        raise ValueError("no trials to analyse (is the study name right, has anyone taken part?)")
    results = paper.analyze(trials, group=args.group, subject=args.subject)
    drawn = examples(args.db, trials) if args.study else None
    titles = {n: scenarios.get(n).title for n in scenarios.names()}
    paths = report.write(results, Path(args.out), title, titles, drawn)
    if args.json:
        print(paths["results"].read_text(encoding="utf-8"), end="")
    else:
        s = results["summary"]
        print(f"{s['participants']} participants, {s['trials']} trials analysed "
              f"({s['excluded_participants']} excluded participants left out)")  # fmt: skip
        for row in results["wilcoxon_first_last"]:
            test = row.get("apa") or row["note"]
            print(f"  pass, first vs last, {row['condition']} / {row['setting']}: {test}")
        for row in results["anova"]:
            test = row.get("apa") or row["note"]
            print(f"  lane progress across robots ({row['group']}): {test}")
        print(f"wrote {paths['report']} and {len(paths) - 1} data files")
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    import time
    from pathlib import Path

    from tqdm import tqdm

    from analysis import simulation
    from server.humans.experiment import default_participants, run_all

    setting = args.setting
    default_robots, default_humans = default_participants(setting)  # unknown settings fail here
    robots = _names(args.robots) if args.robots else list(default_robots)
    people = _names(args.humans) if args.humans else list(default_humans)
    if not robots or not people:
        raise ValueError("name at least one robot (--robots) and one human (--humans)")
    if args.sweep:
        return _simulate_sweep(args)
    study = args.study or f"simulation-{setting}-seed{args.seed}"
    if args.db:
        from sqlalchemy import select

        from server.store.db import migrate
        from server.store.models import Study

        migrate(args.db)
        with _sessions(args.db)() as session:  # refuse before hours of work, not after
            if session.scalar(select(Study.id).where(Study.name == study)) is not None:
                raise ValueError(f"a study named {study!r} exists already; choose --study NAME")
    total = len(robots) * len(people) * args.interactions
    t0 = time.perf_counter()
    with tqdm(total=total, unit="interaction", desc="simulating", disable=args.quiet) as bar:
        records = run_all(
            robots, people, args.interactions, args.seed, args.processes, bar.update, setting,
            scheduler=args.scheduler,
        )  # fmt: skip
    wall = time.perf_counter() - t0
    data = simulation.frame(records)
    results = simulation.summarize(
        data, robots, people, args.seed, args.interactions, wall, setting
    )
    if args.db:
        from server.store.db import transaction
        from server.store.simulations import store_run

        with transaction(_sessions(args.db)) as session:
            store_run(session, study, robots, people, args.interactions, args.seed, records)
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


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from pathlib import Path

    from server.reproduce import run

    if args.render_only:
        from analysis.claims import render

        result = render(Path(args.out))
        print(f"wrote {Path(args.out) / 'claims.html'} from the CSVs there")
        return 0
    result = run(Path(args.out), args.seed, args.quick, args.scheduler, args.processes,
                 progress=not args.quiet)  # fmt: skip
    for c in result["claims"]:
        for o in c["ours"]:
            agree = o["agree"]
            print(f"{c['id']:<24}{o['population']:<13}direction {agree['direction']!s:<6} "
                  f"significance {agree['significance']!s:<6}{o.get('n_note') or ''}")  # fmt: skip
    print(f"wrote {Path(args.out) / 'claims.html'} ({result['run']['wall']['total_s']} s)")
    return 0


def _names(text: str) -> list[str]:
    return [n.strip() for n in text.split(",") if n.strip()]


def _simulate_sweep(args: argparse.Namespace) -> int:
    import time
    from pathlib import Path

    from tqdm import tqdm

    from analysis import sweep
    from analysis.report import json_ready

    axes = sweep.parse(args.sweep)
    grid = sweep.cells(axes)
    per_cell = 20 * args.interactions + 6 * args.drone_interactions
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


def _cmd_train_bc(args: argparse.Namespace) -> int:
    from server.humans import training

    if bool(args.synthetic) == bool(args.study):
        raise ValueError("give either --db URL --study NAME or --synthetic")
    if args.synthetic:
        policy = training.from_synthetic(args.interactions)
    else:
        from server.store.trajectories import complete_drives

        with _sessions(args.db)() as session:
            drives = complete_drives(session, args.study, args.setting)
        source = f"study {args.study}"
        policy = training.from_drives(drives, args.interactions, args.setting, source)
    policy.save(args.out)
    print(f"wrote {args.out}: {policy.meta['samples']} samples from {policy.meta['source']}")
    return 0


def _cmd_migrate(args: argparse.Namespace) -> int:
    from server.store.db import migrate

    migrate(args.db)
    print(f"{args.db} is at the newest schema")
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
    names = planners.names() if args.planner == "all" else [args.planner]
    for name in names:
        if name not in planners.names():
            raise ValueError(f"unknown planner {name!r}; choose from {', '.join(planners.names())}")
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


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.target == "sim":
        from bench.sim import run

        result = run(batch=args.batch, steps=args.steps, baseline_worlds=args.baseline_worlds)
    elif args.target == "server":
        from bench.server import run as run_server

        levels = tuple(int(n) for n in args.levels.split(","))
        result = run_server(db=args.db, watch=args.watch, levels=levels)
    elif args.target == "realtime":
        from bench.realtime import run as run_realtime

        result = run_realtime(pg=args.pg_server)
    elif args.target == "simulate":
        from bench.simulate import run as run_simulate

        result = run_simulate(
            interactions=args.interactions, processes=args.processes,
            progress=not args.json or sys.stderr.isatty(),
        )  # fmt: skip
    elif args.target == "planner":
        from bench.planner import run as run_planner

        result = run_planner(states=args.states, progress=not args.json or sys.stderr.isatty())
    else:  # argparse's choices keep anything else out
        raise AssertionError(args.target)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        for row in result if isinstance(result, list) else [result]:
            for key, value in row.items():
                print(f"{key:<32}{value}")
            print()
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="influence",
        description="Study how robots influence people over long-term, repeated interaction.",
    )
    parser.add_argument("--version", action="version", version=f"influence-study {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    serve = sub.add_parser(
        "serve",
        help="migrate the database and serve the studies over HTTP",
        description="Migrate the database and serve the studies over HTTP. Every setting "
        "can also come from the environment (INFLUENCE_<NAME>) or an env file; an option "
        "given here wins.",
    )
    from server.settings import add_arguments

    add_arguments(serve)
    serve.set_defaults(func=_cmd_serve)

    admin = sub.add_parser("admin", help="experimenter accounts")
    admin_sub = admin.add_subparsers(dest="admin_action", required=True)
    create = admin_sub.add_parser("create", help="create an experimenter account")
    create.add_argument("--db", default=DEFAULT_URL, help="database URL")
    create.add_argument("--username", required=True)
    create.add_argument(
        "--password-stdin", action="store_true", help="read the password from stdin"
    )
    create.add_argument(
        "--admin", action="store_true", help="an admin: creates accounts and studies, owns all"
    )
    create.set_defaults(func=_cmd_admin)
    revoke = admin_sub.add_parser("revoke", help="revoke every token of an account")
    revoke.add_argument("--db", default=DEFAULT_URL, help="database URL")
    revoke.add_argument("--username", required=True)
    revoke.set_defaults(func=_cmd_admin)

    study = sub.add_parser(
        "study",
        help="create, update, list, show, open, pause or close studies; collaborators, the "
        "audit log, deleting a participant's data",
    )
    study.add_argument(
        "action",
        choices=["create", "update", "list", "show", "open", "pause", "close", "collaborators",
                 "audit", "delete-participant"],
    )  # fmt: skip
    study.add_argument("name", nargs="?", help="study name (all but create and list)")
    study.add_argument("--db", default=DEFAULT_URL, help="database URL")
    study.add_argument("--config", help="configuration document (JSON) for create and update")
    study.add_argument("--owner", help="create: the account that owns the new study")
    study.add_argument(
        "--add", metavar="USER=ROLE", help="collaborators: give USER a role (owner, editor, viewer)"
    )
    study.add_argument("--remove", metavar="USER", help="collaborators: take USER's role away")
    study.add_argument("--external-id", help="delete-participant: prolific:ID, mturk:ID or the ID")
    study.add_argument("--token", help="delete-participant: the participant's token instead")
    study.add_argument("--yes", action="store_true", help="delete-participant: confirm it")
    study.set_defaults(func=_cmd_study)

    export = sub.add_parser("export", help="write a study's data (streamed) as CSV or JSON")
    export.add_argument("--db", default=DEFAULT_URL, help="database URL")
    export.add_argument("--study", required=True)
    export.add_argument("--format", choices=["csv", "json"], default="csv")
    export.add_argument(
        "--table",
        choices=["long", "wide", "questions", "events", "codebook", "all"],
        default="long",
        help="which table (default long: a row per trial); all writes every table into --out",
    )
    export.add_argument("--out", required=True, help="file (a directory with --table all)")
    export.add_argument(
        "--raw-ids",
        action="store_true",
        help="recruitment ids as recorded instead of the study's pseudonyms (audited)",
    )
    export.set_defaults(func=_cmd_export)

    bots = sub.add_parser("bots", help="take a study through the HTTP API as N participants")
    bots.add_argument("--url", default="http://127.0.0.1:8000")
    bots.add_argument("--study", required=True)
    bots.add_argument("--n", type=int, default=10)
    bots.add_argument("--concurrency", type=int, default=5)
    bots.add_argument(
        "--policy",
        default="random",
        help="always-yield, always-pass, random, or a simulated human: stackelberg, memory, "
        "belief, bc-first4, bc-last4",
    )
    bots.add_argument("--seed", type=int, default=0)
    bots.add_argument(
        "--in-order", action="store_true",
        help="arrive one after another (trials still run concurrently): the same data from "
        "the same seed however the threads interleave",
    )  # fmt: skip
    bots.add_argument(
        "--token", help="experimenter token, to read the right answers (or INFLUENCE_TOKEN)"
    )
    bots.add_argument(
        "--watch", type=float, default=0.0, help="watch clips at this speed (1 = real time)"
    )
    bots.add_argument("--json", action="store_true")
    bots.set_defaults(func=_cmd_bots)

    ana = sub.add_parser(
        "analyze", help="the paper's statistics and figures: report.html, results.json, CSVs"
    )
    ana.add_argument("--db", default=DEFAULT_URL, help="database URL (with --study)")
    ana.add_argument("--study", help="study name in the database")
    ana.add_argument("--trials", help="a long export (CSV) instead of the database")
    ana.add_argument("--out", required=True, help="directory for the report and tables")
    ana.add_argument(
        "--group", help="a column of the long export to analyse separately (e.g. a human type)"
    )
    ana.add_argument(
        "--subject",
        default="participant",
        help="the repeated-measures unit: participant, or interaction for a simulation run",
    )
    ana.add_argument("--json", action="store_true", help="print results.json")
    ana.add_argument(
        "--include-attention-checks",
        action="store_true",
        help="analyse the attention-check trials too (left out by default)",
    )
    ana.set_defaults(func=_cmd_analyze)

    sim = sub.add_parser(
        "simulate", help="the paper's simulation experiment: every robot with every human"
    )
    sim.add_argument(
        "--setting", default="highway", help="highway (section 5) or drone (section 6)"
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
        "--render-only",
        action="store_true",
        help="run nothing: compute claims.json and claims.html again from --out's CSVs",
    )
    rpr.set_defaults(func=_cmd_reproduce)

    bc = sub.add_parser("train-bc", help="fit a Behavior Cloning human on stored driving")
    bc.add_argument("--db", default=DEFAULT_URL, help="database URL (with --study)")
    bc.add_argument("--study", help="a study with stored trajectories (in-person or simulated)")
    bc.add_argument("--synthetic", action="store_true", help="the shipped SYNTHETIC set instead")
    bc.add_argument("--interactions", default="first:4", help="first:N or last:N per participant")
    bc.add_argument("--setting", default="highway")
    bc.add_argument("--out", required=True, help="model file to write (JSON)")
    bc.set_defaults(func=_cmd_train_bc)

    rep = sub.add_parser("replay", help="re-simulate stored trials and report any that differ")
    rep.add_argument("--db", default=DEFAULT_URL, help="database URL")
    rep.add_argument("--study", required=True)
    rep.add_argument("--participant", type=int)
    rep.add_argument("--json", action="store_true")
    rep.add_argument("--processes", type=int, help="for a simulation run: worker processes")
    rep.set_defaults(func=_cmd_replay)

    mig = sub.add_parser("migrate", help="bring a database to the newest schema")
    mig.add_argument("--db", default=DEFAULT_URL, help=f"database URL (default {DEFAULT_URL})")
    mig.set_defaults(func=_cmd_migrate)

    demo = sub.add_parser(
        "demo", help="simulate one interaction of each scenario and print its outcome"
    )
    demo.add_argument("--seed", type=int, default=0, help="seed of the initial states (default 0)")
    demo.add_argument("--json", action="store_true", help="print JSON instead of a table")
    demo.set_defaults(func=_cmd_demo)

    scen = sub.add_parser("scenarios", help="list the registered scenarios, or print one as JSON")
    scen.add_argument(
        "name", nargs="?", help="print this scenario's geometry and parameters as JSON"
    )
    scen.set_defaults(func=_cmd_scenarios)

    aud = sub.add_parser(
        "audit", help="is each setting a real interaction? conflict, reactions, who went first"
    )
    aud.add_argument("--setting", help="one setting (default: every registered one)")
    aud.add_argument(
        "--planner", default="stackelberg", help="a planner, or all (default stackelberg)"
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

    bench = sub.add_parser(
        "bench", help="run a benchmark against its baseline, measured in the same run"
    )
    bench.add_argument(
        "target",
        choices=["sim", "planner", "simulate", "server", "realtime"],
        help="what to benchmark",
    )
    bench.add_argument("--json", action="store_true", help="print one JSON object")
    bench.add_argument(
        "--batch", type=int, default=8192, help="worlds stepped at once (default 8192)"
    )
    bench.add_argument("--steps", type=int, default=100, help="steps per world (default 100)")
    bench.add_argument(
        "--baseline-worlds", type=int, default=200, help="worlds run by the object-per-car baseline"
    )
    bench.add_argument(
        "--states", type=int, default=12, help="planner: sampled states per scenario (default 12)"
    )
    bench.add_argument(
        "--interactions",
        type=int,
        default=100,
        help="simulate: interactions per pair of the paper's grid (default 100)",
    )
    bench.add_argument(
        "--processes", type=int, help="simulate: worker processes (default: every core)"
    )
    bench.add_argument(
        "--db",
        help="server: database URL (default: a throw-away SQLite file and PostgreSQL database)",
    )
    bench.add_argument(
        "--levels", default="1,10,50,200", help="server: participants at once (default 1,10,50,200)"
    )
    bench.add_argument(
        "--watch",
        type=float,
        default=1.0,
        help="server: bots watch clips at this speed (1 = real time)",
    )
    bench.add_argument(
        "--pg-server",
        help="realtime: the PostgreSQL server its two-worker rows make a throw-away database on "
        "(default postgresql://postgres@127.0.0.1:5432/postgres)",
    )
    bench.set_defaults(func=_cmd_bench)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from server.sim import allocator

    allocator.tune()  # before any worker forks: they inherit it
    try:
        return int(args.func(args) or 0)
    except Exception as exc:
        from server.store.errors import StoreError

        if isinstance(exc, StoreError | ValueError | KeyError | FileNotFoundError):
            print(f"error: {exc}", file=sys.stderr)
            return 2
        raise


if __name__ == "__main__":
    sys.exit(main())
