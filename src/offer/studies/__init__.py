"""Studies of the paper and beyond it: the reproduction and its claims, the helicopter, the
forgetting detector, the benchmark and the NumPy reference. Not needed to use OFFER."""
