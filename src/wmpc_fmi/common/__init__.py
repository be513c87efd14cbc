"""Helpers shared by several layers (paths, build cache, C compilation)."""
