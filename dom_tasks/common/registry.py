"""A small name -> factory registry shared by the plugin families (perception, controllers).

Built-in plugins register with the :meth:`Registry.register` decorator when their module is imported.
Third-party plugins are discovered through an entry-point group (e.g. ``dom.controllers``): a package
declares ``[project.entry-points."dom.controllers"] my_ctrl = "my_pkg.ctrl:MyController"`` and dom finds it
without being edited. Entry points are loaded lazily, the first time a name is looked up or listed.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from importlib.metadata import entry_points
from typing import Any, Generic, TypeVar

T = TypeVar("T")


class RegistryError(KeyError):
    """An unknown or duplicate plugin name; the message lists the available names."""

    def __str__(self) -> str:  # KeyError would repr() the message
        return str(self.args[0])


class Registry(Generic[T]):
    """Maps plugin names to factories (classes or callables returning a ``T``).

    Args:
        family: human-readable family name used in error messages, e.g. ``"controller"``.
        entry_point_group: the ``importlib.metadata`` entry-point group searched for third-party plugins.
    """

    def __init__(self, family: str, entry_point_group: str):
        self.family = family
        self.entry_point_group = entry_point_group
        self._factories: dict[str, Callable[..., T]] = {}
        self._origins: dict[str, str] = {}
        self._discovered = False

    def register(self, name: str) -> Callable[[Callable[..., T]], Callable[..., T]]:
        """Decorator: register ``factory`` under ``name``. A name already taken raises ``RegistryError``."""

        def decorator(factory: Callable[..., T]) -> Callable[..., T]:
            self._add(name, factory, origin=f"{factory.__module__}.{factory.__qualname__}")
            return factory

        return decorator

    def make(self, spec: str | Mapping[str, Any], **kwargs: Any) -> T:
        """Build a plugin from a name, or from a config mapping with a ``name`` key and keyword arguments.

        Keyword arguments given here override those in the mapping.
        """
        if isinstance(spec, str):
            name, params = spec, {}
        elif isinstance(spec, Mapping):
            if "name" not in spec:
                raise RegistryError(f"{self.family} config has no 'name' key; available: {self.available()}")
            params = {k: v for k, v in spec.items() if k != "name"}
            name = spec["name"]
        else:
            raise TypeError(f"{self.family} spec must be a name or a mapping, got {type(spec).__name__}")
        params.update(kwargs)
        factory = self.get(name)
        try:
            inspect.signature(factory).bind(**params)
        except TypeError as err:
            accepted = [p for p in inspect.signature(factory).parameters if p not in ("args", "kwargs")]
            raise TypeError(f"{self.family} {name!r}: {err}; it accepts: {', '.join(accepted) or '(no options)'}; "
                            f"given: {', '.join(sorted(params))}") from None
        return factory(**params)

    def get(self, name: str) -> Callable[..., T]:
        """The factory registered under ``name``; an unknown name raises ``RegistryError``."""
        self._discover()
        try:
            return self._factories[name]
        except KeyError:
            raise RegistryError(
                f"unknown {self.family} {name!r}; available: {', '.join(self.available()) or '(none)'}"
            ) from None

    def available(self) -> list[str]:
        """Sorted names of all registered and discovered plugins."""
        self._discover()
        return sorted(self._factories)

    def _add(self, name: str, factory: Callable[..., T], origin: str) -> None:
        if name in self._factories:  # both sources named: the one that holds the name and the newcomer
            raise RegistryError(
                f"{self.family} {name!r} is registered twice (again by {origin}), first by {self._origins[name]}; "
                f"taken names: {', '.join(sorted(self._factories))}"
            )
        self._factories[name] = factory
        self._origins[name] = origin

    def _discover(self) -> None:
        if self._discovered:
            return
        self._discovered = True
        for ep in entry_points(group=self.entry_point_group):
            self._add(ep.name, ep.load(), origin=f"entry point {ep.value!r}")
