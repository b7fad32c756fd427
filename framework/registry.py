"""Small, strict name -> factory registries with entry-point plugins.

``ENERGIES`` and ``OPTIMIZERS`` are the two registries. Every factory, the
built-ins included, is found through the entry-point groups
``supportless.energies`` and ``supportless.optimizers`` (supportless's own
pyproject.toml lists its built-ins there, like any plugin); the objects are
loaded the first time a name is looked up or listed. The decorator adds a
factory's metadata (``kind=...``) when its module is imported.
"""

from __future__ import annotations

from importlib import metadata
from typing import Any, Callable, Generic, Iterator, TypeVar

from .errors import ConfigError

F = TypeVar("F", bound=Callable[..., Any])


class Registry(Generic[F]):
    """Maps a name to a factory; duplicates and unknown names are errors."""

    def __init__(
        self,
        kind: str,
        entry_point_group: str,
        plural: str | None = None,
    ):
        self.kind = kind
        self.plural = plural or f"{kind}s"
        self.entry_point_group = entry_point_group
        self._factories: dict[str, F] = {}
        self._metadata: dict[str, dict[str, Any]] = {}
        self._loaded = False
        self._load_error: Exception | None = None

    def register(self, name: str, **info: Any) -> Callable[[F], F]:
        """Decorator: ``@ENERGIES.register("overhang")``."""

        def decorate(factory: F) -> F:
            self.add(name, factory, **info)
            return factory

        return decorate

    def add(self, name: str, factory: F, **info: Any) -> None:
        if not isinstance(name, str) or not name:
            raise ValueError(f"{self.kind} name must be a non-empty string, got {name!r}")
        existing = self._factories.get(name)
        if existing is not None and existing is not factory:
            raise ValueError(
                f"{self.kind} {name!r} is already registered by "
                f"{existing.__module__}.{getattr(existing, '__qualname__', existing)}; choose another name"
            )
        self._factories[name] = factory
        # The same factory again (its entry point after its decorator) keeps the metadata it came with.
        if info or name not in self._metadata:
            self._metadata[name] = dict(info)

    def _load(self) -> None:
        if self._load_error is not None:
            # A failed load is not retried piecemeal (a half-imported module would
            # register twice): every lookup raises the same error until reload().
            raise self._load_error
        if self._loaded:
            return
        # Set first so that a module which looks a name up while it registers does not recurse.
        self._loaded = True
        try:
            for entry_point in metadata.entry_points(group=self.entry_point_group):
                self._load_plugin(entry_point)
        except Exception as error:
            self._load_error = error
            raise

    def _load_plugin(self, entry_point) -> None:
        """One installed plugin's entry point; its failures are the user's to fix, in one line."""
        where = f"{entry_point.name} = {entry_point.value} (group {self.entry_point_group})"
        try:
            obj = entry_point.load()
        except Exception as err:
            raise ConfigError(
                f"the plugin entry point {where} cannot be loaded ({type(err).__name__}: {' '.join(str(err).split())})",
                "install what the plugin needs, or uninstall it",
            ) from None
        # An entry point may name a factory (registered under the entry point's
        # name; a name taken by another factory is an error, never a silent skip)
        # or a module that registers itself on import.
        if callable(obj):
            try:
                self.add(entry_point.name, obj)
            except ValueError as err:
                raise ConfigError(
                    f"the plugin entry point {where} clashes: {err}",
                    "rename the entry point in the plugin, or uninstall one of the two",
                ) from None

    def reload(self) -> None:
        """Scan entry points again (after installing a plugin at run time)."""
        self._loaded = False
        self._load_error = None
        self._load()

    def get(self, name: str) -> F:
        self._load()
        try:
            return self._factories[name]
        except KeyError:
            known = ", ".join(sorted(self._factories)) or "none"
            raise ConfigError(
                f"unknown {self.kind} {name!r}; known {self.plural}: {known}",
                f"use one of the known names or install the plugin that provides {name!r}",
            ) from None

    def info(self, name: str) -> dict[str, Any]:
        self.get(name)
        return dict(self._metadata[name])

    def create(self, name: str, *args: Any, **kwargs: Any) -> Any:
        return self.get(name)(*args, **kwargs)

    def names(self) -> list[str]:
        self._load()
        return sorted(self._factories)

    def __contains__(self, name: object) -> bool:
        self._load()
        return name in self._factories

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())


ENERGIES: Registry = Registry("energy", "supportless.energies", plural="energies")
OPTIMIZERS: Registry = Registry("optimizer", "supportless.optimizers")
