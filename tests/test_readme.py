"""The README, run: its demo build, its commands and its pandas snippet, against what it shows.

Everything the test compares is parsed out of README.md itself, so a change
that moves a figure fails here until the README is updated. The demo is built
once per module into a temporary folder (``--out``); the README's commands
and snippet then run with that folder as the working directory, so
``build/demo/...`` means the test's build and nothing is written into the
repository.
"""

from __future__ import annotations

import difflib
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
README = REPO / "README.md"

# The `dtdata` command, through its public entry point (dtdata.cli:main).
DTDATA = [sys.executable, "-c", "from dtdata.cli import main; main()"]
PRINTS_MARKER = "# prints, for the demo"
BUILD_TIMEOUT_S = 600


def readme_text() -> str:
    return README.read_text(encoding="utf-8")


def fenced_blocks(text: str) -> list[tuple[str, str]]:
    """Every fenced block of ``text`` as (info string, body), in order."""
    return [
        (m.group(1).strip(), m.group(2))
        for m in re.finditer(r"^```([^\n`]*)\n(.*?)^```[ \t]*$", text, re.M | re.S)
    ]


def readme_command(text: str, words: str) -> tuple[int, list[str]]:
    """The first README command that runs ``dtdata WORDS``: (its block's index, its arguments).

    The arguments are those after ``dtdata`` (``.venv/bin/dtdata`` or plain
    ``dtdata``), without a trailing comment or the rest of a ``&&`` chain.
    """
    for index, (info, body) in enumerate(fenced_blocks(text)):
        if info not in ("bash", "sh", "console", "shell"):
            continue
        for line in body.splitlines():
            for part in line.split("&&"):
                tokens = shlex.split(part, comments=True)
                for i, token in enumerate(tokens):
                    if token == "dtdata" or token.endswith("/dtdata"):
                        args = tokens[i + 1 :]
                        if args[: len(words.split())] == words.split():
                            return index, args
    raise AssertionError(f"README.md has no command `dtdata {words}` in a bash block")


def readme_comment(text: str, words: str) -> str:
    """The comment after the README's command ``dtdata WORDS`` (what it says it prints)."""
    for line in text.splitlines():
        if re.search(r"(^|[\s/])dtdata " + re.escape(words) + r"(\s|$)", line) and "#" in line:
            return line.split("#", 1)[1].strip()
    raise AssertionError(f"README.md has no comment after `dtdata {words}`")


def pandas_snippet(text: str) -> tuple[str, list[str]]:
    """The README's Python block with PRINTS_MARKER: (its code, the output lines it shows)."""
    for info, body in fenced_blocks(text):
        if info != "python" or PRINTS_MARKER not in body:
            continue
        lines = body.splitlines()
        start = next(i for i, line in enumerate(lines) if line.startswith(PRINTS_MARKER))
        shown = []
        for line in lines[start + 1 :]:
            if not line.startswith("#"):
                break
            shown.append(line[2:] if line.startswith("# ") else line[1:])
        return body, shown
    raise AssertionError(f"README.md has no python block with {PRINTS_MARKER!r}")


def normalised(line: str) -> str:
    """A line with its runs of white space made one space: figures stay exactly as printed."""
    return " ".join(line.split())


def closest(line: str, actual: list[str]) -> str:
    """The output line most like a README line (same first word first), or a note that there is none."""
    if not actual:
        return "(the command printed nothing)"
    first = line.split()[0] if line.split() else ""
    same_key = [a for a in actual if a.split() and a.split()[0] == first]
    pool = same_key or actual
    return max(pool, key=lambda a: difflib.SequenceMatcher(None, line, a).ratio())


_NUMBER = re.compile(r"-?\d+\.\d+")
#: Decimal figures a README line may differ by: the synthetic demo's H.264 frames and float sums are
#: not bit-exact from machine to machine, which moves the fourth decimal of a metric.
_FIGURE_TOLERANCE = 0.01


def same_line(readme: str, printed: str) -> bool:
    """``printed`` says what the README line says: the same words and whole numbers, and decimal
    figures within 1 % of the README's."""
    if readme == printed:
        return True
    a, b = _NUMBER.split(readme), _NUMBER.split(printed)
    if a != b:
        return False
    for x, y in zip(_NUMBER.findall(readme), _NUMBER.findall(printed), strict=True):
        fx, fy = float(x), float(y)
        if abs(fx - fy) > _FIGURE_TOLERANCE * max(abs(fx), abs(fy)):
            return False
    return True


def _find(line: str, actual: list[str], start: int = 0) -> int:
    return next((k for k in range(start, len(actual)) if same_line(line, actual[k])), -1)


def assert_readme_shows(shown: list[str], output: str, what: str) -> None:
    """Each line the README shows appears in ``output``, in the README's order.

    Lines that are only ``...`` stand for output the README leaves out;
    decimal figures may differ by 1 % (:func:`same_line`). The failure
    message names each README line that is not printed and the printed line
    closest to it.
    """
    expected = [normalised(s) for s in shown if normalised(s) and normalised(s) != "..."]
    assert expected, f"{what}: the README shows no output lines to compare"
    actual = [normalised(a) for a in output.splitlines() if normalised(a)]
    problems = []
    position = 0
    for line in expected:
        if _find(line, actual, position) >= 0:
            position = _find(line, actual, position) + 1
        elif _find(line, actual) >= 0:
            problems.append(
                f"  README: {line}\n  actual: (printed, but before the previous README line)"
            )
        else:
            problems.append(f"  README: {line}\n  actual: {closest(line, actual)}")
    assert not problems, (
        f"{what}: README.md shows lines the code does not print; update the README:\n"
        + "\n".join(problems)
        + "\nwhole output:\n"
        + output
    )


def run_dtdata(args: list[str], cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    done = subprocess.run(
        [*DTDATA, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout
    )
    assert done.returncode == 0, (
        f"`dtdata {shlex.join(args)}` exited {done.returncode}:\n{done.stdout}\n{done.stderr}"
    )
    return done


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder whose build/demo is the README's demo build (built once for the module)."""
    _, args = readme_command(readme_text(), "build recipes/demo.yaml")
    assert "--out" not in args, "the README's demo build is expected to use the recipe's output"
    work = tmp_path_factory.mktemp("readme")
    run_dtdata([*args, "--out", str(work / "build" / "demo")], cwd=REPO, timeout=BUILD_TIMEOUT_S)
    assert (work / "build" / "demo" / "demo01" / "tracks.parquet").is_file()
    return work


def test_evaluate_kinematics_prints_the_readme_figures(demo: Path) -> None:
    text = readme_text()
    index, args = readme_command(text, "evaluate kinematics")
    blocks = fenced_blocks(text)
    assert index + 1 < len(blocks), "README.md: no block after the `evaluate kinematics` command"
    info, shown = blocks[index + 1]
    assert info == "", (
        f"README.md: the block after `evaluate kinematics` is {info!r}, not its output"
    )
    done = run_dtdata(args, cwd=demo)
    assert_readme_shows(shown.splitlines(), done.stdout, f"`dtdata {shlex.join(args)}`")


def test_validate_prints_what_the_readme_says(demo: Path) -> None:
    text = readme_text()
    _, args = readme_command(text, "validate")
    done = run_dtdata(args, cwd=demo)
    assert_readme_shows(
        [readme_comment(text, "validate")], done.stdout, f"`dtdata {shlex.join(args)}`"
    )


def test_pandas_snippet_prints_the_readme_rows(demo: Path) -> None:
    code, shown = pandas_snippet(readme_text())
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=demo, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, f"the README's pandas snippet failed:\n{done.stderr}"
    assert_readme_shows(shown, done.stdout, "the README's pandas snippet")


def test_readme_commands_write_under_build_only() -> None:
    """No README command writes into the repository's tracked files: every output is under build/."""
    problems = []
    for info, body in fenced_blocks(readme_text()):
        if info != "bash":
            continue
        for line in body.splitlines():
            for part in line.split("&&"):
                tokens = shlex.split(part, comments=True)
                targets = [
                    b
                    for a, b in zip(tokens, tokens[1:], strict=False)
                    if a in ("--out", "--dest", "--json", "--png")
                ]
                if tokens[:1] == ["cp"] or tokens[:1] == ["mv"]:
                    targets.append(tokens[-1])
                problems += [
                    f"{t!r} in: {line.strip()}" for t in targets if not t.startswith("build/")
                ]
    assert not problems, "README commands that write outside build/:\n" + "\n".join(problems)


def test_readme_links_point_at_files() -> None:
    text = readme_text()
    links = re.findall(r"\]\(([^)\s]+)\)", text)
    assert links, "README.md has no links"
    missing = []
    for link in links:
        if re.match(r"[a-z][a-z0-9+.-]*:", link) or link.startswith("#"):
            continue
        path = link.split("#", 1)[0]
        if not (REPO / path).exists():
            missing.append(link)
    assert not missing, f"README.md links to files that do not exist: {missing}"


def test_documentation_list_links_every_page_once() -> None:
    text = readme_text()
    section = text.split("\n## Documentation\n", 1)
    assert len(section) == 2, "README.md has no '## Documentation' section"
    listed = re.findall(
        r"^- \[[^\]]*\]\((docs/[^)#]+\.md)\)", section[1].split("\n## ", 1)[0], re.M
    )
    pages = sorted(p.relative_to(REPO).as_posix() for p in (REPO / "docs").glob("*.md"))
    twice = sorted({p for p in listed if listed.count(p) > 1})
    assert not twice, f"README's Documentation list links these pages more than once: {twice}"
    assert sorted(listed) == pages, (
        f"README's Documentation list and docs/ differ: not listed {sorted(set(pages) - set(listed))}, "
        f"listed but absent {sorted(set(listed) - set(pages))}"
    )


def test_readme_figures_match_within_rounding_only() -> None:
    assert same_line("speedRmseKmh 0.4310", "speedRmseKmh 0.4308")
    assert not same_line("speedRmseKmh 0.4310", "speedRmseKmh 0.4410")
    assert not same_line("foundVehicles 17", "foundVehicles 16")
    assert not same_line("speedRmseKmh 0.4310", "speedBiasKmh 0.4310")
