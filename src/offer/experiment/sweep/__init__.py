"""Sweeps: a grid of cells, each an ordinary results directory, run locally or on Ray, and one
comparison over them."""
