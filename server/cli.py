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


def _trial_store_unreachable(url: str) -> str | None:
    try:
        from server.study.trial_store import RedisTrials

        store = RedisTrials(url)
    except ImportError:
        return "--trial-store needs the redis package: pip install -e '.[cluster]'"
    except ValueError as exc:  # not a Redis URL
        return f"--trial-store {url}: {exc}"
    try:
        return store.reachable()
    finally:
        store.close()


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
            message = e["msg"].removeprefix("Value error, ")
            print(f"error: {field}: {message}" if field else f"error: {message}", file=sys.stderr)
        return 2
    if settings.workers > 1 and settings.db.startswith("sqlite"):
        print(
            "error: --workers > 1 needs PostgreSQL (--db postgresql+psycopg://...): SQLite "
            "allows one writer at a time and its file cannot be shared safely by many servers",
            file=sys.stderr,
        )
        return 2
    if settings.scheduler:
        from server.study.cluster import reachable

        why = reachable(settings.scheduler)
        if why is not None:
            print(f"error: {why}", file=sys.stderr)
            return 2
    if settings.trial_store:
        why = _trial_store_unreachable(settings.trial_store)
        if why is not None:
            print(f"error: {why}", file=sys.stderr)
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


def _read_password(args: argparse.Namespace, prompt: str) -> str:
    if args.password_stdin:
        return sys.stdin.readline().rstrip("\n")
    import getpass

    return getpass.getpass(prompt)


def _cmd_admin(args: argparse.Namespace) -> int:
    from datetime import UTC, datetime

    from server.store import audit, auth
    from server.store.db import transaction

    actor = audit.command_line()
    now = datetime.now(UTC)
    action = args.admin_action
    if action == "password":
        # As the page does: the current password first, then the new one.
        current = _read_password(args, f"current password of {args.username}: ")
        new = _read_password(args, f"new password for {args.username}: ")
        n = auth.change_password(_sessions(args.db), args.username, current, new, "cli",
                                 now=now, limit=auth.Limit(), actor=actor)  # fmt: skip
        print(f"password of {args.username!r} changed; {n} token(s) revoked")
        return 0
    if action == "create":
        password = _read_password(args, f"password for {args.username}: ")
    with transaction(_sessions(args.db)) as session:
        if action == "create":
            auth.create_experimenter(session, args.username, password, args.admin, actor)
            print(f"{'admin' if args.admin else 'experimenter'} {args.username!r} created")
        elif action == "revoke":
            n = auth.revoke_all(session, args.username, now, actor)
            print(f"revoked {n} token(s) of {args.username!r}")
        elif action == "reset":
            temporary = auth.reset_password(session, args.username, actor, now)
            print(f"temporary password of {args.username!r} (it must be changed at the next "
                  f"sign-in; every token was revoked):\n{temporary}")  # fmt: skip
        elif action in ("disable", "enable"):
            auth.set_disabled(session, args.username, action == "disable", actor, now)
            print(f"{args.username!r} {action}d")
        elif action == "list":
            for a in auth.accounts(session):
                flags = [f for f, on in (("admin", a["admin"]), ("disabled", a["disabled"]),
                         ("must-change-password", a["must_change_password"])) if on]  # fmt: skip
                print(f"{a['username']:<24} {' '.join(flags)}".rstrip())
        else:  # audit
            print(json.dumps(audit.entries(session, None), indent=2))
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
                print(f"note: {study.name!r} is a draft and turns participants away until "
                      f"`influence study open {study.name}`, which needs each exit's own code",
                      file=sys.stderr)  # fmt: skip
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


class _ExportTables:
    """The store's export tables and "all", for ``--table``: looked up only when argparse
    checks a value or prints the help, since most commands never need the slow import."""

    def _names(self) -> list[str]:
        from server.store.exports import table_names

        return [*table_names(), "all"]

    def __contains__(self, value: object) -> bool:
        return value in self._names()

    def __iter__(self):  # type: ignore[no-untyped-def]
        return iter(self._names())


def _cmd_export(args: argparse.Namespace) -> int:
    from pathlib import Path

    from server.store import audit, exports, studies
    from server.store.db import transaction

    factory = _sessions(args.db)
    # The API's export rule (exports.authorize). The command line holds the database's
    # credentials, so it may do what an owner may: raw ids and the bonus table, audited.
    role = "owner"
    with transaction(factory) as session:
        study = studies.get_study(session, args.study)
        if args.table == "all":
            tables, left_out = exports.everything(study, raw_ids=args.raw_ids)
        else:
            tables, left_out = [args.table], {}
        grants = [exports.authorize(study, t, role, raw_ids=args.raw_ids) for t in tables]
        for grant in grants:
            grant.record(session, audit.command_line())
    out = Path(args.out)
    if args.table == "all":
        out.mkdir(parents=True, exist_ok=True)
    for grant in grants:
        table = grant.table
        path = out / f"{args.study}-{table}.{args.format}" if args.table == "all" else out
        with factory() as session, open(path, "w", newline="") as f:
            for chunk in exports.stream(
                session, args.study, table, args.format, raw_ids=grant.raw_ids
            ):
                f.write(chunk)
        print(f"wrote {path}{' (raw recruitment ids; audited)' if grant.raw_ids else ''}")
    for table, why in left_out.items():
        print(f"left out {table}: {why}")
    return 0


def _cmd_bots(args: argparse.Namespace) -> int:
    import os

    from server.bots import account, run_bots, summary

    study = args.study_name or args.study
    if not study or (args.study_name and args.study and args.study_name != args.study):
        raise ValueError("name one study: influence bots [--dry-run] STUDY (or --study STUDY)")
    token = args.token or os.environ.get("INFLUENCE_TOKEN")
    n = args.n if args.n is not None else (1 if args.dry_run else 10)
    result = run_bots(args.url, study, n, args.concurrency, args.policy, args.seed,
                      token, args.watch, in_order=args.in_order,
                      population=args.population, planted=args.planted,
                      dry_run=args.dry_run, pace=args.pace)  # fmt: skip
    if args.json:
        print(json.dumps(result))
    else:
        print(account(result) if args.dry_run else summary(result))
    return 0 if result["errors"] == 0 else 1


def _cmd_replay(args: argparse.Namespace) -> int:
    from server.humans.experiment import run_all
    from server.store.replay import replay

    def simulate(robots, humans, interactions, seed, setting, people=None):  # type: ignore[no-untyped-def]
        return run_all(robots, humans, interactions, seed, args.processes, setting=setting,
                       people=people)  # fmt: skip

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
    if not args.include_incomplete and trials["status"].isna().all():
        raise ValueError(
            "this long export has no status column (it predates it), so completers cannot be "
            "told apart: export it again, or pass --include-incomplete to analyse everyone"
        )
    results = paper.analyze(
        trials, group=args.group, subject=args.subject, include_incomplete=args.include_incomplete
    )
    if not results["summary"]["trials"]:
        left = ", ".join(f"{n} {r}" for r, n in results["sample"]["left_out_by_reason"].items())
        raise ValueError(
            f"no completers to analyse (left out: {left}); --include-incomplete analyses "
            "everyone who was not excluded"
        )
    # The example interactions come from the participants analysed (a completer's last).
    kept, _ = paper.sample(trials, args.include_incomplete)
    drawn = examples(args.db, kept) if args.study else None
    titles = {n: scenarios.get(n).title for n in scenarios.names()}
    paths = report.write(results, Path(args.out), title, titles, drawn)
    if args.json:
        print(paths["results"].read_text(encoding="utf-8"), end="")
    else:
        s = results["summary"]
        print(f"{s['participants']} participants, {s['trials']} trials analysed; "
              f"{report.left_out_text(results['sample'])}")  # fmt: skip

        def line(label: str, row: dict) -> None:  # type: ignore[type-arg]
            warning = f"  [warning: {row['warning']}]" if row.get("warning") else ""
            print(f"  {label}: {row.get('apa') or row['note']}{warning}")

        for row in results["wilcoxon_first_last"]:
            line(f"pass, first vs last, {row['condition']} / {row['setting']}", row)
        for row in results["paired_t_first_last"]:
            line(f"lane progress, first vs last, {row['condition']} / {row['setting']}", row)
        for row in results["between_subjects"]:
            test = "Mann-Whitney" if row["test"] == "mann_whitney" else "Welch t"
            line(f"{row['measure']}, {row['a']} vs {row['b']} / {row['setting']}, {test}", row)
        for row in results["mixed_anova"]:
            line(f"mixed ANOVA ({row['group']}), {row.get('source', '')}".rstrip(", "), row)
        for row in results["anova"]:
            if row.get("apa") or not results["between_subjects"]:  # else: why it is empty
                line(f"lane progress across robots ({row['group']})", row)
        if results["warnings"]:
            print(f"{len(results['warnings'])} test(s) warned as too small to read at face "
                  "value (the warning column of the report and results.json)")  # fmt: skip
        print(f"wrote {paths['report']} and {len(paths) - 1} data files")
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    import time
    from pathlib import Path

    from tqdm import tqdm

    from analysis import simulation
    from server.humans import population
    from server.humans.experiment import check, default_participants, people_of, run_all

    setting = args.setting
    default_robots, default_humans = default_participants(setting)  # unknown settings fail here
    robots = _names(args.robots) if args.robots else list(default_robots)
    types = _names(args.humans) if args.humans else list(default_humans)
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

        with transaction(_sessions(args.db)) as session:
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


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from pathlib import Path

    from tqdm import tqdm

    from analysis import calibration as cal
    from server.humans import population

    if args.study and args.trials:
        raise ValueError("give --study NAME (with --db) or --from long.csv, not both")
    if min(args.population_size, args.generations, args.bank_seeds) < 1:
        raise ValueError("--population-size, --generations and --bank-seeds must be at least 1")
    base = population.load(args.base)
    targets, design = None, None
    if args.study or args.trials:
        from analysis import load

        trials = load.from_csv(args.trials) if args.trials else load.trials(args.db, args.study)
        targets, design = cal.study_targets(trials)
        parts: tuple[str, ...] = ("online",)
    else:
        targets = cal.paper_targets(args.targets) if args.targets != "all" else None
        parts = ("online", "inperson") + (("drone",) if not args.no_held_out else ())
    with tqdm(unit="trial", desc="bank", disable=args.quiet) as bar:
        bank = Path(args.bank or cal.BANK_FILE)
        banks = cal.banks_for(parts, bank, args.bank_seeds, args.processes, bar.update)
    settings = cal.Settings(args.population_size, args.generations)
    with tqdm(unit="study", desc="simulated studies (ABC-SMC)", disable=args.quiet) as bar:
        fitted, report = cal.calibrate(
            base, banks, args.seed, targets, design, not args.no_held_out, settings,
            lambda: bar.update(1),
        )  # fmt: skip
    command = "influence calibrate " + " ".join(_argv_of(args))
    made_by = {
        "command": command,
        "seed": args.seed,
        "bank": {k: len(b) for k, b in banks.items()},
        "base": args.base or "the shipped population (server/humans/data/population.json)",
    }
    description = f"Fitted by ABC-SMC to {report['targets_from']} (Stackelberg robot)."
    fitted = fitted.model_copy(
        update={"description": description, "made_by": made_by, "fit": report}
    )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fitted.save(out)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        for name, p in report["parameters"].items():
            print(f"{name:<20}{p['median']:9.3f}  90% [{p['low']:.3f}, {p['high']:.3f}]")
        for row in report["beside"]:
            m = row["model"]
            print(f"  {row['name']:<34}{row['value']:8.3f}  model {m['median']:.3f} "
                  f"[{m['low']:.3f}, {m['high']:.3f}]")  # fmt: skip
        print(f"wrote {out}")
    return 0


def _study_config(text: str):  # type: ignore[no-untyped-def]
    """A study configuration from a JSON file, or a ready study's name (demo, demo-driving)."""
    from pathlib import Path

    from server.study.config import StudyConfig
    from server.study.presets import DEMOS

    named = {c.name: c for c in DEMOS}
    if text in named:
        return named[text]
    path = Path(text)
    if not path.is_file():
        raise ValueError(f"--study {text}: no such file, nor a ready study ({', '.join(named)})")
    return StudyConfig.model_validate_json(path.read_text())


def _sweep(text: str | None) -> list[int]:
    if not text:
        return []
    key, _, values = text.partition("=")
    if key.strip() != "n" or not values:
        raise ValueError('--sweep takes "n=10,20,45,90"')
    try:
        ns = [int(v) for v in values.split(",") if v.strip()]
    except ValueError:
        raise ValueError('--sweep takes whole numbers: "n=10,20,45,90"') from None
    if not ns or min(ns) < 2 or max(ns) > 10_000 or len(ns) > 20:
        raise ValueError("--sweep takes 1 to 20 values of n, each from 2 to 10000")
    return ns


POWER_DEFAULTS = {"online": "learning", "inperson": "d=0.76", "figure4": "offset=-0.3"}


def _cmd_power(args: argparse.Namespace) -> int:
    from dataclasses import replace
    from pathlib import Path

    from tqdm import tqdm

    from analysis import power as pw
    from analysis.figures import power_curve
    from analysis.report import json_ready
    from server.humans.planted import parse

    if args.replicates < 1 or args.replicates > 100_000:
        raise ValueError("--replicates must be from 1 to 100000")
    if args.n < 2 or args.n > 10_000:
        raise ValueError("--n must be from 2 to 10000")
    config = _study_config(args.study) if args.study else None
    kind = args.design or ("inperson" if config is not None and config.mode == "in-person"
                           else "online")  # fmt: skip
    population, banks, planted = None, None, None
    if args.population:
        if args.planted:
            raise ValueError("give --planted or --population, not both")
        from analysis import calibration as cal
        from server.humans.population import load

        population = load(args.population)
        banks = cal.banks_for(("online",), cal.BANK_FILE, cal.BANK_SEEDS)
    else:
        planted = parse(args.planted or POWER_DEFAULTS[kind])
    design = pw.design_of(kind, config, args.n, planted, population, banks)
    if not 0 < args.alpha < 1:
        raise ValueError("--alpha must be between 0 and 1")
    design = replace(design, alpha=args.alpha)
    sweep = _sweep(args.sweep)
    total = args.replicates * len({args.n, *sweep})
    with tqdm(total=total, unit="study", desc="replicate studies", disable=args.quiet) as bar:
        result = pw.power(design, args.replicates, args.seed, sweep, args.scheduler, bar.update)
    result["command"] = "influence power " + " ".join(sys.argv[2:])
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "power.json").write_text(json.dumps(json_ready(result), indent=2) + "\n")
        if result["curve"]:
            test, condition, setting = pw.headline(result)
            points = [r for r in result["curve"] if (r["test"], r["condition"], r["setting"])
                      == (test, condition, setting)]  # fmt: skip
            title = f"{test.replace('_', ' ')}, {setting} ({kind})"
            (out / "power.svg").write_text(
                power_curve(points, title, result["design"]["paper_n"]) + "\n"
            )
    if args.json:
        print(json.dumps(json_ready(result), indent=2))
    else:
        for r in result["tests"]:
            exact = "" if r["analytic"] is None else f"  analytic {r['analytic']:.3f}"
            print(f"{r['setting']:<14}{r['test']:<10}{r['condition']:<34}{r['rate']:6.3f}  "
                  f"95% [{r['ci'][0]:.3f}, {r['ci'][1]:.3f}]{exact}")  # fmt: skip
        if args.out:
            print(f"wrote {Path(args.out) / 'power.json'}")
    return 0


def _argv_of(args: argparse.Namespace) -> list[str]:
    """The calibrate options that change its result, as a command line."""
    out = [f"--out {args.out}", f"--seed {args.seed}"]
    for name in ("study", "trials", "targets", "base", "bank_seeds", "population_size",
                 "generations"):  # fmt: skip
        value = getattr(args, name)
        if value not in (None, "all") and not (name == "bank_seeds" and value == 300):
            flag = "--from" if name == "trials" else "--" + name.replace("_", "-")
            out.append(f"{flag} {value}")
    return out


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
        paths = tuple(args.paths.split(","))
        result = run_server(
            db=args.db, watch=args.watch, levels=levels, paths=paths, pace=args.pace
        )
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
    elif args.target == "trial":
        from bench.trial import run as run_trial

        result = run_trial(progress=not args.json or sys.stderr.isatty())
    elif args.target == "hosts":
        from bench.two_hosts import run as run_hosts

        result = run_hosts()
    elif args.target == "power":
        from bench.power import run as run_power

        result = run_power(replicates=args.replicates)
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

    def account_command(name: str, about: str, username: bool = True) -> argparse.ArgumentParser:
        command = admin_sub.add_parser(name, help=about)
        command.add_argument("--db", default=DEFAULT_URL, help="database URL")
        if username:
            command.add_argument("--username", required=True)
        command.set_defaults(func=_cmd_admin)
        return command

    create = account_command("create", "create an experimenter account")
    create.add_argument(
        "--password-stdin", action="store_true", help="read the password from stdin"
    )
    create.add_argument(
        "--admin", action="store_true", help="an admin: creates accounts and studies, owns all"
    )
    account_command("revoke", "revoke every token of an account")
    password = account_command(
        "password", "change an account's password, given its current one (revokes its tokens)"
    )
    password.add_argument(
        "--password-stdin",
        action="store_true",
        help="read the current password, then the new one, a line each from stdin",
    )
    account_command(
        "reset",
        "give an account a temporary password (printed) that it must change at its next "
        "sign-in; revokes its tokens",
    )
    account_command("disable", "disable an account: no sign-in, every token revoked at once")
    account_command("enable", "enable a disabled account again (it signs in afresh)")
    account_command("list", "list the accounts: admin, disabled, must change password", False)
    account_command("audit", "the accounts' audit log (JSON, newest first)", False)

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
    study.add_argument(
        "--token",
        help="delete-participant: the participant's token instead (--token=T if T starts with -)",
    )
    study.add_argument("--yes", action="store_true", help="delete-participant: confirm it")
    study.set_defaults(func=_cmd_study)

    export = sub.add_parser("export", help="write a study's data (streamed) as CSV or JSON")
    export.add_argument("--db", default=DEFAULT_URL, help="database URL")
    export.add_argument("--study", required=True)
    export.add_argument("--format", choices=["csv", "json"], default="csv")
    export.add_argument(
        "--table",
        choices=_ExportTables(),
        metavar="TABLE",  # else argparse lists the choices, importing the store, at once
        default="long",
        help="%(choices)s (default long: a row per trial); all writes every table into --out "
        "(the bonus table, Prolific's own ids, only with --raw-ids); bonus and --raw-ids are "
        "audited",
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
    bots.add_argument("study_name", nargs="?", metavar="STUDY", help="the study (or --study)")
    bots.add_argument("--study")
    bots.add_argument(
        "--dry-run", action="store_true",
        help="take the study's preview link (needs --token): nothing counts, and the "
        "output says what a participant would meet, page by page, and the exit",
    )  # fmt: skip
    bots.add_argument("--n", type=int, help="bots (default 10; 1 with --dry-run)")
    bots.add_argument("--concurrency", type=int, default=5)
    bots.add_argument(
        "--policy",
        default="random",
        help="always-yield, always-pass, random, planted (see --planted), or a simulated "
        "human: stackelberg, memory, belief, bc-first4, bc-last4, outcome-learner (drawn "
        "from --population)",
    )
    bots.add_argument(
        "--planted",
        help='the planted policy\'s effect: "a=-1.4,b=0.12" (pass with probability '
        'logistic(a + b k) at interaction k), per setting "highway:a=..,b=..;roundabout:..", '
        "or learning, null, reversed",
    )
    bots.add_argument("--seed", type=int, default=0)
    bots.add_argument(
        "--in-order", action="store_true",
        help="arrive one after another (trials still run concurrently): the same data from "
        "the same seed however the threads interleave",
    )  # fmt: skip
    bots.add_argument(
        "--token",
        help="experimenter token with a role in the study, to read the right answers and "
        "the preview link (or INFLUENCE_TOKEN; --token=T if T starts with -); without one "
        "the bots answer as naive people",
    )
    bots.add_argument(
        "--watch", type=float, default=0.0, help="watch clips at this speed (1 = real time)"
    )
    bots.add_argument(
        "--pace",
        choices=["fixed", "people"],
        default="fixed",
        help="watching bots read and react in step (fixed) or each at drawn times (people)",
    )
    bots.add_argument(
        "--population",
        help="population file the outcome-learner bots are drawn from (default: the shipped one)",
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
    ana.add_argument(
        "--include-incomplete",
        action="store_true",
        help="analyse participants who did not complete too (withdrawn, timed out, in "
        "progress); by default only completers are, and the report counts who was left out",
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

    pwr = sub.add_parser(
        "power",
        help="how often a design's analysis detects a planted effect (or a population's)",
        description="Simulate R replicate studies of a design with planted participants (or "
        "people of a population file), run the analysis influence analyze runs on each, and "
        "report each test's detection rate (p < alpha in the planted direction) with its "
        "95%% Clopper-Pearson interval, beside the analytic power where there is one.",
    )
    pwr.add_argument("--design", choices=["online", "inperson", "figure4"],
                     help="online (default), inperson, or figure4 (the four robots)")  # fmt: skip
    pwr.add_argument(
        "--study", help="the design's study: a configuration JSON file, or demo / demo-driving"
    )
    pwr.add_argument(
        "--planted",
        help='the planted effect: "a=..,b=.." per setting (online), "d=.." (in person), '
        '"offset=.." (figure4); or learning, null, reversed '
        "(default: learning, d=0.76, offset=-0.3)",
    )
    pwr.add_argument("--population", help="people of this population file instead (online)")
    pwr.add_argument("--n", type=int, default=45, help="participants per condition")
    pwr.add_argument("--replicates", type=int, default=200, help="simulated studies per n")
    pwr.add_argument("--seed", type=int, default=0)
    pwr.add_argument("--alpha", type=float, default=0.05)
    pwr.add_argument("--sweep", help='a power curve over n: "n=10,20,45,90"')
    pwr.add_argument("--scheduler", help="a Dask scheduler (tcp://HOST:PORT) for the replicates")
    pwr.add_argument("--out", help="directory for power.json and power.svg (the curve)")
    pwr.add_argument("--json", action="store_true")
    pwr.add_argument("--quiet", action="store_true", help="no progress bar")
    pwr.set_defaults(func=_cmd_power)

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

    cal = sub.add_parser(
        "calibrate",
        help="fit a population of people who learn from outcomes (ABC-SMC) to the paper's "
        "aggregates or a study's data",
    )
    cal.add_argument("--out", required=True, help="the population file to write (JSON)")
    cal.add_argument("--seed", type=int, default=0)
    cal.add_argument("--db", default=DEFAULT_URL, help="database URL (with --study)")
    cal.add_argument("--study", help="fit to this study's completed participants instead")
    cal.add_argument("--from", dest="trials", help="... or to a long export (CSV)")
    cal.add_argument(
        "--targets", choices=["all", "online", "hw+int"], default="all",
        help="which of the paper's aggregates (default all: online and in person)",
    )  # fmt: skip
    cal.add_argument("--base", help="population file whose other parameters are kept")
    cal.add_argument(
        "--bank", default=None, help="bank of simulated trials to read and extend "
        "(default: the shipped server/study/data/bank.json)",
    )  # fmt: skip
    cal.add_argument("--bank-seeds", type=int, default=300, help="starts per bank (default 300)")
    cal.add_argument("--population-size", type=int, default=300, help="ABC-SMC particles")
    cal.add_argument("--generations", type=int, default=10, help="ABC-SMC generations")
    cal.add_argument("--no-held-out", action="store_true", help="skip the held-out predictions")
    cal.add_argument("--processes", type=int, help="worker processes for the bank")
    cal.add_argument("--json", action="store_true", help="print the fit's report")
    cal.add_argument("--quiet", action="store_true", help="no progress bars")
    cal.set_defaults(func=_cmd_calibrate)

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
        choices=["sim", "planner", "simulate", "server", "realtime", "power", "trial", "hosts"],
        help="what to benchmark",
    )
    bench.add_argument("--json", action="store_true", help="print one JSON object")
    bench.add_argument(
        "--replicates", type=int, default=1000, help="power: replicate studies per check"
    )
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
        "--paths",
        default="baseline,lockstep",
        help="server: the simulation paths to run, baseline (one trial a task, as before "
        "issue 29) and lockstep (default both)",
    )
    bench.add_argument(
        "--pace",
        choices=["fixed", "people"],
        default="fixed",
        help="server: bots read and react in step (fixed, default) or each at its own "
        "drawn times, as people do (people)",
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
