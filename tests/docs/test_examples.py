"""The documentation's examples run, and print what the pages say they print.

A page marks its examples by the fence's language: a ```console block is a shell session (`$ ` lines
are commands, the lines after each its output, stdout and stderr together), a ```pycon block is a
Python session checked as a doctest. Each page's examples run in order in a folder of its own holding
copies of configs/ and examples/, as a user's clone would. Outputs are compared as doctests compare
them: `...` stands for any text (wall times, paths that change)."""

import doctest
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
FENCE = re.compile(r"^```(console|pycon)[^\n]*\n(.*?)^```", re.S | re.M)
CHECKER = doctest.OutputChecker()
FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


def examples(page: Path) -> list[tuple[str, str]]:
    return [(m.group(1), m.group(2)) for m in FENCE.finditer(page.read_text())]


def shell_steps(block: str) -> list[tuple[str, str]]:
    """(command, expected output) pairs of a console block."""
    steps: list[tuple[str, list[str]]] = []
    for line in block.splitlines():
        if line.startswith("$ "):
            steps.append((line[2:], []))
        elif steps:
            steps[-1][1].append(line)
        else:
            raise AssertionError(f"output before any command: {line!r}")
    return [(command, "\n".join(out) + "\n" if out else "") for command, out in steps]


PAGES = sorted(p for p in DOCS.rglob("*.md") if examples(p))


def test_the_docs_have_examples_to_run():
    names = {p.relative_to(DOCS).as_posix() for p in PAGES}
    assert {"getting-started/first-experiment.md", "getting-started/first-comparison.md"} <= names
    assert any(kind == "pycon" for p in PAGES for kind, _ in examples(p))


@pytest.mark.expensive
@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(DOCS).as_posix())
def test_a_pages_examples_print_what_it_says(page, tmp_path):
    for folder in ("configs", "examples"):
        shutil.copytree(ROOT / folder, tmp_path / folder, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}", COLUMNS="200")
    for kind, block in examples(page):
        if kind == "console":
            for command, expected in shell_steps(block):
                done = subprocess.run(
                    ["bash", "-c", command],
                    cwd=tmp_path,
                    env=env,
                    stdout=subprocess.PIPE,
                    stderr=subprocess.STDOUT,
                    text=True,
                )
                assert done.returncode == 0, f"{page.name}: $ {command}\n{done.stdout}"
                assert CHECKER.check_output(expected, done.stdout, FLAGS), (
                    f"{page.name}: $ {command}\nexpected:\n{expected}\ngot:\n{done.stdout}"
                )
        else:
            run_doctest(page, block, tmp_path)


def run_doctest(page: Path, block: str, cwd: Path) -> None:
    test = doctest.DocTestParser().get_doctest(block, {}, page.name, str(page), 0)
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    failures: list[str] = []
    before = os.getcwd()
    os.chdir(cwd)  # the session's paths are the page's, relative to a clone's folder
    try:
        result = runner.run(test, out=failures.append)
    finally:
        os.chdir(before)
    assert result.failed == 0, "".join(failures)
