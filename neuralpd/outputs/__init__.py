"""What a run leaves behind: the run directory (run_dir.py, run_outputs.py), summary.csv and the per-step
export table (tables.py), weights.json, the rerun recording; log.mcap itself is neuralpd/log's."""
