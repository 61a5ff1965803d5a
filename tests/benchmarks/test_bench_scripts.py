"""Each benchmark script runs to its end at smoke sizes (BENCH_SMOKE=1, benchmarks/report.py's `sized`):
a change to the code a script measures, say a function it calls renamed, fails here rather than in the
next `make bench`. `make test-bench` runs them (CI does, beside make test). The figures of a smoke run
mean nothing and are not asserted; only that every measurement ran and was kept."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.bench, pytest.mark.expensive]
ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = sorted(p.name for p in (ROOT / "benchmarks").glob("bench_*.py"))


def test_make_bench_runs_every_bench_script():
    makefile = (ROOT / "Makefile").read_text()
    assert SCRIPTS and [s for s in SCRIPTS if f"$(BIN)/python benchmarks/{s}" not in makefile] == []


@pytest.mark.parametrize("script", SCRIPTS)
def test_a_bench_script_runs_at_smoke_sizes_and_keeps_its_lines(script, tmp_path):
    out = tmp_path / "bench"
    env = {**os.environ, "BENCH_SMOKE": "1", "BENCH_OUT": str(out), "BENCH_TMP": str(tmp_path)}
    done = subprocess.run(
        [sys.executable, f"benchmarks/{script}"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-4000:]
    record = json.loads((out / script.replace(".py", ".json")).read_text())
    assert record["smoke"] is True and record["script"] == f"benchmarks/{script}"
    printed = [line for line in done.stdout.splitlines() if line.strip()]
    assert [line["text"] for line in record["lines"]] == printed
    for line in record["lines"]:
        for name, figure in line["figures"].items():
            assert isinstance(figure["value"], int | float), (name, figure)
