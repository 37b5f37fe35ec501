"""The README's headline table: every number in it is read from the file of ``docs/results/`` its row names.

Each row of the table (by its first cell) has its lookups here: the file, the row of it (column = value
equalities that pick exactly one row), the column and how the README prints it. The numbers of the row's value
cell must be, in order, those of its lookups; a row without lookups, or a lookup without its row, fails.
"""
import csv
import re
import shlex
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
RESULTS = ROOT / "docs" / "results"

NMPC = "NMPC (N = 30, every 1 s)"
TUNED = "LQR (30 m margin, tip weight 1e+06)"
RANDOM_200 = "random gusts (seeds 1000..1199)"
PAPER = "paper_comparison.csv"
COMPARE = "compare_seeds_1000_1199.md"


# The study re-flown at its defaults with a budget of IPOPT iterations (docs/studies/uncertainty.md).
ROBUSTNESS = "robustness_kept.csv"
ADAPTIVE = "adaptive NMPC (terminal penalty)"
ROBUST_PPO = "ppo_robust"  # agents/trained/ppo_robust.zip, a --model row of the study
FIDELITY = "fidelity.csv"
REGRET = "regret_random_gusts_comparison.csv"
ANY_START = "tasks/CableRendezvousAnyStart-v0/comparison.csv"
REGRET_SCENARIO = "random gusts (seeds 1000..1099)"
SOFT_5 = {"touchdown": "soft", "limit_m_s": "5"}


def _study(policy, turbulence, physics, column="success_rate", style="percent1"):
    return ROBUSTNESS, {"policy": policy, "turbulence": turbulence, "physics": physics}, column, style


def _moderate(policy):
    return _study(policy, "moderate", "off")


def _severe(policy, column="success_rate", style="percent1"):
    return _study(policy, "severe", "on", column, style)


def _fidelity(policy, links, column="success_rate", style="percent0"):
    return FIDELITY, {"policy": policy, "cable_links": str(links)}, column, style


def _compared(policy, column="success [95 % CI]"):
    return COMPARE, {"policy": policy, "scenario": RANDOM_200}, column, "text"


#: README row (its first cell) -> (the lookups of the numbers in that label, those of the value cell), each
#: lookup (file in docs/results, row filters, column, format), in print order.
HEADLINE = {
    "the calm-air optimum: rendezvous time, cost J (the paper's in brackets)": ([], [
        (PAPER, {"quantity": "rendezvous time t_f"}, "ours_operational", "text"),
        (PAPER, {"quantity": "cost J (time + effort)"}, "ours_operational", "text"),
        (PAPER, {"quantity": "rendezvous time t_f"}, "paper", "text"),
        (PAPER, {"quantity": "cost J (time + effort)"}, "paper", "text"),
    ]),
    "through the paper's two gusts: open loop, then the paper's LQR tracker, miss (the paper's in brackets)": ([], [
        (PAPER, {"quantity": "open loop through the paper's two gusts: miss"}, "ours_operational", "text"),
        (PAPER, {"quantity": "LQR tracker (finite-horizon) through the paper's two gusts: miss"}, "ours_operational",
         "text"),
        (PAPER, {"quantity": "open loop through the paper's two gusts: miss"}, "paper", "text"),
        (PAPER, {"quantity": "LQR tracker (finite-horizon) through the paper's two gusts: miss"}, "paper", "text"),
    ]),
    "random gusts, 200 test seeds: the tuned LQR tracker's success": (
        [_compared(TUNED, "episodes")], [_compared(TUNED)]),
    "random gusts, 200 test seeds: the shipped PPO and SAC agents": (
        [_compared("PPO", "episodes")], [_compared("PPO"), _compared("SAC")]),
    "any start and target, 200 test seeds: NMPC, the shipped any-start PPO and SAC, the tuned tracker": (
        [(ANY_START, {"policy": NMPC}, "episodes", "text")],
        [(ANY_START, {"policy": NMPC}, "success_rate", "percent0"),
         (ANY_START, {"policy": "ppo_anystart"}, "success_rate", "percent0"),
         (ANY_START, {"policy": "sac_anystart"}, "success_rate", "percent0"),
         (ANY_START, {"policy": TUNED}, "success_rate", "percent0")]),
    "random gusts, 100 seeds: NMPC's success, and its mean regret J - J* against each episode's clairvoyant "
    "optimum": (
        [(REGRET, {"policy": NMPC, "scenario": REGRET_SCENARIO}, "episodes", "text")],
        [(REGRET, {"policy": NMPC, "scenario": REGRET_SCENARIO}, "success_rate", "percent0"),
         (REGRET, {"policy": NMPC, "scenario": REGRET_SCENARIO}, "regret_mean", ".4f")]),
    "moderate Dryden turbulence, 200 seeds: success of NMPC, the robust-task PPO, the shipped SAC, the tuned "
    "tracker": (
        [_study(NMPC, "moderate", "off", "episodes", "text")],
        [_moderate(NMPC), _moderate(ROBUST_PPO), _moderate("SAC"), _moderate(TUNED)]),
    "severe turbulence and randomized physics, 200 seeds: NMPC, the robust-task PPO, the shipped SAC, the adaptive "
    "NMPC (terminal penalty)": (
        [_severe(NMPC, "episodes", "text")],
        [_severe(NMPC), _severe(ROBUST_PPO), _severe("SAC"), _severe(ADAPTIVE)]),
    "calm air, randomized physics (a wrong model), 200 seeds: NMPC, the adaptive NMPC (terminal penalty)": (
        [_study(NMPC, "none", "on", "episodes", "text")], [_study(NMPC, "none", "on"), _study(ADAPTIVE, "none", "on")]),
    "a soft delivery, the tip at most 5 m/s over the ground: the optimum's cost J and rendezvous time": (
        [("delivery_tradeoff.csv", SOFT_5, "limit_m_s", "text")],
        [("delivery_tradeoff.csv", SOFT_5, "cost_J", ".4f"),
         ("delivery_tradeoff.csv", SOFT_5, "final_time_s", ".2f")]),
    "the soft delivery, 50 random-gust seeds: soft NMPC, the tuned tracker": (
        [("delivery_baselines.csv", {"policy": "NMPC (soft)"}, "episodes", "text")],
        [("delivery_baselines.csv", {"policy": "NMPC (soft)"}, "success_rate", "percent0"),
         ("delivery_baselines.csv", {"policy": "LQR, tip weights"}, "success_rate",
          "percent0")]),
    "the two-link policies on a cable of 8 links, 50 random-gust seeds: NMPC, SAC, the open loop (on 2 links)": (
        [_fidelity(NMPC, 8, "cable_links", "text"), _fidelity(NMPC, 8, "episodes", "text"),
         _fidelity(NMPC, 2, "cable_links", "text")],
        [_fidelity(NMPC, 8), _fidelity("SAC", 8), _fidelity("open loop", 8),
         _fidelity(NMPC, 2), _fidelity("SAC", 2), _fidelity("open loop", 2)]),
}

NUMBER = re.compile(r"[-+]?\d+(?:[.,]\d+)*(?:[eE][-+]?\d+)?")


def markdown_table(lines: list[str]) -> list[dict[str, str]]:
    """The first Markdown table in ``lines`` as rows of header -> cell text."""
    start = next(i for i, line in enumerate(lines) if line.startswith("|"))
    rows = []
    for line in lines[start:]:
        if not line.startswith("|"):
            break
        rows.append([cell.strip() for cell in line.strip().strip("|").split("|")])
    header, body = rows[0], rows[2:]
    assert set(rows[1]) <= {"---", ":---", "---:", ":---:"}, f"not a Markdown table: {rows[1]}"
    return [dict(zip(header, row, strict=True)) for row in body]


def headline_rows() -> list[dict[str, str]]:
    lines = README.read_text(encoding="utf-8").splitlines()
    start = lines.index("## Results")
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")), len(lines))
    return markdown_table(lines[start:end])


def source_rows(name: str) -> list[dict[str, str]]:
    path = RESULTS / name
    if path.suffix == ".csv":
        with path.open(newline="", encoding="utf-8") as handle:
            return list(csv.DictReader(handle))
    return markdown_table(path.read_text(encoding="utf-8").splitlines())


def looked_up(name: str, where: dict[str, str], column: str, style: str) -> str:
    """The value at ``column`` of the one row of ``name`` that ``where`` picks, as the README prints it."""
    matches = [row for row in source_rows(name) if all(row.get(key) == value for key, value in where.items())]
    assert len(matches) == 1, f"{name}: {len(matches)} rows match {where} (one must)"
    text = matches[0][column]
    assert text.strip(), f"{name}: {where} has no {column!r}"
    if style == "text":
        return text
    value = float(text)
    if style.startswith("percent"):
        return f"{value * 100:.{int(style[len('percent'):])}f} %"
    return format(value, style)


def linked_files(cell: str) -> list[str]:
    """The files a cell links, each as a lookup names it: its path under docs/results."""
    return [Path(target).relative_to("docs/results").as_posix() for target in re.findall(r"\]\(([^)]+)\)", cell)]


def test_the_headline_rows_are_the_ones_checked_here():
    assert [row["result"] for row in headline_rows()] == list(HEADLINE)
    assert 6 <= len(HEADLINE) <= 12


@pytest.mark.parametrize("label", list(HEADLINE))
def test_each_headline_number_is_its_files(label):
    rows = {row["result"]: row for row in headline_rows()}
    assert label in rows, f"README.md's headline table has no row {label!r}"
    row = rows[label]
    label_lookups, value_lookups = HEADLINE[label]
    assert linked_files(row["source"]) == sorted({name for name, *_ in label_lookups + value_lookups}), (
        f"the source cell must link the file(s) the numbers come from: {row['source']}")
    for target in re.findall(r"\]\(([^)]+)\)", row["source"]):
        assert (ROOT / target).is_file(), target
    for cell, lookups in ((label, label_lookups), (row["value"], value_lookups)):
        expected = [looked_up(*lookup) for lookup in lookups]
        assert NUMBER.findall(cell) == NUMBER.findall(" ".join(expected)), (
            f"README row {label!r}: {cell!r} has other numbers than its files, {expected}")


def test_number_parsing_and_formats():
    assert NUMBER.findall("41.39 s, J 2.9808 (32.78 s, J 3.0390037)") == ["41.39", "2.9808", "32.78", "3.0390037"]
    assert NUMBER.findall("97 % [94, 99], 1e-5, 8,977") == ["97", "94", "99", "1e-5", "8,977"]
    assert looked_up("delivery_baselines.csv", {"policy": "NMPC (soft)"}, "success_rate", "percent0") == "100 %"
    with pytest.raises(AssertionError, match="0 rows match"):
        looked_up("delivery_baselines.csv", {"policy": "no such policy"}, "success_rate", "percent0")


def _steps(command: str) -> list[list[str]]:
    """A shell line's commands (split at ``&&``), each as its words, ``python -m pip`` read as ``pip`` and
    ``--quiet`` dropped."""
    steps = []
    for part in command.split("&&"):
        words = [word for word in shlex.split(part) if word != "--quiet"]
        if words[:3] == ["python", "-m", "pip"]:
            words = ["pip", *words[3:]]
        steps.append(words)
    return steps


def test_ci_runs_the_readmes_test_command():
    """.ci/run installs and tests as the README's second quick-start command says, in that order."""
    readme = README.read_text(encoding="utf-8")
    command = next(line for line in readme.splitlines() if line.endswith("python -m pytest"))
    wanted = [step for step in _steps(command) if step[0] not in ("python3", ".")]  # the venv is CI's own
    assert wanted == [["pip", "install", "torch==2.13.0"], ["pip", "install", "-e", ".[test]"],
                      ["python", "-m", "pytest"]]
    ci = [words for line in (ROOT / ".ci" / "run").read_text().splitlines()
          if line.strip() and not line.lstrip().startswith("#") for words in _steps(line)]
    positions = [ci.index(step) for step in wanted]
    assert positions == sorted(positions), f".ci/run must run {wanted} in order"
