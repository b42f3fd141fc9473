"""What a finished ``offer reproduce`` report holds, panel by panel (two test modules check it)."""

from pathlib import Path

TINY = {"runs": 2, "episodes": 20, "eval_every": 10, "eval_episodes": 2}  # the files don't change
TASKS = {
    "a": "mountain-car-unaliased",
    "b": "mountain-car-aliased",
    "c": "mountain-car-4feature",
    "d": "robot-arm",
    "e": "robot-arm-continuous",
    "f": "helicopter-gust",
}


def check_report(out: Path, letters: str) -> None:
    """Every file and table of a report of the panels ``letters`` (with the arm's and the
    helicopter's extras where those panels are in it), as a non-lean run writes them."""
    report = (out / "report.md").read_text()
    for letter in letters:
        assert (out / f"panel-{letter}.png").stat().st_size > 0
        for name in ("config.json", "curves.csv", "summary.json", "figure.png"):
            assert (out / f"panel-{letter}" / name).stat().st_size > 0
        assert (out / f"panel-{letter}" / "robust" / "curves.csv").stat().st_size > 0
        assert f"`{TASKS[letter]}`" in report and f"](panel-{letter}.png)" in report
    # per panel a table of means and one of medians, each with a row per algorithm, then the
    # claims tested both ways, then the same two tables for the robust preset; the arm's
    # forgetting table has a row per algorithm too
    n = len(letters)
    assert report.count("| algo (mean ± s.e. over runs) |") == 2 * n
    assert report.count("| algo (median over runs) |") == 2 * n
    assert report.count("| claim (and our test on the mean) |") == n
    assert report.count("**Beyond the paper: the robust preset**") == n
    arm = int("d" in letters)
    assert report.count("| offer |") == 4 * n + arm and report.count("| pg |") == 4 * n + arm
    assert ("| algo | safe at the end | ever safe | lost |" in report) == bool(arm)
    if "f" in letters:
        assert (out / "panel-f" / "episode.png").stat().st_size > 0
        assert "](panel-f/episode.png)" in report and "| OFFER |" in report
    assert "Total wall time" in report
