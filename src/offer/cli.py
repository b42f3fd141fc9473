"""The ``offer`` command: run experiments, plot them, list tasks, and a quick demo."""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import sys
import time
import tomllib
import warnings
from pathlib import Path
from typing import Any

from offer.config import ALGOS, Config, ConfigError
from offer.experiment import (
    CHECKPOINT_EVERY,
    RECORD,
    Interrupted,
    NonFiniteError,
    train_and_save,
)
from offer.loading import load_task
from offer.plots import plot_results
from offer.primary import resolve_curvature
from offer.sweep import SweepStopped
from offer.tasks import Task, TaskError, make, mlp_fields, registered, tasks, with_mlp, with_policy

DEMO = {"task": "mountain-car-unaliased", "runs": 48, "episodes": 3000, "eval_every": 250}


class UsageError(Exception):
    """A bad command-line argument; reported on one line with exit status 2."""


class _Parser(argparse.ArgumentParser):
    """argparse that reports errors on one line, naming the problem."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(message)


class Progress:
    """A one-line progress bar on stderr, drawn only when stderr is a terminal."""

    def __init__(self, label: str, total: int, width: int = 30) -> None:
        self.label, self.total, self.width = label, total, width
        self.start = time.perf_counter()
        self.live = sys.stderr.isatty()

    def __call__(self, done: int) -> None:
        if not self.live:
            return
        frac = done / self.total
        elapsed = time.perf_counter() - self.start
        eta = elapsed * (1 - frac) / frac if frac > 0 else float("nan")
        bar = "#" * round(frac * self.width)
        sys.stderr.write(
            f"\r{self.label:<28} [{bar:<{self.width}}] {done}/{self.total} "
            f"episodes  {elapsed:5.0f}s elapsed, ~{eta:4.0f}s left "
        )
        if done >= self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()


class StopOnSignals:
    """While active, SIGINT and SIGTERM only ask training to stop (``caught``) and are kept."""

    def __init__(self) -> None:
        self.signal: int | None = None

    def caught(self) -> bool:
        """Whether a stop signal arrived."""
        return self.signal is not None

    def _handle(self, signum: int, frame: Any) -> None:
        self.signal = signum
        sys.stderr.write("\noffer: stopping after the current chunk of episodes...\n")

    def __enter__(self) -> StopOnSignals:
        self.previous = {s: signal.signal(s, self._handle) for s in (signal.SIGINT, signal.SIGTERM)}
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        for s, handler in self.previous.items():
            signal.signal(s, handler)
        if isinstance(exc, Interrupted | SweepStopped):
            exc.signal = self.signal


def _parse_assignments(items: list[str], what: str) -> dict[str, str]:
    """NAME=VALUE strings into a dict."""
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise UsageError(f"{what} expects NAME=VALUE, got {item!r}")
        out[name] = value
    return out


def _task_from_args(name: str, p_items: list[str]) -> Task:
    """The named task with any --p overrides of true probabilities."""
    task = load_task(name)
    overrides = {}
    for var, value in _parse_assignments(p_items, "--p").items():
        try:
            overrides[var] = float(value)
        except ValueError:
            raise UsageError(f"--p {var}: {value!r} is not a number") from None
    try:
        return task.with_p(**overrides) if overrides else task
    except ValueError as err:
        raise UsageError(str(err)) from None


def _configs(task: Task, args: argparse.Namespace, record: dict[str, Any]) -> list[Config]:
    """One validated Config per requested algorithm: the task's defaults (or the record's
    configs, with ``--config``), then the flags."""
    recorded = {c["algo"]: c for c in record.get("configs", [])}
    algo_list = args.algo or (",".join(recorded) if recorded else "offer,pg")
    algos = [a.strip() for a in algo_list.split(",") if a.strip()]
    for algo in algos:
        if algo not in ALGOS:
            raise UsageError(f"unknown algo {algo!r}; choose from {', '.join(ALGOS)}")
    if not algos:
        raise UsageError("--algo needs at least one algorithm")
    if len(set(algos)) != len(algos):
        raise UsageError(f"--algo lists an algorithm twice: {algo_list}")
    assigned = _parse_assignments(args.set, "--set").items()
    changes: dict[str, Any] = {k: v for k, v in assigned if k not in POLICY_FIELDS}
    for flag in ("episodes", "eval_every", "eval_episodes"):
        if getattr(args, flag) is not None:
            changes[flag] = getattr(args, flag)
    try:
        configs = []
        for algo in algos:
            base = task.defaults.replace(**recorded.get(algo, {}))
            configs.append(base.replace(**changes, algo=algo))
            if configs[-1].primary == "newton":  # does Newton's curvature fit the policy?
                resolve_curvature(configs[-1].curvature, task.policy)
        return configs
    except ConfigError as err:
        raise UsageError(str(err)) from None


POLICY_FIELDS = ("hidden", "activation", "normalize", "log_std", "learn_std", "use_bias")
TRUE, FALSE = ("true", "1", "yes", "on"), ("false", "0", "no", "off")


def _policy_value(name: str, value: str) -> Any:
    """A policy field's value from its command-line string."""
    text = value.strip().lower()
    if name == "hidden":
        try:
            return tuple(int(w) for w in text.split(",") if w.strip()) if text != "none" else ()
        except ValueError:
            raise UsageError(f"--set hidden expects widths like 64,64, got {value!r}") from None
    if name in ("normalize", "learn_std", "use_bias"):
        if text not in TRUE + FALSE:
            raise UsageError(f"--set {name} expects true or false, got {value!r}")
        return text in TRUE
    if name == "log_std":
        try:
            return float(text)
        except ValueError:
            raise UsageError(f"--set log_std expects a number, got {value!r}") from None
    return value


def _with_policy_args(task: Task, args: argparse.Namespace, record: dict[str, Any]) -> Task:
    """The task with the policy asked for: ``--policy`` and the policy fields of ``--set``, over
    the record's policy (``--config``, ``--resume``). A task taken from the record keeps the
    recorded policy exactly (and must still have it); a task named on the command line takes
    only a recorded MLP's fields."""
    recorded = record.get("policy")
    fields = {
        k: _policy_value(k, v)
        for k, v in _parse_assignments(args.set, "--set").items()
        if k in POLICY_FIELDS
    }
    from_record = args.task is None and recorded is not None
    recorded_mlp = isinstance(recorded, dict) and recorded.get("kind") == "mlp"
    kind = args.policy or ("mlp" if recorded_mlp else "linear")
    try:
        if kind == "linear":
            if fields:
                raise UsageError(f"--set {', '.join(fields)} applies to --policy mlp")
            return with_policy(task, recorded) if from_record and args.policy is None else task
        if recorded_mlp and from_record and not fields:
            return with_policy(task, recorded)
        return with_mlp(task, **{**(mlp_fields(recorded) if recorded_mlp else {}), **fields})
    except TaskError as err:
        raise UsageError(str(err)) from None


RUN_DEFINING = (
    "config",
    "policy",
    "algo",
    "runs",
    "episodes",
    "eval_every",
    "eval_episodes",
    "seed",
    "p",
    "set",
)


def _absolute(spec: str | None) -> str | None:
    """A ``file.py:function`` spec with the file's absolute path (records are read elsewhere)."""
    if spec is None:
        return None
    target, sep, function = spec.rpartition(":")
    if sep and target.endswith(".py") and Path(target).is_file():
        return f"{Path(target).resolve()}:{function}"
    return spec


def read_record(path: str) -> dict[str, Any]:
    """A run's record: a config.json that ``offer run`` wrote, or a TOML file of its fields."""
    file = Path(path)
    if not file.is_file():
        raise UsageError(f"--config {path}: no such file")
    try:
        if file.suffix == ".toml":
            record = tomllib.loads(file.read_text())
        else:
            record = json.loads(file.read_text())
    except (ValueError, UnicodeDecodeError) as err:
        raise UsageError(
            f"--config {path} is not valid {file.suffix[1:] or 'JSON'}: {err}"
        ) from None
    if not isinstance(record, dict) or not isinstance(record.get("configs", []), list):
        raise UsageError(f"--config {path}: expected the fields of a config.json (configs, ...)")
    if not all(isinstance(c, dict) and "algo" in c for c in record.get("configs", [])):
        raise UsageError(f"--config {path}: every entry of configs needs an algo")
    if not isinstance(record.get("policy", {}), dict):
        raise UsageError(f"--config {path}: policy must be a table of the policy's fields")
    return record


def _recorded_p(record: dict[str, Any]) -> list[str]:
    """The record's true probabilities of flags, as --p assignments."""
    variables = record.get("envvars", {}).get("variables", {})
    return [f"{n}={v['p']}" for n, v in variables.items() if v.get("family") == "bernoulli"]


def run_experiment(
    task: Task,
    configs: list[Config],
    runs: int,
    seed: int,
    out: Path,
    force: bool,
    spec: str | None = None,
    checkpoint_every: int = CHECKPOINT_EVERY,
    resume: bool = False,
) -> dict[str, Any]:
    """Train every config, save the results and the figure; print and return the summary.

    SIGINT and SIGTERM stop training after the current chunk: what is done is saved and
    ``Interrupted`` is raised (``main`` prints one line and exits with 128 + the signal).
    """
    if checkpoint_every < 1:
        raise UsageError(f"--checkpoint-every must be >= 1, got {checkpoint_every}")
    with StopOnSignals() as signals:
        _, timings = train_and_save(
            task,
            configs,
            runs,
            seed,
            out,
            force,
            progress=Progress,
            spec=spec,
            checkpoint_every=checkpoint_every,
            resume=resume,
            stop=signals.caught,
        )
    summary = json.loads((out / "summary.json").read_text())
    for algo, s in summary.items():
        parts = [
            f"{k[8:] or 'combined'} {v['mean']:.4g}±{v['se']:.2g}"
            for k, v in s.items()
            if k.startswith("penalty")
        ]
        qs = [f"{k} {v['mean']:.3f}" for k, v in s.items() if k.startswith("q_")]
        print(
            f"{algo:>6}: final penalty "
            + ", ".join(parts)
            + "; "
            + ", ".join(qs)
            + f"  ({timings[algo]:.0f}s)"
        )
    print(f"results in {out}/ (figure: {out / 'figure.png'})")
    return summary


def _cmd_run(args: argparse.Namespace) -> None:
    if args.resume:
        changed = [
            f"--{k.replace('_', '-')}" for k in RUN_DEFINING if getattr(args, k) not in (None, [])
        ]
        if changed or args.task:
            raise UsageError(
                "--resume DIR continues a run as its record defines it: give no task and no "
                f"{', '.join(changed) or 'task'} (only --checkpoint-every)"
            )
        if not (Path(args.resume) / RECORD).is_file():
            raise UsageError(f"--resume {args.resume}: no {RECORD} there, so nothing to resume")
        args.config, args.out = str(Path(args.resume) / RECORD), args.resume
    record = read_record(args.config) if args.config else {}
    spec = _absolute(args.task) or record.get("task_spec", record.get("task"))
    if spec is None:
        raise UsageError("offer run needs a task (or --config FILE naming one)")
    task = _task_from_args(spec, _recorded_p(record) + args.p)
    task = _with_policy_args(task, args, record)
    configs = _configs(task, args, record)
    try:
        runs = args.runs if args.runs is not None else int(record.get("runs", 48))
        seed = args.seed if args.seed is not None else int(record.get("seed", 0))
    except (TypeError, ValueError):
        raise UsageError(f"--config {args.config}: runs and seed must be integers") from None
    if runs < 1:
        raise UsageError(f"--runs must be >= 1, got {runs}")
    out = Path(args.out) if args.out else Path("results") / re.sub(r"[^\w.-]+", "_", task.name)
    run_experiment(
        task,
        configs,
        runs,
        seed,
        out,
        args.force,
        spec=spec,
        checkpoint_every=args.checkpoint_every,
        resume=bool(args.resume),
    )


def _cmd_evaluate(args: argparse.Namespace) -> None:
    from offer.checkpoint import evaluate_saved

    p = {}
    for var, value in _parse_assignments(args.p, "--p").items():
        try:
            p[var] = float(value)
        except ValueError:
            raise UsageError(f"--p {var}: {value!r} is not a number") from None
    if args.episodes is not None and args.episodes < 1:
        raise UsageError(f"--episodes must be >= 1, got {args.episodes}")
    directory = Path(args.dir)
    if not (directory / "config.json").is_file():
        raise UsageError(f"{directory} is not a results directory (no config.json)")
    name = "_".join(f"{k}={v:g}" for k, v in sorted(p.items())) or "original"
    target = directory / "evaluations" / f"{name}-{args.episodes or 'run'}.json"
    if target.exists() and not args.force:
        raise UsageError(f"{target} exists; pass --force to replace it")
    try:
        table = evaluate_saved(directory, p, args.episodes)
    except (ValueError, FileNotFoundError, KeyError) as err:
        raise UsageError(err.args[0] if err.args else str(err)) from None
    target.parent.mkdir(exist_ok=True)
    target.write_text(json.dumps(table, indent=2))
    under = ", ".join(f"{k}={v:g}" for k, v in p.items()) or "the original MDP"
    print(f"evaluation of the saved policies in {directory} under {under}:")
    for algo, row in table["algos"].items():
        parts = [
            f"{k[8:] or 'combined'} {v['mean']:.4g}±{v['se']:.2g}"
            for k, v in row.items()
            if k.startswith("penalty")
        ]
        print(f"{algo:>6}: " + ", ".join(parts) + f" (eval s.e. {row['penalty']['eval_se']:.2g})")
    print(f"wrote {target}")


def _cmd_plot(args: argparse.Namespace) -> None:
    print(plot_results(args.dir, args.out))


def _cmd_tasks(args: argparse.Namespace) -> None:
    plugins = registered()
    for name in tasks():
        where = f"(from {plugins[name].value})" if name in plugins else make(name).description
        print(f"{name:<26} {where}")


def _cmd_demo(args: argparse.Namespace) -> None:
    out = Path(args.out) if args.out else _fresh_dir(Path("offer-demo"))
    task = make(DEMO["task"])
    base = task.defaults.replace(episodes=DEMO["episodes"], eval_every=DEMO["eval_every"])
    print(f"demo: OFFER vs PG on {task.name}, {DEMO['runs']} runs x {DEMO['episodes']} episodes")
    run_experiment(task, [base.replace(algo=a) for a in ALGOS], DEMO["runs"], 0, out, force=False)


def _cmd_reproduce(args: argparse.Namespace) -> None:
    from offer.report import reproduce

    path = reproduce(
        args.out, quick=args.quick, force=args.force, seed=args.seed, progress_factory=Progress
    )
    print(f"report: {path}")


def _cmd_bench(args: argparse.Namespace) -> None:
    from offer.bench import format_table, run_benchmark, write_json

    try:
        runs = tuple(int(r) for r in args.runs.split(","))
    except ValueError:
        raise UsageError(f"--runs expects comma-separated integers, got {args.runs!r}") from None
    if not runs or min(runs) < 1:
        raise UsageError(f"--runs values must be >= 1, got {args.runs}")
    if args.episodes < 1:
        raise UsageError(f"--episodes must be >= 1, got {args.episodes}")
    if args.out and Path(args.out).exists() and not args.force:
        raise UsageError(f"{args.out} exists; choose another --out or pass --force")
    result = run_benchmark(runs, args.episodes, log=lambda m: print(m, file=sys.stderr))
    print(format_table(result))
    if args.out:
        write_json(result, args.out)
        print(f"wrote {args.out}")


SWEEP_FAILED = 10  # exit status 10 + the number of failed cells (2 is bad input, 130 a stop)


def _cmd_sweep(args: argparse.Namespace) -> int:
    """Run a sweep; the exit status is 0, or 10 + the number of failed cells (at most 110)."""
    from offer.sweep import prepare, run_local

    if args.backend == "ray":
        from offer.sweep_ray import require_ray

        require_ray()
    elif args.address is not None:
        raise UsageError("--address is for --backend ray")
    spec, out, index = prepare(args.spec, args.out)
    cells = spec.cells()
    print(
        f"sweep: {len(cells)} cells ({len(spec.tasks)} task(s) x {len(spec.points)} point(s) x "
        f"{len(spec.seeds)} seed(s)), {', '.join(spec.algos)}, {spec.runs} runs each; "
        f"backend {args.backend}; in {out}/",
        file=sys.stderr,
    )

    def log(message: str) -> None:
        print(message, file=sys.stderr, flush=True)

    if args.backend == "ray":
        from offer.sweep_ray import run_ray

        failed = run_ray(spec, out, index, log, args.address)
    else:
        with StopOnSignals() as signals:
            failed = run_local(spec, out, index, log, signals.caught)
    print(f"sweep: {len(cells) - failed} of {len(cells)} cells done; {failed} failed ({out}/)")
    return SWEEP_FAILED + min(failed, 100) if failed else 0


def _cmd_compare(args: argparse.Namespace) -> None:
    from offer.compare import compare

    out = args.out or (args.dirs[0] if len(args.dirs) == 1 else "compare")
    paths = compare(args.dirs, out)
    print(paths["table"].read_text())
    print(f"wrote {paths['table']}, {paths['csv']}, {paths['figure']}")


def _fresh_dir(stem: Path) -> Path:
    """``stem``, or ``stem-2``, ``stem-3``, ... whichever does not exist yet."""
    path, n = stem, 1
    while path.exists():
        n += 1
        path = stem.with_name(f"{stem.name}-{n}")
    return path


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``offer``."""
    parser = _Parser(prog="offer", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    run = sub.add_parser("run", help="train algorithms on a task and write a results directory")
    run.add_argument(
        "task",
        nargs="?",
        help="a task name (see `offer tasks`), path/to/file.py:function or module:function",
    )
    run.add_argument(
        "--config",
        default=None,
        metavar="FILE",
        help="re-run from a record: a config.json written by offer run (or TOML of its fields);"
        " flags override it",
    )
    run.add_argument("--algo", default=None, help="comma-separated: offer, pg (default both)")
    run.add_argument(
        "--policy",
        choices=("linear", "mlp"),
        default=None,
        help="linear: the task's own (default); mlp: a network on the raw observations, its "
        f"fields set with --set ({', '.join(POLICY_FIELDS)}), e.g. --set hidden=64,64",
    )
    run.add_argument("--runs", type=int, default=None, help="runs per algorithm (default 48)")
    run.add_argument("--episodes", type=int, default=None, help="training episodes per run")
    run.add_argument("--seed", type=int, default=None, help="default 0")
    run.add_argument(
        "--resume", default=None, metavar="DIR", help="continue a stopped run from its checkpoints"
    )
    run.add_argument(
        "--checkpoint-every",
        type=int,
        default=CHECKPOINT_EVERY,
        help=f"evaluation points between checkpoints (default {CHECKPOINT_EVERY})",
    )
    run.add_argument("--out", default=None, help="results directory (default results/<task>)")
    run.add_argument("--force", action="store_true", help="overwrite existing results")
    run.add_argument("--eval-every", type=int, default=None, help="episodes between evaluations")
    run.add_argument(
        "--eval-episodes", type=int, default=None, help="evaluation episodes per stratum of z"
    )
    run.add_argument(
        "--p",
        action="append",
        default=[],
        metavar="VAR=PROB",
        help="override a true probability, e.g. --p rare=0.02",
    )
    run.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override a config field, e.g. --set alpha=0.05 --set primary=adam (or a policy"
        " field with --policy mlp)",
    )
    run.set_defaults(func=_cmd_run)
    ev = sub.add_parser("evaluate", help="evaluate a results directory's saved policies")
    ev.add_argument("dir")
    ev.add_argument(
        "--p", action="append", default=[], metavar="VAR=PROB", help="another true probability"
    )
    ev.add_argument("--episodes", type=int, default=None, help="episodes per stratum of z")
    ev.add_argument("--force", action="store_true", help="replace an existing evaluation file")
    ev.set_defaults(func=_cmd_evaluate)
    plot = sub.add_parser("plot", help="plot a results directory (writes figure.png)")
    plot.add_argument("dir")
    plot.add_argument("--out", default=None, help="figure path (default <dir>/figure.png)")
    plot.set_defaults(func=_cmd_plot)
    sub.add_parser("tasks", help="list the tasks").set_defaults(func=_cmd_tasks)
    demo = sub.add_parser("demo", help="a small OFFER-vs-PG experiment with a figure")
    demo.add_argument("--out", default=None, help="results directory (default a fresh offer-demo)")
    demo.set_defaults(func=_cmd_demo)
    rep = sub.add_parser("reproduce", help="every panel of Figure 1 and a report")
    rep.add_argument("--quick", action="store_true", help="a small budget (4 runs, 500 episodes)")
    rep.add_argument("--out", default="report", help="report directory (default report/)")
    rep.add_argument("--force", action="store_true", help="replace an existing report")
    rep.add_argument("--seed", type=int, default=0)
    rep.set_defaults(func=_cmd_reproduce)
    bench = sub.add_parser("bench", help="training throughput against NumPy and Gymnasium")
    bench.add_argument("--runs", default="1,8,48,256", help="comma-separated runs values")
    bench.add_argument("--episodes", type=int, default=250, help="timed episodes per run")
    bench.add_argument("--out", default=None, help="write the result as JSON to this file")
    bench.add_argument("--force", action="store_true", help="overwrite --out")
    bench.set_defaults(func=_cmd_bench)
    sweep = sub.add_parser("sweep", help="run a grid of cells (tasks x parameters x seeds)")
    sweep.add_argument("spec", help="the sweep's TOML file")
    sweep.add_argument("--out", required=True, help="the sweep's directory (re-run to resume)")
    sweep.add_argument("--backend", choices=("local", "ray"), default="local")
    sweep.add_argument(
        "--address", default=None, help="an existing Ray cluster (e.g. auto); default: a new one"
    )
    sweep.set_defaults(func=_cmd_sweep)
    cmp = sub.add_parser("compare", help="one table, CSV and figure over sweeps or results")
    cmp.add_argument("dirs", nargs="+", help="sweep directories or results directories")
    cmp.add_argument(
        "--out", default=None, help="where to write (default: the one DIR given, else compare/)"
    )
    cmp.set_defaults(func=_cmd_compare)
    return parser


def use_all_cores() -> None:
    """On a CPU, expose one XLA device per core so that runs are split over the cores.

    Must run before JAX creates its CPU backend; an ``XLA_FLAGS`` the user set is left alone.
    """
    if "XLA_FLAGS" not in os.environ:
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
        os.environ["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={cores or 1}"


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status (2 for bad input)."""
    use_all_cores()
    warnings.formatwarning = lambda message, *_: f"offer: warning: {message}\n"
    try:
        args = build_parser().parse_args(argv)
        status = args.func(args)
    except (Interrupted, SweepStopped) as stopped:
        print(f"offer: {stopped}", file=sys.stderr)
        return 128 + (getattr(stopped, "signal", None) or signal.SIGINT)
    except (UsageError, ConfigError, OSError, NonFiniteError, ValueError) as err:
        print(f"offer: error: {err}", file=sys.stderr)
        return 2
    return status or 0


if __name__ == "__main__":
    sys.exit(main())
