"""Command line: ``python -m suites list | run | report | publish | docs | ...`` (docs/cli.md).

Each subcommand's parser names its handler (``set_defaults(func=...)``); a handler imports what it
needs inside, so ``--help`` and a bad argument answer without loading torch, Ray and pandas.

Exit status: 0 success, 1 some trials failed, 2 bad input (one line on stderr, nothing written),
130 interrupted (Ctrl-C; the run resumes with --resume).
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from pathlib import Path

from suites.definition.schema import DefinitionError
from suites.execution.raysession import RaySessionError
from suites.store.demos import DemoFileError
from suites.store.knowledge import ArtifactError
from suites.store.runs import RunDirError, check_writable

from suites.analysis.claims.suite_data import PerSeedError
from suites.pages import PageError

USER_ERRORS = (DefinitionError, DemoFileError, RunDirError, ArtifactError, RaySessionError,
               PerSeedError, PageError)  # claims' errors too


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return value


def _seeds(text: str) -> int | str:
    """A number of seeds, or "auto" (rounds of seeds until the claims are decided)."""
    if text == "auto":
        return text
    try:
        return _positive_int(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"must be a positive integer or 'auto', got {text!r}") from None


def _at_least_two(text: str) -> int:
    value = _positive_int(text)
    if value < 2:
        raise argparse.ArgumentTypeError(f"must be at least 2 (a round needs a variance), got {text!r}")
    return value


class _Parser(argparse.ArgumentParser):
    """Bad arguments are one line (which argument, what is allowed) and exit status 2."""

    def error(self, message: str):
        self.exit(2, f"error: {self.prog}: {message} (see --help)\n")


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("rlbnk-suite")
    except PackageNotFoundError:  # a checkout on sys.path without an install
        return "0.1.0 (not installed)"


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="python -m suites", description="RLBNK reproduction suite")
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(dest="command", required=True)

    listing = sub.add_parser("list", help="list suites, their settings and methods")
    listing.set_defaults(func=cmd_list)
    listing.add_argument("suite", nargs="?", help="only this suite: a name, or a path to a suite file (with the "
                         "tasks.toml and methods.toml of its folder)")

    run = sub.add_parser("run", help="run a suite under Ray Tune, then write its report")
    run.set_defaults(func=cmd_run)
    run.add_argument("suite", help="suite name (see `list`), or a path to a suite file: a name containing '/' or "
                     "ending in .toml (tasks.toml and methods.toml in its folder add or override tasks and methods)")
    run.add_argument("--seeds", type=_seeds, help="number of seeds (0..N-1), or 'auto': rounds of seeds, added "
                     "only where claims are undecided (alpha spending); default: the suite's")
    run.add_argument("--max-seeds", type=_at_least_two, help="--seeds auto: the cap (default 30); with --resume "
                     "of an adaptive run, a higher cap raises that run's")
    run.add_argument("--round-seeds", type=_at_least_two, default=5,
                     help="--seeds auto: seeds per round (default 5)")
    run.add_argument("--spending", choices=["pocock", "obrien-fleming"], default="pocock",
                     help="--seeds auto: the alpha-spending rule over rounds (default pocock)")
    run.add_argument("--episodes", type=_positive_int, help="episodes per learning trial; default: the suite's")
    run.add_argument("--smoke", action="store_true", help="tiny budget for every setting (CI)")
    run.add_argument("--dry-run", action="store_true", help="print the trial grid and cost estimate, run nothing")
    where = run.add_mutually_exclusive_group()
    where.add_argument("--num-cpus", type=_positive_int, help="CPUs of the local Ray (default: all)")
    where.add_argument("--address", help="address of an existing Ray cluster")
    run.add_argument("--out", type=Path, help="run folder (default results/runs/<suite>/<time>)")
    run.add_argument("--resume", type=Path, metavar="RUN_DIR",
                     help="continue an interrupted run: finished trials are kept, the others run again")
    run.add_argument("--retries", type=int, default=1, help="times a failing block is retried (default 1)")
    run.add_argument("--seeds-per-trial", type=_positive_int, metavar="S",
                     help="seeds trained together in one trial (default: from the plan and the CPUs, at most 10)")
    run.add_argument("--cache-dir", type=Path, help="artifacts reused across runs (default results/cache)")
    run.add_argument("--no-report", action="store_true", help="skip the report at the end")

    report = sub.add_parser("report", help="regenerate figures and tables from run folders (each its own report)")
    report.set_defaults(func=cmd_report)
    report.add_argument("run_dirs", type=Path, nargs="+", metavar="RUN_DIR")

    board = sub.add_parser("leaderboard", help="rank methods per setting over one or more run folders")
    board.set_defaults(func=cmd_leaderboard)
    board.add_argument("run_dirs", type=Path, nargs="+")
    board.add_argument("--out", type=Path, default=Path("results") / "leaderboard",
                       help="output folder (default results/leaderboard)")

    compare = sub.add_parser("compare", help="two runs of the same settings: did what the methods learn change?")
    compare.set_defaults(func=cmd_compare)
    compare.add_argument("run_a", type=Path, metavar="RUN_A")
    compare.add_argument("run_b", type=Path, metavar="RUN_B")
    compare.add_argument("--out", type=Path, help="also write the table as CSV here")

    conditions = sub.add_parser("conditions", help="claim x condition -> verdict: the Figure 7 (CartPole) claims "
                                "tested alone in each condition of the runs' normal-reward CartPole settings")
    conditions.set_defaults(func=cmd_conditions)
    conditions.add_argument("run_dirs", type=Path, nargs="+", metavar="RUN_DIR",
                            help="finished run folders; a condition two runs share is taken from the first")
    conditions.add_argument("--out", type=Path, help="also write the long table as CSV here")

    check = sub.add_parser("check", help="regression gate: smoke of every suite + comparison with its reference "
                           "(suites/config/gate/)")
    check.set_defaults(func=cmd_check)
    check.add_argument("--update", action="store_true", help="write the reference from this run instead")
    check.add_argument("--num-cpus", type=_positive_int, help="CPUs of the local Ray (default: all)")
    check.add_argument("--no-smoke", action="store_true",
                       help="skip gate 1 (`all --smoke`), when the tests have just run it (CI)")

    expert = sub.add_parser("expert", help="train a PPO expert of a task (writes suites/experts/<task>-<name>.npz)")
    expert.set_defaults(func=cmd_expert)
    expert.add_argument("action", choices=["train"])
    expert.add_argument("task", choices=_expert_tasks())
    expert.add_argument("--seed", type=int, default=0)
    expert.add_argument("--target", type=_expert_target, default=500.0,
                        help="greedy mean return to aim at, in (0, 500]; below 500 the first checkpoint within "
                             "+-20%% of it is kept (default 500: all evaluation episodes reach the time limit)")
    expert.add_argument("--name", default="ppo",
                        help="expert name, file <task>-<name>.npz (default ppo; a target below 500 needs "
                             "another, e.g. ppo100)")
    calibrate = sub.add_parser("calibrate", help="time each learner on this machine (under a minute) for the "
                               "dry-run's estimate and the block sizes; or, --check, a finished run against it")
    calibrate.set_defaults(func=cmd_calibrate)
    calibrate.add_argument("--cache-dir", type=Path, help="where the rates are kept (default results/cache)")
    calibrate.add_argument("--jobs", type=_positive_int, help="timings run at once, one per CPU, as a run loads "
                           "the machine (default: the CPUs this process may use)")
    calibrate.add_argument("--check", type=Path, metavar="RUN_DIR", help="time nothing: print a finished run's "
                           "measured block and wall times against the estimate of its plan on its CPUs")
    add_policy_commands(sub)
    add_publishing_commands(sub)
    return parser


def add_publishing_commands(sub) -> None:
    publish = sub.add_parser("publish", help="copy a finished run into results/published/<suite>-<seeds>/ (records "
                             "without wall_time, manifest without this machine's paths, timings, report), then "
                             "regenerate docs/results.md and the README's results block")
    publish.set_defaults(func=cmd_publish)
    publish.add_argument("run_dir", type=Path, metavar="RUN_DIR")
    publish.add_argument("--to", type=Path, metavar="DIR", help="publish here instead (default "
                         "results/published/<suite>-<seeds>)")
    publish.add_argument("--force", action="store_true", help="replace a run published there before")
    publish.add_argument("--no-pages", action="store_true", help="leave docs/ and the README alone")
    publish.add_argument("--partial", action="store_true", help="a run still going or stopped: its finished seeds, "
                         "to <suite>-<seeds>-partial; `run SUITE --resume` of that folder goes on from them")
    docs = sub.add_parser("docs", help="regenerate the generated pages (docs/cli.md, docs/results.md, the claim "
                          "catalogue in docs/claims.md, the README's results block)")
    docs.set_defaults(func=cmd_docs)
    docs.add_argument("--check", action="store_true", help="write nothing; exit 1 if a generated page is out of date")
    study = sub.add_parser("demos-study", help="the NIW tables each way of collecting the demonstrations gives, "
                           "against the paper's Tables 2-4 (a few minutes; results/published/demo-protocols/)")
    study.set_defaults(func=cmd_demos_study)
    study.add_argument("--tasks", nargs="+", default=None, metavar="TASK", help="default cartpole catcher flappybird")
    study.add_argument("--out", type=Path, metavar="DIR", help="default results/published/demo-protocols")
    study.add_argument("--seeds", type=_positive_int, default=5, help="demonstration seeds per protocol (default 5)")
    study.add_argument("--no-pages", action="store_true", help="leave docs/ alone")


def cmd_publish(args) -> int:
    from suites.publish import publish

    _run_folders([args.run_dir])
    publish(args.run_dir, to=args.to, force=args.force, partial=args.partial, log=lambda line: print(line, flush=True))
    if not args.no_pages:
        _write_pages()
    return 0


def _write_pages() -> None:
    from suites.pages import write_pages

    for line in write_pages(build_parser()):
        print(line)


def cmd_leaderboard(args) -> int:
    from suites.analysis.leaderboard import write_leaderboard

    _run_folders(args.run_dirs)
    check_writable(args.out, "--out")
    write_leaderboard(args.run_dirs, args.out)
    return 0


def cmd_check(args) -> int:
    from suites.check import run_check

    _warn_drift()
    return run_check(update=args.update, num_cpus=args.num_cpus, smoke=not args.no_smoke,
                     log=lambda line: print(line, flush=True))


def cmd_demos_study(args) -> int:
    from suites.execution import protocol_study

    out = args.out or protocol_study.OUT
    check_writable(out, "--out folder")
    print("demonstration protocols against the paper's NIW tables:", flush=True)
    frame = protocol_study.run_study(args.tasks, args.seeds,
                                     log=lambda line: print(line, flush=True))
    protocol_study.write_study(frame, out, ["python", "-m", "suites", "demos-study", *sys.argv[2:]])
    for row in protocol_study.summary(frame).itertuples():
        print(f"  {row.task:<11} {row.protocol:<9}" + (f" eps {row.epsilon:g}" if row.epsilon else "        ")
              + f" {row.pairs:>6} pairs: distance {row.distance:.3f} +- {row.sd:.3f} over {row.seeds} seeds, "
              f"paper's threshold on {row.agree:.1f}/{row.features} features")
    if not args.no_pages:
        _write_pages()
    print(f"-> {out}")
    return 0


def cmd_docs(args) -> int:
    from suites.pages import stale_pages

    if args.check:
        stale = stale_pages(build_parser())
        for page in stale:
            print(f"out of date: {page} (python -m suites docs writes it)", file=sys.stderr)
        return 1 if stale else 0
    _write_pages()
    return 0


def _physics_item(text: str) -> tuple[str, float]:
    from suites.execution.reevaluate import parse_physics_item

    try:
        return parse_physics_item(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _phi(text: str) -> float:
    from suites.execution.reevaluate import check_noise

    try:
        return check_noise(float(text))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text!r}") from None


def add_policy_commands(sub) -> None:
    """``watch`` and ``evaluate``: what the saved policies of a run (policies/) are for."""
    watch = sub.add_parser("watch", help="a saved policy playing its setting, as an animated GIF")
    watch.set_defaults(func=cmd_watch)
    watch.add_argument("run_dir", type=Path, metavar="RUN_DIR")
    watch.add_argument("--setting", required=True)
    watch.add_argument("--method", required=True)
    watch.add_argument("--seed", type=int, required=True)
    watch.add_argument("--episodes", type=_positive_int, default=1,
                       help="episodes of the final greedy checkpoint to show (default 1, at most 10)")
    watch.add_argument("--out", type=Path, help="GIF file (default RUN_DIR/watch/<setting>__<method>__seed<N>.gif)")
    validate = sub.add_parser("validate-stats", help="null and power simulations of the verdict procedure (error "
                              "rates with 95%% intervals, on synthetic data and a stored run's per-seed metrics)")
    validate.set_defaults(func=cmd_validate)
    validate.add_argument("--reps", type=_positive_int, default=None,
                          help="replications per simulation (default 1000; --quick: 150)")
    validate.add_argument("--quick", action="store_true", help="the CI part: fewer scenarios and replications")
    validate.add_argument("--per-seed", type=Path, action="append", default=None, metavar="CSV",
                          help="a stored run's per-seed table (default: each paper suite's main published run, "
                               "suites/measured/per_seed/); its settings are split by the suite that defines them")
    validate.add_argument("--spending", choices=("pocock", "obrien-fleming"), action="append", default=None,
                          help="the spending rule(s) to simulate (default: both; --quick: pocock)")
    validate.add_argument("--data", choices=("both", "synthetic", "stored"), default="both",
                          help="simulate synthetic data, the stored per-seed tables, or both (default)")
    validate.add_argument("--workers", type=_positive_int, default=None, help="processes (default: the CPUs)")
    validate.add_argument("--out", type=Path, default=None, help="also write the tables (markdown) to this file")
    evaluate = sub.add_parser("evaluate", help="re-evaluate every saved CartPole policy of a run under new "
                              "physics or observation noise (writes RUN_DIR/evaluations/)")
    evaluate.set_defaults(func=cmd_evaluate)
    evaluate.add_argument("run_dir", type=Path, metavar="RUN_DIR")
    condition = evaluate.add_mutually_exclusive_group(required=True)
    condition.add_argument("--physics", type=_physics_item, nargs="+", metavar="KEY=VALUE",
                           help="CartPole physics (pole_length, cart_mass, pole_mass, gravity, force_mag, tau)")
    condition.add_argument("--noise", type=_phi, nargs="+", metavar="PHI",
                           help="observation noise levels, the noise suite's protocol")


def cmd_validate(args) -> int:
    from suites.analysis.claims.simulate import validate
    from suites.analysis.claims.suite_data import published_tables, read_tables

    tables = {} if args.data == "synthetic" else read_tables(args.per_seed) if args.per_seed else published_tables()
    if args.data == "stored" and not tables:
        print("error: --data stored: no per-seed table (give --per-seed CSV, or publish a run's per_seed.csv)",
              file=sys.stderr)
        return 2
    if args.out is not None:
        check_writable(args.out.parent if str(args.out.parent) else Path("."), "--out")
    reps = args.reps or (150 if args.quick else 1000)
    rules = tuple(dict.fromkeys(args.spending or (("pocock",) if args.quick else ("pocock", "obrien-fleming"))))
    text, _ = validate(reps, tables, rules, quick=args.quick, workers=args.workers or os.cpu_count() or 1,
                       synthetic=args.data != "stored", log=lambda line: print(line, flush=True))
    print(text)
    if args.out is not None:
        args.out.write_text(text)
    return 0


def cmd_watch(args) -> int:
    from suites.analysis.watch import watch

    watch(args.run_dir, args.setting, args.method, args.seed, args.episodes, args.out)
    return 0


def cmd_evaluate(args) -> int:
    from suites.execution.reevaluate import reevaluate

    physics = dict(args.physics) if args.physics is not None else None
    noise = list(dict.fromkeys(args.noise)) if args.noise is not None else None
    reevaluate(args.run_dir, physics=physics, noise=noise)
    return 0


def cmd_list(args) -> int:
    from suites.definition.registry import extended, list_suites, load_methods, suite_named

    target = args.suite
    suites = [suite_named(target)] if target else [suite_named(name) for name in list_suites()]
    with extended(suites[0].definitions if target else None):  # a suite file's own methods are listed too
        methods = load_methods()
    for suite in suites:
        settings = ", ".join(f"{s.name} ({s.episodes} ep.)" for s in suite.settings)
        print(f"{suite.name}: {suite.description}" + (f" ({suite.path})" if suite.definitions else ""))
        print(f"    settings: {settings}")
        print(f"    methods:  {', '.join(suite.methods)}; seeds: {suite.seeds}; trials: {suite.n_trials}")
    print("methods:")
    for m in methods.values():
        print(f"    {m.name:<22} {m.description}" + (f" (plug-in {m.learner})" if m.is_plugin else ""))
    return 0


def cmd_run(args) -> int:
    from suites.definition.registry import extended, suite_named
    from suites.execution.estimate import rates

    suite = suite_named(args.suite)
    rates.use_cache(args.cache_dir)  # the estimate reads the calibration stored with the run's cache
    with extended(suite.definitions):  # a suite file's own tasks and methods, for everything the run does
        return _run(args, suite)


def _run(args, suite) -> int:
    from suites.execution.runner import RunInterrupted

    try:
        return _run_suite(args, suite)
    except RunInterrupted as stop:  # Ctrl-C: one line saying how to go on, exit 130 as a shell's Ctrl-C
        where = f" --address {args.address}" if args.address else ""
        print(f"{stop}; resume with python -m suites run {args.suite} --resume {stop.run_dir}{where}",
              file=sys.stderr, flush=True)
        return 130


def _dry_run_cpus(args) -> int | None:
    """The CPUs a dry-run schedules on: ``--num-cpus``, else the cluster's at ``--address`` (asked),
    else this machine's; one line on stderr when the cluster cannot be reached."""
    if args.num_cpus is not None or not args.address:
        return args.num_cpus
    from suites.execution.raysession import RaySessionError, cluster_cpus

    try:
        return cluster_cpus(args.address)
    except RaySessionError as exc:
        print(f"{exc}; the schedule below is for this machine's {os.cpu_count()} CPUs", file=sys.stderr)
        return None


def _run_suite(args, suite) -> int:
    from suites.execution.plan import RunError, plan
    from suites.execution.runner import execute, new_run_dir

    seeds, episodes, smoke = args.seeds, args.episodes, args.smoke
    adaptive = None
    if args.resume is not None:
        from suites.store.runs import is_published, read_manifest, unpack

        if is_published(args.resume):  # a published (or --partial) run: go on in a new run folder
            target = new_run_dir(suite.name, args.out)
            count = unpack(args.resume, target)
            print(f"unpacked {count} finished trials of {args.resume} into {target}", flush=True)
            args.resume, args.out = target, None
        if args.out is not None:
            raise RunError("--resume and --out both name the run folder: give one")

        manifest = read_manifest(args.resume)
        before = manifest.get("plan") or {}
        if before.get("suite") != suite.name:
            file = ((manifest.get("suite") or {}).get("definitions") or {}).get("file")  # a run of a suite file
            raise RunError(f"--resume {args.resume}: that folder holds a run of suite {before.get('suite')!r}"
                           + (f" (from {file})" if file else "") + f", not {suite.name!r}")
        seeds, episodes, smoke = seeds or before["seeds"], episodes or before["episodes"], smoke or before["smoke"]
        adaptive = before.get("adaptive")  # None for a fixed run, which --seeds auto continues as its first round
    if seeds == "auto":
        from suites.execution.adaptive import DEFAULT_MAX_SEEDS, planned_looks, run_adaptive

        adaptive = adaptive or {"round_seeds": args.round_seeds, "max_seeds": DEFAULT_MAX_SEEDS,
                                "spending": args.spending}
        if args.max_seeds is not None:  # a resumed adaptive run's cap can be raised (run_adaptive refuses lower)
            adaptive = {**adaptive, "max_seeds": args.max_seeds}
        planned = planned_looks(suite, adaptive["round_seeds"], adaptive["max_seeds"], adaptive["spending"])
        if args.dry_run:
            args.num_cpus = _dry_run_cpus(args)
            print(f"--seeds auto: rounds at {planned} seeds ({adaptive['spending']} alpha spending); the first "
                  "round, then only the arms of undecided claims:")
            print(plan(suite, seeds=planned[0], episodes=episodes, smoke=smoke)
                  .describe(cpus=args.num_cpus, seeds_per_trial=args.seeds_per_trial))
            _warn_kernel()  # after the rates line, which names the kernel
            return 0
        run_dir = args.resume.resolve() if args.resume is not None else new_run_dir(suite.name, args.out)
        _warn_drift()
        run_dir, failed = run_adaptive(suite, run_dir, round_seeds=adaptive["round_seeds"],
                                       max_seeds=adaptive["max_seeds"], spending=adaptive["spending"],
                                       episodes=episodes, smoke=smoke, resume=args.resume is not None,
                                       log=lambda line: print(line, flush=True), num_cpus=args.num_cpus,
                                       address=args.address, retries=args.retries, cache_dir=args.cache_dir,
                                       seeds_per_trial=args.seeds_per_trial)
    else:
        the_plan = plan(suite, seeds=seeds, episodes=episodes, smoke=smoke)
        if args.dry_run:
            print(the_plan.describe(cpus=_dry_run_cpus(args), seeds_per_trial=args.seeds_per_trial))
            _warn_kernel()  # after the rates line, which names the kernel
            return 0
        run_dir = args.resume.resolve() if args.resume is not None else new_run_dir(suite.name, args.out)
        _warn_drift()
        run_dir, failed = execute(the_plan, run_dir, num_cpus=args.num_cpus, address=args.address,
                                  log=lambda line: print(line, flush=True), retries=args.retries,
                                  resume=args.resume is not None, cache_dir=args.cache_dir,
                                  seeds_per_trial=args.seeds_per_trial)
    if not args.no_report:
        from suites.analysis.report import make_report

        make_report(run_dir)
    if failed:
        print(f"{len(failed)} trial(s) failed: {', '.join(failed)} (tracebacks in {run_dir / 'trials'})",
              file=sys.stderr)
        return 1
    print(f"done: {run_dir}")
    return 0


def _warn_drift() -> None:
    """The environment's differences from the committed one: packages off the lock (a warning), a
    BLAS kernel chosen by an environment variable (a note)."""
    from suites.execution.provenance import drift_warning, package_drift

    warning = drift_warning(package_drift())
    if warning:
        print(warning, file=sys.stderr, flush=True)
    _warn_kernel()


def _warn_kernel() -> None:
    """The records' digits and the dry-run's rates are this kernel's: say so where the environment
    chose it. On stdout, beside the plan: it is no error."""
    from suites.execution.provenance import kernel_warning

    note = kernel_warning()
    if note:
        print(note, flush=True)


def _run_folders(run_dirs: list[Path]) -> None:
    for d in run_dirs:
        if not d.is_dir():
            raise RunDirError(f"{d}: no such run folder")


def cmd_report(args) -> int:
    from suites.analysis.report import make_report

    _run_folders(args.run_dirs)
    for run_dir in args.run_dirs:
        check_writable(run_dir / "report", "report folder")
    for run_dir in args.run_dirs:
        make_report(run_dir)
    return 0


def cmd_compare(args) -> int:
    from suites.analysis.compare import compare_markdown, compare_runs

    _run_folders([args.run_a, args.run_b])
    table = compare_runs(args.run_a, args.run_b)
    if table.empty:
        raise RunDirError(f"{args.run_a} and {args.run_b} share no (setting, method) with training records")
    print(compare_markdown(table, args.run_a.name, args.run_b.name))
    if args.out is not None:
        check_writable(args.out.parent, "--out folder")
        table.to_csv(args.out, index=False)
    return 0


def cmd_conditions(args) -> int:
    from suites.analysis.claims import condition_table as ct
    from suites.definition.claims import load_claims
    from suites.definition.registry import load_methods, load_tasks
    from suites.pages.conditions import condition_rows, main_budget

    _run_folders(args.run_dirs)
    for d in args.run_dirs:
        if not (d / "manifest.json").exists():
            raise RunDirError(f"{d}: no manifest.json (not a run folder)")
    tasks, methods = load_tasks(), load_methods()
    rows, _ = condition_rows(args.run_dirs, tasks, methods, load_claims())
    table = ct.table(rows, ct.defaults_of(tasks, methods, main_budget()))
    if table.empty:
        raise RunDirError("none of these runs has a normal-reward CartPole setting with a Figure 7 claim's arms")
    print(ct.markdown(table), end="")
    if args.out is not None:
        check_writable(args.out.parent, "--out folder")
        table.to_csv(args.out, index=False)
    return 0


class _Lazy:
    """argparse ``choices`` read on use (a bad value, ``--help``), not on every start."""

    def __init__(self, fn):
        self.fn = fn

    def __contains__(self, value) -> bool:
        return value in self.fn()

    def __iter__(self):
        return iter(self.fn())


def _expert_tasks() -> _Lazy:
    """The tasks a PPO expert can be trained on: not variants, of an env kind with ``ppo_expert``."""
    def tasks() -> list[str]:
        from suites.definition.registry import load_tasks

        return [name for name, task in load_tasks().items() if not task.variant_of and task.kind.ppo_expert]

    return _Lazy(tasks)


def _expert_target(text: str) -> float:
    from suites.experts.train import check_target

    try:
        return check_target(float(text))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc) if "must lie" in str(exc) else f"not a number: {text!r}") from None


def cmd_calibrate(args) -> int:
    from suites.execution.estimate import rates
    from suites.execution.estimate.calibrate import calibrate

    cache = args.cache_dir or rates.default_cache()
    if args.check is not None:
        from suites.execution.estimate.accuracy import estimate_vs_measured

        _run_folders([args.check])
        print(estimate_vs_measured(args.check, rates.load(cache)))
        return 0
    check_writable(cache, "cache folder (--cache-dir)")
    result = calibrate(args.jobs, log=lambda line: print(line, flush=True))
    path = rates.write_cache(cache, result)
    for name, row in result["rates"].items():
        print(f"  {name:<12} " + ", ".join(f"S = {s}: {r:,.0f}" for s, r in row.items()) + " env steps/s")
    print(f"  bc fit       {result['fit']['bc'] * 1000:.2f} ms per demonstration pair and seed")
    print(f"{result['seconds']:.0f} s on {result['jobs']} CPU(s) ({result['cpu_model']}: {result['cpu']}) -> {path}")
    print(f"the estimate now uses: {rates.load(cache).source}")
    return 0


def cmd_expert(args) -> int:
    from suites.experts import HERE
    from suites.definition.registry import load_tasks
    from suites.experts.train import ExpertTrainingError, check_name, train_expert

    task = load_tasks()[args.task]
    try:
        check_name(args.name, args.target, task.env)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    check_writable(HERE, "expert folder")
    try:
        train_expert(task, seed=args.seed, target=args.target, name=args.name)
    except ExpertTrainingError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    warnings.filterwarnings("ignore", category=FutureWarning)  # pgmpy's deprecation notices
    args = build_parser().parse_args(argv)
    from suites.execution.plan import RunError

    try:
        return args.func(args)
    except (*USER_ERRORS, RunError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # the reader went away (`... --dry-run | head`): no error of ours; silence the final flush
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:
        if exc.filename is None:
            raise
        # a file the command needs cannot be read or written (disk full, a folder turned read-only)
        print(f"error: {exc.filename}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
