"""Hydra hooks of the app: the callback that validates a sweep's first job before anything is launched."""

from __future__ import annotations

from typing import Any

from omegaconf import DictConfig

from supportless.framework.errors import SupportlessError


class SweepRefused(BaseException):
    """A sweep's first job failed validation; ``error`` is the SupportlessError.

    A BaseException because Hydra turns an Exception raised by a callback
    into a warning and carries on launching.
    """

    def __init__(self, error: SupportlessError):
        super().__init__(str(error))
        self.error = error


class CheckFirstJob:
    """Hydra callback: before a sweep launches (perhaps dozens of cluster jobs),
    compose its first job's configuration and validate it.

    A bad value that every job shares (``-m budget=0 seed=0,1,2``) then fails
    in one line before anything is submitted (:class:`SweepRefused`); values
    that only some jobs take are still checked by each job itself.
    """

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        from hydra import compose
        from hydra.core.override_parser.overrides_parser import OverridesParser

        # The basic sweeper's order: the preset's sweeper.params, then the command line.
        params = [f"{k}={v}" for k, v in (config.hydra.sweeper.get("params") or {}).items()]
        task = [str(o) for o in config.hydra.overrides.task]
        first = []
        for override in OverridesParser.create().parse_overrides(params + task):
            if override.is_sweep_override():
                first.append(f"{override.get_key_element()}={next(iter(override.sweep_string_iterator()))}")
            else:
                first.append(override.input_line)
        cfg = compose(config_name=kwargs.get("config_name") or "config", overrides=first)
        from supportless.experiments.config_errors import in_config_terms
        from supportless.experiments.validate import validate

        try:
            validate(cfg)
        except SupportlessError as error:
            err = in_config_terms(error)
            raise SweepRefused(type(err)(f"{err.problem} (in the sweep's first job; nothing was launched)", err.fix)) from None

    # Hydra calls these on every callback object.
    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        return None

    def on_run_end(self, config: DictConfig, **kwargs: Any) -> None:
        return None

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        return None

    def on_job_start(self, config: DictConfig, **kwargs: Any) -> None:
        return None

    def on_job_end(self, config: DictConfig, job_return: Any, **kwargs: Any) -> None:
        return None
