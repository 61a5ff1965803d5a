"""Controllers: error e in, command u out, one per axis. One file per built-in kind (spec model, initial
state, compiled step, label), registry.py listing them, plugin.py for user classes, instances.py holding
one run's controller."""
