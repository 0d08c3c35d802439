"""Passes over a checked topology, in order (pipeline.PASSES): resolve_constants (constants.py),
fill_defaults (defaults.py), expand_sides (sides.py), bind_slots (slots.py).  They import only the model."""
