"""What a run leaves behind: the run directory (run_dir.py), log.mcap (mcap_log.py), summary.csv and
the per-step export table (tables.py)."""
