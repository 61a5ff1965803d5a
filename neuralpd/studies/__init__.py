"""Studies of many runs, lowest first: where runs go (executors: a local process pool or Dask), what study
files share (study_file), a sweep's report (report); a study's folder and its lock (study_dir); seed
groups (seeds); sweeps and a tune's confirmation (sweep, confirm); and tuning (tune)."""
