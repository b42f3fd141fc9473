"""CI runs the README's two set-up commands verbatim (issue 31): what a newcomer types is what
CI checks, so CI fails whenever a newcomer's fresh clone would."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SET_UP = re.compile(r"^## Set up\n.*?^```bash\n(.*?)^```", re.MULTILINE | re.DOTALL)


def readme_commands(readme: str) -> list[str]:
    """The commands of the README's "Set up" block, each without its trailing comment."""
    block = SET_UP.search(readme)
    assert block, "README.md has no ```bash block under '## Set up'"
    lines = (line.split(" #")[0].strip() for line in block.group(1).splitlines())
    return [line for line in lines if line]


def ci_lines(script: str) -> list[str]:
    """The lines that ``.ci/run`` executes (comments and blank lines dropped)."""
    lines = (line.strip() for line in script.splitlines())
    return [line for line in lines if line and not line.startswith("#")]


def drift(readme: str, script: str) -> list[str]:
    """What keeps ``script`` from running the README's commands verbatim, in the README's
    order, after it creates and activates a fresh virtual environment (empty: nothing)."""
    lines, problems = ci_lines(script), []
    venv = next((i for i, line in enumerate(lines) if line.startswith("python -m venv")), None)
    active = next((i for i, line in enumerate(lines) if "bin/activate" in line), None)
    if venv is None or active is None or active < venv:
        problems.append("no fresh virtual environment created and activated")
    at = active if active is not None else -1
    for command in readme_commands(readme):
        later = [i for i, line in enumerate(lines) if line == command and i > at]
        if not later:
            problems.append(f"not run verbatim (after the previous one): {command}")
        else:
            at = later[0]
    return problems


def test_ci_runs_the_readme_commands_verbatim():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    script = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert readme_commands(readme) == [
        "pip install -e . && offer demo",
        "pip install -e '.[test]' && pytest",
    ]
    assert drift(readme, script) == []


def test_editing_either_side_alone_is_caught():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    script = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    test = "pip install -e '.[test]' && pytest"
    assert drift(readme.replace(test, test + " -x"), script)  # the README alone
    assert drift(readme, script.replace(test, "pip install -e '.[test]' && python -m pytest"))
    assert drift(readme, script.replace(test, "# " + test))  # commented out
    assert drift(readme, re.sub(r"(?m)^python -m venv.*$", "", script))  # no fresh venv
    demo = "pip install -e . && offer demo"
    swapped = script.replace(demo, "@").replace(test, demo).replace("@", test)
    assert drift(readme, swapped)  # the README's order


IMPORTS_A_TEST = re.compile(
    r"^\s*(from|import)\s+(tests\b|test_\w+|conftest\b)|\btests\.test_\w+", re.MULTILINE
)


def test_no_test_module_imports_another():
    """A test module imported as ``tests.x`` works only where the working directory is on
    ``sys.path`` (``python -m pytest``, not the README's ``pytest``): shared helpers are in
    ``tests/testkit``, fixtures in conftest.py."""
    offenders = [
        f"{path.relative_to(ROOT)}: {match.group(0).strip()}"
        for path in sorted((ROOT / "tests").rglob("*.py"))
        if path.name != "test_ci.py"
        for match in IMPORTS_A_TEST.finditer(path.read_text(encoding="utf-8"))
    ]
    assert offenders == []
    assert IMPORTS_A_TEST.search("from tests.test_plots import RANGES")  # power
    assert IMPORTS_A_TEST.search('spec = "tests.test_user_tasks:walk_task"')
    assert not IMPORTS_A_TEST.search("from testkit.results import RANGES")
