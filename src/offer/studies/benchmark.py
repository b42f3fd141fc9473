"""The rare-event benchmark's report: every method of a sweep, per task, at an equal budget.

``offer benchmark DIR... --out OUT`` reads finished ``offer sweep`` cells
(``benchmarks/rare-events.toml``, say) and writes ``report.md``, one figure per task and the
tables it is made from (``benchmark_tables``: ``runs.csv``, every run's final values,
``curves.csv`` and ``benchmark.json``). A DIR is a sweep's directory or an earlier report's;
several of one spec make one report of all their cells (``gather``). A method is an ``algos``
entry of the spec (``offer``, ``offer+robust``, ...), ``+pgpe`` added for a cell under that
learner (a line style and marker of its own in the figures); its runs are those of every seed's
cell. Per task and method: the final expected penalty under p and per stratum, CVaR_0.1, both
from the stratified evaluation of the saved final policies (``evaluate_strata`` with the keys of
the run's last evaluation, so the penalties are summary.json's); the environment steps until a
run first reaches the task's threshold (the spec's ``[thresholds]``, else
``default_threshold``); wall time, episodes and environment steps per run; and the ranking
(``ranking``): the methods within 2 s.e. of the best, on the expected penalty and on CVaR.
"""

from __future__ import annotations

import json
import math
import re
import tomllib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from offer.core.learner import get_learner, learners
from offer.experiment.record import RUNS
from offer.experiment.stats import breakdown, fmt, fmt_like, mean_se, shown_name
from offer.experiment.sweep.local import (
    DEFAULT_LEARNER,
    INDEX,
    SPEC_COPY,
    Spec,
    method_name,
    method_policy,
    parse_spec,
    split_method,
)
from offer.studies.benchmark_tables import (
    TABLES,
    BenchmarkError,
    Method,
    Source,
    is_tables,
    merge,
    read_tables,
    write_tables,
)

if TYPE_CHECKING:
    from matplotlib.figure import Figure

REPORT = "report.md"
WITHIN = 2.0  # a method ranks with the best when within this many s.e. of the difference
CVAR_LABEL = "CVaR_0.1"
LINE_STYLES = ("-", "--", ":", "-.")  # per learner, in the order of learners(): paper, pgpe, ppo
MARKERS = ("o", "s", "^", "v")


@dataclass(frozen=True)
class Rank:
    """A method against the task's best: the mean difference, its s.e., whether within."""

    diff: float
    se: float
    within: bool | None  # None: no s.e. (one run) and a difference
    best: bool
    paired: bool


def difference(best: np.ndarray, other: np.ndarray, paired: bool) -> tuple[float, float]:
    """mean(other) - mean(best) and its standard error: of the per-run differences when paired,
    else sqrt(se_best^2 + se_other^2)."""
    if paired:
        d = np.asarray(other, float) - np.asarray(best, float)
        mean, se = mean_se(d)
        return float(mean), float(se)
    (m_b, s_b), (m_o, s_o) = mean_se(np.asarray(best, float)), mean_se(np.asarray(other, float))
    return float(m_o - m_b), float(math.hypot(s_b, s_o))


def ranking(
    values: dict[str, np.ndarray], keys: dict[str, list[tuple[int, int]]]
) -> dict[str, Rank]:
    """Per method: its difference from the best (the lowest mean) and whether it is within
    ``WITHIN`` s.e. of it (mean difference <= WITHIN x s.e.); paired by run where both methods
    have the same (seed, run) keys (the same run key: the same starting policy and evaluation
    keys), else unpaired."""
    means = {m: float(np.mean(v)) for m, v in values.items()}
    finite = {m: x for m, x in means.items() if math.isfinite(x)}
    if not finite:
        return {}
    best = min(finite, key=finite.__getitem__)
    ranks = {}
    for method, v in values.items():
        paired = keys[method] == keys[best]
        diff, se = difference(values[best], v, paired)
        if method == best or diff <= 0:
            within: bool | None = True
        elif math.isnan(se):
            within = None
        else:
            within = diff <= WITHIN * se
        ranks[method] = Rank(diff, se, within, method == best, paired)
    return ranks


def steps_to(penalty: np.ndarray, steps: np.ndarray, threshold: float) -> np.ndarray:
    """Per run (rows): the environment steps at its first evaluation point with a penalty at or
    below ``threshold``; inf for a run that never reached it."""
    reached = np.asarray(penalty) <= threshold
    first = np.argmax(reached, axis=1)
    at = np.take_along_axis(np.asarray(steps, float), first[:, None], axis=1)[:, 0]
    return np.where(reached.any(axis=1), at, np.inf)


def equal_steps(methods: list[Method]) -> float:
    """The largest environment-step count that every run of every method reached: the fewest
    steps any run took over its whole budget of episodes."""
    return float(min(np.stack(m.curve_steps)[:, -1].min() for m in methods))


def at_steps(penalty: np.ndarray, steps: np.ndarray, s: float) -> np.ndarray:
    """Per run (rows): the evaluated penalty at its last evaluation point at or below ``s``
    environment steps (the curves start at 0 steps, before training, so there is one)."""
    steps = np.asarray(steps, float)
    last = np.sum(steps <= s, axis=1) - 1
    return np.take_along_axis(np.asarray(penalty, float), last[:, None], axis=1)[:, 0]


def default_threshold(methods: list[Method]) -> float:
    """A task's threshold where the spec gives none: halfway between the mean penalty before
    training (every method's runs) and the best method's final mean."""
    start = np.mean([c[0] for m in methods for c in m.curve_penalty])
    best = min(float(np.mean(m.penalty)) for m in methods)
    return float((start + best) / 2)


def steps_text(x: float) -> str:
    """Environment steps as '1.23 M', '456 k', '789'; 'never' for inf."""
    if not math.isfinite(x):
        return "never"
    for scale, unit in ((1e9, " G"), (1e6, " M"), (1e3, " k")):
        if abs(x) >= scale:
            return f"{x / scale:.3g}{unit}"
    return f"{x:.0f}"


def label_of(method: str) -> str:
    """A method's name in the figures: OFFER, PG baseline, OFFER (robust), OFFER (robust,
    PGPE), epopt, ..."""
    from offer.experiment.plots import LABELS

    algo, preset, learner = split_method(method)
    base = LABELS.get(algo, algo)
    extra = [preset] if preset else []
    extra += [] if learner == DEFAULT_LEARNER else [learner.upper()]
    extra += [method_policy(method)] if method_policy(method) else []
    return f"{base} ({', '.join(extra)})" if extra else base


def _entry(method: str) -> str:
    """The ``algos`` entry of a method: its name without the learner (``offer+robust``)."""
    algo, preset, _ = split_method(method)
    return f"{algo}+{preset}" if preset else algo


def read_sweep(directory: Path) -> tuple[Spec, str, dict[str, Any]]:
    """The sweep's spec (its copy in the directory), that text, and its index's cells."""
    if not (directory / INDEX).is_file() or not (directory / SPEC_COPY).is_file():
        raise BenchmarkError(
            f"{directory} is not a sweep's directory (no {INDEX} or {SPEC_COPY}) nor a "
            f"benchmark's (no {TABLES})"
        )
    text = (directory / SPEC_COPY).read_text()
    try:
        spec = parse_spec(tomllib.loads(text))
        index = json.loads((directory / INDEX).read_text())
    except (tomllib.TOMLDecodeError, ValueError) as err:
        raise BenchmarkError(f"{directory}: {err}") from None
    cells = index.get("cells") if isinstance(index, dict) else None
    if not isinstance(cells, dict) or not all(isinstance(r, dict) for r in cells.values()):
        raise BenchmarkError(f"{directory / INDEX} is not a sweep's index (damaged or edited)")
    return spec, text, cells


class _Evaluator:
    """Each task loaded and its stratified evaluation compiled once, for all its cells."""

    def __init__(self, episodes: int | None) -> None:
        self.episodes = episodes
        self.cache: dict[tuple[str, int, str], tuple[Any, Any]] = {}

    def __call__(self, cell: Path, algo: str, n: int) -> tuple[Any, np.ndarray, np.ndarray]:
        """(task, per-stratum means (runs, S), CVaR (runs,)) of ``algo``'s final policies."""
        import jax
        import jax.numpy as jnp

        from offer.core.evaluate import evaluate_strata
        from offer.core.learner import trained_task
        from offer.core.memory import check_evaluation_memory
        from offer.core.task import is_host
        from offer.experiment.checkpoint import restore_params
        from offer.experiment.saved import learner_of, read_record, task_of
        from offer.tasks.loading import record_spec

        n = self.episodes or n
        learner = learner_of(cell, algo)
        key = (record_spec(read_record(cell)), n, learner)
        if key not in self.cache:
            task = trained_task(task_of(cell), learner)
            run = lambda k, th, task=task, n=n: evaluate_strata(k, task, th, n)  # noqa: E731
            self.cache[key] = (task, run if is_host(task.env) else jax.jit(run))
        task, run = self.cache[key]
        saved = restore_params(cell, algo)
        if "last_eval_key" not in saved["state"]:
            raise BenchmarkError(f"{cell} was saved by an older offer, without its last eval key")
        keys = jnp.asarray(saved["state"]["last_eval_key"])
        check_evaluation_memory(task, int(keys.shape[0]), n)
        strata = run(keys, jax.tree.map(jnp.asarray, saved["theta"]))
        return task, np.asarray(strata.mean), np.asarray(strata.cvar)


def collect(directory: str | Path, eval_episodes: int | None = None) -> Source:
    """A sweep's spec, its text, its cells' records and every (task, method)'s runs; the final
    policies evaluated with ``eval_episodes`` per stratum (default: each run's own, with its last
    evaluation's keys)."""
    from offer.core.evaluate import combine_strata
    from offer.experiment.results import load_results, marginals

    directory = Path(directory)
    spec, text, cells = read_sweep(directory)
    evaluate = _Evaluator(eval_episodes)
    found: dict[tuple[str, str], Method] = {}
    versions: list[dict[str, str]] = []
    for name, record in cells.items():
        if record.get("status") != "done":
            continue
        results = load_results(directory / name)
        config, curves = results["config"], results["curves"]
        trained = {k: v for k, v in config.get("versions", {}).items() if k in ("offer", "jax")}
        versions += [] if trained in versions else [trained]
        configs = {c["algo"]: c for c in config["configs"]}
        params = record.get("params", {})
        for algo in results["summary"]:
            method = method_name(algo, params)
            task, strata, cvar = evaluate(directory / name, algo, configs[algo]["eval_episodes"])
            m = found.setdefault(
                (record["task"], method), Method(record["task"], config["task"], method)
            )
            m.default_episodes = task.defaults.episodes
            m.eval_episodes = eval_episodes or configs[algo]["eval_episodes"]
            runs = strata.shape[0]
            m.keys += [(int(record["seed"]), r) for r in range(runs)]
            m.penalty += np.asarray(combine_strata(task, strata)).tolist()
            named = {
                f"penalty_{s}": strata[:, i] for i, s in enumerate(task.envvars.stratum_names())
            }
            by_value = marginals(task.envvars, strata)
            named |= {
                f"marginal_{v}": by_value[:, i] for i, v in enumerate(task.envvars.marginal_names())
            }
            for column, values in named.items():
                m.columns.setdefault(column, []).extend(values.tolist())
            m.cvar += cvar.tolist()
            sel = curves["algo"] == algo
            penalty = curves["penalty"][sel].reshape(runs, -1)
            steps = curves["env_steps"][sel].reshape(runs, -1)
            m.curve_penalty += list(penalty)
            m.curve_steps += list(steps.astype(float))
            m.env_steps += steps[:, -1].astype(float).tolist()
            recorded = configs[algo]
            spread = get_learner(recorded.get("learner", "paper")).spread
            m.episodes.add(int(recorded["episodes"]) * int(recorded["batch_size"]) * spread)
            m.wall_s += float(config.get("wall_time_s", {}).get(algo, math.nan))
    methods = list(found.values())
    return Source(spec, text, cells, methods, eval_episodes, versions, [directory.name])


def ordered(spec: Spec, methods: list[Method]) -> list[Method]:
    """The methods in the spec's task order, then the learners' (the paper's first), then the
    algos entries'."""
    tasks = {t: i for i, t in enumerate(spec.tasks)}
    entries = {entry: i for i, entry in enumerate(spec.algos)}
    ranked = {name: i for i, name in enumerate(learners())}

    def place(m: Method) -> tuple[int, int, int]:
        learner = split_method(m.method)[2]
        return tasks.get(m.task, 0), ranked.get(learner, 0), entries.get(_entry(m.method), 0)

    return sorted(methods, key=place)


def gather(directories: Sequence[str | Path], eval_episodes: int | None = None) -> Source:
    """Every source as one (``merge``): a sweep's directory is collected (its final policies
    evaluated), a benchmark's (its benchmark.json) read back."""
    sources, where = [], []
    for directory in map(Path, directories):
        if (directory / INDEX).is_file() or not is_tables(directory):
            sources.append(collect(directory, eval_episodes))
        else:
            tables = read_tables(directory)
            if eval_episodes is not None and eval_episodes != tables.eval_episodes:
                raise BenchmarkError(
                    f"--eval-episodes is for sweeps: {directory} holds a benchmark's tables, "
                    f"whose final policies were evaluated with "
                    f"{tables.eval_episodes or 'their own'} episodes per stratum"
                )
            sources.append(tables)
        where.append(str(directory))
    return merge(sources, where)


def _with_median(x: np.ndarray) -> str:
    """mean ± s.e. over runs, then the median rounded like the mean (one run: the mean)."""
    mean, se = (float(v) for v in mean_se(x))
    if x.size < 2:
        return fmt(mean, se)
    return f"{fmt(mean, se)} (median {fmt_like(float(np.median(x)), se)})"


def _verdict(rank: Rank | None) -> str:
    """'best', 'yes', '**no**', or '—' (no s.e. to tell)."""
    if rank is None or rank.within is None:
        return "—"
    return "best" if rank.best else "yes" if rank.within else "**no**"


def _diff(rank: Rank | None) -> str:
    """A method's mean minus the best's ± its s.e. ('—' for the best)."""
    if rank is None or rank.best:
        return "—"
    return fmt(rank.diff, rank.se) + ("" if rank.paired else " (unpaired)")


def _best_and_within(ranks: dict[str, Rank]) -> list[str]:
    """The summary's two cells for one ranking: the best method, and the others within."""
    best = next((k for k, r in ranks.items() if r.best), "—")
    others = [k for k, r in ranks.items() if r.within and not r.best]
    return [best, ", ".join(others) or "none"]


def _number(x: float) -> str:
    """A threshold as written in the report: 4 significant figures, thousands separated."""
    return f"{x:,.4g}"


def _slug(name: str) -> str:
    """A task's name as a file name."""
    return re.sub(r"[^\w.-]+", "_", name)


def _row(cells: list[str]) -> str:
    """A markdown table row."""
    return "| " + " | ".join(cells) + " |"


def task_tables(
    methods: list[Method], threshold: float, how: str
) -> tuple[list[str], dict[str, Rank], dict[str, Rank], dict[str, np.ndarray], dict[str, Rank]]:
    """One task's table lines (values, then the rankings), its rankings on expected penalty and
    CVaR, its steps to threshold, and its ranking at equal environment steps."""
    columns = breakdown(methods[0].columns)
    keys = {m.method: m.keys for m in methods}
    reach = {
        m.method: steps_to(np.stack(m.curve_penalty), np.stack(m.curve_steps), threshold)
        for m in methods
    }
    on_penalty = ranking({m.method: m.array("penalty") for m in methods}, keys)
    on_cvar = ranking({m.method: m.array("cvar") for m in methods}, keys)
    s_equal = equal_steps(methods)
    early = {
        m.method: at_steps(np.stack(m.curve_penalty), np.stack(m.curve_steps), s_equal)
        for m in methods
    }
    on_steps = ranking(early, keys)
    head = ["method", "runs", "expected penalty", *map(shown_name, columns), CVAR_LABEL]
    head += [f"reached {_number(threshold)}", "episodes / run", "env steps / run", "wall s"]
    lines = [
        f"Threshold: an evaluated penalty of {_number(threshold)} or less ({how}).",
        "",
        _row(head),
        "|" + "---|" * len(head),
    ]
    for m in methods:
        steps = reach[m.method]
        reached = f"{int(np.isfinite(steps).sum())} of {steps.size}, median "
        row = [m.method, str(len(m.penalty)), _with_median(m.array("penalty"))]
        row += [_with_median(m.array(c)) for c in columns]
        row += [fmt(*(float(v) for v in mean_se(m.array("cvar"))))]
        row += [reached + steps_text(float(np.median(steps)))]
        row += [", ".join(f"{e:,}" for e in sorted(m.episodes))]
        row += [f"{np.mean(m.env_steps):,.0f}", f"{m.wall_s:.1f}"]
        lines.append(_row(row))
    within = f"within {WITHIN:g} s.e."
    lines += [
        "",
        _row(["method", "expected penalty − best", within, f"{CVAR_LABEL} − best", within]),
    ]
    lines.append("|---|---|---|---|---|")
    for m in methods:
        a, b = on_penalty.get(m.method), on_cvar.get(m.method)
        lines.append(_row([m.method, _diff(a), _verdict(a), _diff(b), _verdict(b)]))
    lines += [
        "",
        f"At equal environment steps: {s_equal:,.0f} per run, the most that every run of every "
        "method reached; each run's evaluated penalty at its last evaluation point at or below "
        "it (its training curve, not the final policy's evaluation).",
        "",
        _row(["method", f"penalty at {steps_text(s_equal)} steps", "− best", within]),
        "|---|---|---|---|",
    ]
    for m in methods:
        c = on_steps.get(m.method)
        lines.append(_row([m.method, _with_median(early[m.method]), _diff(c), _verdict(c)]))
    return lines, on_penalty, on_cvar, reach, on_steps


def figure_of(methods: list[Method], threshold: float) -> Figure:
    """One task: mean penalty curves against environment steps (± 1 s.e. shaded, the threshold
    dashed), then every method's final expected penalty and CVaR_0.1 (mean ± 1 s.e., median)."""
    from matplotlib.figure import Figure

    from offer.experiment.plots import FONT, colours_of, set_penalty_scale, steps_ticks

    entries = {m.method: _entry(m.method) for m in methods}
    by_entry = colours_of(entries.values())  # a colour per algos entry, whatever the learner
    colours = {m: by_entry[e] for m, e in entries.items()}
    order = {name: i for i, name in enumerate(learners())}  # a learner's line style and marker
    nth = {m: order.get(split_method(m)[2], 0) for m in entries}
    fig = Figure(figsize=(15, max(4.0, 0.35 * len(methods) + 2.5)))
    ax_curve, ax_pen, ax_cvar = fig.subplots(1, 3, width_ratios=[1.6, 1, 1])
    shown = [np.array([threshold])]
    for m in methods:
        penalty, steps = np.stack(m.curve_penalty), np.stack(m.curve_steps)
        mean, se = mean_se(penalty)
        se = np.nan_to_num(se)
        low = np.maximum(mean - se, 0.0) if np.all(penalty >= 0) else mean - se  # stop at 0
        x = steps.mean(axis=0)
        style = LINE_STYLES[nth[m.method] % len(LINE_STYLES)]
        ax_curve.plot(x, mean, style, color=colours[m.method], label=label_of(m.method))
        ax_curve.fill_between(x, low, mean + se, color=colours[m.method], alpha=0.12)
        shown.append(mean)
    ax_curve.axhline(threshold, color="grey", linestyle="--", linewidth=1, label="threshold")
    means = np.concatenate(shown)
    if set_penalty_scale(ax_curve, means) == "log":  # a band reaching 0 does not set the axis
        ax_curve.set_ylim(bottom=float(means[means > 0].min()) / 2)
    ax_curve.set(
        xlabel="environment steps (per run)",
        ylabel="penalty, original MDP (mean over runs)",
        title=f"{methods[0].name}: learning curves (± 1 s.e.)",
    )
    steps_ticks(ax_curve)
    ax_curve.legend(fontsize=FONT)
    labels = [label_of(m.method) for m in methods]
    for ax, what, title in (
        (ax_pen, "penalty", "final expected penalty"),
        (ax_cvar, "cvar", f"final {CVAR_LABEL}"),
    ):
        values = []
        for i, m in enumerate(methods):
            x = m.array(what)
            mean, se = (float(v) for v in mean_se(x))
            se = 0.0 if math.isnan(se) else se
            low = min(se, mean) if np.all(x >= 0) else se  # a bar stops at 0
            marker = MARKERS[nth[m.method] % len(MARKERS)]
            ax.errorbar(mean, i, xerr=[[low], [se]], fmt=marker, color=colours[m.method], capsize=3)
            ax.plot(float(np.median(x)), i, "D", mfc="none", color=colours[m.method], ms=7)
            values += [mean - low, mean + se, float(np.median(x))]
        set_penalty_scale(ax, values, axis="x")
        ax.set_yticks(np.arange(len(methods)), labels)
        ax.invert_yaxis()
        ax.set(xlabel=f"{title} (lower is better)", title=f"{title}: mean ± 1 s.e., ◇ median")
    for ax in (ax_curve, ax_pen, ax_cvar):
        ax.tick_params(labelsize=FONT + 1)
    fig.tight_layout()
    return fig


def _episodes_text(values: set[int] | list[int]) -> str:
    """Episode counts, sorted and thousands separated."""
    return ", ".join(f"{e:,}" for e in sorted(values))


def budget_lines(spec: Spec, methods: list[Method]) -> list[str]:
    """What the budget was, whether it was equal per task, and whether it is below the design's
    (``RUNS`` runs, the tasks' default episodes)."""
    seeds = ", ".join(map(str, spec.seeds))
    counting = (
        'episodes (`budget = "episodes"`: a method that draws N episodes per iteration, as EPOpt '
        "does, runs episodes / N iterations)"
        if spec.budget == "episodes"
        else "iterations (no `budget` key: a method with batch_size N > 1 trains on N times as "
        "many episodes)"
    )
    lines = [
        f"**Budget.** {spec.runs} runs per method, seed{'s' * (len(spec.seeds) > 1)} {seeds}; "
        f"the spec's `episodes` count {counting}."
    ]
    per_task: dict[str, set[int]] = {m.name: set() for m in methods}
    for m in methods:
        per_task[m.name] |= m.episodes
    unequal = [f"{t} ({_episodes_text(e)})" for t, e in per_task.items() if len(e) > 1]
    if unequal:
        lines.append(
            f"**The budgets are not equal**: episodes per run differ on {'; '.join(unequal)}."
        )
    else:
        lines.append(
            "Equal budgets: every method of a task trained on as many episodes per run "
            "(iterations x batch_size, from each cell's config.json): "
            + "; ".join(f"{t} {_episodes_text(e)}" for t, e in per_task.items())
            + "."
        )
    per_run = {e for es in per_task.values() for e in es}
    defaults = {m.default_episodes for m in methods}
    reduced = [f"{spec.runs} runs, not {RUNS}"] if spec.runs < RUNS else []
    if max(per_run) < max(defaults):
        reduced.append(
            f"{_episodes_text(per_run)} episodes per run, not the tasks' default "
            f"{_episodes_text(defaults)}"
        )
    if reduced:
        lines.append(
            f"**A reduced budget**: {'; '.join(reduced)}. A check of the harness and a first "
            "look, not the benchmark's result."
        )
    return lines


def _reading(eval_episodes: int | None, n_eval: list[int]) -> list[str]:
    """The report's paragraphs on what each number is and the ranking rule."""
    keys = (
        ", with the keys of the run's last evaluation, so these are its summary.json's numbers"
        if eval_episodes is None
        else ""
    )
    return [
        "**How to read it.** Lower is better. *Expected penalty*: one episode's total penalty "
        "under the true p, from the stratified evaluation of each run's final policy "
        f"({_episodes_text(n_eval)} episodes per stratum{keys}); each stratum's beside it. "
        f"*{CVAR_LABEL}*: the mean of the worst 10% (of probability under p) of one episode's "
        "total penalty, from the same episodes. Both are mean ± s.e. over runs, the median in "
        "brackets. *Reached*: how many runs' evaluated penalty was at or below the task's "
        "threshold at some evaluation point during training, and the median over all runs of "
        "the environment steps (of training episodes) until the first such point, a run that "
        "never reached it counting as infinitely many ('never' unless more than half did). "
        "*Wall s*: the wall time of training all of a method's runs (vmapped together; "
        "compilation, evaluations and checkpoints included), the seeds' "
        "cells added.",
        "",
        f"**Ranking rule.** Per task the best method has the lowest mean; another is within "
        f"{WITHIN:g} s.e. of it when its mean minus the best's is at most {WITHIN:g} standard "
        "errors of that difference. Runs with the same seed and run index share their run key "
        "(starting policy and evaluation keys), so the s.e. is that of the paired per-run "
        "differences; methods whose runs differ are compared unpaired (sqrt(se_a² + se_b²)), "
        "marked so. Episodes are ragged, so the rule is also applied at equal environment "
        "steps: at the most steps that every run of every method of the task reached, to each "
        "run's evaluated penalty at its last evaluation point at or below that count.",
    ]


def _csv_rows(
    name: str, mine: list[Method], reach: dict[str, np.ndarray], threshold: float
) -> Iterator[dict[str, Any]]:
    """runs.csv's rows of one task: every run's final values."""
    for m in mine:
        for i, (seed, run) in enumerate(m.keys):
            row: dict[str, Any] = {"task": name, "method": m.method, "seed": seed, "run": run}
            row |= {"penalty": m.penalty[i], "cvar_0.1": m.cvar[i]}
            row |= {c: v[i] for c, v in m.columns.items()}
            row |= {"steps_to_threshold": reach[m.method][i], "threshold": threshold}
            row |= {"env_steps": m.env_steps[i], "episodes": max(m.episodes)}
            yield row


def _check_out(out: Path, directories: Sequence[Path], source: Source) -> None:
    """Refuse an ``out`` that holds a benchmark's tables with cells that none of the sources
    has: writing there would lose them (name it as a source too, to add to it)."""
    if not is_tables(out) or any(out.resolve() == d.resolve() for d in directories):
        return
    lost = sorted(read_tables(out).done() - source.done())
    if lost:
        raise BenchmarkError(
            f"--out {out} holds a benchmark with {len(lost)} cell(s) that none of the sources has "
            f"({', '.join(lost[:3])}{', ...' if len(lost) > 3 else ''}): name it as a source too, "
            "to add to it, or choose another --out"
        )


def _made_from(sweeps: list[str]) -> str:
    """The report's first line's sources: 'the sweep `a`' or 'the sweeps `a`, `b`'."""
    names = ", ".join(f"`{s}`" for s in dict.fromkeys(sweeps))
    return f"the sweep{'s' * (len(set(sweeps)) > 1)} {names}"


def report(
    directories: str | Path | Sequence[str | Path],
    out: str | Path | None = None,
    eval_episodes: int | None = None,
) -> dict[str, Path]:
    """Write report.md, one figure per task and the tables (runs.csv, curves.csv,
    benchmark.json) into ``out`` (default: the first source's directory), from sweeps and
    earlier benchmarks' tables (``gather``); return their paths (the figures' under their tasks'
    names)."""
    from offer.experiment.provenance import machine

    if isinstance(directories, str | Path):
        directories = [directories]
    directories = [Path(d) for d in directories]
    out = Path(out) if out is not None else directories[0]
    source = gather(directories, eval_episodes)
    spec, text, cells = source.spec, source.text, source.cells
    methods = ordered(spec, source.methods)
    if not methods:
        raise BenchmarkError(f"{', '.join(map(str, directories))}: no finished cells")
    _check_out(out, directories, source)
    out.mkdir(parents=True, exist_ok=True)
    by_task: dict[str, list[Method]] = {}
    for m in methods:
        by_task.setdefault(m.task, []).append(m)
    within = f"within {WITHIN:g} s.e."
    lines = [
        f"# Rare-event benchmark: {len(by_task)} task(s) x {len({m.method for m in methods})} "
        "method(s)",
        "",
        f"Written by `offer benchmark` (`offer.studies.benchmark`) from {_made_from(source.sweeps)}"
        " (the spec is at the end); not edited by hand.",
        "",
        " ".join(budget_lines(spec, methods)),
        "",
        *_reading(source.eval_episodes, sorted({m.eval_episodes for m in methods})),
        "",
        _row(
            [
                "task",
                "best: expected penalty",
                within,
                f"best: {CVAR_LABEL}",
                within,
                "best at equal env steps",
                within,
            ]
        ),
        "|---|---|---|---|---|---|---|",
    ]
    sections: list[str] = []
    records: list[dict[str, Any]] = []
    paths = {"report": out / REPORT}
    for task, mine in by_task.items():
        given = spec.thresholds.get(task)
        threshold = default_threshold(mine) if given is None else given
        how = (
            "the spec's [thresholds]"
            if given is not None
            else "none in the spec's [thresholds]: halfway from the mean penalty before training "
            "to the best final mean"
        )
        table, on_penalty, on_cvar, reach, on_steps = task_tables(mine, threshold, how)
        name = mine[0].name
        paths[name] = out / f"{_slug(name)}.png"
        figure_of(mine, threshold).savefig(paths[name], dpi=110)
        lines.append(
            _row(
                [
                    name,
                    *_best_and_within(on_penalty),
                    *_best_and_within(on_cvar),
                    *_best_and_within(on_steps),
                ]
            )
        )
        heading = f"## {name}" + (f" — `{task}`" if task != name else "")
        sections += [heading, "", f"![{name}]({paths[name].name})", "", *table, ""]
        records += _csv_rows(name, mine, reach, threshold)
    lines += ["", *sections]
    done = source.done()
    missing = [f"{n} ({r.get('status')})" for n, r in cells.items() if n not in done]
    if missing:
        lines += [f"**{len(missing)} cell(s) not done, left out**: {', '.join(missing)}.", ""]
    wall = sum(float(cells[n].get("wall_s", 0.0)) for n in done)
    trained = "; ".join(
        f"offer {v.get('offer', '?')}, JAX {v.get('jax', '?')}" for v in source.versions
    )
    here = machine()
    lines += [
        f"Trained with {trained or 'unrecorded versions'}; the cells' wall time in all: "
        f"{wall:.0f} s ({len(done)} cells). This report was made on {here['cpu']} "
        f"({here['cores']} cores, {here['backend']}).",
        "",
        "The spec (`offer sweep SPEC --out DIR`, then `offer benchmark DIR`):",
        "",
        "```toml",
        text.rstrip(),
        "```",
        "",
    ]
    paths["report"].write_text("\n".join(lines))
    paths |= write_tables(out, replace(source, methods=methods), records)
    return paths
