"""The real youBot: what its logs say about the controllers that ran on it (and, next, its actuators)."""
