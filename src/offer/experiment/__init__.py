"""Experiment tooling: results directories (training and saving them, checkpoints, saved
policies, plots, statistics, provenance) and sweeps over them. No argument parsing."""
