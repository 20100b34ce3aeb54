"""Experiments on the simulated robot: catch trials (paper Fig. 5, 7, 8)."""
