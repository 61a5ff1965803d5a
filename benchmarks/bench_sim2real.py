"""Sim-to-real costs, printed: the closed loop on a logged timing under the identified plant (us/step,
against the same controller at a fixed dt), identifying the robot from all seven real runs, and a
20-seed SNPD replay. Run with `make bench`; figures, not assertions.
"""

import subprocess
import sys
import tempfile
import time
from pathlib import Path

from report import say, sized  # benchmarks/report.py: what is printed is kept as JSON too

from neuralpd.pipeline.experiment import simulate_spec
from neuralpd.realrobot import identify, logs, replay
from neuralpd.realrobot.plant import IDEAL
from neuralpd.realrobot.runs import collect
from neuralpd.spec.load import validate_spec

ROOT = logs.logs_root() / "Experimental results"


def main():
    if not ROOT.is_dir():
        say(f"sim2real bench skipped: no logs at {ROOT} (set YOUBOT_LOGS)")
        return
    runs = collect([ROOT])
    rose = next(r for r in runs if r.name == "npd/Prueba_4")
    start = time.perf_counter()
    fitted = [r for r in runs if r.name != rose.name][: sized(6, 1)]
    plant = identify.plant_models(identify.identify(fitted))
    say(f"identify on {len(fitted)} runs (about 17,000 samples each, 8 joints): {time.perf_counter() - start:.1f} s")
    for label, models in (("ideal plant", IDEAL), ("identified plant", plant)):
        data = replay.replay_data(rose, models, "snpd")
        data["output"] = {"mcap": False}
        spec = validate_spec(data, "bench")
        simulate_spec(spec)  # compile or load first
        best = min(simulate_spec(spec).loop_wall_s for _ in range(sized(3, 1)))
        say(f"SNPD on the logged timing, {label}: {best / spec.steps * 1e6:.2f} us/step ({spec.steps} steps)")
    fixed = validate_spec(
        {"trajectory": {"kind": "rose"}, "controller": {"kind": "snpd"}, "output": {"mcap": False}}, "bench"
    )
    simulate_spec(fixed)
    best = min(simulate_spec(fixed).loop_wall_s for _ in range(3))
    say(f"SNPD at a fixed dt (the same loop): {best / fixed.steps * 1e6:.2f} us/step")
    with tempfile.TemporaryDirectory() as tmp:
        plant_file = Path(tmp) / "plant.yaml"
        plant_file.write_text(plant.to_yaml())
        start = time.perf_counter()
        subprocess.run(
            [
                sys.executable,
                "-m",
                "neuralpd",
                "replay",
                str(rose.path),
                "--plant",
                str(plant_file),
                "--out",
                str(Path(tmp) / "replay"),
                *sized([], ["--seeds", "2", "--duration", "2"]),
            ],
            check=True,
            capture_output=True,
        )
        wall = time.perf_counter() - start
        say(f"neuralpd replay npd/Prueba_4, {sized(20, 2)} seeds with logs and the figure: {wall:.1f} s")


if __name__ == "__main__":
    main()
