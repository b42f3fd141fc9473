"""``offer bench``'s learner rows alone: offer and pg under every learner at 48 runs, on
mountain car (250 episodes per run) and ``helicopter-gust`` (500), the used environment steps per
second and the ratio to the paper's learner in the same rounds (docs/performance.md).

    python benchmarks/learners.py
"""

from __future__ import annotations

import os

os.environ.setdefault(  # one XLA device per core, as offer's command line sets it
    "XLA_FLAGS",
    "--xla_force_host_platform_device_count="
    f"{len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else os.cpu_count()}",
)

from offer.core.config import Config  # noqa: E402
from offer.studies.bench import METHOD_RUNS, TASK, bench_learners, format_learners  # noqa: E402
from offer.tasks.loading import make  # noqa: E402


def main() -> None:
    """Time both tasks' rows and print their table."""
    rows = bench_learners(make(TASK), Config(episodes=250, eval_every=250), METHOD_RUNS)
    heli = make("helicopter-gust")
    rows += bench_learners(heli, heli.defaults.replace(episodes=500, eval_every=500), METHOD_RUNS)
    print("\n".join(format_learners(rows)))


if __name__ == "__main__":
    main()
