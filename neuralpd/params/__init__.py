"""The typed parameters every kind's spec model is built from: strict models, checked vectors, paths
relative to the spec (types), and a logged run named by its path (logged). Below the kinds, which the
Spec (spec/) assembles."""
