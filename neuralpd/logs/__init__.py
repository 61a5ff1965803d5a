"""Logged runs read back: log.mcap (its schemas and reader) and the authors' run folders. Low in the tree:
the spec (a logged timing or trajectory), analysis and the real-robot tools read through it."""
