"""A fuzz test of the command line: argument lists drawn from the real flags, good and bad.

Every call exits 0 or 2, never prints a traceback, and never changes an existing results
directory unless ``--force`` (or ``--resume``, which continues that same run) was given.
"""

import contextlib
import io
import shutil
from pathlib import Path

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from offer.cli import main  # noqa: E402

pytestmark = pytest.mark.slow  # long-running: CI runs it with -m slow

ROOT = Path(__file__).parent.parent
SMALL = ["--runs", "1", "--episodes", "4", "--eval-every", "2", "--eval-episodes", "1"]


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


@pytest.fixture(scope="module")
def existing(tmp_path_factory):
    """A real results directory (robot-arm, tiny) that no call may change without --force."""
    out = tmp_path_factory.mktemp("fuzz") / "existing"
    assert main(["run", "robot-arm", *SMALL, "--out", str(out)]) == 0
    return out


def values(good: list[str], bad: list[str]) -> st.SearchStrategy[str]:
    return st.sampled_from(good + bad)


TASKS = ["robot-arm", "tests.test_user_tasks:walk_task", "no-such-task", "x.py:f", ":", ""]
FLAGS = {
    "--algo": values(["offer", "pg", "offer,pg"], ["ppo", "", "offer,offer", ","]),
    "--runs": values(["1", "2"], ["0", "-3", "x", "1.5", ""]),
    "--episodes": values(["1", "3", "5"], ["0", "-1", "ten", "1e9x"]),
    "--eval-every": values(["1", "2", "7"], ["0", "-2", "a"]),
    "--eval-episodes": values(["1", "2"], ["0", "b"]),
    "--seed": values(["0", "3"], ["s"]),
    "--p": values(["near=0.1", "rare=0.5"], ["near=1.5", "near=-0.1", "near", "=1", "x=0.1"]),
    "--set": values(["alpha=0.1", "q_min=0.01"], ["alpha=-1", "q_min=0.9", "speed=1", "alpha"]),
    "--checkpoint-every": values(["1", "3"], ["0", "-1", "z"]),
    "--config": values([], ["missing.json", str(ROOT / "pyproject.toml")]),
}


@st.composite
def command(draw, existing: Path, fresh: Path) -> list[str]:
    kind = draw(st.sampled_from(["run", "run", "run", "evaluate", "plot", "tasks", "bench", "x"]))
    out = draw(st.sampled_from([str(existing), str(fresh), str(existing / "config.json")]))
    if kind == "run":
        argv = ["run"] + draw(st.lists(st.sampled_from(TASKS), max_size=1))
        for flag in draw(st.lists(st.sampled_from(sorted(FLAGS)), max_size=5, unique=True)):
            argv += [flag, draw(FLAGS[flag])]
        if "--episodes" not in argv:
            argv += ["--episodes", "3"]  # keep the calls that train cheap
        if "--runs" not in argv:
            argv += ["--runs", "1"]
        argv += ["--eval-episodes", "1"] if "--eval-episodes" not in argv else []
        argv += ["--out", out] + draw(st.sampled_from([[], [], ["--force"], ["--resume", out]]))
        return argv
    if kind == "evaluate":
        extra = draw(st.lists(st.sampled_from(["--p", "near=0.2", "--episodes", "0", "2"])))
        return ["evaluate", draw(st.sampled_from([str(existing), str(fresh), "nowhere"])), *extra]
    if kind == "plot":
        return ["plot", draw(st.sampled_from([str(existing), "nowhere"]))]
    if kind == "bench":
        return ["bench", "--runs", draw(st.sampled_from(["0", "x", "-1,2", ""]))]
    if kind == "tasks":
        return ["tasks"]
    return [draw(st.sampled_from(["", "trian", "--help-me", "run --runs"]))]


def check(argv: list[str], existing: Path, before: dict[str, bytes]) -> None:
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            code = main(argv)
        except SystemExit as stop:  # argparse's --help
            code = stop.code
    text = err.getvalue() + out.getvalue()
    hypothesis.event(f"{argv[0] if argv else ''} exit {code}")
    assert code in (0, 2), (argv, code, text)
    assert "Traceback" not in text, (argv, text)
    allowed = "--force" in argv or "--resume" in argv
    if not allowed:
        after = snapshot(existing)
        changed = {k for k in before if after.get(k) != before[k]}
        assert not changed, (argv, changed)


def fuzz(existing: Path, tmp_path: Path, examples: int) -> None:
    fresh = tmp_path / "fresh"

    @settings(max_examples=examples, deadline=None, suppress_health_check=list(HealthCheck))
    @given(command(existing, fresh))
    def body(argv):
        shutil.rmtree(fresh, ignore_errors=True)
        check(argv, existing, snapshot(existing))

    body()


def test_the_command_line_never_crashes(existing, tmp_path):
    fuzz(existing, tmp_path, examples=60)


@pytest.mark.slow
def test_the_command_line_never_crashes_many(existing, tmp_path):
    fuzz(existing, tmp_path, examples=400)
