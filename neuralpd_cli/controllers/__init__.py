"""Controllers: error e in, command u out, one per axis. Each module holds one controller's pure
step function (numba-compiled, called by both simulation loops); dispatch.py selects among them."""
