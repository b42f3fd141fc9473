"""``offer reproduce``: every panel of the paper's Figure 1 (plus two beyond it) and a report.

Each panel is one task run with OFFER and PG at the defaults; the report puts our final numbers
next to the paper's claims and says, claim by claim, whether the claim holds under an explicit
numerical test (stated in the table). Differences are judged against 2 standard errors.
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from offer.bench import machine
from offer.experiment import train_and_save
from offer.results import ResultsExistError
from offer.tasks import Task, make
from offer.train import Curves

Claim = tuple[str, str, bool]  # (the paper's claim and our test, our figures, holds)


@dataclass(frozen=True)
class Panel:
    """One panel: its letter, task, and the claims to check on its curves."""

    letter: str
    task: str
    title: str
    claims: Callable[[Task, dict[str, Curves]], list[Claim]]
    extras: Callable[[Task, dict[str, Curves], Path], list[str]] | None = None  # more report


def _final(x: np.ndarray) -> tuple[float, float]:
    """Mean and standard error over runs of the last evaluation point of (runs, points)."""
    last = x[:, -1]
    return float(last.mean()), float(last.std(ddof=1) / np.sqrt(len(last)))


def _fmt(mean: float, se: float) -> str:
    return f"{mean:,.4g} ± {se:,.2g}"


def _lower(a: np.ndarray, b: np.ndarray) -> tuple[bool, str]:
    """Whether a's final mean is below b's by more than 2 standard errors of the difference."""
    (ma, sa), (mb, sb) = _final(a), _final(b)
    return mb - ma > 2 * np.hypot(sa, sb), f"{_fmt(ma, sa)} vs {_fmt(mb, sb)}"


def _improves(x: np.ndarray) -> tuple[bool, str]:
    """Whether the final mean is below the initial one by more than 2 standard errors."""
    drop = x[:, 0] - x[:, -1]
    se = drop.std(ddof=1) / np.sqrt(len(drop))
    return drop.mean() > 2 * se, f"{x[:, 0].mean():,.4g} -> {x[:, -1].mean():,.4g}"


def _stratum(task: Task, curves: Curves, label: str) -> np.ndarray:
    return curves.penalty_strata[..., task.envvars.stratum_names().index(label)]


def _q(task: Task, curves: Curves, name: str) -> np.ndarray:
    return curves.q[..., task.envvars.report_names().index(name)]


def _mountain_car_claims(target_q: float, aliased: bool):
    def claims(task: Task, c: dict[str, Curves]) -> list[Claim]:
        offer, pg = c["offer"], c["pg"]
        out = []
        holds, fig = _lower(offer.penalty, pg.penalty)
        out.append(("OFFER's combined penalty is lower than PG's (by > 2 s.e.)", fig, holds))
        holds, fig = _improves(_stratum(task, pg, "normal"))
        out.append(("PG learns normal events (its normal penalty falls, > 2 s.e.)", fig, holds))
        first, last = pg.penalty[:, 0].mean(), pg.penalty[:, -1].mean()
        out.append(
            (
                "PG shows negligible learning of the combined penalty (falls by < 25%)",
                f"{first:,.4g} -> {last:,.4g}",
                last > 0.75 * first,
            )
        )
        q, se = _final(_q(task, offer, "rare"))
        out.append(
            (
                f"OFFER learns P(rare) ≈ {target_q} (within 0.1)",
                _fmt(q, se),
                abs(q - target_q) < 0.1,
            )
        )
        if aliased:
            (mo, so), (mp, sp) = (
                _final(_stratum(task, offer, "normal")),
                _final(_stratum(task, pg, "normal")),
            )
            out.append(
                (
                    "OFFER catches up with PG on normal events (not worse by > 2 s.e.)",
                    f"{_fmt(mo, so)} vs {_fmt(mp, sp)}",
                    mo - mp <= 2 * np.hypot(so, sp),
                )
            )
        else:
            holds, fig = _lower(_stratum(task, pg, "normal"), _stratum(task, offer, "normal"))
            out.append(
                (
                    "OFFER learns more slowly than PG on normal events (PG lower, > 2 s.e.)",
                    f"PG {fig.split(' vs ')[0]} vs OFFER {fig.split(' vs ')[1]}",
                    holds,
                )
            )
        return out

    return claims


def _four_feature_claims(task: Task, c: dict[str, Curves]) -> list[Claim]:
    offer, pg = c["offer"], c["pg"]
    holds, fig = _lower(offer.penalty, pg.penalty)
    out = [("OFFER's combined penalty is lower than PG's (by > 2 s.e.)", fig, holds)]
    triggers = [_final(_q(task, offer, n)) for n in ("trigger_a", "trigger_b")]
    out.append(
        (
            "OFFER drives both trigger probabilities high (each > 0.5; p = 0.1)",
            ", ".join(_fmt(*t) for t in triggers),
            all(m > 0.5 for m, _ in triggers),
        )
    )
    spread = {n: float(_q(task, offer, n)[:, -1].std(ddof=1)) for n in ("slippery", "jittery")}
    out.append(
        (
            "slippery and jittery probabilities vary per run (s.d. over runs > 0.1)",
            ", ".join(f"{n} s.d. {v:.3f}" for n, v in spread.items()),
            all(v > 0.1 for v in spread.values()),
        )
    )
    return out


def _arm_claims(task: Task, c: dict[str, Curves]) -> list[Claim]:
    offer, pg = c["offer"], c["pg"]
    holds, fig = _lower(offer.penalty, pg.penalty)
    out = [("OFFER's combined penalty is lower than PG's (by > 2 s.e.)", fig, holds)]
    wall = task.env.params.wall_penalty
    near_offer, near_pg = _final(_stratum(task, offer, "near")), _final(_stratum(task, pg, "near"))
    out.append(
        (
            f"OFFER learns a safe policy near the wall (near-wall penalty < {0.1 * wall:g}, "
            f"a tenth of one hit)",
            _fmt(*near_offer),
            near_offer[0] < 0.1 * wall,
        )
    )
    out.append(
        (
            f"PG cannot solve the task (its near-wall penalty stays >= {0.1 * wall:g})",
            _fmt(*near_pg),
            near_pg[0] >= 0.1 * wall,
        )
    )
    return out


def _continuous_claims(task: Task, c: dict[str, Curves]) -> list[Claim]:
    offer, pg = c["offer"], c["pg"]
    holds, fig = _lower(offer.penalty, pg.penalty)
    out = [("(ours) OFFER's combined penalty is lower than PG's (by > 2 s.e.)", fig, holds)]
    mean = _final(_q(task, offer, "wall_mean"))
    out.append(
        (
            "(ours) the proposal's mean moves towards the arm (below the true 3.0, > 2 s.e.)",
            _fmt(*mean),
            3.0 - mean[0] > 2 * mean[1],
        )
    )
    return out


def _helicopter_claims(task: Task, c: dict[str, Curves]) -> list[Claim]:
    offer, pg = c["offer"], c["pg"]
    holds, fig = _lower(offer.penalty, pg.penalty)
    out = [("(ours) OFFER's expected cost is lower than PG's (by > 2 s.e.)", fig, holds)]
    holds, fig = _lower(_stratum(task, offer, "gust"), _stratum(task, pg, "gust"))
    out.append(("(ours) OFFER's cost in gusts is lower than PG's (by > 2 s.e.)", fig, holds))
    p = float(task.envvars.members["gust"].p)
    gust, calm = _stratum(task, pg, "gust")[:, 0], _stratum(task, pg, "calm")[:, 0]
    out.append(
        (
            "(ours) the gust is significant: at the start p J(gust) > (1 - p) J(calm)",
            f"{p * gust.mean():,.4g} vs {(1 - p) * calm.mean():,.4g}",
            p * gust.mean() > (1 - p) * calm.mean(),
        )
    )
    return out


def _helicopter_extras(task: Task, c: dict[str, Curves], out: Path) -> list[str]:
    from offer.helicopter_study import study_of_curves

    return [
        line.replace("](episode.png)", f"]({out.name}/episode.png)")
        for line in study_of_curves(task, c, out)
    ]


PANELS = (
    Panel(
        "a",
        "mountain-car-unaliased",
        "Figure 1a: mountain car, unaliased",
        _mountain_car_claims(0.8, aliased=False),
    ),
    Panel(
        "b",
        "mountain-car-aliased",
        "Figure 1b: mountain car, aliased",
        _mountain_car_claims(0.9, aliased=True),
    ),
    Panel(
        "c", "mountain-car-4feature", "Figure 1c: mountain car, 4-feature psi", _four_feature_claims
    ),
    Panel("d", "robot-arm", "Figure 1d: robotic arm", _arm_claims),
    Panel(
        "e",
        "robot-arm-continuous",
        "beyond the paper: arm with a continuous wall position",
        _continuous_claims,
    ),
    Panel(
        "f",
        "helicopter-gust",
        "beyond the paper: helicopter hovering with a rare gust (the paper's future work)",
        _helicopter_claims,
        _helicopter_extras,
    ),
)

QUICK = {"runs": 4, "episodes": 500, "eval_every": 250, "eval_episodes": 4}


def _summary_rows(task: Task, c: dict[str, Curves]) -> list[str]:
    """Markdown rows: final penalties (combined and, if few, per stratum) and proposal."""
    labels = task.envvars.stratum_names()
    show = list(labels) if len(labels) <= 4 else []
    head = ["algo", "combined"] + show + [f"q {n}" for n in task.envvars.report_names()]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for algo, curves in c.items():
        cells = [algo, _fmt(*_final(curves.penalty))]
        cells += [_fmt(*_final(_stratum(task, curves, s))) for s in show]
        cells += [_fmt(*_final(_q(task, curves, n))) for n in task.envvars.report_names()]
        rows.append("| " + " | ".join(cells) + " |")
    return rows


def reproduce(
    out: str | Path,
    quick: bool = False,
    force: bool = False,
    seed: int = 0,
    progress_factory: Callable[[str, int], Callable[[int], None]] | None = None,
    panels: tuple[Panel, ...] = PANELS,
) -> Path:
    """Run every panel, write ``<out>/panel-<x>/`` results, ``panel-<x>.png`` and report.md."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ResultsExistError(f"report path {out} exists and is not a directory")
    ours = [out / "report.md"] + [
        out / f"panel-{p.letter}{ext}" for p in PANELS for ext in ("", ".png")
    ]
    held = [path for path in ours if path.exists()]
    if held and not force:
        raise ResultsExistError(
            f"report directory {out} already holds a report ({held[0].name}, ...); "
            "choose another --out or pass --force"
        )
    for path in held:  # --force replaces the report's own files, nothing else
        shutil.rmtree(path) if path.is_dir() else path.unlink()
    out.mkdir(parents=True, exist_ok=True)
    runs = QUICK["runs"] if quick else 48
    lines = [
        "# OFFER: reproduction of Figure 1 (Ciosek & Whiteson, AAAI 2017)",
        "",
        f"{'Quick budget' if quick else 'Default budget'}: {runs} runs per algorithm, seed "
        f"{seed}. Final values are mean ± standard error over runs on the original MDP "
        "(lower is better). A claim holds when its stated test passes.",
        "",
    ]
    total_start = time.perf_counter()
    for panel in panels:
        task = make(panel.task)
        quick_changes = {k: v for k, v in QUICK.items() if k != "runs"} if quick else {}
        base = task.defaults.replace(**quick_changes)
        panel_dir = out / f"panel-{panel.letter}"
        configs = [base.replace(algo=a) for a in ("offer", "pg")]
        curves, timings = train_and_save(
            task,
            configs,
            runs,
            seed,
            panel_dir,
            progress=progress_factory,
            label=f"{panel.letter}) ",
        )
        shutil.copyfile(panel_dir / "figure.png", out / f"panel-{panel.letter}.png")
        steps = sum(int(c.env_steps[:, -1].sum()) for c in curves.values())
        lines += [
            f"## ({panel.letter}) {panel.title} — `{task.name}`",
            "",
            f"![panel {panel.letter}](panel-{panel.letter}.png)",
            "",
            f"{base.episodes:,} episodes per run; wall time "
            f"{sum(timings.values()):.0f} s; {steps:,} environment steps in all.",
            "",
        ]
        lines += _summary_rows(task, curves) + [
            "",
            "| claim (and our test) | ours | holds |",
            "|---|---|---|",
        ]
        for claim, figures, holds in panel.claims(task, curves):
            lines.append(f"| {claim} | {figures} | {'yes' if holds else '**no**'} |")
        lines.append("")
        if panel.extras is not None:
            lines += panel.extras(task, curves, panel_dir)
    m = machine()
    lines.append(
        f"Total wall time: {time.perf_counter() - total_start:.0f} s on {m['cpu']} "
        f"({m['cores']} cores, JAX {m['jax']}, {m['backend']})."
    )
    (out / "report.md").write_text("\n".join(lines) + "\n")
    return out / "report.md"
