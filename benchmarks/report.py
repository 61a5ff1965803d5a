"""What a benchmark prints, kept as JSON too: each line with its named figures, written to
$BENCH_OUT/<script>.json (default runs/bench) when the script ends, with the commit, the date and the
machine. The documentation's results pages read it (docs/results/make_pages.py).

BENCH_SMOKE=1 runs a script at tiny sizes (`sized`): every path it measures, in seconds, so a test
(tests/benchmarks) sees a script break when the code under it changes; its figures mean nothing."""

import atexit
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

LINES: list[dict] = []
SCRIPT = Path(sys.argv[0]).stem
SMOKE = os.environ.get("BENCH_SMOKE") == "1"


def sized(full, smoke):
    """`full` when benchmarking, `smoke` under BENCH_SMOKE=1."""
    return smoke if SMOKE else full


def say(text: str, **figures) -> None:
    """Print a result line; `figures` are its numbers by name: a value, or (value, unit[, target])."""
    print(text, flush=True)
    named = {}
    for name, figure in figures.items():
        value, unit, target = (tuple(figure) + (None, None))[:3] if isinstance(figure, tuple) else (figure, None, None)
        named[name] = {"value": value, "unit": unit, "target": target}
    LINES.append({"text": text, "figures": named})


def _commit() -> str:
    done = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True)
    return done.stdout.strip() + ("+changes" if dirty.stdout.strip() else "") if done.returncode == 0 else "unknown"


@atexit.register
def _write() -> None:
    if not LINES:
        return
    out = Path(os.environ.get("BENCH_OUT", "runs/bench-smoke" if SMOKE else "runs/bench"))  # never the pages' figures
    out.mkdir(parents=True, exist_ok=True)
    record = {
        "script": f"benchmarks/{SCRIPT}.py",
        "commit": _commit(),
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "machine": f"{os.cpu_count()} cores, {platform.machine()}, Python {platform.python_version()}",
        "smoke": SMOKE,
        "lines": LINES,
    }
    (out / f"{SCRIPT}.json").write_text(json.dumps(record, indent=2) + "\n")
