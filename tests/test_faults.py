"""Fault injection (issue 21, "nothing lost and nothing silently wrong").

One small real results directory is written once; every reader's answer on an undamaged copy is
the reference. Then each file kind is damaged in a copy (truncated to half, zeroed, bits flipped,
deleted) and every reader is run on it in this process. Each reader must either

* give the right answer: exit status 0 and the same numbers as on the undamaged copy (compared
  as numbers, NaN equal to NaN; for ``--resume``: the uninterrupted run's curves.csv, summary.json
  and saved parameters, falling back to an older checkpoint where the newest is damaged), or
* refuse: exit status 2 and stderr, apart from lines starting with ``offer: warning:`` (and blank
  lines), exactly one line that names the damaged file,

and never show a traceback, never exit 0 with a wrong number. A reader that does not read the
damaged file is expected to give the right answer (or refuse naming it, which a results directory
checked against its manifest.json may do).

Then a ``--force`` re-run killed part-way must leave the complete old run or a refusal, and a run
into a full disk must fail with one line and leave nothing readable as a complete result.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytestmark = pytest.mark.slow  # long-running: CI runs it with -m slow

TASK = "mountain-car-unaliased"
ARGS = ["--runs", "2", "--episodes", "20", "--eval-every", "5", "--eval-episodes", "2"]
RUN = ["run", TASK, *ARGS, "--checkpoint-every", "1", "--seed", "0"]
NAME = "res"  # every copy has this name: compare's table names a results directory by it
WARNING = "offer: warning:"
CLI = [sys.executable, "-m", "offer.cli"]  # (``python -m offer`` has no __main__)


# --- running a reader ---------------------------------------------------------------------------


@dataclass
class Captured:
    out: str = ""
    err: str = ""


@contextlib.contextmanager
def capture() -> Iterator[Captured]:
    """Everything written to stdout and stderr meanwhile: by Python (sys.stdout/sys.stderr and
    absl's log handler, which holds the stream it was made with) and by C++ (file descriptors 1
    and 2; XLA's and tensorstore's logs)."""
    box = Captured()
    py_out, py_err = io.StringIO(), io.StringIO()
    absl_handler = None
    with contextlib.suppress(Exception):
        from absl import logging as absl_logging

        absl_handler = absl_logging.get_absl_handler().python_handler
    absl_stream = absl_handler.stream if absl_handler is not None else None
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    saved = {fd: os.dup(fd) for fd in (1, 2)}
    files = {fd: tempfile.TemporaryFile() for fd in (1, 2)}
    for fd, f in files.items():
        os.dup2(f.fileno(), fd)
    try:
        if absl_handler is not None:
            absl_handler.stream = py_err
        with contextlib.redirect_stdout(py_out), contextlib.redirect_stderr(py_err):
            yield box
    finally:
        if absl_handler is not None:
            absl_handler.stream = absl_stream
        for fd in (1, 2):
            os.dup2(saved[fd], fd)
            os.close(saved[fd])
        texts = {}
        for fd, f in files.items():
            f.seek(0)
            texts[fd] = f.read().decode(errors="replace")
            f.close()
        box.out = py_out.getvalue() + texts[1]
        box.err = py_err.getvalue() + texts[2]


@dataclass
class Outcome:
    """A reader's exit status (None: an exception escaped), its output and its answer (what it
    printed and wrote, as numbers where they are numbers; only with status 0)."""

    rc: int | None
    out: str
    err: str
    answer: Any = None
    notes: list[str] = field(default_factory=list)

    def describe(self) -> str:
        return f"rc={self.rc}\n--- stdout:\n{self.out[-3000:]}\n--- stderr:\n{self.err[-3000:]}"


def call_main(argv: list[str]) -> tuple[int | None, str, str]:
    from offer.cli import main

    with capture() as box:
        try:
            rc = main(argv)
        except SystemExit as exit_:
            rc = exit_.code if isinstance(exit_.code, int) else 1
        except Exception:  # noqa: BLE001 - a bug: the user would see this traceback
            rc = None
            traceback.print_exc()
    return rc, box.out, box.err


def normalised(text: str, *paths: Path) -> str:
    """``text`` with the copies' own paths replaced by placeholders."""
    for i, path in enumerate(paths):
        for spelling in sorted({str(path.resolve()), str(path)}, key=len, reverse=True):
            text = text.replace(spelling, f"<PATH{i}>")
    return text


def answer_or_why(get: Callable[[], Any]) -> Any:
    """``get()``, or a string saying why it could not be read (never equal to a real answer)."""
    try:
        return get()
    except Exception as err:  # noqa: BLE001
        return f"<unreadable answer: {err!r}>"


def numbers_of_csv(path: Path, drop: tuple[str, ...] = ()) -> dict[str, list[Any]]:
    """A CSV's columns; numbers as floats, anything else as text."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    columns: dict[str, list[Any]] = {}
    for row in rows:
        for key, value in row.items():
            if key in drop:
                continue
            try:
                parsed: Any = float(value)
            except (TypeError, ValueError):
                parsed = value
            columns.setdefault(key, []).append(parsed)
    return columns


def pixels(path: Path) -> np.ndarray:
    import matplotlib.image

    return np.asarray(matplotlib.image.imread(path))


def read_plot(d: Path, scratch: Path) -> Outcome:
    figure = scratch / "figure.png"
    rc, out, err = call_main(["plot", str(d), "--out", str(figure)])
    outcome = Outcome(rc, out, err)
    if rc == 0:
        outcome.answer = answer_or_why(
            lambda: {"stdout": normalised(out, d, scratch), "pixels": pixels(figure)}
        )
    return outcome


def read_evaluate(d: Path, scratch: Path) -> Outcome:
    rc, out, err = call_main(["evaluate", str(d)])
    outcome = Outcome(rc, out, err)
    if rc == 0:
        table = d / "evaluations" / "original-run.json"
        outcome.answer = answer_or_why(
            lambda: {"stdout": normalised(out, d, scratch), "table": json.loads(table.read_text())}
        )
    return outcome


def read_compare(d: Path, scratch: Path) -> Outcome:
    where = scratch / "compare"
    rc, out, err = call_main(["compare", str(d), "--out", str(where)])
    outcome = Outcome(rc, out, err)
    if rc == 0:
        outcome.answer = answer_or_why(
            lambda: {
                "stdout": normalised(out, d, scratch),
                "csv": numbers_of_csv(where / "compare.csv", drop=("path",)),
                "figure": pixels(where / "compare.png"),
            }
        )
    return outcome


def finished_run(d: Path) -> dict[str, Any]:
    """What a finished run leaves that a resume rewrites: curves.csv, summary.json and the final
    parameters of both algorithms."""
    import jax

    from offer.experiment.checkpoint import restore_params

    params = {
        algo: [np.asarray(x) for x in jax.tree.leaves(restore_params(d, algo))]
        for algo in ("offer", "pg")
    }
    return {
        "curves": numbers_of_csv(d / "curves.csv"),
        "summary": json.loads((d / "summary.json").read_text()),
        "params": params,
    }


def read_resume(d: Path, scratch: Path) -> Outcome:
    rc, out, err = call_main(["run", "--resume", str(d)])
    outcome = Outcome(rc, out, err)
    if rc == 0:
        outcome.answer = answer_or_why(lambda: finished_run(d))
    return outcome


def observations() -> list[np.ndarray]:
    import jax
    import jax.numpy as jnp

    import offer

    task = offer.make(TASK)
    found = []
    for seed in (1, 2):
        for rare in (0.0, 1.0):
            state = task.env.reset(jax.random.PRNGKey(seed), jnp.asarray([rare]))
            found.append(np.asarray(task.env.observation(state)))
    return found


def read_load_policy(d: Path, scratch: Path) -> Outcome:
    """``offer.load_policy``: status 0 with its answers, 2 for an ``InputError`` (its message as
    the one line that ``offer`` would print), None for any other exception."""
    import jax

    import offer
    from offer.errors import InputError

    answer: dict[str, Any] = {}
    rc: int | None = 0
    with capture() as box:
        try:
            obs = observations()
            for algo, run in (("offer", 0), ("offer", 1), ("pg", 0)):
                policy = offer.load_policy(d, algo, run)
                answer[f"{algo}/{run}/dist"] = [np.asarray(policy.dist(o)) for o in obs]
                answer[f"{algo}/{run}/act"] = [
                    np.asarray(policy.act(o, jax.random.PRNGKey(k))) for k in (0, 1) for o in obs
                ]
        except InputError as err:
            rc = 2
            print(f"offer: error: {err}", file=sys.stderr)
        except Exception:  # noqa: BLE001 - a bug
            rc = None
            traceback.print_exc()
    return Outcome(rc, box.out, box.err, answer if rc == 0 else None)


READERS: dict[str, Callable[[Path, Path], Outcome]] = {
    "plot": read_plot,
    "evaluate": read_evaluate,
    "compare": read_compare,
    "resume": read_resume,
    "load_policy": read_load_policy,
}


# --- comparing answers --------------------------------------------------------------------------


def differences(a: Any, b: Any, where: str = "") -> list[str]:
    """Where two answers differ (numbers exactly, NaN equal to NaN); [] if they are the same."""
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            return [f"{where}: keys {sorted(set(a) ^ set(b))} in one only"]
        return [d for k in a for d in differences(a[k], b[k], f"{where}/{k}")]
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        x, y = np.asarray(a), np.asarray(b)
        if x.shape != y.shape or x.dtype.kind != y.dtype.kind:
            return [f"{where}: shape/dtype {x.shape} {x.dtype} vs {y.shape} {y.dtype}"]
        same = (
            np.array_equal(x, y, equal_nan=True) if x.dtype.kind in "fc" else np.array_equal(x, y)
        )
        return [] if same else [f"{where}: arrays differ"]
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        if len(a) != len(b):
            return [f"{where}: {len(a)} vs {len(b)} items"]
        return [
            d
            for i, (x, y) in enumerate(zip(a, b, strict=True))
            for d in differences(x, y, f"{where}[{i}]")
        ]
    if isinstance(a, float) and isinstance(b, float):
        return [] if (a == b or (math.isnan(a) and math.isnan(b))) else [f"{where}: {a!r} vs {b!r}"]
    return [] if a == b and type(a) is type(b) else [f"{where}: {a!r:.200} vs {b!r:.200}"]


def error_lines(err: str) -> list[str]:
    """stderr's lines apart from warnings and blank lines."""
    return [line for line in err.splitlines() if line.strip() and not line.startswith(WARNING)]


def log(label: str, outcome: Outcome, reference: Outcome) -> None:
    """With OFFER_FAULTS_LOG set, append what a reader did (for a report of the cases)."""
    where = os.environ.get("OFFER_FAULTS_LOG")
    if not where:
        return
    right = outcome.rc == 0 and not differences(outcome.answer, reference.answer)
    lines = error_lines(outcome.err)
    entry = {"case": label, "rc": outcome.rc, "right": right, "lines": len(lines)}
    entry["first"] = (lines[0] if lines else "")[:300]
    with open(where, "a") as fh:
        fh.write(json.dumps(entry) + "\n")


def check(outcome: Outcome, reference: Outcome, names: list[str] | None, label: str = "") -> None:
    """The right answer, or status 2 with one line naming one of ``names`` (None: any line)."""
    log(label, outcome, reference)
    assert "Traceback" not in outcome.err, "a traceback:\n" + outcome.describe()
    assert outcome.rc is not None, "an exception escaped:\n" + outcome.describe()
    if outcome.rc == 0:
        wrong = differences(outcome.answer, reference.answer)
        assert not wrong, (
            "exit status 0 with a wrong answer: "
            + "; ".join(wrong[:5])
            + ("\n" + outcome.describe())
        )
        return
    assert outcome.rc == 2, "neither the right answer nor a refusal:\n" + outcome.describe()
    lines = error_lines(outcome.err)
    assert len(lines) == 1, f"a refusal must be one line, got {len(lines)}:\n" + outcome.describe()
    if names is not None:
        assert any(n in lines[0] for n in names), (
            f"the refusal does not name the damaged file ({' or '.join(names)}): {lines[0]}"
        )


# --- the results directory and the references -------------------------------------------------


@pytest.fixture(scope="module")
def base(tmp_path_factory) -> Path:
    """The undamaged results directory (never changed: readers get copies)."""
    out = tmp_path_factory.mktemp("base") / NAME
    rc, stdout, stderr = call_main([*RUN, "--out", str(out)])
    assert rc == 0, f"rc={rc}\n{stdout}\n{stderr}"
    steps = [p.name for p in (out / "checkpoints" / "offer").iterdir() if p.name.isdigit()]
    assert len(steps) == 2, steps  # the latest two kept, so a damaged newest has one before it
    return out


def fresh_copy(base: Path, root: Path) -> tuple[Path, Path]:
    """A copy of ``base`` (named NAME) and an empty scratch folder, both under ``root``."""
    copy = root / "copy" / NAME
    shutil.copytree(base, copy)
    scratch = root / "scratch"
    scratch.mkdir()
    return copy, scratch


@pytest.fixture(scope="module")
def reference(base, tmp_path_factory) -> Callable[[str], Outcome]:
    """Each reader's outcome on an undamaged copy (computed once, when first asked for)."""
    found: dict[str, Outcome] = {}

    def get(reader: str) -> Outcome:
        if reader not in found:
            d, scratch = fresh_copy(base, tmp_path_factory.mktemp(f"ref-{reader}"))
            found[reader] = READERS[reader](d, scratch)
        outcome = found[reader]
        if outcome.rc != 0 or isinstance(outcome.answer, str):
            pytest.fail(f"{reader} fails on the undamaged directory:\n{outcome.describe()}")
        return outcome

    return get


@pytest.mark.parametrize("reader", list(READERS))
def test_every_reader_answers_on_the_undamaged_directory(base, reference, reader):
    outcome = reference(reader)
    assert "Traceback" not in outcome.err
    if reader == "plot":
        assert outcome.answer["pixels"].size > 0
    if reader == "evaluate":
        assert "expected penalty" in outcome.answer["stdout"]
    if reader == "resume":  # a finished run resumed is the same run, curves.csv untouched
        wrong = differences(outcome.answer, finished_run(base))
        assert not wrong, wrong[:5]


def test_the_manifest_holds_the_sha256_of_every_file(base):
    """manifest.json is JSON and holds the SHA-256 (hex) of every file of the results (run.json,
    config.json, curves.csv, summary.json, figure.png, params/); checkpoints/ may be left out."""
    manifest = base / "manifest.json"
    assert manifest.is_file(), f"no manifest.json in a results directory: {os.listdir(base)}"
    text = manifest.read_text()
    json.loads(text)
    files = [p for p in base.rglob("*") if p.is_file() and p != manifest]
    missing = [
        str(p.relative_to(base))
        for p in files
        if "checkpoints" not in p.relative_to(base).parts
        and hashlib.sha256(p.read_bytes()).hexdigest() not in text
    ]
    assert not missing, f"manifest.json lacks the SHA-256 of {missing}"


# --- damage --------------------------------------------------------------------------------------


def largest_file(folder: Path) -> Path:
    files = [p for p in folder.rglob("*") if p.is_file()]
    assert files, f"no files in {folder}"
    return max(files, key=lambda p: (p.stat().st_size, str(p)))


def newest_checkpoint(d: Path, algo: str) -> Path:
    folder = d / "checkpoints" / algo
    return max((p for p in folder.iterdir() if p.name.isdigit()), key=lambda p: int(p.name))


# kind -> (the file to damage in a copy, the names a refusal may give it, bytes a flip changes)
KINDS: dict[str, tuple[Callable[[Path], Path], list[str], int]] = {
    "curves.csv": (lambda d: d / "curves.csv", ["curves.csv"], 64),
    "config.json": (lambda d: d / "config.json", ["config.json"], 64),
    "run.json": (lambda d: d / "run.json", ["run.json"], 64),
    "summary.json": (lambda d: d / "summary.json", ["summary.json"], 64),
    "params_offer": (lambda d: largest_file(d / "params" / "offer"), ["params/offer"], 64),
    "checkpoints_offer": (
        lambda d: largest_file(newest_checkpoint(d, "offer")),
        ["checkpoints/offer"],
        1,
    ),
    "manifest.json": (lambda d: d / "manifest.json", ["manifest.json"], 64),
}


def truncate(path: Path, _: int) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def zero(path: Path, _: int) -> None:
    path.write_bytes(bytes(path.stat().st_size))


def flip(path: Path, count: int) -> None:
    """XOR the lowest bit of ``count`` bytes in the middle of the file."""
    data = bytearray(path.read_bytes())
    start = max(0, len(data) // 2 - count // 2)
    for i in range(start, min(len(data), start + count)):
        data[i] ^= 0x01
    path.write_bytes(bytes(data))


def delete(path: Path, _: int) -> None:
    path.unlink()


DAMAGES: dict[str, Callable[[Path, int], None]] = {
    "truncate": truncate,
    "zero": zero,
    "flip": flip,
    "delete": delete,
}

CASES = [
    pytest.param(kind, damage, reader, id=f"{kind}-{damage}-{reader}")
    for kind in KINDS
    for damage in DAMAGES
    for reader in READERS
]


@pytest.mark.parametrize(("kind", "damage", "reader"), CASES)
def test_a_damaged_file_gives_the_right_answer_or_one_line_naming_it(
    base, reference, tmp_path, kind, damage, reader
):
    """The damaged file is named, in the one line of a refusal, by its basename (curves.csv,
    config.json, run.json, summary.json, manifest.json) or, for a file inside orbax's folders,
    by its algorithm's folder as a path fragment: ``params/offer`` or ``checkpoints/offer``
    (a message giving the file's whole path contains it too). A reader that does not read the
    file must still give the right answer; --resume's right answer is the uninterrupted run's
    curves.csv, summary.json and parameters, whichever checkpoint it continues from."""
    expected = reference(reader)
    d, scratch = fresh_copy(base, tmp_path)
    locate, names, flipped = KINDS[kind]
    target = locate(d)
    if not target.is_file():
        pytest.fail(f"nothing to damage: the results directory has no {target.relative_to(d)}")
    DAMAGES[damage](target, flipped)
    check(READERS[reader](d, scratch), expected, names, f"{kind}-{damage}-{reader}")


@pytest.fixture(scope="module")
def stopped(base, tmp_path_factory) -> Path:
    """base's run (the same run.json), stopped after offer's second evaluation chunk as a signal
    stops it: offer's checkpoints 1 and 2, nothing of pg, no final parameters."""
    import offer
    from offer.experiment.run import Interrupted, train_and_save

    record = json.loads((base / "run.json").read_text())
    task = offer.make(TASK)
    configs = [task.defaults.replace(**c) for c in record["configs"]]
    out = tmp_path_factory.mktemp("stopped") / NAME
    asked = iter([False, True])
    with capture(), pytest.raises(Interrupted):
        train_and_save(
            task,
            configs,
            record["runs"],
            record["seed"],
            out,
            spec=TASK,
            checkpoint_every=1,
            stop=lambda: next(asked),
        )
    assert json.loads((out / "run.json").read_text()) == record
    steps = sorted(
        int(p.name) for p in (out / "checkpoints" / "offer").iterdir() if p.name.isdigit()
    )
    assert steps == [1, 2], steps
    return out


@pytest.mark.parametrize("damage", list(DAMAGES))
def test_a_stopped_run_with_its_newest_checkpoint_damaged_resumes_to_the_uninterrupted_run(
    base, stopped, tmp_path, damage
):
    """The newest checkpoint of a stopped run damaged (its largest file; a flip changes 1 byte):
    --resume falls back to the one before and finishes with the uninterrupted run's curves.csv,
    summary.json and parameters, or refuses with one line naming checkpoints/offer."""
    d, scratch = fresh_copy(stopped, tmp_path)
    target = largest_file(newest_checkpoint(d, "offer"))
    DAMAGES[damage](target, 1)
    uninterrupted = Outcome(0, "", "", finished_run(base))
    check(read_resume(d, scratch), uninterrupted, ["checkpoints/offer"], f"stopped-{damage}")


# --- a forced re-run killed part-way -------------------------------------------------------------

KILL_RUN = [
    *CLI,
    "run",
    TASK,
    "--runs",
    "2",
    "--episodes",
    "200",  # longer than the old run, and a new seed: nothing of it may show as the old run
    "--eval-every",
    "5",
    "--eval-episodes",
    "2",
    "--checkpoint-every",
    "1",
    "--seed",
    "5",
    "--force",
]


def has_checkpoint(d: Path, algo: str) -> bool:
    folder = d / "checkpoints" / algo
    return folder.is_dir() and any(p.name.isdigit() for p in folder.iterdir())


@pytest.mark.parametrize("moment", ["run.json", "offer-checkpoint", "pg-checkpoint"])
def test_a_killed_forced_rerun_leaves_the_old_run_or_a_refusal(base, reference, tmp_path, moment):
    """SIGKILL a ``--force`` re-run (seed 5) over a finished run (seed 0) once its run.json is
    written (then: once it has a checkpoint of offer; of pg). It never finished, so every reader
    must refuse with one line or show the complete old run exactly (its reference answers)."""
    d, scratch_root = fresh_copy(base, tmp_path)
    old = (d / "run.json").read_bytes()
    proc = subprocess.Popen(
        [*KILL_RUN, "--out", str(d)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    try:
        deadline = time.time() + 90
        while time.time() < deadline and proc.poll() is None:
            record = d / "run.json"
            with contextlib.suppress(OSError):
                started = record.read_bytes() not in (old, b"")
                if started and (
                    moment == "run.json"
                    or (moment == "offer-checkpoint" and has_checkpoint(d, "offer"))
                    or (moment == "pg-checkpoint" and has_checkpoint(d, "pg"))
                ):
                    break
            time.sleep(0.01)
        assert proc.poll() is None, (
            f"the re-run ended (rc {proc.returncode}) before it could be killed: "
            + proc.stderr.read().decode(errors="replace")[-2000:]
        )
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        proc.stderr.close()
    problems = []
    for reader in ("plot", "compare", "load_policy", "evaluate"):  # evaluate writes into d last
        scratch = scratch_root / reader
        scratch.mkdir()
        try:
            check(READERS[reader](d, scratch), reference(reader), None, f"kill-{moment}-{reader}")
        except AssertionError as err:
            problems.append(f"{reader}: {err}")
    assert not problems, "\n\n".join(problems)


# --- a full disk ------------------------------------------------------------------------------


@contextlib.contextmanager
def tmpfs(where: Path, size: int) -> Iterator[Path]:
    """A tmpfs of ``size`` bytes mounted at ``where`` (skips the test where mounting fails)."""
    where.mkdir(parents=True, exist_ok=True)
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
        capture_output=True,
        text=True,
    )
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs: {mounted.stderr.strip()}")
    try:
        yield where
    finally:
        if subprocess.run(["umount", str(where)], capture_output=True).returncode != 0:
            subprocess.run(["umount", "-l", str(where)], capture_output=True)


@pytest.fixture(scope="module")
def room(base, tmp_path_factory) -> int:
    """The bytes a finished results directory takes on a tmpfs (whole pages per file)."""
    with tmpfs(tmp_path_factory.mktemp("room") / "disk", 64 * 2**20) as disk:
        shutil.copytree(base, disk / NAME)
        stats = os.statvfs(disk)
        return (stats.f_blocks - stats.f_bfree) * stats.f_frsize


def whole_but_the_figure(out: Path) -> bool:
    """Whether a results directory holds every result of a finished run, each verified against
    its checksum, the figure aside: missing, or never recorded (``check_complete`` passes where
    it was neither written nor recorded, as when the disk filled on it)."""
    from offer.errors import InputError
    from offer.experiment.run import check_complete

    try:
        check_complete(out)
    except InputError as err:
        return "figure.png" in str(err)
    return True


@pytest.mark.parametrize("fraction", [0.1, 0.5, 0.9], ids=["10%", "50%", "90%"])
def test_a_full_disk_fails_with_one_line_and_leaves_nothing_readable(
    base, room, tmp_path, fraction
):
    """``offer run`` into a tmpfs with room for a fraction of a finished results directory (so
    that it fills up early, midway, near the end): status 2, one line on stderr apart from
    warnings (fewer than 3 lines in all: no traceback, no orbax log), and no reader takes what it
    left for a complete result: plot, evaluate, compare and load_policy each refuse with one
    line; unless the disk filled on the figure alone, after every result was whole and
    checksummed (as it did once at 90%), when they read those results."""
    size = max(16 * 1024, int(room * fraction) // 4096 * 4096)
    with tmpfs(tmp_path / "disk", size) as disk:
        out = disk / NAME
        done = subprocess.run(
            [*CLI, *RUN, "--out", str(out)], capture_output=True, text=True, timeout=300
        )
        err, problems = done.stderr, []
        lines = err.strip().splitlines()
        shown = f"rc={done.returncode}, {len(lines)} stderr lines:\n{err[-3000:]}"
        if "Traceback" in err:
            problems.append(f"offer run: a traceback: {shown}")
        elif done.returncode != 2 or len(error_lines(err)) != 1 or len(lines) >= 3:
            problems.append(f"offer run: not status 2 with one line: {shown}")
        left = sorted(os.listdir(out)) if out.is_dir() else []
        # the disk filled on the last file, the figure (drawn from the results once they are
        # whole and checksummed): the run fails as above, and the results are readable
        whole = out.is_dir() and whole_but_the_figure(out)
        for reader in ("plot", "evaluate", "compare", "load_policy"):
            scratch = tmp_path / "scratch" / reader
            scratch.mkdir(parents=True)
            outcome = READERS[reader](out, scratch)
            if whole:
                if outcome.rc != 0:
                    problems.append(f"{reader} refused whole results: " + outcome.describe())
            elif (
                "Traceback" in outcome.err or outcome.rc != 2 or len(error_lines(outcome.err)) != 1
            ):
                problems.append(
                    f"{reader} on the half-written directory (holding {left}): "
                    "not a one-line refusal: " + outcome.describe()
                )
        assert not problems, f"a tmpfs of {size} bytes ({room} needed):\n" + "\n\n".join(problems)
