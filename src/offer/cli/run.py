"""``offer run`` (train, re-run from a record, resume) and ``offer demo``."""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import tomllib
from pathlib import Path
from typing import TYPE_CHECKING, Any

from offer.cli.common import (
    StopOnSignals,
    UsageError,
    fresh_dir,
    parse_assignments,
    parse_p,
    penalties,
)
from offer.cli.progress import Progress
from offer.core.config import PRESETS, Config, did_you_mean
from offer.experiment.record import CHECKPOINT_EVERY, RECORD, RUNS

if TYPE_CHECKING:
    from offer.core.task import Task

DEMO = {
    "task": "mountain-car-unaliased",
    "algos": ("offer", "pg"),
    "runs": RUNS,
    "episodes": 3000,
    "eval_every": 250,
}


def _task_from_args(name: str, p_items: list[str]) -> Task:
    """The named task with any --p overrides of true probabilities."""
    from offer.tasks.loading import load_task

    task = load_task(name)
    overrides = parse_p(p_items)
    return task.with_p(**overrides) if overrides else task


def _configs(task: Task, args: argparse.Namespace, record: dict[str, Any]) -> list[Config]:
    """One validated Config per requested algorithm: the task's defaults (or the record's
    configs, with ``--config``), then the flags."""
    from offer.core.algorithm import algorithms, with_algorithm
    from offer.core.learner import with_learner
    from offer.core.primary import resolve_curvature
    from offer.core.task import learner_defaults_of
    from offer.tasks.mlp import MLP_FIELDS

    recorded = {c["algo"]: c for c in record.get("configs", [])}
    algo_list = args.algo or (",".join(recorded) if recorded else "offer,pg")
    algos = [a.strip() for a in algo_list.split(",") if a.strip()]
    for algo in algos:
        if algo not in algorithms():
            raise UsageError(f"unknown algo {algo!r}; choose from {', '.join(algorithms())}")
    if not algos:
        raise UsageError("--algo needs at least one algorithm")
    if len(set(algos)) != len(algos):
        raise UsageError(f"--algo lists an algorithm twice: {algo_list}")
    assigned = parse_assignments(args.set, "--set").items()
    fields = [f.name for f in dataclasses.fields(Config)] + list(MLP_FIELDS)
    for name, _ in assigned:
        if name not in fields:
            raise UsageError(f"--set {name}: no such field{did_you_mean(name, fields)}")
    changes: dict[str, Any] = {k: v for k, v in assigned if k not in MLP_FIELDS}
    for flag in ("episodes", "eval_every", "eval_episodes"):
        if getattr(args, flag) is not None:
            changes[flag] = getattr(args, flag)
    configs = []
    for algo in algos:
        base = with_algorithm(task.defaults, algo).replace(**recorded.get(algo, {}))
        base = base.preset(args.preset or "faithful")
        config = base.replace(**changes, algo=algo)
        if config.learner != base.learner:  # the switch: the learner's defaults and budget,
            # --episodes and --eval-every counting episodes as the task's defaults do
            config = with_learner(config, dict(assigned), learner_defaults_of(task))
        configs.append(config)
        if configs[-1].primary == "newton":  # does Newton's curvature fit the policy?
            resolve_curvature(configs[-1].curvature, task.policy)
    return configs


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
    from offer.core.task import TaskError
    from offer.tasks.mlp import (
        MLP_FIELDS,
        RESIDUAL_FIELDS,
        mlp_fields,
        with_mlp,
        with_policy,
        with_residual,
    )

    recorded = record.get("policy")
    fields = {
        k: _policy_value(k, v)
        for k, v in parse_assignments(args.set, "--set").items()
        if k in MLP_FIELDS
    }
    from_record = args.task is None and recorded is not None
    recorded_kind = recorded.get("kind") if isinstance(recorded, dict) else None
    kind = args.policy or (recorded_kind if recorded_kind in ("mlp", "residual") else "linear")
    if kind == "linear":
        if fields:
            raise UsageError(
                f"--set {', '.join(fields)} applies to --policy mlp (hidden to residual too)"
            )
        return with_policy(task, recorded) if from_record and args.policy is None else task
    if kind == recorded_kind and from_record and not fields:
        return with_policy(task, recorded)
    if kind == "residual":
        other = [k for k in fields if k not in RESIDUAL_FIELDS]
        if other:
            raise UsageError(
                f"--set {', '.join(other)} applies to --policy mlp; the residual network takes "
                f"{', '.join(RESIDUAL_FIELDS)}"
            )
        try:  # a task named beside a residual record takes the record's network
            if recorded_kind == "residual" and not fields:
                return with_policy(task, recorded)
            return with_residual(task, **fields)
        except TaskError as err:
            raise UsageError(f"--policy residual: {err}") from None
    recorded_mlp = recorded_kind == "mlp"
    return with_mlp(task, **{**(mlp_fields(recorded) if recorded_mlp else {}), **fields})


RUN_DEFINING = (
    "config",
    "policy",
    "preset",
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


RECORD_FIELDS: dict[str, type | tuple[type, ...]] = {  # what record_of and save_results write
    "task": str,
    "task_spec": str,
    "runs": int,
    "seed": int,
    "configs": list,
    "envvars": dict,
    "policy": dict,
    "versions": dict,
    "wall_time_s": dict,
    "integrity": str,
}
MAX_SEED = 2**32 - 1  # seeds (and runs) JAX's PRNG keys take


def _kind_name(kind: type | tuple[type, ...]) -> str:
    names = {str: "a string", int: "an integer", list: "a list", dict: "a table"}
    return names.get(kind, str(kind))  # type: ignore[arg-type]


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
    except OSError as err:
        raise UsageError(f"--config {path}: cannot read it: {err}") from None
    except (ValueError, UnicodeDecodeError) as err:
        raise UsageError(
            f"--config {path} is not valid {file.suffix[1:] or 'JSON'}: {err}"
        ) from None
    if not isinstance(record, dict) or not isinstance(record.get("configs", []), list):
        raise UsageError(f"--config {path}: expected the fields of a config.json (configs, ...)")
    for key, value in record.items():
        kind = RECORD_FIELDS.get(key)
        if kind is None:
            raise UsageError(
                f"--config {path}: unknown field {key!r}{did_you_mean(key, RECORD_FIELDS)}"
            )
        if isinstance(value, bool) or not isinstance(value, kind):
            raise UsageError(f"--config {path}: {key} must be {_kind_name(kind)}, got {value!r}")
    for key in ("runs", "seed"):
        if key in record and not 0 <= record[key] <= MAX_SEED:
            raise UsageError(
                f"--config {path}: {key} must be in [0, {MAX_SEED}], got {record[key]}"
            )
    if not all(isinstance(c, dict) and "algo" in c for c in record.get("configs", [])):
        raise UsageError(f"--config {path}: every entry of configs needs an algo")
    for i, c in enumerate(record.get("configs", [])):
        if not isinstance(c["algo"], str):
            raise UsageError(
                f"--config {path}: configs[{i}].algo must be a string, got {c['algo']!r}"
            )
    if not isinstance(record.get("policy", {}), dict):
        raise UsageError(f"--config {path}: policy must be a table of the policy's fields")
    return record


def _recorded_p(record: dict[str, Any], where: str) -> list[str]:
    """The record's true probabilities of flags, as --p assignments; ``where`` names the
    record in errors."""
    variables = record.get("envvars", {}).get("variables", {})
    if not isinstance(variables, dict):
        raise UsageError(f"{where}: envvars.variables must be a table, got {variables!r}")
    assignments = []
    for name, fields in variables.items():
        if not isinstance(fields, dict):
            raise UsageError(
                f"{where}: envvars.variables.{name} must be a table of the variable's fields, "
                f"got {fields!r}"
            )
        if fields.get("family") != "bernoulli":
            continue
        p = fields.get("p")
        if isinstance(p, bool) or not isinstance(p, int | float):
            raise UsageError(
                f"{where}: envvars.variables.{name}.p must be a probability, got {p!r}"
            )
        assignments.append(f"{name}={p!r}")
    return assignments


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
    from offer.experiment.results import read_json
    from offer.experiment.run import train_and_save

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
    summary = read_json(out / "summary.json")
    for algo, s in summary.items():
        runs = "1 run (no s.e.)" if s["runs"] == 1 else f"{s['runs']} runs"
        print(f"{algo:>6}: {runs}, {penalties(s)}  ({timings[algo]:.0f} s)")
        print(f"{'':>6}  {proposal_words(task, s)}")
    print(f"results in {out}/ (figure: {out / 'figure.png'})")
    return summary


def proposal_words(task: Task, row: dict[str, Any]) -> str:
    """Where the proposal ended (the mean over runs) next to the true p, in words, and how
    even the last interval's importance weights were (the median run's ESS / n)."""
    import numpy as np

    ev = task.envvars
    true = dict(zip(ev.report_names(), np.asarray(ev.report(ev.psi_true())).tolist(), strict=True))
    parts = []
    for name, member in ev.members.items():
        for column in member.report_names(name):
            q, p = row[f"q_{column}"]["mean"], true[column]
            shown = column.replace("_", " ") if member.continuous else f"P({column})"
            parts.append(f"{shown} {q:.3g} (true {p:.3g})")
    if all(np.isclose(row[f"q_{c}"]["mean"], true[c], rtol=1e-5, atol=1e-7) for c in true):
        return "z drawn from the true p throughout"
    words = "proposal at the end: " + ", ".join(parts)
    if "ess_fraction" in row:
        words += f"; weights: ESS/n {row['ess_fraction']['median']:.2g} in the median run"
    return words


def _cmd_run(args: argparse.Namespace) -> None:
    from offer.tasks.loading import record_spec

    if args.resume:
        changed = [
            f"--{k.replace('_', '-')}" for k in RUN_DEFINING if getattr(args, k) not in (None, [])
        ]
        if changed or args.task:
            given = ([f"the task {args.task!r}"] if args.task else []) + changed
            listed = given[0] if len(given) == 1 else f"{', '.join(given[:-1])} and {given[-1]}"
            raise UsageError(
                f"--resume DIR continues a run as its record defines it: leave out {listed} "
                "(only --checkpoint-every may be given with --resume)"
            )
        if not (Path(args.resume) / RECORD).is_file():
            raise UsageError(f"--resume {args.resume}: no {RECORD} there, so nothing to resume")
        args.config, args.out = str(Path(args.resume) / RECORD), args.resume
    record = read_record(args.config) if args.config else {}
    if not args.task and not ({"task", "task_spec"} & set(record)):
        raise UsageError("offer run needs a task (or --config FILE naming one)")
    spec = _absolute(args.task) or record_spec(record)
    task = _task_from_args(spec, _recorded_p(record, f"--config {args.config}") + args.p)
    task = _with_policy_args(task, args, record)
    configs = _configs(task, args, record)
    try:
        runs = args.runs if args.runs is not None else int(record.get("runs", RUNS))
        seed = args.seed if args.seed is not None else int(record.get("seed", 0))
    except (TypeError, ValueError):
        raise UsageError(f"--config {args.config}: runs and seed must be integers") from None
    if runs < 1:
        raise UsageError(f"--runs must be >= 1, got {runs}")
    if not 0 <= seed <= MAX_SEED:
        raise UsageError(f"--seed must be in [0, {MAX_SEED}], got {seed}")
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


def _cmd_demo(args: argparse.Namespace) -> None:
    from offer.tasks.loading import make

    out = Path(args.out) if args.out else fresh_dir(Path("offer-demo"))
    task = make(DEMO["task"])
    base = task.defaults.replace(episodes=DEMO["episodes"], eval_every=DEMO["eval_every"])
    print(f"demo: OFFER vs PG on {task.name}, {DEMO['runs']} runs x {DEMO['episodes']} episodes")
    run_experiment(
        task, [base.replace(algo=a) for a in DEMO["algos"]], DEMO["runs"], 0, out, force=False
    )


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """``offer run`` (with --resume and --config) and ``offer demo``."""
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
    run.add_argument(
        "--algo",
        default=None,
        help="comma-separated algorithm names (default offer,pg)",
    )
    run.add_argument(
        "--policy",
        choices=("linear", "mlp", "residual"),
        default=None,
        help="linear: the task's own (default); mlp: a network on the raw observations, its "
        "fields set with --set (docs/policies.md), e.g. --set hidden=64,64; residual: the "
        "task's linear controller plus a network whose output starts at zero (--set hidden; "
        "the task's own widths and, with --set learner=..., its settings for that learner)",
    )
    run.add_argument(
        "--preset",
        choices=PRESETS,
        default=None,
        help="faithful: the paper's algorithm (the default); robust: bounded weights and steps "
        "(--set defensive=0.1 --set trust_ratio=3; docs/design.md s.11); --set overrides it",
    )
    run.add_argument("--runs", type=int, default=None, help=f"runs per algorithm (default {RUNS})")
    run.add_argument(
        "--episodes",
        type=int,
        default=None,
        help="training episodes per run (iterations of Alg. 3; switching to a batched learner "
        "with --set learner=pgpe divides it by the episodes per iteration)",
    )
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
        " field with --policy mlp or residual)",
    )
    run.set_defaults(func=_cmd_run)
    demo = sub.add_parser("demo", help="a small OFFER-vs-PG experiment with a figure")
    demo.add_argument("--out", default=None, help="results directory (default a fresh offer-demo)")
    demo.set_defaults(func=_cmd_demo)
