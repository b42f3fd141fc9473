"""Checkpoints, interruptions and --resume with real ``offer run`` subprocesses."""

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import jax
import numpy as np
import pytest

from offer.experiment.checkpoint import restore_params

ARGS = ["--runs", "4", "--episodes", "300", "--eval-every", "20", "--eval-episodes", "2"]
RUN = [sys.executable, "-m", "offer.cli", "run", "robot-arm", *ARGS, "--seed", "2"]


def offer_run(out: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([*RUN, *extra, "--out", str(out)], capture_output=True, text=True)


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("whole") / "res"
    assert offer_run(out).returncode == 0
    return out


def start(out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [*RUN, "--checkpoint-every", "1", *extra, "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def wait_for_checkpoint(out: Path, algo: str, at_least: int, proc: subprocess.Popen) -> None:
    """Until ``algo`` has a finished checkpoint numbered >= at_least (orbax renames it there)."""
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        folder = out / "checkpoints" / algo
        steps = (
            [int(p.name) for p in folder.iterdir() if p.name.isdigit()] if folder.is_dir() else []
        )
        if steps and max(steps) >= at_least:
            return
        time.sleep(0.05)
    raise AssertionError(f"no checkpoint {at_least} of {algo} in time")


def same_params(a: Path, b: Path) -> bool:
    def leaves(out: Path, algo: str) -> list:
        return jax.tree.leaves(restore_params(out, algo))

    return all(
        np.array_equal(x, y)
        for algo in ("offer", "pg")
        for x, y in zip(leaves(a, algo), leaves(b, algo), strict=True)
    )


def resume(out: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "offer.cli", "run", "--resume", str(out)],
        capture_output=True,
        text=True,
    )


@pytest.mark.parametrize(
    ("sig", "code"),
    [  # SIGINT's own path (Ctrl-C) is the slow suite's in tests/test_reproduce_resume.py
        pytest.param(signal.SIGTERM, 143, marks=pytest.mark.slow),
        pytest.param(signal.SIGINT, 130, marks=pytest.mark.full),
    ],
)
def test_a_signal_saves_the_points_so_far_and_resume_finishes_the_run(
    uninterrupted, tmp_path, sig, code
):
    out = tmp_path / "res"
    proc = start(out)
    wait_for_checkpoint(out, "offer", 2, proc)
    proc.send_signal(sig)
    output, _ = proc.communicate(timeout=120)
    assert proc.returncode == code, output
    assert "Traceback" not in output and "--resume" in output.splitlines()[-1]
    saved = (out / "curves.csv").read_text().splitlines()
    whole = (uninterrupted / "curves.csv").read_text().splitlines()
    offer_rows = [r for r in saved[1:] if r.startswith("offer,")]
    assert offer_rows and len(saved) < len(whole)
    assert set(offer_rows) <= set(whole)  # the points saved are those of the whole run
    done = resume(out)
    assert done.returncode == 0, done.stderr
    assert (out / "curves.csv").read_text() == (uninterrupted / "curves.csv").read_text()
    assert same_params(out, uninterrupted)


@pytest.mark.parametrize(
    ("algo", "after"),
    [  # killed late in OFFER's run and inside PG's (after OFFER's finished) in the slow suite;
        # its first checkpoint, a repetition of the late one, with -m full
        pytest.param("offer", 1, marks=pytest.mark.full),
        pytest.param("offer", 7, marks=pytest.mark.slow),
        pytest.param("pg", 3, marks=pytest.mark.slow),
    ],
)
def test_kill_9_then_resume_gives_the_uninterrupted_run_bit_for_bit(
    uninterrupted, tmp_path, algo, after
):
    out = tmp_path / "res"
    proc = start(out)
    wait_for_checkpoint(out, algo, after, proc)
    time.sleep(0.3 * after % 1.0)  # somewhere inside the next chunk
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=60)
    done = resume(out)
    assert done.returncode == 0, done.stderr
    assert (out / "curves.csv").read_text() == (uninterrupted / "curves.csv").read_text()
    assert same_params(out, uninterrupted)


@pytest.mark.slow
def test_a_corrupted_checkpoint_is_skipped(uninterrupted, tmp_path):
    out = tmp_path / "res"
    proc = start(out)
    wait_for_checkpoint(out, "offer", 3, proc)
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=60)
    folder = out / "checkpoints" / "offer"
    newest = max((p for p in folder.iterdir() if p.name.isdigit()), key=lambda p: int(p.name))
    for f in newest.rglob("*"):
        if f.is_file() and f.stat().st_size > 0 and "METADATA" not in f.name:
            f.write_bytes(b"\0" * 7)  # truncated and overwritten by hand
    done = resume(out)
    assert done.returncode == 0, done.stderr
    assert "unreadable" in done.stderr
    assert (out / "curves.csv").read_text() == (uninterrupted / "curves.csv").read_text()


@pytest.mark.slow
def test_with_no_usable_checkpoint_the_run_starts_again(uninterrupted, tmp_path):
    """Every checkpoint damaged: each is set aside (kept, not deleted) and the run trains again
    from its first episode, to the uninterrupted run's numbers."""
    out = tmp_path / "res"
    proc = start(out)
    wait_for_checkpoint(out, "offer", 1, proc)
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=60)
    for f in (out / "checkpoints").rglob("*"):
        if f.is_file() and f.stat().st_size > 0:
            f.write_bytes(b"\0")
    done = resume(out)
    assert done.returncode == 0, done.stderr
    assert "no usable checkpoint is left" in done.stderr and "Traceback" not in done.stderr
    assert any((out / "checkpoints" / "offer-unreadable").iterdir())
    assert (out / "curves.csv").read_text() == (uninterrupted / "curves.csv").read_text()


def test_resume_needs_a_record(tmp_path):
    done = resume(tmp_path)
    assert done.returncode == 2 and "nothing to resume" in done.stderr


@pytest.mark.slow
def test_resume_refuses_flags_that_change_the_run(uninterrupted):
    for flag in (["--runs", "2"], ["--episodes", "10"], ["--algo", "pg"], ["--p", "near=0.1"]):
        done = subprocess.run(
            [sys.executable, "-m", "offer.cli", "run", "--resume", str(uninterrupted), *flag],
            capture_output=True,
            text=True,
        )
        assert done.returncode == 2 and "only --checkpoint-every" in done.stderr, flag


@pytest.mark.slow
def test_a_forced_new_run_leaves_nothing_of_the_old_one(uninterrupted, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(uninterrupted, out)
    proc = start(out, "--force", "--set", "alpha=0.2")
    deadline = time.time() + 60
    while (out / "params").exists() and time.time() < deadline:  # the new run clears it first
        time.sleep(0.05)
    wait_for_checkpoint(out, "offer", 2, proc)
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=120)
    assert not (out / "params").exists() and not (out / "checkpoints" / "pg").exists()


@pytest.mark.slow
def test_a_task_without_discrete_variables_resumes_to_the_uninterrupted_run(tmp_path):
    """robot-arm-continuous has no f* statistics (zero-size arrays, which orbax cannot save):
    stopped after two chunks and resumed, it gives the uninterrupted run's curves and state."""
    import offer
    from offer.experiment.run import Interrupted, train_and_save

    task = offer.make("robot-arm-continuous")
    configs = [
        offer.Config(algo=a, episodes=60, eval_every=20, eval_episodes=2) for a in ("offer", "pg")
    ]
    whole, _ = train_and_save(task, configs, 2, 0, tmp_path / "whole", checkpoint_every=1)
    asked = iter([False, True])
    with pytest.raises(Interrupted):
        train_and_save(
            task, configs, 2, 0, tmp_path / "part", checkpoint_every=1, stop=lambda: next(asked)
        )
    resumed, _ = train_and_save(task, configs, 2, 0, tmp_path / "part", resume=True)
    for algo in ("offer", "pg"):
        np.testing.assert_array_equal(resumed[algo].penalty, whole[algo].penalty)
        assert resumed[algo].fstar.shape == (2, 4, 0)
    assert same_params(tmp_path / "whole", tmp_path / "part")


@pytest.mark.slow
def test_an_unreadable_last_checkpoint_is_set_aside_and_the_run_finishes(tmp_path):
    """A finished run whose newest checkpoint is damaged: --resume falls back to the one before,
    moves the damaged one aside (kept, not deleted), retrains the last chunk and ends with the
    same numbers (before: 'Checkpoint for step 4 already exists', every time)."""
    import warnings

    import offer
    from offer.experiment.run import train_and_save

    task = offer.make("mountain-car-unaliased")
    configs = [offer.Config(algo="offer", episodes=40, eval_every=10, eval_episodes=2)]
    out = tmp_path / "res"
    train_and_save(task, configs, 2, 0, out, checkpoint_every=1)
    whole = (out / "curves.csv").read_text()
    step = out / "checkpoints" / "offer" / "4"
    biggest = max((f for f in step.rglob("*") if f.is_file()), key=lambda f: f.stat().st_size)
    biggest.write_bytes(biggest.read_bytes()[: biggest.stat().st_size // 2])  # truncated
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        train_and_save(task, configs, 2, 0, out, checkpoint_every=1, resume=True)
    said = " ".join(str(w.message) for w in caught)
    assert "is unreadable" in said and "moved to" in said
    aside = out / "checkpoints" / "offer-unreadable" / "4"
    assert aside.is_dir() and any(f.is_file() for f in aside.rglob("*"))
    assert (out / "curves.csv").read_text() == whole
    assert sorted(p.name for p in (out / "checkpoints" / "offer").iterdir() if p.name.isdigit())


@pytest.mark.slow
def test_an_edited_record_is_refused_naming_the_fields(tmp_path, capsys):
    """A stopped run whose run.json was edited (eval_every, alpha) does not resume: one line
    naming each changed field, exit 2, nothing trained; undone, it resumes."""
    from offer.cli import main

    out = tmp_path / "res"
    args = ["run", "robot-arm", "--runs", "1", "--episodes", "8", "--eval-every", "2"]
    args += ["--eval-episodes", "1", "--algo", "pg", "--checkpoint-every", "1", "--out", str(out)]
    calls = []
    from offer.experiment import run as run_module

    original = run_module.train_and_save

    def stopping(*a, **k):
        k["stop"] = lambda: calls.append(1) or len(calls) >= 2
        return original(*a, **k)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(run_module, "train_and_save", stopping)
        assert main(args) == 130
    record = (out / "run.json").read_text()
    edited = record.replace('"eval_every": 2', '"eval_every": 4').replace(
        '"alpha": 0.05', '"alpha": 0.07'
    )
    assert edited != record
    (out / "run.json").write_text(edited)
    capsys.readouterr()
    assert main(["run", "--resume", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "configs[0].eval_every: 4 now, 2 in the checkpoint" in err
    assert "configs[0].alpha: 0.07 now, 0.05 in the checkpoint" in err
    (out / "run.json").write_text(record)
    assert main(["run", "--resume", str(out)]) == 0


def test_a_field_added_since_a_checkpoint_counts_as_its_default():
    import offer
    from offer.experiment.checkpoint import record_differences

    now = {"runs": 2, "configs": [offer.Config().to_dict()]}
    older = {"runs": 2, "configs": [dict(offer.Config().to_dict())]}
    del older["configs"][0]["active_rate"]
    assert record_differences(now, older) == []
    changed = {"runs": 2, "configs": [offer.Config(alpha=0.5).to_dict()]}
    assert record_differences(changed, older) == [
        "configs[0].alpha: 0.5 now, 0.05 in the checkpoint"
    ]
