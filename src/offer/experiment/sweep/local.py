"""``offer sweep``: a grid of tasks x hyper-parameters x seeds, each cell an ``offer run``.

A spec (TOML, read with ``tomllib``) names ``tasks`` (built-in names, ``file.py:function`` or
``module:function``), ``algos``, ``runs``, ``seeds``, a ``[grid]`` of ``offer.Config`` fields
(their cartesian product), optional fixed ``[config]`` fields for every cell, optional explicit
``[[cells]]`` (each a table of Config fields, swept like one point of the grid) and, for Ray,
``num_cpus`` and ``max_retries``. Everything is checked before anything runs (``load_spec``).

An ``algos`` entry may name a preset, ``offer+robust``: such entries train in cells of their own
(each point again with ``preset`` among its parameters), since a results directory holds one
run of each algorithm. A point that sets ``learner`` (``[[cells]]`` with ``learner = "pgpe"``)
trains every algorithm under that learner: the benchmark's methods ``offer+pgpe``, ``pg+pgpe``,
... (``method_name``); one that sets ``policy`` (and ``hidden``) trains that policy in place of
the task's own (``offer run --policy``; ``cell_task``). ``budget = "episodes"`` makes
``episodes`` and ``eval_every`` count episodes, not iterations: each algorithm's are divided by
its ``batch_size`` (EPOpt's 20), so that every algorithm of a task trains on as many episodes
per run. ``[thresholds]`` (a penalty
per task) is for the benchmark report (``offer.studies.benchmark``); the sweep only checks it.

Each cell is an ordinary results directory (``offer run``'s format: ``offer plot``, ``offer
evaluate``, ``--resume`` work on it) named from its parameters; ``sweep.json`` indexes them with
their status, error, timestamps and wall time. A finished cell is never recomputed; a cell
stopped part-way continues from its checkpoint. Backends: ``local`` (the cells one after
another in this process) and ``ray`` (``sweep_ray.py``), which give the same numbers.
``select_cells`` picks some of a spec's cells by name (``offer sweep --cells``), so that a sweep
can be run in parts, on several machines or across sessions, into one directory or several.
"""

from __future__ import annotations

import fnmatch
import hashlib
import itertools
import json
import math
import re
import time
import tomllib
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from offer.core.algorithm import algorithms, with_algorithm
from offer.core.config import PRESETS, Config, ConfigError
from offer.core.learner import BUDGET, episodes_per_iteration, with_learner
from offer.core.task import Task, first_line, learner_defaults_of
from offer.errors import InputError, Stopped
from offer.experiment.record import RECORD, RUNS
from offer.experiment.run import Interrupted, ProgressFactory, check_complete, train_and_save
from offer.tasks.loading import load_task
from offer.tasks.mlp import POLICY_KINDS, with_policy_kind

INDEX = "sweep.json"
SPEC_COPY = "sweep.toml"
KEYS = {
    "tasks",
    "algos",
    "runs",
    "seeds",
    "grid",
    "config",
    "cells",
    "num_cpus",
    "max_retries",
    "budget",
    "thresholds",
}
BUDGETS = ("iterations", "episodes")  # what ``episodes`` and ``eval_every`` count
PRESET = "preset"  # the parameter that names an algos entry's preset (offer+robust)
POLICY, HIDDEN = "policy", "hidden"  # a cell's policy kind and widths (offer run --policy)
LEARNER = "learner"  # the Config field of a cell's learner (a [grid] or [[cells]] may set it)
DEFAULT_LEARNER = Config().learner  # a method's name leaves the paper's learner out


class SweepError(InputError):
    """A sweep spec that cannot be run; the message names the problem (exit status 2)."""


class SweepStopped(Stopped):
    """A stop signal arrived between two cells: the finished ones are kept."""

    def __init__(self, done: int, total: int) -> None:
        super().__init__(
            f"stopped the sweep after {done} of {total} cells; run the same command to go on"
        )


@dataclass(frozen=True)
class Cell:
    """One point of the sweep: a task, a seed and the Config fields it sets."""

    task: str
    seed: int
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def name(self) -> str:
        """The cell's directory name: task, parameters and seed (a task given as a file or
        module gets a short hash of its spec, so that two files' ``make`` stay apart)."""
        task = self.task
        if ":" in task:
            digest = hashlib.sha1(task.encode()).hexdigest()[:6]
            task = f"{Path(task.rpartition(':')[0]).stem}.{task.rpartition(':')[2]}-{digest}"
        task = re.sub(r"[^\w.-]+", "_", task)
        parts = [task] + [f"{k}={_text(v)}" for k, v in sorted(self.params.items())]
        return re.sub(r"[^\w.=,+-]+", "_", "--".join(parts + [f"seed={self.seed}"]))


def _text(value: Any) -> str:
    if isinstance(value, list):  # a network's widths: 64x64
        return "x".join(map(str, value))
    return f"{value:g}" if isinstance(value, float) else str(value)


def split_entry(entry: str) -> tuple[str, str]:
    """An ``algos`` entry as (algorithm, preset): ``offer+robust`` -> ("offer", "robust");
    ``pg`` -> ("pg", "")."""
    algo, _, preset = entry.partition("+")
    return algo, preset


def method_name(algo: str, params: dict[str, Any]) -> str:
    """A cell's algorithm as a method of the benchmark: its ``algos`` entry (``offer``, or
    ``offer+robust`` in a cell whose parameters name a preset), then ``+pgpe`` where the cell's
    parameters choose a learner other than the paper's (``offer+robust+pgpe``)."""
    learner = params.get(LEARNER, DEFAULT_LEARNER)
    parts = [algo, params.get(PRESET, ""), "" if learner == DEFAULT_LEARNER else learner]
    return "+".join(p for p in [*parts, policy_label(params)] if p)


def policy_label(params: dict[str, Any]) -> str:
    """A cell's policy in a method's name: "" for the task's own, ``residual`` or
    ``residual-64x64`` (with its widths), ``mlp``."""
    kind = params.get(POLICY, "linear")
    if kind == "linear":
        return ""
    return f"{kind}-{_text(params[HIDDEN])}" if HIDDEN in params else kind


def split_method(method: str) -> tuple[str, str, str]:
    """A method's name (``method_name``) as (algorithm, preset, learner): ``offer+robust+pgpe``
    -> ("offer", "robust", "pgpe"); ``pg`` -> ("pg", "", "paper")."""
    algo, *rest = method.split("+")
    preset = next((r for r in rest if r in PRESETS), "")
    learner = next(
        (r for r in rest if r not in PRESETS and r != method_policy(method)), DEFAULT_LEARNER
    )
    return algo, preset, learner


def method_policy(method: str) -> str:
    """The policy part of a method's name (``policy_label``): ``offer+pgpe+residual-64x64`` ->
    ``residual-64x64``; "" for the task's own."""
    kinds = tuple(k for k in POLICY_KINDS if k != "linear")
    return next((r for r in method.split("+")[1:] if r.startswith(kinds)), "")


@dataclass(frozen=True)
class Spec:
    """A validated sweep spec (``load_spec``)."""

    tasks: tuple[str, ...]
    algos: tuple[str, ...]
    runs: int
    seeds: tuple[int, ...]
    points: tuple[dict[str, Any], ...]  # the grid's product, then the explicit cells
    config: dict[str, Any]
    num_cpus: float = 1.0
    max_retries: int = 2
    budget: str = "iterations"  # BUDGETS: what ``episodes`` and ``eval_every`` count
    thresholds: dict[str, float] = field(default_factory=dict)  # per task, for the report

    def cells(self) -> list[Cell]:
        """Every cell: tasks x points x seeds."""
        return [
            Cell(t, s, dict(p))
            for t, p, s in itertools.product(self.tasks, self.points, self.seeds)
        ]

    def algos_of(self, cell: Cell) -> list[str]:
        """The algorithms a cell trains: the entries with its preset (none: the plain ones)."""
        preset = cell.params.get(PRESET, "")
        return [a for a, p in map(split_entry, self.algos) if p == preset]


def _check_fields(table: Any, where: str) -> dict[str, Any]:
    if not isinstance(table, dict):
        raise SweepError(f"{where} must be a table of Config fields, got {table!r}")
    names = ({f.name for f in fields(Config)} - {"algo"}) | {POLICY, HIDDEN}
    unknown = sorted(set(table) - names)
    if unknown:
        raise SweepError(f"{where}: unknown Config field(s) {', '.join(unknown)}")
    return dict(table)


def _check_value(name: str, value: Any, where: str) -> None:
    """A Config field's value, checked by Config itself (types and ranges); a cell's policy
    kind (POLICY_KINDS) and a network's widths (a list of integers >= 1)."""
    if name == POLICY:
        if value not in POLICY_KINDS:
            raise SweepError(f"{where}: policy = {value!r}; choose from {', '.join(POLICY_KINDS)}")
        return
    if name == HIDDEN:
        widths = isinstance(value, list) and all(
            isinstance(w, int) and not isinstance(w, bool) and w >= 1 for w in value
        )
        if not widths:
            raise SweepError(f"{where}: hidden = {value!r} is not a list of widths like [64, 64]")
        return
    kind = type(getattr(Config(), name))
    if kind is bool or isinstance(value, bool) != (kind is bool):
        raise SweepError(f"{where}: {name} = {value!r} is not a {kind.__name__}")
    if kind in (int, float) and not isinstance(value, int | float):
        raise SweepError(f"{where}: {name} = {value!r} is not a number")
    if kind is int and isinstance(value, float) and not value.is_integer():
        raise SweepError(f"{where}: {name} = {value!r} is not an integer")
    if kind is str and not isinstance(value, str):
        raise SweepError(f"{where}: {name} = {value!r} is not a string")
    try:
        Config().replace(**{name: value})
    except ConfigError as err:
        raise SweepError(f"{where}: {err}") from None


def _int_list(spec: dict[str, Any], key: str, default: list[int] | None = None) -> list[int]:
    value = spec.get(key, default)
    if isinstance(value, int) and not isinstance(value, bool):
        value = [value]
    ok = (
        isinstance(value, list)
        and value
        and all(isinstance(v, int) and not isinstance(v, bool) for v in value)
    )
    if not ok:
        raise SweepError(f"{key} must be a non-empty list of integers, got {value!r}")
    return value


def parse_spec(spec: dict[str, Any], check_task: Callable[[str], None] | None = None) -> Spec:
    """Validate a spec's fields (a dict from TOML); ``check_task`` raises for an unknown task."""
    unknown = sorted(set(spec) - KEYS)
    if unknown:
        raise SweepError(
            f"unknown sweep key(s) {', '.join(unknown)}; known: {', '.join(sorted(KEYS))}"
        )
    tasks = spec.get("tasks")
    if isinstance(tasks, str):
        tasks = [tasks]
    if not (isinstance(tasks, list) and tasks and all(isinstance(t, str) for t in tasks)):
        raise SweepError(f"tasks must be a non-empty list of task names, got {tasks!r}")
    for task in tasks:
        if check_task is not None:
            check_task(task)
    algos = spec.get("algos", ["offer", "pg"])
    if isinstance(algos, str):
        algos = [algos]
    if not (
        isinstance(algos, list)
        and algos
        and all(isinstance(a, str) and split_entry(a)[0] in algorithms() for a in algos)
    ):
        raise SweepError(
            f"algos must be a non-empty list of {', '.join(algorithms())} (each optionally "
            f"+{'/+'.join(PRESETS)}), got {algos!r}"
        )
    for entry in algos:
        if "+" in entry and split_entry(entry)[1] not in PRESETS:
            raise SweepError(
                f"algos entry {entry!r}: unknown preset {split_entry(entry)[1]!r}; choose from "
                f"{', '.join(PRESETS)}"
            )
    if len(set(algos)) != len(algos):
        raise SweepError(f"algos lists an algorithm twice: {algos}")
    presets = list(dict.fromkeys(split_entry(a)[1] for a in algos))  # "" for the plain ones
    runs = spec.get("runs", RUNS)
    if not (isinstance(runs, int) and not isinstance(runs, bool) and runs >= 1):
        raise SweepError(f"runs must be an integer >= 1, got {runs!r}")
    seeds = _int_list(spec, "seeds", [0])
    if len(set(seeds)) != len(seeds):
        raise SweepError(f"seeds lists a seed twice: {seeds}")
    fixed = _check_fields(spec.get("config", {}), "[config]")
    for name, value in fixed.items():
        _check_value(name, value, "[config]")
    grid = _check_fields(spec.get("grid", {}), "[grid]")
    for name, values in grid.items():
        if not isinstance(values, list) or not values:
            raise SweepError(f"[grid] {name} must be a non-empty list of values, got {values!r}")
        for value in values:
            _check_value(name, value, f"[grid] {name}")
        if len(set(map(repr, values))) != len(values):
            raise SweepError(f"[grid] {name} lists a value twice: {values}")
    clash = sorted(set(grid) & set(fixed))
    if clash:
        raise SweepError(f"{', '.join(clash)} both in [grid] and in [config]")
    names = sorted(grid)
    points = [
        dict(zip(names, combo, strict=True))
        for combo in itertools.product(*(grid[n] for n in names))
    ]
    explicit = spec.get("cells", [])
    if not isinstance(explicit, list):
        raise SweepError(f"cells must be a list of tables ([[cells]]), got {explicit!r}")
    for i, cell in enumerate(explicit):
        table = _check_fields(cell, f"[[cells]] {i + 1}")
        for name, value in table.items():
            _check_value(name, value, f"[[cells]] {i + 1}")
        points.append(table)
    if not grid and "grid" in spec and not explicit:
        raise SweepError("[grid] is empty: give at least one field with a list of values")
    if not points:
        points = [{}]
    points = [p | ({PRESET: preset} if preset else {}) for preset in presets for p in points]
    budget = spec.get("budget", BUDGETS[0])
    if budget not in BUDGETS:
        raise SweepError(f"budget must be one of {', '.join(map(repr, BUDGETS))}, got {budget!r}")
    thresholds = spec.get("thresholds", {})
    if not isinstance(thresholds, dict):
        raise SweepError(f"[thresholds] must be a table of task = penalty, got {thresholds!r}")
    for task, value in thresholds.items():
        if task not in tasks:
            raise SweepError(f"[thresholds] names {task!r}, which is not among the tasks")
        if not (
            isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
        ):
            raise SweepError(f"[thresholds] {task!r} = {value!r} is not a finite number")
    num_cpus = spec.get("num_cpus", 1)
    if not (isinstance(num_cpus, int | float) and not isinstance(num_cpus, bool) and num_cpus > 0):
        raise SweepError(f"num_cpus must be a number > 0, got {num_cpus!r}")
    retries = spec.get("max_retries", 2)
    if not (isinstance(retries, int) and not isinstance(retries, bool) and retries >= 0):
        raise SweepError(f"max_retries must be an integer >= 0, got {retries!r}")
    result = Spec(
        tuple(tasks),
        tuple(algos),
        runs,
        tuple(seeds),
        tuple(points),
        fixed,
        float(num_cpus),
        retries,
        budget,
        {t: float(v) for t, v in thresholds.items()},
    )
    names_seen = [c.name for c in result.cells()]
    if len(set(names_seen)) != len(names_seen):
        twice = sorted({n for n in names_seen if names_seen.count(n) > 1})
        raise SweepError(
            f"two cells would be the same: {twice[0]} (a [[cells]] entry repeats the grid?)"
        )
    return result


def load_spec(path: str | Path) -> Spec:
    """Read and validate a TOML spec; every task is built once to check it."""
    path = Path(path)
    if not path.is_file():
        raise SweepError(f"no such sweep spec: {path}")
    try:
        spec = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise SweepError(f"{path} is not valid TOML: {err}") from None

    def check_task(name: str) -> None:
        try:
            load_task(name)
        except Exception as err:  # noqa: BLE001 - any failure to build it is reported
            raise SweepError(f"task {name!r}: {str(err).splitlines()[0]}") from None

    result = parse_spec(spec, check_task)
    for cell in result.cells():  # the fields together, on each task's defaults
        try:
            cell_configs(result, cell)
        except ConfigError as err:
            raise SweepError(f"cell {cell.name}: {err}") from None
    return result


def cell_task(spec: Spec, cell: Cell) -> Task:
    """The cell's task with its policy (``policy``, ``hidden``: the cell's, else [config]'s) in
    place of its own."""
    chosen = {**spec.config, **cell.params}
    widths = {HIDDEN: tuple(chosen[HIDDEN])} if HIDDEN in chosen else {}
    return with_policy_kind(load_task(cell.task), chosen.get(POLICY, "linear"), **widths)


def cell_configs(spec: Spec, cell: Cell) -> list[Config]:
    """The cell's Configs, one per algorithm: the task's defaults, the algorithm's, the cell's
    preset, [config], the cell's fields (a learner chosen there brings its defaults and, when
    batched, the task's budget in episodes: ``with_learner``); with ``budget = "episodes"``,
    then ``episodes`` and ``eval_every`` divided by each algorithm's episodes per iteration
    (``SweepError`` unless exactly)."""
    task = cell_task(spec, cell)
    params = {k: v for k, v in cell.params.items() if k != PRESET}
    fields = {**spec.config, **params}  # an explicit cell's fields win over [config]
    fields = {k: v for k, v in fields.items() if k not in (POLICY, HIDDEN)}
    preset = cell.params.get(PRESET) or PRESETS[0]
    explicit = {*fields, *(BUDGET if spec.budget == "episodes" else ())}
    configs = []
    for a in spec.algos_of(cell):
        base = with_algorithm(task.defaults, a).preset(preset)
        config = base.replace(**fields)
        if config.learner != base.learner:  # the switch: the learner's defaults and budget
            config = with_learner(config, explicit, learner_defaults_of(task))
        configs.append(config)
    return [_per_episode(c, cell) for c in configs] if spec.budget == "episodes" else configs


def _per_episode(config: Config, cell: Cell) -> Config:
    """``config`` with ``episodes`` and ``eval_every`` counted in episodes: both divided by its
    episodes per iteration (``batch_size``, twice that for PGPE's pairs), which must divide them."""
    m = episodes_per_iteration(config)
    unit = f"batch_size {m}" if m == config.batch_size else f"{m} episodes per iteration"
    for name in ("episodes", "eval_every"):
        if getattr(config, name) % m:
            raise SweepError(
                f'cell {cell.name}: budget = "episodes": {config.algo}\'s {name} = '
                f"{getattr(config, name)} is not a multiple of its {unit}"
            )
    return config.replace(episodes=config.episodes // m, eval_every=config.eval_every // m)


def run_cell(
    spec: Spec,
    cell: Cell,
    out: str | Path,
    stop: Callable[[], bool] | None = None,
    progress: ProgressFactory | None = None,
) -> dict[str, Any]:
    """Train one cell into ``out/<cell name>`` (resuming a stopped one); return its record.
    ``stop()`` (the local backend's signals) stops it after a chunk: ``Interrupted``;
    ``progress`` makes each algorithm's bar.

    Runs wherever it is called: in the driver (local backend) or in a Ray worker.
    """
    directory = Path(out) / cell.name
    started = time.time()
    task = cell_task(spec, cell)
    resume = (directory / RECORD).is_file()  # finished algorithms are reused, not retrained
    train_and_save(
        task,
        cell_configs(spec, cell),
        spec.runs,
        cell.seed,
        directory,
        force=True,
        spec=cell.task,
        resume=resume,
        stop=stop,
        progress=progress,
        label=f"{cell.name}: ",
    )
    return {
        "status": "done",
        "started": started,
        "finished": time.time(),
        "wall_s": time.time() - started,
        "resumed": resume,
    }


def failure(err: BaseException, started: float) -> dict[str, Any]:
    """A failed cell's record: the error's last line and traceback."""
    return {
        "status": "failed",
        "error": first_line(err),
        "traceback": "".join(traceback.format_exception(err)),
        "started": started,
        "finished": time.time(),
    }


class Index:
    """``sweep.json``: the spec and every cell's record, rewritten atomically on each change."""

    def __init__(self, out: Path, spec: Spec, spec_text: str) -> None:
        self.path = out / INDEX
        try:
            old = json.loads(self.path.read_text()) if self.path.is_file() else {}
        except (OSError, ValueError, UnicodeDecodeError) as err:
            raise SweepError(f"{self.path} cannot be read (damaged?): {err}") from None
        if not isinstance(old, dict) or not isinstance(old.get("cells", {}), dict):
            raise SweepError(f"{self.path} is not a sweep's index (damaged or edited)")
        old_cells = old.get("cells", {})
        identity = ("task", "seed", "params")
        self.data = {"spec": spec_text, "cells": {}}
        for c in spec.cells():  # a cell's earlier outcome is kept; a new cell is pending
            earlier = {k: v for k, v in old_cells.get(c.name, {}).items() if k not in identity}
            record = {"task": c.task, "seed": c.seed, "params": c.params}
            self.data["cells"][c.name] = record | {"status": "pending"} | earlier
        self.write()

    def done(self, name: str) -> bool:
        """Whether the cell finished (in this sweep or an earlier run of it) and its results
        are all there and verify; if they do not, it is pending again, the reason kept."""
        if self.data["cells"][name].get("status") != "done":
            return False
        try:
            check_complete(self.path.parent / name)
        except InputError as err:
            self.update(name, {"status": "pending", "redo": first_line(err)})
            return False
        return True

    def why_again(self, name: str) -> str:
        """Why a cell that was done runs again ('' for one that was not done)."""
        reason = self.data["cells"][name].get("redo")
        return f" again: its results do not verify ({reason})" if reason else ""

    def update(self, name: str, record: dict[str, Any]) -> None:
        """Record a cell's outcome (in place of any earlier one)."""
        cell = self.data["cells"][name]
        self.data["cells"][name] = {k: cell[k] for k in ("task", "seed", "params")} | record
        self.write()

    def write(self) -> None:
        """Write sweep.json atomically."""
        tmp = self.path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(self.data, indent=2))
        tmp.replace(self.path)


def prepare(spec_path: str | Path, out: str | Path) -> tuple[Spec, Path, Index]:
    """Validate the spec, check ``out`` is this sweep's (or new), and open its index."""
    spec = load_spec(spec_path)
    out = Path(out)
    text = Path(spec_path).read_text()
    if out.exists() and not out.is_dir():
        raise SweepError(f"--out {out} exists and is not a directory")
    if (out / SPEC_COPY).is_file() and (out / SPEC_COPY).read_text() != text:
        raise SweepError(
            f"{out} holds another sweep (its {SPEC_COPY} differs from {spec_path}); "
            "choose another --out"
        )
    if out.is_dir() and any(out.iterdir()) and not (out / SPEC_COPY).is_file():
        raise SweepError(f"{out} is not empty and holds no sweep; choose another --out")
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / SPEC_COPY).write_text(text)
    except OSError as err:
        raise SweepError(f"--out {out}: cannot write the sweep there: {err}") from None
    return spec, out, Index(out, spec, text)


def select_cells(spec: Spec, patterns: Sequence[str] | None) -> list[Cell]:
    """The spec's cells whose names match one of the shell-style ``patterns``
    (``helicopter-gust--*``), in the spec's order; every cell for None. A pattern that matches
    no cell is an error that lists the names."""
    cells = spec.cells()
    if patterns is None:
        return cells
    unmatched = [p for p in patterns if not any(fnmatch.fnmatchcase(c.name, p) for c in cells)]
    if unmatched:
        names = ", ".join(c.name for c in cells)
        raise SweepError(f"--cells {' '.join(unmatched)} matches none of the cells: {names}")
    return [c for c in cells if any(fnmatch.fnmatchcase(c.name, p) for p in patterns)]


def run_local(
    spec: Spec,
    out: Path,
    index: Index,
    log: Callable[[str], None],
    stop: Callable[[], bool],
    cells_done: Callable[[int], None] | None = None,
    progress: ProgressFactory | None = None,
    cells: Sequence[Cell] | None = None,
) -> int:
    """The cells (default: the spec's every cell) one after another in this process; returns how
    many failed. ``cells_done(n)`` is told after each cell (the sweep's bar), ``progress`` makes
    the cells' own bars."""
    cells = spec.cells() if cells is None else cells
    failed = 0
    for i, cell in enumerate(cells, 1):
        if index.done(cell.name):
            log(f"[{i}/{len(cells)}] {cell.name}: done before, skipped")
            if cells_done is not None:
                cells_done(i)
            continue
        if stop():
            raise SweepStopped(i - 1, len(cells))
        started = time.time()
        log(f"[{i}/{len(cells)}] {cell.name}: running{index.why_again(cell.name)}")
        try:
            record = run_cell(spec, cell, out, stop, progress)
        except Interrupted:
            index.update(cell.name, {"status": "interrupted", "finished": time.time()})
            raise
        except Exception as err:  # noqa: BLE001 - a failed cell is recorded, the rest go on
            record = failure(err, started)
            failed += 1
            log(f"[{i}/{len(cells)}] {cell.name}: FAILED ({record['error']})")
        else:
            log(f"[{i}/{len(cells)}] {cell.name}: done in {record['wall_s']:.1f}s")
        index.update(cell.name, record)
        if cells_done is not None:
            cells_done(i)
    return failed
