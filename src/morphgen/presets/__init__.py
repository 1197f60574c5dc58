"""Experiment specs shipped with morphgen: `morphgen experiment presets` lists them."""
