"""Hydra experiments, command line and reports."""
