"""One way to validate parameters: rules beside the fields, one message format.

Every parameter and config class of the package is a frozen dataclass that inherits
:class:`Validated`. A field's type comes from its annotation (``int``, ``float``, ``bool``,
``str``, ``tuple`` of numbers, or another dataclass) and its range from :func:`param`::

    @dataclass(frozen=True)
    class ParallaxParams(Validated):
        n: int = param(90, ge=3)              # N
        gain_step: float = param(0.05, gt=0)  # G_{i+1} - G_i

Construction checks every field before anything else runs:

* a wrong type raises :class:`ParamTypeError` (a ``TypeError`` and a ``ValueError``), a bad
  value :class:`ParamError` (a ``ValueError``);
* every message reads ``"{Class}.{field} must be ..., got {value!r}"``;
* booleans are never numbers, numbers are finite unless ``finite=False``;
* numbers are stored as ``float`` (``int`` fields as ``int``) and sequences as tuples, so
  that two equal configs compare, hash and serialise equally.

Rules that tie fields together go in the class's ``_check()`` method, called after the
fields are checked. :func:`from_dict` builds a dataclass (nested ones included) from plain
data such as a TOML table, naming the source, the key and the value of anything wrong;
:func:`to_dict` is its inverse. ``docs/contributing.md`` says why this helper and not attrs
or pydantic.

A class may move a field into a nested table and keep the old key readable for a release:
its class attribute ``renamed`` maps the old key to the new dotted one
(``{"delta_v_th": "plasticity.delta_v_th"}``). :func:`from_dict`, :func:`replace` and a
constructor wrapped by :func:`renamed` then take the old key with a ``FutureWarning``
naming both, and refuse the two given at once.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import typing
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = [
    "ParamError",
    "ParamTypeError",
    "Validated",
    "param",
    "from_dict",
    "to_dict",
    "check_number",
    "check_int",
    "check_bool",
    "from_dict_strict",
    "renamed",
    "replace",
    "upgrade",
]


class ParamError(ValueError):
    """A parameter with a bad value; the message names the class, the field and the value."""


class ParamTypeError(ParamError, TypeError):
    """A parameter of the wrong type (also a ``ValueError``, as before version 0.2)."""


_RULES = "cx_bodysize.rules"


def param(
    default: Any = dataclasses.MISSING,
    *,
    default_factory: Any = dataclasses.MISSING,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    choices: tuple | None = None,
    finite: bool = True,
    min_items: int = 0,
    increasing: bool = False,
) -> Any:
    """A dataclass field with its range.

    Parameters
    ----------
    default, default_factory
        As :func:`dataclasses.field`.
    gt, ge, lt, le : float, optional
        Bounds (greater than, at least, less than, at most); for a sequence, of each item.
    choices : tuple, optional
        The allowed values (for ``str`` fields).
    finite : bool
        Reject inf and NaN (numbers and sequence items).
    min_items : int
        Fewest items of a sequence field.
    increasing : bool
        A sequence field must be strictly increasing.
    """
    rules = {
        "gt": gt,
        "ge": ge,
        "lt": lt,
        "le": le,
        "choices": choices,
        "finite": finite,
        "min_items": min_items,
        "increasing": increasing,
    }
    return dataclasses.field(
        default=default, default_factory=default_factory, metadata={_RULES: rules}
    )


def _is_number(v: Any) -> bool:
    return not isinstance(v, bool | np.bool_) and isinstance(
        v, int | float | np.integer | np.floating
    )


def _is_int(v: Any) -> bool:
    return not isinstance(v, bool | np.bool_) and isinstance(v, int | np.integer)


def _bounds_text(rules: Mapping) -> str:
    parts = []
    for key, op in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
        if rules.get(key) is not None:
            parts.append(f"{op} {rules[key]!r}")
    return " and ".join(parts)


def _in_bounds(x: float, rules: Mapping) -> bool:
    r = rules
    return not (
        (r.get("gt") is not None and not x > r["gt"])
        or (r.get("ge") is not None and not x >= r["ge"])
        or (r.get("lt") is not None and not x < r["lt"])
        or (r.get("le") is not None and not x <= r["le"])
    )


def check_number(
    owner: str,
    name: str,
    value: Any,
    *,
    integer: bool = False,
    finite: bool = True,
    **bounds: float | None,
) -> float | int:
    """Check one number and return it as ``float`` (or ``int``); raise with a clear message.

    ``owner`` and ``name`` name it in the message (``"CatchScene.ball_distance_m"``, or an
    empty owner for a function argument); ``bounds`` are ``gt``, ``ge``, ``lt``, ``le``.
    """
    label = f"{owner}.{name}" if owner else name
    kind = "an integer" if integer else "a number"
    if not (_is_int(value) if integer else _is_number(value)):
        raise ParamTypeError(f"{label} must be {kind}, got {value!r}")
    x = int(value) if integer else float(value)
    if finite and not integer and not math.isfinite(x):
        raise ParamError(f"{label} must be finite, got {value!r}")
    if not _in_bounds(x, bounds):
        raise ParamError(f"{label} must be {_bounds_text(bounds)}, got {value!r}")
    return x


def check_int(owner: str, name: str, value: Any, **bounds: float | None) -> int:
    """:func:`check_number` for integers."""
    return int(check_number(owner, name, value, integer=True, **bounds))


def check_bool(owner: str, name: str, value: Any, *, none: bool = False) -> bool | None:
    """Check a flag: ``True`` or ``False`` (``numpy.bool_`` too), or ``None`` if ``none``.

    No truthiness: ``"no"``, ``0`` or ``1`` are refused with :class:`ParamTypeError`
    (a ``TypeError``), naming ``owner.name`` and the value. Returns a plain ``bool`` (or
    None).
    """
    if none and value is None:
        return None
    if not isinstance(value, bool | np.bool_):
        label = f"{owner}.{name}" if owner else name
        allowed = "True, False or None" if none else "True or False"
        raise ParamTypeError(f"{label} must be {allowed}, got {value!r}")
    return bool(value)


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _kind(hint: Any) -> tuple[str, Any]:
    """What a field's annotation asks for: ("int" | "float" | "bool" | "str" | "seq" |
    "dataclass" | "any", detail)."""
    if hint is bool:
        return "bool", None
    if hint is int:
        return "int", None
    if hint is float:
        return "float", None
    if hint is str:
        return "str", None
    origin = typing.get_origin(hint)
    if hint is tuple or origin is tuple:
        return "seq", None
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        return "dataclass", hint
    return "any", None


def _check_field(cls_name: str, f: dataclasses.Field, hint: Any, value: Any) -> Any:
    rules = f.metadata.get(_RULES, {})
    label = f"{cls_name}.{f.name}"
    kind, detail = _kind(hint)
    if kind == "bool":
        if not isinstance(value, bool | np.bool_):
            raise ParamTypeError(f"{label} must be True or False, got {value!r}")
        return bool(value)
    if kind in ("int", "float"):
        bounds = {k: rules.get(k) for k in ("gt", "ge", "lt", "le")}
        return check_number(
            cls_name,
            f.name,
            value,
            integer=kind == "int",
            finite=rules.get("finite", True),
            **bounds,
        )
    if kind == "str":
        if not isinstance(value, str):
            raise ParamTypeError(f"{label} must be a string, got {value!r}")
        choices = rules.get("choices")
        if choices is not None and value not in choices:
            raise ParamError(f"{label} must be one of {list(choices)}, got {value!r}")
        return value
    if kind == "seq":
        if isinstance(value, str | bytes | Mapping) or not hasattr(value, "__iter__"):
            raise ParamTypeError(f"{label} must be a sequence of numbers, got {value!r}")
        items = tuple(value)
        bounds = {k: rules.get(k) for k in ("gt", "ge", "lt", "le")}
        out = []
        for i, item in enumerate(items):
            if not _is_number(item):
                raise ParamTypeError(
                    f"{label} must be a sequence of numbers, got {value!r} (item {i}: {item!r})"
                )
            x = float(item)
            if rules.get("finite", True) and not math.isfinite(x):
                raise ParamError(f"{label} must hold finite numbers, got {value!r}")
            if not _in_bounds(x, bounds):
                raise ParamError(f"{label} must hold numbers {_bounds_text(bounds)}, got {value!r}")
            out.append(x)
        if len(out) < rules.get("min_items", 0):
            raise ParamError(
                f"{label} must hold at least {rules['min_items']} numbers, got {value!r}"
            )
        if rules.get("increasing") and any(b <= a for a, b in zip(out, out[1:], strict=False)):
            raise ParamError(f"{label} must be strictly increasing, got {value!r}")
        return tuple(out)
    if kind == "dataclass":
        if not isinstance(value, detail):
            raise ParamTypeError(f"{label} must be a {detail.__name__}, got {value!r}")
        return value
    return value


class Validated:
    """Mixin of the package's frozen parameter dataclasses: checks every field on construction.

    Subclasses add cross-field rules in ``_check(self)`` (raise :class:`ParamError`).
    """

    def __post_init__(self) -> None:
        cls = type(self)
        hints = _hints(cls)
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            checked = _check_field(cls.__name__, f, hints.get(f.name), value)
            if checked is not value:
                object.__setattr__(self, f.name, checked)
        self._check()

    def _check(self) -> None:
        """Rules that tie fields together (none by default)."""

    def fail(self, message: str) -> ParamError:
        """A :class:`ParamError` prefixed with the class name, for ``_check``."""
        return ParamError(f"{type(self).__name__} {message}")


def to_dict(obj: Any) -> dict[str, Any]:
    """A dataclass (nested ones included) as plain data: dicts, lists, numbers, strings."""

    def plain(v: Any) -> Any:
        if dataclasses.is_dataclass(v) and not isinstance(v, type):
            return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, tuple | list):
            return [plain(x) for x in v]
        if isinstance(v, np.generic):
            return v.item()
        return v

    return plain(obj)


def from_dict(cls: type, data: Mapping[str, Any], *, source: str = "", prefix: str = "") -> Any:
    """Build the dataclass ``cls`` from plain data (a TOML table), nested dataclasses too.

    Parameters
    ----------
    cls : dataclass type
    data : mapping
        Field values by name; missing fields take their defaults.
    source : str
        Where the data came from (a file name), to start every error message with.
    prefix : str
        The dotted key of ``data`` inside its source (for nested tables).

    Raises
    ------
    ParamError
        For an unknown key (naming the valid ones), a wrong type or a bad value, naming the
        source, the key and the value.
    """
    where = f"{source}: " if source else ""
    if not isinstance(data, Mapping):
        raise ParamTypeError(
            f"{where}{prefix or cls.__name__} must be a table of fields, got {data!r}"
        )
    data = upgrade(cls, data, source=source, prefix=prefix)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        key = f"{prefix}{unknown[0]}"
        raise ParamError(
            f"{where}unknown key {key!r} for {cls.__name__}; valid keys: {', '.join(sorted(fields))}"
        )
    hints = _hints(cls)
    kwargs = {}
    for name, value in data.items():
        kind, detail = _kind(hints.get(name))
        if kind == "dataclass" and isinstance(value, Mapping):
            # A partial table keeps the field's own defaults (a config's default_factory
            # may differ from the nested class's defaults), not the class's.
            default = _field_default(fields[name])
            if isinstance(default, detail):
                value = {**to_dict(default), **value}
            value = from_dict(detail, value, source=source, prefix=f"{prefix}{name}.")
        kwargs[name] = value
    try:
        return cls(**kwargs)
    except ParamError as exc:
        message = str(exc)
        field = next((n for n in kwargs if f"{cls.__name__}.{n} " in message), None)
        key = (
            f" (key {prefix}{field!s})" if field else (f" (table {prefix[:-1]})" if prefix else "")
        )
        raise type(exc)(f"{where}{message}{key}") from None
    except TypeError as exc:  # a constructor that is not Validated
        raise ParamTypeError(f"{where}{cls.__name__}: {exc}") from None


def _missing_keys(cls: type, data: Mapping[str, Any], prefix: str) -> list[str]:
    """The dotted keys of ``cls``'s fields that ``data`` lacks, nested dataclasses too."""
    hints = _hints(cls)
    missing = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        if f.name not in data:
            missing.append(f"{prefix}{f.name}")
            continue
        kind, detail = _kind(hints.get(f.name))
        if kind == "dataclass" and isinstance(data[f.name], Mapping):
            missing += _missing_keys(detail, data[f.name], f"{prefix}{f.name}.")
    return missing


def from_dict_strict(
    cls: type, data: Mapping[str, Any], *, source: str = "", prefix: str = ""
) -> Any:
    """:func:`from_dict` for files that must be complete: every field given, none defaulted.

    A saved model must say every value it was made with, so that a missing key is an error
    rather than a default that may not be the one it was saved with.

    Raises
    ------
    ParamError
        For a missing key (naming the source, the dotted key and the valid keys), and for
        everything :func:`from_dict` refuses.
    """
    where = f"{source}: " if source else ""
    if isinstance(data, Mapping):
        missing = _missing_keys(cls, data, prefix)
        if missing:
            owner = cls
            for part in missing[0][len(prefix) :].split(".")[:-1]:
                owner = _kind(_hints(owner).get(part))[1]
            valid = sorted(f.name for f in dataclasses.fields(owner) if f.init)
            raise ParamError(
                f"{where}missing key {missing[0]!r} for {owner.__name__}; "
                f"a complete table has: {', '.join(valid)}"
            )
    return from_dict(cls, data, source=source, prefix=prefix)


def replace(obj: Any, changes: Mapping[str, Any], *, source: str = "") -> Any:
    """A copy of dataclass ``obj`` with dotted keys changed (``"fly.speed_cv": 0.2``), checked."""
    data = to_dict(obj)
    renames = getattr(type(obj), "renamed", None) or {}
    for key, value in changes.items():
        if key in renames:
            _warn_renamed(type(obj), key, renames[key], source, stacklevel=3)
            key = renames[key]
        node = data
        parts = key.split(".")
        for part in parts[:-1]:
            if not isinstance(node.get(part), dict):
                raise ParamError(
                    f"{source + ': ' if source else ''}unknown key {key!r} for {type(obj).__name__}"
                )
            node = node[part]
        node[parts[-1]] = value
    return from_dict(type(obj), data, source=source)


def _field_default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


def _warn_renamed(
    cls: type, old: str, new: str, source: str = "", prefix: str = "", stacklevel: int = 4
) -> None:
    where = f"{source}: " if source else ""
    warnings.warn(
        f"{where}{cls.__name__}'s key '{prefix}{old}' is deprecated: write '{prefix}{new}' "
        f"(the table [{prefix}{new.rsplit('.', 1)[0]}], since cx_bodysize 0.2.0); the old key "
        "is read until the next release",
        FutureWarning,
        stacklevel=stacklevel,
    )


def upgrade(
    cls: type, data: Mapping[str, Any], *, source: str = "", prefix: str = "", warn: bool = True
) -> Mapping[str, Any]:
    """``data`` (a table of ``cls``'s fields) with the old keys of ``cls.renamed`` moved to
    their new dotted places, each with a ``FutureWarning`` (unless ``warn`` is False); the
    table itself if it has none.

    Raises
    ------
    ParamError
        For an old key given beside its new one (naming both), or an old key whose new
        table is given but is not a table.
    """
    renames = getattr(cls, "renamed", None) or {}
    old = [k for k in data if k in renames] if isinstance(data, Mapping) else []
    if not old:
        return data
    where = f"{source}: " if source else ""
    out = {k: dict(v) if isinstance(v, Mapping) else v for k, v in data.items()}
    for key in old:
        new = renames[key]
        table, leaf = new.split(".")
        node = out.setdefault(table, {})
        if not isinstance(node, dict):
            raise ParamTypeError(
                f"{where}{prefix}{table} must be a table of fields, got {node!r} "
                f"(the key {prefix}{key!r} goes into it)"
            )
        if leaf in node:
            raise ParamError(
                f"{where}{cls.__name__} gets both {prefix}{key}={out[key]!r} and "
                f"{prefix}{new}={node[leaf]!r}: give {prefix}{new} only"
            )
        if warn:
            _warn_renamed(cls, key, new, source, prefix)
        node[leaf] = out.pop(key)
    return out


def renamed(cls: type) -> type:
    """Class decorator (over ``@dataclass``): the constructor also takes the old keys of
    ``cls.renamed`` as keywords (``CatchConfig(delta_v_th=0.1)``), with a
    ``FutureWarning``, into the nested field they moved to, starting from that field's
    value or default."""
    init = cls.__init__
    renames = cls.renamed

    @functools.wraps(init)
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        old = [k for k in kwargs if k in renames]
        if old:
            fields = {f.name: f for f in dataclasses.fields(cls)}
            given = {renames[k].split(".")[0] for k in old} & set(kwargs)
            if given:
                table = sorted(given)[0]
                key = next(k for k in old if renames[k].startswith(f"{table}."))
                raise ParamError(
                    f"{cls.__name__} gets both {key}={kwargs[key]!r} and {table}="
                    f"{kwargs[table]!r}: give {table} only"
                )
            for key in old:
                table, leaf = renames[key].split(".")
                _warn_renamed(cls, key, renames[key], stacklevel=3)
                node = kwargs.get(table, _field_default(fields[table]))
                try:
                    kwargs[table] = dataclasses.replace(node, **{leaf: kwargs.pop(key)})
                except ParamError as exc:
                    raise type(exc)(f"{cls.__name__}.{key} (now {renames[key]}): {exc}") from None
        init(self, *args, **kwargs)

    cls.__init__ = __init__
    return cls
