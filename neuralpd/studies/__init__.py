"""Studies of many runs: seeds, sweeps, tuning; executors (local process pool, Dask)."""
