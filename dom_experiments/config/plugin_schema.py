"""Typed config schemas built from plugins' signatures: a default lives once, in the plugin's signature.

:func:`plugin_schema` turns a plugin factory into a dataclass (an OmegaConf structured config) with one field per
keyword argument, typed by its annotation and defaulting to its default. Stored in Hydra's ConfigStore as
``schema/<group>/<plugin>`` (:func:`store_schemas`, run by dom's SearchPathPlugin before every composition), it is
the base of the plugin's YAML (``defaults: [/schema/controller/ppc@_here_, _self_]``), which then holds only what
differs. At composition, a value of the wrong type (``controller.k1=fast``) or a key the plugin does not take
(``controller.nope=1``) is refused naming the key, the value and the type.

Where a plugin takes ``**kwargs``, the arguments of what receives them are its too: the callables in its
``forwarded_options`` class attribute, else the next base class's ``__init__`` (``super().__init__(**kwargs)``).
An annotation OmegaConf cannot check (a union, a mapping) is typed ``Any``; an argument whose default a config
cannot hold (an object) is left out, and the plugin keeps it.
"""

from __future__ import annotations

import dataclasses
import inspect
import typing
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any, Optional

SCHEMA_GROUP = "schema"
"""ConfigStore group of the schemas: ``schema/<plugin group>/<plugin name>``."""
_CHECKED = (bool, int, float, str)


def plain_value(value: Any) -> tuple[bool, Any]:
    """``(True, value as a config value)`` for None, bool, int, float, str and lists/tuples/str-keyed dicts of
    them; ``(False, None)`` for anything else."""
    if value is None or isinstance(value, bool | int | float | str):
        return True, value
    if isinstance(value, list | tuple):
        items = [plain_value(v) for v in value]
        return all(ok for ok, _ in items), [v for _, v in items]
    if isinstance(value, Mapping) and all(isinstance(k, str) for k in value):
        items = {k: plain_value(v) for k, v in value.items()}
        return all(ok for ok, _ in items.values()), {k: v for k, (_, v) in items.items()}
    return False, None


def plugin_parameters(factory: Callable[..., Any]) -> list[inspect.Parameter]:
    """The keyword arguments ``factory`` takes, those it forwards through ``**kwargs`` included (see the module);
    ``self``, ``name`` and ``*args`` are left out."""
    return [parameter for parameter, _ in _declared_parameters(factory)]


def _declared_parameters(factory: Callable[..., Any], skipped: tuple[str, ...] = ("self", "name")
                         ) -> list[tuple[inspect.Parameter, Callable[..., Any]]]:
    """:func:`plugin_parameters`, each with the function that declares it (whose annotations type it); the
    ``skipped`` names left out (a plugin's ``name`` is its registry's)."""
    owner = next(vars(c)["__init__"] for c in factory.__mro__ if "__init__" in vars(c)) if inspect.isclass(factory) \
        else factory  # a class's arguments are its nearest __init__'s
    signature = inspect.signature(owner)
    found = [(p, owner) for p in signature.parameters.values()
             if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD) and p.name not in skipped]
    if not any(p.kind == p.VAR_KEYWORD for p in signature.parameters.values()):
        return found
    names = {p.name for p, _ in found}
    for target in _receivers(factory):
        for parameter, declared_by in _declared_parameters(target, skipped):
            if parameter.name not in names:
                found.append((parameter, declared_by))
                names.add(parameter.name)
    return found


def _receivers(factory: Callable[..., Any]) -> Iterator[Callable[..., Any]]:
    """What receives ``factory``'s ``**kwargs``: its ``forwarded_options``, else its next base class with an
    ``__init__``."""
    forwarded = getattr(factory, "forwarded_options", None)
    if forwarded is not None:
        yield from forwarded
    elif inspect.isclass(factory):
        base = next((b for b in factory.__mro__[1:] if "__init__" in vars(b)), object)
        if base is not object:
            yield base


def plugin_schema(name: str, factory: Callable[..., Any]) -> type:
    """A dataclass with ``name`` (fixed to ``name``) and one field per argument of :func:`plugin_parameters`,
    typed by its annotation (:func:`_field_type`) and defaulting to its default (an argument without one is
    Hydra's mandatory ``???``)."""
    return signature_schema(f"{getattr(factory, '__name__', name)}Schema", factory, fixed={"name": name})


def signature_schema(schema_name: str, *factories: Callable[..., Any], fixed: Mapping[str, str] | None = None,
                     only: Sequence[str] | None = None, leave_out: Sequence[str] = ()) -> type:
    """A dataclass ``schema_name`` with the string fields ``fixed`` (name -> default) first, then one field per
    argument of each of ``factories`` in turn (:func:`plugin_parameters`; a name an earlier factory has is kept
    once), typed by its annotation and defaulting to its default (``???`` where there is none): the schema of
    a config node that several signatures read (a tool's node: ``study`` is a :class:`StudySpec` and its
    execution options). ``only`` keeps just those arguments, ``leave_out`` drops these."""
    fields = [(key, str, dataclasses.field(default=value)) for key, value in (fixed or {}).items()]
    names = {key for key, _, _ in fields}
    for factory in factories:
        for parameter, owner in _declared_parameters(factory, skipped=("self",)):
            if parameter.name in names or parameter.name in leave_out or (only is not None and
                                                                         parameter.name not in only):
                continue
            names.add(parameter.name)
            typed = _field_type(owner, parameter)
            if parameter.default is parameter.empty:
                fields.append((parameter.name, typed, dataclasses.field(default="???")))
                continue
            holdable, value = plain_value(parameter.default)
            if not holdable:
                continue
            default = (dataclasses.field(default_factory=lambda v=value: v) if isinstance(value, list | dict)
                       else dataclasses.field(default=value))
            fields.append((parameter.name, typed, default))
    return dataclasses.make_dataclass(schema_name, fields)


_UnionType = type(int | None)


def _field_type(owner: Callable[..., Any], parameter: inspect.Parameter) -> Any:
    """``bool``, ``int``, ``float``, ``str`` or ``Optional`` of one of them, as ``owner`` annotates ``parameter``;
    ``Any`` otherwise (or when the annotations do not evaluate)."""
    try:
        annotation = typing.get_type_hints(owner).get(parameter.name, Any)
    except Exception:  # an annotation that does not evaluate here: untyped
        return Any
    if annotation in _CHECKED:
        return annotation
    options = typing.get_args(annotation) if typing.get_origin(annotation) in (typing.Union, _UnionType) else ()
    if len(options) == 2 and type(None) in options:
        other = next(o for o in options if o is not type(None))
        return Optional[other] if other in _CHECKED else Any  # noqa: UP045  (OmegaConf reads typing.Optional)
    return Any


def store_schemas(group: str, factories: dict[str, Callable[..., Any]], provider: str = "dom") -> None:
    """Store :func:`plugin_schema` of each ``factories`` entry (plugin name -> factory) in Hydra's ConfigStore as
    ``schema/<group>/<name>``."""
    from hydra.core.config_store import ConfigStore

    store = ConfigStore.instance()
    for name, factory in factories.items():
        store.store(group=f"{SCHEMA_GROUP}/{group}", name=name, node=plugin_schema(name, factory), provider=provider)


def schema_defaults(name: str, factory: Callable[..., Any]) -> dict[str, Any]:
    """The defaults of :func:`plugin_schema` as a plain dict (``name`` included; ``???`` where there is none)."""
    schema = plugin_schema(name, factory)
    return {f.name: (f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default)
            for f in dataclasses.fields(schema)}


def unknown_keys(cfg: Mapping[str, Any], schema: type, prefix: str = "") -> list[tuple[str, tuple[str, ...]]]:
    """``(full key, the keys allowed beside it)`` for each key of ``cfg`` (a plain mapping) that ``schema`` (a
    dataclass) does not declare, looking into fields typed by a dataclass or ``dict[str, <dataclass>]``.

    Hydra refuses ``key=value`` for an undeclared key at composition, but an append (``+key=value``) goes into a
    typed node unchecked, and the root of a config is never typed (Hydra's own ``hydra`` node lives there): the
    door runs this (:func:`refuse_unknown_keys`)."""
    hints = typing.get_type_hints(schema)
    found: list[tuple[str, tuple[str, ...]]] = []
    for key, value in cfg.items():
        if key not in hints:
            found.append((f"{prefix}{key}", tuple(hints)))
            continue
        typed = hints[key]
        if dataclasses.is_dataclass(typed) and isinstance(value, Mapping):
            found += unknown_keys(value, typed, f"{prefix}{key}.")
        elif typing.get_origin(typed) is dict and dataclasses.is_dataclass(typing.get_args(typed)[1]) \
                and isinstance(value, Mapping):
            for name, item in value.items():
                if isinstance(item, Mapping):
                    found += unknown_keys(item, typing.get_args(typed)[1], f"{prefix}{key}.{name}.")
    return found


def refuse_unknown_keys(cfg: Mapping[str, Any], schema: type, what: str, ignored: tuple[str, ...] = ("hydra",)
                        ) -> None:
    """``ValueError`` naming each key of ``cfg`` (``ignored`` top-level keys aside) that ``schema`` does not declare
    (:func:`unknown_keys`) and the keys allowed beside it; ``what`` names the config (``"the experiment"``)."""
    unknown = unknown_keys({k: v for k, v in cfg.items() if k not in ignored}, schema)
    if unknown:
        raise ValueError(f"{what} has no key " + "; no key ".join(
            f"{key} (it takes {', '.join(allowed)})" for key, allowed in unknown))
