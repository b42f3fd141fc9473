"""The Ray backend of ``offer sweep``: each cell a Ray task, retried if its worker dies.

``ray.init()`` starts a Ray cluster on this machine; ``address`` joins an existing one (``ray
start --head`` on a head node, ``ray start --address HEAD:6379`` on the workers; "auto" finds a
local one). Workers write their cell's results directory themselves, so on a real cluster the
sweep's output directory must be on a file system every node mounts at the same path (NFS, a
cloud file store); the driver keeps ``sweep.json``. A task is retried up to the spec's
``max_retries`` times when its worker process dies (killed, out of memory, a node lost), not
when the cell itself raises: that is recorded as a failed cell. A retried cell continues from
its last checkpoint, and its numbers are those of an undisturbed run.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from offer.experiment.sweep.local import Cell, Index, Spec, SweepError, failure, run_cell

INSTALL = "--backend ray needs Ray, an optional extra: pip install -e '.[ray]'"


def require_ray() -> Any:
    """The ray module, or a SweepError that says how to install it."""
    try:
        import ray
    except ImportError:
        raise SweepError(INSTALL) from None
    return ray


def _cell_task(spec: Spec, cell: Cell, out: str) -> dict[str, Any]:
    """What a Ray worker runs: one cell, written to the shared output directory."""
    return run_cell(spec, cell, out)


def run_ray(
    spec: Spec,
    out: Path,
    index: Index,
    log: Callable[[str], None],
    address: str | None = None,
    cells_done: Callable[[int], None] | None = None,
    cells: Sequence[Cell] | None = None,
) -> int:
    """Submit every unfinished cell (of ``cells``, default the spec's every cell) as a Ray task
    (``num_cpus`` each); returns how many failed. ``cells_done(n)`` is told how many cells are
    finished (the sweep's bar)."""
    ray = require_ray()
    with warnings.catch_warnings():  # Ray forks and execs its own processes, which JAX warns of
        warnings.filterwarnings("ignore", message="os.fork", category=RuntimeWarning)
        if address is None:
            ray.init(include_dashboard=False, log_to_driver=False, configure_logging=False)
        else:
            ray.init(address=address, log_to_driver=False, configure_logging=False)
    try:
        cpus = ray.cluster_resources().get("CPU", 0.0)
        if spec.num_cpus > cpus:
            raise SweepError(
                f"num_cpus = {spec.num_cpus:g} per cell, but the Ray cluster has {cpus:g} CPUs: "
                "no cell could ever start"
            )
        remote = ray.remote(num_cpus=spec.num_cpus, max_retries=spec.max_retries)(_cell_task)
        cells = spec.cells() if cells is None else cells
        pending, failed = {}, 0
        for cell in cells:
            if index.done(cell.name):
                log(f"{cell.name}: done before, skipped")
                continue
            if index.why_again(cell.name):
                log(f"{cell.name}: running{index.why_again(cell.name)}")
            pending[remote.remote(spec, cell, str(out.resolve()))] = (cell, time.time())
            index.update(cell.name, {"status": "submitted"})
        total, skipped = len(pending), len(cells) - len(pending)
        if cells_done is not None:
            cells_done(skipped)
        while pending:
            (ref,), _ = ray.wait(list(pending), num_returns=1)
            cell, started = pending.pop(ref)
            try:
                record = ray.get(ref)
            except Exception as err:  # noqa: BLE001 - recorded; the other cells go on
                cause = getattr(err, "cause", None) or err
                record = failure(cause, started)
                failed += 1
                log(f"[{total - len(pending)}/{total}] {cell.name}: FAILED ({record['error']})")
            else:
                log(
                    f"[{total - len(pending)}/{total}] {cell.name}: done in {record['wall_s']:.1f}s"
                )
            index.update(cell.name, record)
            if cells_done is not None:
                cells_done(skipped + total - len(pending))
        return failed
    finally:
        ray.shutdown()
