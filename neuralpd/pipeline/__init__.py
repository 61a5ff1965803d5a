"""One experiment from spec to run directory, lowest first: loop (the closed loop over a block of steps:
a compiled fast path and a plain Python reference path over any kinematics), experiment (a spec
assembled, its blocks run; no files written) and runner (the blocks through the writers into a run
directory)."""
