"""``offer reproduce`` stopped by a signal and continued with ``--resume``, and a Ctrl-C at any
time of any command: one line, exit status 130, no traceback."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from offer.cli import main
from testkit.reproduce import TINY, check_report


def masked(report: Path) -> str:
    """A report without its wall times (the one thing a stop and --resume may change)."""
    text = report.read_text()
    text = re.sub(r"wall time [\d,]+ s;", "wall time N s;", text)
    text = re.sub(r"the same runs and budget, [\d,]+ s\.", "the same runs and budget, N s.", text)
    return re.sub(r"Total wall time: .*\n", "", text)


@pytest.mark.slow
def test_a_stopped_reproduce_resumes_panel_by_panel_to_the_same_report(
    tmp_path, monkeypatch, capsys
):
    """Three panels at a tiny budget (the mountain car, the arm with its forgetting table, the
    helicopter), uninterrupted: every file and table of the report. Then Ctrl-C in panel d, then
    again in its robust half: each time one line naming the --resume that continues it; --resume
    keeps panel a as it was (not trained again), continues panel d from its checkpoints, trains
    panel f and writes the report of the uninterrupted run."""
    from offer.studies import reproduce as study

    monkeypatch.setattr(study, "QUICK", TINY)
    monkeypatch.setattr(study, "PANELS", tuple(p for p in study.PANELS if p.letter in "adf"))
    full, out = tmp_path / "full", tmp_path / "stopped"
    assert main(["reproduce", "--quick", "--out", str(full)]) == 0
    check_report(full, "adf")
    assert main(["reproduce", "--quick", "--out", str(full)]) == 2
    assert "already holds a report" in capsys.readouterr().err

    trained, interrupt_at = [], {out / "panel-d", out / "panel-d" / "robust"}
    real = study.train_and_save

    def train_and_save(task, configs, runs, seed, folder, **kwargs):
        trained.append(Path(folder))
        if Path(folder) in interrupt_at:  # a Ctrl-C as this training starts
            interrupt_at.discard(Path(folder))
            os.kill(os.getpid(), signal.SIGINT)
        return real(task, configs, runs, seed, folder, **kwargs)

    monkeypatch.setattr(study, "train_and_save", train_and_save)
    capsys.readouterr()
    command = ["reproduce", "--quick", "--lean", "--out", str(out)]
    assert main(command) == 128 + signal.SIGINT
    err = capsys.readouterr().err
    last = err.strip().splitlines()[-1]
    assert "Traceback" not in err and "stopped at panel d" in last and "complete: a;" in last
    assert last.endswith(f"continue with: offer reproduce --resume --out {out} --quick --lean")
    panel_a = {p: p.read_bytes() for p in (out / "panel-a").rglob("*.csv")}
    stamps = {p: p.stat().st_mtime_ns for p in panel_a}
    assert not (out / "report.md").exists()

    # other flags than it was started with, or no --resume: refused, nothing trained
    for flags, words in (
        (["--resume", "--quick", "--seed", "1", "--lean"], "--quick --seed 0 --lean"),
        (["--resume", "--lean"], "this call differs in --quick;"),
        (["--resume", "--quick"], "this call differs in --lean;"),
        (["--quick", "--lean"], "continue it with --resume"),
    ):
        trained.clear()
        assert main(["reproduce", *flags, "--out", str(out)]) == 2, flags
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and words in err, (flags, err)
        assert not trained

    resume = ["reproduce", "--quick", "--lean", "--resume", "--out", str(out)]
    trained.clear()
    assert main(resume) == 128 + signal.SIGINT  # stopped again, in panel d's robust half
    assert "stopped at panel d" in capsys.readouterr().err
    assert trained == [out / "panel-d", out / "panel-d" / "robust"]
    trained.clear()
    assert main(resume) == 0
    rest = [
        out / "panel-d",
        out / "panel-d" / "robust",
        out / "panel-f",
        out / "panel-f" / "robust",
    ]
    assert trained == rest  # never panel a again
    assert {p: p.read_bytes() for p in panel_a} == panel_a
    assert {p: p.stat().st_mtime_ns for p in panel_a} == stamps

    assert masked(out / "report.md") == masked(full / "report.md")
    for part in (f"panel-{x}{half}" for x in "adf" for half in ("", "/robust")):
        for name in ("curves.csv", "summary.json"):
            assert (out / part / name).read_bytes() == (full / part / name).read_bytes()
        assert not (out / part / "checkpoints").exists() and not (out / part / "params").exists()
    assert main(resume) == 2  # a finished report: nothing to continue
    assert "holds a finished report" in capsys.readouterr().err


def interrupted(code: str, after: float) -> subprocess.CompletedProcess:
    """Run ``python -c code`` and send it SIGINT ``after`` seconds after it prints 'ready'."""
    proc = subprocess.Popen(
        [sys.executable, "-c", code],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout.readline().strip() == "ready"
    time.sleep(after)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


PAUSE_AT_IMPORT = """import sys, time
class PauseAt:
    def find_spec(self, name, path=None, target=None):
        if name == {module!r}:
            sys.meta_path.remove(self)
            print('ready', flush=True)
            for _ in range(600):  # short sleeps: a signal caught by another thread runs soon
                time.sleep(0.1)
        return None
sys.meta_path.insert(0, PauseAt())
"""


def stopped_at(code: str) -> subprocess.CompletedProcess:
    """Run ``python -c code``, which prints 'ready' and waits, and Ctrl-C it right then."""
    return interrupted(code, 0.0)


def test_ctrl_c_while_a_command_runs_is_one_line():
    """A Ctrl-C while ``offer tasks`` works (its function waiting inside main): one line on
    stderr, exit status 130."""
    code = (
        "import sys, time\nfrom offer.cli import main, plot\n"
        "def waiting(args):\n    print('ready', flush=True)\n    time.sleep(60)\n"
        "plot._cmd_tasks = waiting\nsys.exit(main(['tasks']))"
    )
    done = stopped_at(code)
    assert done.returncode == 130, done.stderr
    assert done.stderr.strip().splitlines() == ["offer: stopped (Ctrl-C)"]


@pytest.mark.parametrize(
    ("argv0", "start", "module"),
    [
        ("/usr/bin/offer", "from offer.cli import main\nsys.exit(main())", "offer.cli.main"),
        ("/usr/bin/offer", "from offer.cli import main\nsys.exit(main())", "jax"),
        ("/usr/bin/offer", "from offer.cli import main\nsys.exit(main())", "rich"),
        (
            "-m",
            "import runpy\nrunpy.run_module('offer.cli', run_name='__main__')",
            "offer.cli.main",
        ),
        ("-m", "import runpy\nrunpy.run_module('offer.cli', run_name='__main__')", "jax"),
    ],
)
def test_ctrl_c_while_offer_itself_imports_is_one_line(argv0, start, module):
    """A Ctrl-C while the ``offer`` script (or ``python -m offer.cli``) imports the command
    line or main() imports what the command needs: the child waits at the import of ``module``
    (``rich`` and ``offer.cli.main`` as ``offer.cli`` loads, JAX inside main), each after
    ``offer.cli`` has installed its handler (its first line of code). What ``offer`` promises
    starts there: before it (Python finding the package) a Ctrl-C is Python's own."""
    code = PAUSE_AT_IMPORT.format(module=module) + f"sys.argv[:] = [{argv0!r}, 'tasks']\n{start}"
    done = stopped_at(code)
    assert done.returncode == 130, done.stderr
    assert done.stderr.strip().splitlines() == ["offer: stopped (Ctrl-C)"]


def test_ctrl_c_while_reproduce_loads_says_how_to_continue(tmp_path):
    """``offer reproduce`` stops cleanly from its start: before its first training, with the
    --resume that continues it."""
    out = tmp_path / "report"
    code = (
        "import sys\nfrom offer.cli.main import main\nprint('ready', flush=True)\n"
        f"sys.exit(main(['reproduce', '--quick', '--seed', '3', '--out', {str(out)!r}]))"
    )
    done = interrupted(code, 0.3)
    assert "Traceback" not in done.stderr
    assert done.returncode == 130, done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert "stopped at panel a" in last and "panels complete: none" in last
    assert last.endswith(f"offer reproduce --resume --out {out} --quick --seed 3")
    assert not (out / "panel-a" / "checkpoints").exists()  # stopped before training began
