"""The benchmark's tables: what a report is made from, written beside it and read back.

``offer benchmark`` writes, beside report.md, ``runs.csv`` (every run's final values),
``curves.csv`` (every run's evaluated penalty and environment steps at each evaluation point)
and ``benchmark.json`` (the spec, the cells' records, each method's budget, columns and wall
time, the versions). A later ``offer benchmark`` reads such a directory back as a source
(``read_tables``) and gets the same ``Source`` that the sweep gave, value for value, so that
a sweep run in parts, on several machines or across sessions whose sweep directories are gone,
makes one report: ``merge`` joins the parts.
"""

from __future__ import annotations

import csv
import json
import math
import tomllib
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from offer.errors import InputError
from offer.experiment.sweep.local import Spec, parse_spec

RUNS_CSV, CURVES_CSV, TABLES = "runs.csv", "curves.csv", "benchmark.json"
FORMAT = 1  # benchmark.json's format
FIXED = ("task", "method", "seed", "run", "penalty", "cvar_0.1")  # runs.csv's first columns
AFTER = ("steps_to_threshold", "threshold", "env_steps", "episodes")  # and its last


class BenchmarkError(InputError):
    """A directory that is not a finished sweep or benchmark the report can be made from."""


@dataclass
class Method:
    """One method's runs on one task, over the seeds' cells: final values per run and curves."""

    task: str  # the task's spec in the sweep (a name, or file.py:function)
    name: str  # the task's own name (config.json)
    method: str  # the algos entry: offer, offer+robust, epopt, ...
    keys: list[tuple[int, int]] = field(default_factory=list)  # (seed, run) of each run
    penalty: list[float] = field(default_factory=list)
    columns: dict[str, list[float]] = field(default_factory=dict)  # penalty_<s>, marginal_<v>
    cvar: list[float] = field(default_factory=list)
    env_steps: list[float] = field(default_factory=list)  # at the end of each run
    curve_steps: list[np.ndarray] = field(default_factory=list)  # per run, per point
    curve_penalty: list[np.ndarray] = field(default_factory=list)
    episodes: set[int] = field(default_factory=set)  # per run: iterations x batch_size
    default_episodes: int = 0  # the task's default episodes per run (m = 1)
    wall_s: float = 0.0  # every cell's wall time for this method, added
    eval_episodes: int = 0

    def array(self, what: str) -> np.ndarray:
        """A per-run list as an array (``penalty``, ``cvar``, ``env_steps`` or a column)."""
        values = self.columns[what] if what in self.columns else getattr(self, what)
        return np.asarray(values, dtype=float)

    def add(self, other: Method) -> None:
        """Another cell's runs of the same task and method (another seed's), appended."""
        self.keys += other.keys
        self.penalty += other.penalty
        self.cvar += other.cvar
        for column, values in other.columns.items():
            self.columns.setdefault(column, []).extend(values)
        self.env_steps += other.env_steps
        self.curve_steps += other.curve_steps
        self.curve_penalty += other.curve_penalty
        self.episodes |= other.episodes
        self.wall_s += other.wall_s


@dataclass
class Source:
    """What a report is made from: a sweep's (``collect``) or a benchmark's tables'
    (``read_tables``), or several joined (``merge``)."""

    spec: Spec
    text: str  # the spec's TOML
    cells: dict[str, dict[str, Any]]  # sweep.json's records (task, seed, params, status, wall_s)
    methods: list[Method]
    eval_episodes: int | None  # None: each run's own, with its last evaluation's keys
    versions: list[dict[str, str]]  # the offer and JAX versions the cells were trained with
    sweeps: list[str]  # the sweeps' directory names

    def done(self) -> set[str]:
        """The names of the cells whose results are in it."""
        return {n for n, r in self.cells.items() if r.get("status") == "done"}


def _cell_record(record: dict[str, Any]) -> dict[str, Any]:
    """What benchmark.json keeps of a cell's sweep.json record."""
    keep = ("task", "seed", "params", "status", "wall_s")
    return {k: record[k] for k in keep if k in record}


def _floats(values: Iterable[float]) -> tuple[str, str]:
    """A curve's values as text and their type: the shortest float32 spelling where every value
    is a float32 (a record's curves are), else Python's float64 ``repr``; both read back exact."""
    values = [float(v) for v in values]
    if all(math.isnan(v) or float(np.float32(v)) == v for v in values):
        return " ".join(_nan(v) or str(np.float32(v)) for v in values), "float32"
    return " ".join(_nan(v) or repr(v) for v in values), "float64"


def _nan(v: float) -> str:
    """A nan's spelling with its sign ('-nan' reads back with the sign bit set), else ''."""
    return ("-nan" if math.copysign(1.0, v) < 0 else "nan") if math.isnan(v) else ""


def _read_floats(text: str, kind: str) -> np.ndarray:
    """``_floats``'s text back as float64 values."""
    dtype = np.float32 if kind == "float32" else np.float64
    return np.array(text.split(), dtype=dtype).astype(float)


def write_tables(out: Path, source: Source, rows: list[dict[str, Any]]) -> dict[str, Path]:
    """runs.csv (``rows``: every run's final values), curves.csv and benchmark.json in ``out``."""
    paths = {"runs": out / RUNS_CSV, "curves": out / CURVES_CSV, "tables": out / TABLES}
    with paths["runs"].open("w", newline="") as f:
        writer = csv.DictWriter(f, list(dict.fromkeys(k for r in rows for k in r)), restval="")
        writer.writeheader()
        writer.writerows(rows)
    described = []
    with paths["curves"].open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["task", "method", "seed", "run", "env_steps", "penalty"])
        for m in source.methods:
            kinds = set()
            for (seed, run), steps, penalty in zip(
                m.keys, m.curve_steps, m.curve_penalty, strict=True
            ):
                if not np.all(np.asarray(steps) == np.round(steps)):
                    raise BenchmarkError(f"{m.name} {m.method}: environment steps not integers")
                text, kind = _floats(penalty)
                kinds.add(kind)
                steps_text = " ".join(str(int(s)) for s in steps)
                writer.writerow([m.name, m.method, seed, run, steps_text, text])
            described.append(
                {
                    "task": m.task,
                    "name": m.name,
                    "method": m.method,
                    "columns": list(m.columns),
                    "curve_values": "float64" if "float64" in kinds else "float32",
                    "episodes": sorted(m.episodes),
                    "default_episodes": m.default_episodes,
                    "eval_episodes": m.eval_episodes,
                    "wall_s": m.wall_s if math.isfinite(m.wall_s) else None,
                }
            )
    tables = {
        "format": FORMAT,
        "spec": source.text,
        "sweeps": source.sweeps,
        "eval_episodes": source.eval_episodes,
        "versions": source.versions,
        "cells": {n: _cell_record(r) for n, r in source.cells.items()},
        "methods": described,
    }
    paths["tables"].write_text(json.dumps(tables, indent=1) + "\n")
    return paths


def is_tables(directory: Path) -> bool:
    """Whether ``directory`` holds a benchmark's tables (its benchmark.json)."""
    return (directory / TABLES).is_file()


def read_tables(directory: str | Path) -> Source:
    """A benchmark's tables (``write_tables``) back as the Source they were written from."""
    directory = Path(directory)
    try:
        tables = json.loads((directory / TABLES).read_text())
        spec = parse_spec(tomllib.loads(tables["spec"]))
        with (directory / RUNS_CSV).open(newline="") as f:
            runs = list(csv.DictReader(f))
        with (directory / CURVES_CSV).open(newline="") as f:
            curves = list(csv.DictReader(f))
        if tables.get("format") != FORMAT:
            raise ValueError(f"format {tables.get('format')!r}, not {FORMAT}")
        methods = [_method(d, runs, curves) for d in tables["methods"]]
        return Source(
            spec,
            tables["spec"],
            tables["cells"],
            methods,
            tables["eval_episodes"],
            tables["versions"],
            tables["sweeps"],
        )
    except (OSError, ValueError, KeyError, TypeError, tomllib.TOMLDecodeError) as err:
        raise BenchmarkError(f"{directory}: its benchmark tables cannot be read: {err}") from None


def _method(described: dict[str, Any], runs: list[dict], curves: list[dict]) -> Method:
    """One method of benchmark.json, with its runs.csv rows and curves.csv rows."""
    name, method = described["name"], described["method"]
    mine = [r for r in runs if r["task"] == name and r["method"] == method]
    lines = [r for r in curves if r["task"] == name and r["method"] == method]
    keys = [(int(r["seed"]), int(r["run"])) for r in mine]
    if keys != [(int(r["seed"]), int(r["run"])) for r in lines] or not keys:
        raise ValueError(f"{name} {method}: runs.csv and curves.csv hold different runs")
    wall = described["wall_s"]
    return Method(
        described["task"],
        name,
        method,
        keys=keys,
        penalty=[float(r["penalty"]) for r in mine],
        columns={c: [float(r[c]) for r in mine] for c in described["columns"]},
        cvar=[float(r["cvar_0.1"]) for r in mine],
        env_steps=[float(r["env_steps"]) for r in mine],
        curve_steps=[np.array(r["env_steps"].split(), dtype=float) for r in lines],
        curve_penalty=[_read_floats(r["penalty"], described["curve_values"]) for r in lines],
        episodes=set(described["episodes"]),
        default_episodes=int(described["default_episodes"]),
        wall_s=math.nan if wall is None else float(wall),
        eval_episodes=int(described["eval_episodes"]),
    )


def merge(sources: list[Source], where: list[str]) -> Source:
    """Several sources of one spec as one: their cells and each task and method's runs joined.
    Refused: sources of different specs or evaluations, and a cell done in two of them."""
    first = sources[0]
    for source, name in zip(sources[1:], where[1:], strict=True):
        if source.spec != first.spec:
            raise BenchmarkError(f"{name} and {where[0]} come from different sweep specs")
        if source.eval_episodes != first.eval_episodes:
            raise BenchmarkError(
                f"{name} and {where[0]} evaluated the final policies differently "
                f"(--eval-episodes {source.eval_episodes} and {first.eval_episodes})"
            )
    cells: dict[str, dict[str, Any]] = {}
    owner: dict[str, str] = {}
    for source, name in zip(sources, where, strict=True):
        for cell, record in source.cells.items():
            if record.get("status") == "done":
                if cell in owner:
                    raise BenchmarkError(f"cell {cell} is done in both {owner[cell]} and {name}")
                owner[cell] = name
                cells[cell] = record
            else:
                cells.setdefault(cell, record)
    found: dict[tuple[str, str], Method] = {}
    for m in (m for source in sources for m in source.methods):
        key = (m.task, m.method)
        if key not in found:
            found[key] = Method(
                m.task,
                m.name,
                m.method,
                default_episodes=m.default_episodes,
                eval_episodes=m.eval_episodes,
            )
        found[key].add(m)
    versions = [v for source in sources for v in source.versions]
    return Source(
        first.spec,
        first.text,
        cells,
        list(found.values()),
        first.eval_episodes,
        [v for i, v in enumerate(versions) if v not in versions[:i]],
        [s for source in sources for s in source.sweeps],
    )
