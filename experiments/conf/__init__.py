"""Hydra configs of the supportless app (a package so that Hydra finds them as pkg://supportless.experiments.conf)."""
