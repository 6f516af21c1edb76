"""Inverse rendering: lighting recovered from images per parameterization."""
