"""Where dom's configs live, and the configs installed packages add to its groups.

Installed packages add options to dom's groups without a file copied into dom (docs/plugins.md):

* a package that declares an entry point in the group ``dom.configs`` (``my_pkg = "my_pkg.configs"``, a Python
  package holding group folders: ``my_pkg/configs/controller/my_ctrl.yaml``) has it appended to Hydra's config
  search path as ``pkg://my_pkg.configs``;
* a controller or perception plugin of an entry point (``dom.controllers``, ``dom.perception``) that ships no
  YAML of its name gets one composed from its class's signature (``name`` plus each keyword default; ``???``,
  Hydra's mandatory value, where there is none), stored in Hydra's ConfigStore.

Both happen in :func:`extend_search_path`, which dom's Hydra SearchPathPlugin
(``hydra_plugins/dom_searchpath``) calls before every composition whose search path holds dom's ``configs/``:
``tools/run.py``, the training and collection tools, :func:`~dom_experiments.config.compose.compose_experiment`
and :func:`~dom_experiments.config.compose.group_config` alike. A config that two sources ship (an installed
package's YAML with the path of one of dom's, or of another package's), and a plugin named like one of dom's own
options of its group, are refused naming both.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from importlib.metadata import EntryPoint, entry_points
from importlib.util import find_spec
from pathlib import Path
from typing import Any

from dom_experiments.config.plugin_schema import plain_value, plugin_parameters, store_schemas

CONFIG_DIR = Path(__file__).resolve().parents[2] / "configs"
"""dom's own ``configs/``: the groups ``task/``, ``perception/``, ``controller/`` ... and the top-level
``experiment.yaml`` that composes one of each."""


def group_options(group: str) -> list[str]:
    """Names of the options of a config group, e.g. ``group_options("task")``: dom's own, in ``configs/<group>/``
    (:func:`available_options` adds those of installed packages)."""
    return sorted(p.stem for p in (CONFIG_DIR / group).glob("*.yaml"))


# --- configs of installed packages ---------------------------------------------------------------------------

CONFIGS_ENTRY_POINTS = "dom.configs"
"""The entry-point group through which an installed package ships config options: ``<name> = "<package>"``, an
importable package (a folder with ``__init__.py``) whose subfolders are config groups; appended to Hydra's search
path as ``pkg://<package>``."""
PLUGIN_ENTRY_POINTS = {"controller": "dom.controllers", "perception": "dom.perception"}
"""Config group -> the entry-point group of its plugins (the registries' groups)."""
DOM = "dom"
"""The provider of dom's own ``configs/`` (:attr:`ConfigSource.provider`; Hydra's search path calls it ``main``)."""
MISSING = "???"


class ConfigClashError(ValueError):
    """Two sources ship the same config, or an installed plugin has the name of one of dom's own options."""


@dataclass(frozen=True)
class ConfigSource:
    """A folder of configs: dom's ``configs/`` or one an installed package declares (entry point ``dom.configs``).

    Attributes:
        provider: ``"dom"`` or the declaring distribution's name (Hydra's search-path provider).
        path: the Hydra search-path entry: dom's absolute folder, or ``pkg://<package>``.
        origin: who declared it, for messages.
        root: the folder itself (a ``Path`` or an ``importlib.resources`` Traversable).
    """

    provider: str
    path: str
    origin: str
    root: Any = field(compare=False, repr=False)

    def where(self, config: str) -> str:
        """``config`` (e.g. ``"controller/ppc"``) as this source's file, and who declared it, for messages."""
        return f"{self.path.rstrip('/')}/{config}.yaml ({self.origin})"


@dataclass(frozen=True)
class PluginConfig:
    """A config composed from a YAML-less plugin's signature (:func:`signature_config`).

    Attributes:
        group: ``"controller"`` or ``"perception"``.
        name: the plugin's (entry point's) name, the option's name.
        node: ``{"name": name, <argument>: <default or "???">, ...}``.
        required: the arguments without a default (``???`` in ``node``).
        origin: the entry point, for messages.
        provider: the distribution declaring it.
    """

    group: str
    name: str
    node: dict
    required: tuple[str, ...]
    origin: str
    provider: str


def _distribution(ep: EntryPoint) -> str:
    return ep.dist.name if getattr(ep, "dist", None) is not None else "(unknown distribution)"


def _entry_point(ep: EntryPoint, group: str) -> str:
    return f"entry point {group} {ep.name} = {ep.value!r} of {_distribution(ep)}"


def _yaml_configs(root: Any, prefix: str = "") -> Iterator[str]:
    """Config paths (``group/option``, without ``.yaml``) of every YAML file under ``root``, sorted."""
    for entry in sorted(root.iterdir(), key=lambda e: e.name):
        if entry.is_dir():
            if not entry.name.startswith((".", "__")):  # __pycache__ and hidden folders hold no configs
                yield from _yaml_configs(entry, f"{prefix}{entry.name}/")
        elif entry.name.endswith(".yaml"):
            yield prefix + entry.name.removesuffix(".yaml")


def dom_source() -> ConfigSource:
    """dom's own ``configs/``."""
    return ConfigSource(provider=DOM, path=str(CONFIG_DIR), origin="dom's own", root=CONFIG_DIR)


def installed_sources() -> list[ConfigSource]:
    """The config folders installed packages declare (entry-point group ``dom.configs``), sorted by distribution.

    An entry point naming an attribute (``pkg:obj``) or something that is not an importable regular package raises
    ``ValueError`` naming the entry point."""
    sources = []
    eps = sorted(entry_points(group=CONFIGS_ENTRY_POINTS), key=lambda ep: (_distribution(ep), ep.name))
    for ep in eps:
        declared = _entry_point(ep, CONFIGS_ENTRY_POINTS)
        if ep.attr:
            raise ValueError(f"{declared}: must name a package (e.g. \"my_pkg.configs\"), not an attribute")
        try:
            spec = find_spec(ep.module)
        except ImportError as err:
            raise ValueError(f"{declared}: cannot import {ep.module}: {err}") from None
        if spec is None or spec.submodule_search_locations is None or not (spec.origin or "").endswith(
                "__init__.py"):
            raise ValueError(f"{declared}: {ep.module} is not an importable package (a folder with __init__.py "
                             "whose subfolders are config groups)")
        sources.append(ConfigSource(provider=_distribution(ep), path=f"pkg://{ep.module}", origin=declared,
                                    root=resources.files(ep.module)))
    return sources


def shipped_configs(sources: Sequence[ConfigSource]) -> dict[str, ConfigSource]:
    """Config path (``"controller/ppc"``) -> the source shipping it. A path two sources ship raises
    :class:`ConfigClashError` naming both files (Hydra would silently use the first one on its search path)."""
    owner: dict[str, ConfigSource] = {}
    for source in sources:
        for config in _yaml_configs(source.root):
            if config in owner:
                raise ConfigClashError(f"config {config} is shipped twice: by {owner[config].where(config)} and by "
                                       f"{source.where(config)}; rename the installed one")
            owner[config] = source
    return owner


def signature_config(name: str, factory: Callable[..., Any]) -> tuple[dict, tuple[str, ...]]:
    """The config of plugin ``name`` from ``factory``'s signature, and the arguments it has no default for.

    ``{"name": name}`` plus each keyword argument (:func:`~dom_experiments.config.plugin_schema.plugin_parameters`:
    those it forwards through ``**kwargs`` included) with its default; an argument without one is ``???`` (Hydra's
    mandatory value: a run without it is refused naming the key). An argument whose default a config cannot hold
    (an object) is left out: the plugin keeps that default, and it cannot be set from the command line (ship a YAML
    for it)."""
    node: dict[str, Any] = {"name": name}
    required = []
    for param in plugin_parameters(factory):
        if param.default is param.empty:
            node[param.name] = MISSING
            required.append(param.name)
            continue
        ok, value = plain_value(param.default)
        if ok:
            node[param.name] = value
    return node, tuple(required)


def plugin_configs(shipped: Mapping[str, ConfigSource]) -> list[PluginConfig]:
    """A :class:`PluginConfig` for each entry-point plugin (``dom.controllers``, ``dom.perception``) whose option
    (``<group>/<name>``) no installed package ships as YAML.

    Refused with :class:`ConfigClashError`, naming both: a plugin whose name is one of dom's own options of its
    group (``controller=<name>`` would select dom's YAML, not the plugin), and a name two entry points declare."""
    made: list[PluginConfig] = []
    seen: dict[str, str] = {}
    for group, ep_group in PLUGIN_ENTRY_POINTS.items():
        for ep in sorted(entry_points(group=ep_group), key=lambda ep: (ep.name, _distribution(ep))):
            config, origin = f"{group}/{ep.name}", _entry_point(ep, ep_group)
            source = shipped.get(config)
            if source is not None and source.provider == DOM:
                raise ConfigClashError(f"{group} plugin {ep.name!r} ({origin}) has the name of dom's own option "
                                       f"{source.where(config)}; rename the entry point")
            if config in seen:
                raise ConfigClashError(f"{group} plugin {ep.name!r} is declared twice: by {seen[config]} and by "
                                       f"{origin}")
            seen[config] = origin
            if source is None:
                node, required = signature_config(ep.name, ep.load())
                made.append(PluginConfig(group, ep.name, node, required, origin, _distribution(ep)))
    return made


@cache
def discover() -> tuple[tuple[ConfigSource, ...], dict[str, ConfigSource], tuple[PluginConfig, ...]]:
    """Installed packages' config folders, every shipped config (dom's included) by path, and the signature configs
    of YAML-less plugins; looked up once per process, like the registries' entry points (a clash raises each time
    it is asked)."""
    sources = installed_sources()
    shipped = shipped_configs([dom_source(), *sources])
    return tuple(sources), shipped, tuple(plugin_configs(shipped))


def extend_search_path(search_path: Any) -> None:
    """What dom's Hydra SearchPathPlugin does before a composition over dom's configs: append each installed
    package's config folder to ``search_path`` (a ``hydra.core.config_search_path.ConfigSearchPath``) after dom's
    own, and store the configs of YAML-less entry-point plugins in Hydra's ConfigStore (searched last). Clashes
    raise :class:`ConfigClashError` (see :func:`shipped_configs`, :func:`plugin_configs`)."""
    from hydra.core.config_store import ConfigStore

    import control_plugins
    import perception

    sources, _, made = discover()
    for source in sources:
        search_path.append(provider=source.provider, path=source.path)
    store_schemas("controller", {name: control_plugins.CONTROLLERS.get(name) for name in control_plugins.available()})
    store_schemas("perception", {name: perception.EXTRACTORS.get(name) for name in perception.available()})
    store = ConfigStore.instance()
    for plugin in made:
        store.store(group=plugin.group, name=plugin.name, node=plugin.node, provider=plugin.provider)


def available_options(group: str) -> list[str]:
    """Every option of ``group``: dom's own (:func:`group_options`), installed packages' YAML, and those composed
    from YAML-less entry-point plugins."""
    _, shipped, made = discover()
    options = {config.removeprefix(f"{group}/") for config in shipped if config.rpartition("/")[0] == group}
    return sorted(options | {plugin.name for plugin in made if plugin.group == group})
