"""Peak RSS of a command, measured from a small process: `python benchmarks/peak_rss.py CMD ...` prints
"MiB seconds". A child forked from a large process (the bench, some 1 GB) starts with that process's
pages counted in its ru_maxrss; forked from this one, it starts near nothing."""

import os
import subprocess
import sys
import time

start = time.perf_counter()
proc = subprocess.Popen(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
_, status, usage = os.wait4(proc.pid, 0)
if status != 0:
    sys.exit(f"{' '.join(sys.argv[1:])} failed: {proc.stderr.read().decode()}")
print(usage.ru_maxrss / 1024, time.perf_counter() - start)
