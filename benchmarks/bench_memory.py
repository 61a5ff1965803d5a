"""Memory against a run's length: the peak RSS of MNPD runs with their log, 60 s to an hour, and of the
CSV export of the 600 s log, each measured on a process started clean (benchmarks/peak_rss.py). A run
holds a block in memory, whatever its length, so the figure must not grow.

Run with `make bench`. Figures, not assertions: the issue's targets are printed beside them.
"""

import os
import subprocess
import sys
import tempfile

from report import say, sized  # benchmarks/report.py: what is printed is kept as JSON too


def peak_rss(command: list[str]) -> tuple[float, float]:
    """(peak RSS in MiB, wall seconds) of a command, from the kernel's accounting of that child, started
    by a small launcher (benchmarks/peak_rss.py): a child forked from this process, which holds some
    1 GB by now, would count this process's pages in its own peak."""
    launcher = os.path.join(os.path.dirname(os.path.abspath(__file__)), "peak_rss.py")
    done = subprocess.run([sys.executable, launcher, *command], capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(done.stderr)
    rss, wall = map(float, done.stdout.split())
    return rss, wall


def memory_against_duration():
    """Peak RSS of MNPD runs with their log against duration (it must not grow), and of exporting the
    600 s log: memory holds a block, whatever the length."""
    exe = os.path.join(os.path.dirname(sys.executable), "neuralpd")
    say(f"{'MNPD run with log.mcap':<24} {'peak RSS (MiB)':>15} {'wall (s)':>9} {'log (MB)':>9}   target <= 500 MiB")
    with tempfile.TemporaryDirectory(dir=os.environ.get("BENCH_TMP")) as tmp:
        for duration in sized((60, 600, 3600), (0.2,)):
            out = os.path.join(tmp, f"mnpd-{duration}")
            rss, wall = peak_rss(
                [
                    exe,
                    "run",
                    "configs/circle-snpd.yaml",
                    "--set",
                    "controller.kind=mnpd",
                    "--set",
                    f"duration={duration}",
                    "--set",
                    "output.max_log_bytes=20000000000",
                    "--out",
                    out,
                ]
            )
            size = os.path.getsize(os.path.join(out, "log.mcap")) / 1e6
            say(
                f"{f'{duration} s':<24} {rss:15.0f} {wall:9.1f} {size:9.0f}",
                **{f"mnpd_{duration}s_peak_rss": (rss, "MiB", 500), f"mnpd_{duration}s_log": (size, "MB")},
            )
            if duration == sized(600, 0.2):
                rss, wall = peak_rss([exe, "export", out, "-o", os.path.join(tmp, "export.csv")])
                say(
                    f"{'export of the 600 s log':<24} {rss:15.0f} {wall:9.1f}   target <= 15 s",
                    export_600s_wall=(wall, "s", 15),
                    export_600s_peak_rss=(rss, "MiB"),
                )
            if duration != sized(600, 0.2):
                subprocess.run(["rm", "-rf", out], check=True)


if __name__ == "__main__":
    memory_against_duration()
