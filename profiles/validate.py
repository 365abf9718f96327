"""Build frozen dataclasses from parsed TOML or JSON, with one-line errors. Standard library only.

Used for profiles and for model contracts. Errors name the source, the dotted key and the problem;
an unknown key suggests the nearest valid one.
"""

import dataclasses
import difflib
import types
import typing
from typing import Any, Literal, TypeVar, get_args, get_origin, get_type_hints

T = TypeVar("T")


def build_dataclass(cls: type[T], data: Any, source: str, error: type[ValueError], where: str = "") -> T:
    label = where or "the top level"
    if not isinstance(data, dict):
        raise error(f"{source}: {label} must be a table, got {type(data).__name__}")
    hints = get_type_hints(cls)
    known = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    for key in data:
        if key not in known:
            near = difflib.get_close_matches(key, known, n=1)
            hint = f"; did you mean {_dotted(where, near[0])!r}?" if near else f"; valid keys: {', '.join(known)}"
            raise error(f"{source}: unknown key {_dotted(where, key)!r}{hint}")
    values = {}
    for name, field in known.items():
        key = _dotted(where, name)
        if name not in data:
            if field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING:
                raise error(f"{source}: missing key {key!r}")
            continue
        values[name] = _coerce(hints[name], data[name], source, error, key)
    return cls(**values)


def build_value(hint: Any, data: Any, source: str, error: type[ValueError], where: str = "") -> Any:
    """Like build_dataclass, for any supported type hint: a union of dataclasses picks one by `kind`."""
    return _coerce(hint, data, source, error, where)


def _coerce(hint: Any, value: Any, source: str, error: type[ValueError], key: str) -> Any:
    origin = get_origin(hint)
    if origin in (types.UnionType, typing.Union):
        variants = get_args(hint)
        if all(dataclasses.is_dataclass(v) for v in variants):
            return build_dataclass(_pick_variant(variants, value, source, error, key), value, source, error, key)
        for variant in variants:
            if variant is type(None) and value is None:
                return None
            if variant is not type(None) and _matches(variant, value):
                return _coerce(variant, value, source, error, key)
        names = " or ".join("null" if v is type(None) else v.__name__ for v in variants)
        raise error(f"{source}: {key} must be {names}, got {type(value).__name__} {value!r}")
    if dataclasses.is_dataclass(hint):
        return build_dataclass(hint, value, source, error, key)  # type: ignore[arg-type]
    if origin is Literal:
        if value not in get_args(hint):
            raise error(f"{source}: {key} must be one of {list(get_args(hint))}, got {value!r}")
        return value
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise error(f"{source}: {key} must be an array, got {type(value).__name__}")
        item = get_args(hint)[0]
        return tuple(_coerce(item, v, source, error, f"{key}[{i}]") for i, v in enumerate(value))
    if origin is dict:
        if not isinstance(value, dict):
            raise error(f"{source}: {key} must be a table, got {type(value).__name__}")
        return value
    if not _matches(hint, value):
        raise error(f"{source}: {key} must be {hint.__name__}, got {type(value).__name__} {value!r}")
    return float(value) if hint is float else value


def _matches(hint: type, value: Any) -> bool:
    if hint is float:
        return isinstance(value, int | float) and not isinstance(value, bool)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, hint)


def _pick_variant(variants: tuple[type, ...], value: Any, source: str, error: type[ValueError], key: str) -> type:
    kinds = {get_args(get_type_hints(v)["kind"])[0]: v for v in variants}
    kind = value.get("kind") if isinstance(value, dict) else None
    if not isinstance(kind, str) or kind not in kinds:  # a list or table would not even hash
        raise error(f"{source}: {_dotted(key, 'kind')} must be one of {sorted(kinds)}, got {kind!r}")
    return kinds[kind]


def _dotted(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key
