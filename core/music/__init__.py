"""Decoding songs, their beat and bar grid, and per-bar musical features."""
