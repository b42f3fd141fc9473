"""A fuzz test of the command line: argument lists drawn from the real flags, good and bad, and
``offer run --config`` records (TOML) whose every field is drawn from good values, wrong types,
huge values and unknown keys.

Every call exits 0 or 2, never prints a traceback, and never changes an existing results
directory unless ``--force`` (or ``--resume``, which continues that same run) was given. How
many calls trained (exit 0) and how many were refused (exit 2) is printed at the end.

Two tiers: the slow suite (CI) runs a fixed sample (hypothesis derandomised: the same calls on
every run, so nothing but a change turns it red), ``pytest -m full`` the whole 540 calls with
fresh random draws (docs/testing.md).
"""

import collections
import contextlib
import io
import json
import math
import shutil
from pathlib import Path

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from offer.cli import main  # noqa: E402

ROOT = Path(__file__).parent.parent
SMALL = ["--runs", "1", "--episodes", "4", "--eval-every", "2", "--eval-episodes", "1"]


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


TALLY: collections.Counter[str] = collections.Counter()  # "<command> exit <code>" over the module


@pytest.fixture(scope="module", autouse=True)
def tally(request):
    """Print, after the module's fuzz tests, how many calls of each command exited 0 and 2
    (shown without pytest-xdist, ``-n 0``: a worker's output is not)."""
    yield TALLY
    trained = TALLY["run exit 0"] + TALLY["run --config TOML exit 0"]
    counts = "; ".join(f"{what}: {count}" for what, count in sorted(TALLY.items()))
    capture = request.config.pluginmanager.getplugin("capturemanager")
    with capture.global_and_fixture_disabled() if capture else contextlib.nullcontext():
        print(f"\nfuzz: {sum(TALLY.values())} calls, {trained} trained (exit 0); {counts}")


@pytest.fixture(scope="module")
def existing(tmp_path_factory):
    """A real results directory (robot-arm, tiny) that no call may change without --force."""
    out = tmp_path_factory.mktemp("fuzz") / "existing"
    assert main(["run", "robot-arm", *SMALL, "--out", str(out)]) == 0
    return out


def values(good: list[str], bad: list[str]) -> st.SearchStrategy[str]:
    """A flag's value: good six times as often as each bad one, so that over a fifth of all
    calls gets past the checks and trains (the tally says how many)."""
    return st.sampled_from(good * 6 + bad)


GOOD_TASKS = ["robot-arm", "testkit.user_tasks:walk_task"]
TASKS = GOOD_TASKS * 6 + ["no-such-task", "x.py:f", ":", ""]
FLAGS = {
    "--algo": values(
        ["offer", "pg", "offer,pg", "oversample", "fixed-is", "active-is"],
        ["ppo", "", "offer,offer", ","],
    ),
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
    kind = draw(st.sampled_from(["run"] * 6 + ["evaluate", "plot", "tasks", "bench", "x"]))
    out = draw(st.sampled_from([str(fresh)] * 4 + [str(existing), str(existing / "config.json")]))
    if kind == "run":
        argv = ["run"] + draw(st.sampled_from([[t] for t in TASKS] + [[]]))
        for flag in draw(st.lists(st.sampled_from(sorted(FLAGS)), max_size=5, unique=True)):
            argv += [flag, draw(FLAGS[flag])]
        if "--episodes" not in argv:
            argv += ["--episodes", "3"]  # keep the calls that train cheap
        if "--runs" not in argv:
            argv += ["--runs", "1"]
        argv += ["--eval-episodes", "1"] if "--eval-episodes" not in argv else []
        argv += ["--out", out] + draw(st.sampled_from([[]] * 4 + [["--force"], ["--resume", out]]))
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


def check(argv: list[str], existing: Path, before: dict[str, bytes], label: str = "") -> None:
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            code = main(argv)
        except SystemExit as stop:  # argparse's --help
            code = stop.code
    text = err.getvalue() + out.getvalue()
    what = label or (argv[0] if argv else "")
    hypothesis.event(f"{what} exit {code}")
    TALLY[f"{what} exit {code}"] += 1
    assert code in (0, 2), (argv, code, text)
    if code == 2:
        assert err.getvalue().count("\n") == 1 and "offer: error: " in err.getvalue(), text
    assert "Traceback" not in text, (argv, text)
    allowed = "--force" in argv or "--resume" in argv
    if not allowed:
        after = snapshot(existing)
        changed = {k for k in before if after.get(k) != before[k]}
        assert not changed, (argv, changed)


SAMPLE = {"derandomize": True}  # the slow suite's fixed sample
WHOLE = {"derandomize": False}  # pytest -m full: fresh draws
TIERS = {"sample": (pytest.mark.slow, SAMPLE), "whole": (pytest.mark.full, WHOLE)}


def tiers(sample: int, whole: int) -> list:
    """The tiers' parameters: (examples, hypothesis settings) under the slow and full marks."""
    counts = {"sample": sample, "whole": whole}
    return [
        pytest.param(counts[name], how, marks=mark, id=name) for name, (mark, how) in TIERS.items()
    ]


def fuzz(existing: Path, tmp_path: Path, examples: int, how: dict) -> None:
    fresh = tmp_path / "fresh"

    @settings(max_examples=examples, deadline=None, suppress_health_check=list(HealthCheck), **how)
    @given(command(existing, fresh))
    def body(argv):
        shutil.rmtree(fresh, ignore_errors=True)
        check(argv, existing, snapshot(existing))

    body()


@pytest.mark.parametrize(("examples", "how"), tiers(sample=25, whole=460))
def test_the_command_line_never_crashes(existing, tmp_path, examples, how):
    fuzz(existing, tmp_path, examples, how)


# --- offer run --config RECORD.toml: every field of a record, good, of a wrong type, huge ---

HUGE = [10**9, 10**30, 1e30, -1, 2**63, -(2**63), 0]
WRONG = ["x", "", True, 1.5, float("inf"), float("nan"), [], [1, "a"], {}, {"a": {"b": [[]]}}]
NASTY = HUGE + WRONG  # for any field
CONFIG_FIELDS = {  # Config fields (core/config.py) and good values that keep training cheap
    "critic": ["reinforce", "ac"],
    "primary": ["newton", "adam"],
    "curvature": ["auto", "fisher"],
    "episodes": [1, 3],
    "batch_size": [1, 2],
    "gamma": [1.0, 0.99],
    "alpha": [0.05, 0.1],
    "alpha_schedule": ["constant", "robbins-monro"],
    "alpha_tau": [1000.0],
    "alpha_power": [0.6, 1],
    "damping": [0.01, 0],
    "adam_lr": [0.001],
    "baseline_lr": [0.05, 1],
    "critic_lr": [0.01],
    "critic_lambda": [0.9, 0],
    "proposal_lr": [0.05],
    "proposal_b1": [0.9],
    "proposal_b2": [0.999],
    "proposal_init": [0.5, 0.2],
    "q_min": [0.001, 0.01],
    "trust_ratio": [0.0, 3],
    "defensive": [0.0, 0.1],
    "eval_every": [1, 2, 10**9],  # a huge eval_every is fine: one chunk of the few episodes
    "eval_episodes": [1, 2],
    "speed": [],  # no such field
}
NEAR = {"family": "bernoulli", "p": 0.3}
RECORD_VALUES = {  # field: (good values, bad values beyond NASTY)
    "task": (["robot-arm"], ["no-such-task", "x.py:f", ":", ["robot-arm"]]),
    "task_spec": (["robot-arm", "testkit.user_tasks:walk_task"], ["no.such:thing", "a:b:c"]),
    "runs": ([1, 2], [2**32, "2", [1], {"n": 1}]),
    "seed": ([0, 3], [2**32, 2**32 - 1, "0", [0]]),
    "envvars": (
        [{"variables": {"near": NEAR}}, {"family": "product", "variables": {}}],
        [
            {"variables": 3},
            {"variables": []},
            {"variables": {"near": 3}},
            {"variables": {"near": {"family": "bernoulli"}}},
            {"variables": {"near": {"family": "bernoulli", "p": "x"}}},
            {"variables": {"near": {"family": "bernoulli", "p": True}}},
            {"variables": {"near": {"family": "bernoulli", "p": 1e30}}},
            {"variables": {"near": {"family": "bernoulli", "p": [0.5]}}},
            {"variables": {"zzz": {"family": "bernoulli", "p": 0.5}}},
        ],
    ),
    "policy": (
        [{}, {"kind": "mlp", "hidden": [8]}, {"kind": "mlp", "hidden": []}],
        [
            {"kind": 3},
            {"kind": "mlp", "hidden": "8"},
            {"kind": "mlp", "hidden": [10**9]},
            {"kind": "mlp", "hidden": [10**30]},
            {"kind": "mlp", "hidden": [-1]},
            {"kind": "mlp", "hidden": [1.5]},
            {"kind": "mlp", "hidden": [True]},
            {"kind": "mlp", "hidden": [[8]]},
            {"kind": "mlp", "activation": 3},
            {"kind": "mlp", "activation": "sigmoid"},
            {"kind": "mlp", "normalize": "yes"},
            {"kind": "mlp", "use_bias": 1},
            {"kind": "mlp", "speed": 1},
            {"kind": "mlp", "actions": 3},
            {"kind": "mlp", "actions": {"log_std": "x"}},
            {"kind": "mlp", "actions": {"log_std": 1e30}},
            {"kind": "mlp", "actions": {"learn_std": "x"}},
            {"kind": "squashed", "policy": 3},
            {"kind": "residual", "network": {"hidden": "x"}},
            {"kind": "residual", "network": 3},
        ],
    ),
    "versions": ([{}], []),
    "wall_time_s": ([{}, {"offer": 1.0}], [{"offer": "x"}]),
    "speed": ([], [1]),  # no such field
}


def toml_value(value) -> str:
    """``value`` as a TOML value (inline arrays and tables)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else "inf" if value > 0 else "-inf"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(v)}" for k, v in value.items()) + "}"


def field_value(good: list, bad: list) -> st.SearchStrategy:
    """Good values half the time, else a bad one of the field's own or of any field's."""
    return st.one_of(
        st.sampled_from(good) if good else st.sampled_from(NASTY),
        st.sampled_from(bad + NASTY),
    )


@st.composite
def config_table(draw) -> object:
    """An entry of a record's configs: an algo and some Config fields, or something else."""
    if draw(st.integers(0, 9)) == 0:
        return draw(st.sampled_from(NASTY))
    table = {}
    if draw(st.integers(0, 9)):
        table["algo"] = draw(field_value(["offer", "pg"], ["ppo", "OFFER"]))
    for name in draw(st.lists(st.sampled_from(sorted(CONFIG_FIELDS)), max_size=3, unique=True)):
        table[name] = draw(field_value(CONFIG_FIELDS[name], []))
    return table


@st.composite
def toml_record(draw) -> str:
    """A record's TOML: a task (mostly), runs (mostly) and a few other fields, each drawn."""
    record = {}
    if draw(st.integers(0, 9)):
        name = draw(st.sampled_from(["task", "task_spec"]))
        record[name] = draw(field_value(*RECORD_VALUES[name]))
    if draw(st.integers(0, 9)):  # without runs a record trains the default 48: rarely
        record["runs"] = draw(field_value(*RECORD_VALUES["runs"]))
    others = sorted(set(RECORD_VALUES) - {"task", "task_spec", "runs"}) + ["configs"]
    for name in draw(st.lists(st.sampled_from(others), max_size=3, unique=True)):
        if name == "configs":
            if draw(st.booleans()):
                record[name] = draw(st.lists(config_table(), max_size=2))
            else:
                record[name] = draw(st.sampled_from(NASTY))
        else:
            record[name] = draw(field_value(*RECORD_VALUES[name]))
    return "".join(f"{json.dumps(k)} = {toml_value(v)}\n" for k, v in record.items())


@pytest.mark.parametrize(("examples", "how"), tiers(sample=40, whole=80))
def test_toml_records_never_crash(tmp_path, examples, how):
    """``offer run --config RECORD.toml`` with the few episodes of the flags: exit 0 (trained)
    or 2 (one line naming the problem), never a traceback."""
    fresh, record = tmp_path / "fresh", tmp_path / "record.toml"
    flags = ["--episodes", "3", "--eval-episodes", "1", "--out", str(fresh)]

    @settings(max_examples=examples, deadline=None, suppress_health_check=list(HealthCheck), **how)
    @given(toml_record())
    def body(text):
        shutil.rmtree(fresh, ignore_errors=True)
        record.write_text(text)
        try:
            check(["run", "--config", str(record), *flags], fresh, {}, "run --config TOML")
        except AssertionError as err:
            raise AssertionError(f"record:\n{text}\n{err}") from None

    body()
    assert TALLY["run --config TOML exit 0"] and TALLY["run --config TOML exit 2"], TALLY
