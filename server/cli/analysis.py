"""``influence analyze``, ``power`` and ``calibrate``: the paper's statistics on a study, a
design's power, and fitting a population of simulated people."""

from __future__ import annotations

import argparse
import json
import sys

from server.cli.common import DEFAULT_URL, Subparsers, study_config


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
    config = study_config(args.study) if args.study else None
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


def register(sub: Subparsers) -> None:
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
