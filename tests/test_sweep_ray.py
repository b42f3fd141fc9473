"""The Ray backend of ``offer sweep`` (``-m ray``; needs the ``[ray]`` extra): the same cells as
the local backend, on an in-process cluster and on one started with ``ray start``, and a
worker killed mid-sweep whose cell is retried to the same numbers."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from testkit.sweeps import TINY

pytestmark = pytest.mark.ray
ray = pytest.importorskip("ray")

CELLS = [f"mountain-car-unaliased--alpha={a}--seed={s}" for a in ("0.03", "0.05") for s in (0, 1)]


def sweep(spec, out, *extra, env=None):
    """``offer sweep`` in a fresh process (as a user runs it); returns the finished process."""
    return subprocess.run(
        [sys.executable, "-m", "offer.cli", "sweep", str(spec), "--out", str(out), *extra],
        capture_output=True,
        text=True,
        env={**os.environ, **(env or {})},
        timeout=900,
        check=False,
    )


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    """The 4-cell sweep on the local backend: the numbers every backend must give."""
    root = tmp_path_factory.mktemp("local")
    (root / "sweep.toml").write_text(TINY)
    done = sweep(root / "sweep.toml", root / "out")
    assert done.returncode == 0, done.stderr
    return root


def same_cells(a, b):
    for name in CELLS:
        assert (a / name / "curves.csv").read_bytes() == (b / name / "curves.csv").read_bytes()


def test_in_process_ray_gives_the_local_numbers(local, tmp_path):
    done = sweep(local / "sweep.toml", tmp_path / "ray", "--backend", "ray")
    assert done.returncode == 0, done.stderr
    assert "4 of 4 cells done; 0 failed" in done.stdout
    same_cells(local / "out", tmp_path / "ray")


def test_a_started_ray_cluster_gives_the_local_numbers(local, tmp_path):
    ray_cli = shutil.which("ray") or pytest.skip("no ray command")
    head = [ray_cli, "start", "--head", "--node-ip-address", "127.0.0.1", "--num-cpus", "2"]
    started = subprocess.run(
        [*head, "--include-dashboard=false", "--disable-usage-stats"],
        capture_output=True,
        text=True,
        timeout=180,
        check=False,
    )
    try:
        assert started.returncode == 0, started.stderr
        done = sweep(
            local / "sweep.toml", tmp_path / "cluster", "--backend", "ray", "--address", "auto"
        )
        assert done.returncode == 0, done.stderr
        same_cells(local / "out", tmp_path / "cluster")
    finally:
        subprocess.run([ray_cli, "stop", "--force"], capture_output=True, timeout=180, check=False)


def test_a_killed_worker_is_retried_to_the_same_numbers(tmp_path):
    """A cell whose task (tests/fault_task.py) kills its Ray worker at the first episode, the first
    time it runs: Ray retries it (max_retries), the sweep completes, and the cell's numbers are
    those of the same sweep on the local backend (where the marker exists, so nothing dies)."""
    task_file = Path(__file__).with_name("fault_task.py")
    spec = tmp_path / "sweep.toml"
    spec.write_text(
        TINY.replace('tasks = ["mountain-car-unaliased"]', f'tasks = ["{task_file}:task"]')
        .replace("seeds = [0, 1]", "seeds = [0]")
        .replace("alpha = [0.03, 0.05]", "alpha = [0.05]")
    )
    marker = tmp_path / "killed"
    marker.write_text("not this time")
    undisturbed = sweep(spec, tmp_path / "local", env={"OFFER_TEST_KILL_MARKER": str(marker)})
    assert undisturbed.returncode == 0, undisturbed.stderr
    marker.unlink()
    done = sweep(
        spec, tmp_path / "fault", "--backend", "ray", env={"OFFER_TEST_KILL_MARKER": str(marker)}
    )
    assert marker.read_text() == "killed once"  # the worker did die once
    assert done.returncode == 0, done.stderr
    [cell] = [p.name for p in (tmp_path / "local").iterdir() if p.is_dir()]
    local_csv = (tmp_path / "local" / cell / "curves.csv").read_bytes()
    assert (tmp_path / "fault" / cell / "curves.csv").read_bytes() == local_csv
