"""Registration and property checks shared by the Mitsuba plugins (sampler, emitter)."""
from __future__ import annotations

from typing import Callable

from trihex.errors import TrihexError

_registered: set[tuple[str, str]] = set()


class PluginError(TrihexError, RuntimeError):
    """A bad plugin property or configuration; the message starts with the plugin's name."""


def prop_int(props, name: str, default: int, error: Callable[[str], Exception],
             low: int | None = None, high: int | None = None) -> int:
    """Integer property ``name`` (``default`` if absent), within [low, high]; a string, a
    float or an out-of-range value raises ``error`` naming the property and the range."""
    if name not in props:
        return default
    value = props[name]
    if isinstance(value, bool) or not isinstance(value, int):
        raise error(f"property '{name}' must be an integer (got {value!r}); use "
                    f'<integer name="{name}" value="..."/>')
    if (low is not None and value < low) or (high is not None and value > high):
        bound = (f">= {low}" if high is None else f"<= {high}" if low is None
                 else f"in [{low}, {high}]")
        raise error(f"property '{name}' must be {bound} (got {value})")
    return int(value)


def prop_float(props, name: str, default: float, error: Callable[[str], Exception],
               low: float | None = None) -> float:
    """Float property ``name`` (``default`` if absent, integers accepted), finite and >= low."""
    if name not in props:
        return default
    value = props[name]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value != value \
            or value in (float("inf"), float("-inf")):
        raise error(f"property '{name}' must be a finite number (got {value!r}); use "
                    f'<float name="{name}" value="..."/>')
    if low is not None and value < low:
        raise error(f"property '{name}' must be >= {low} (got {value})")
    return float(value)


def prop_str(props, name: str, default: str, error: Callable[[str], Exception],
             choices: tuple[str, ...] | None = None) -> str:
    """String property ``name`` (``default`` if absent), one of ``choices`` when given."""
    if name not in props:
        return default
    value = props[name]
    if not isinstance(value, str):
        raise error(f"property '{name}' must be a string (got {value!r})")
    if choices is not None and value not in choices:
        raise error(f"property '{name}' must be one of {', '.join(choices)} (got '{value}')")
    return value


def check_properties(props, valid: tuple[str, ...], error: Callable[[str], Exception]) -> None:
    """Raise ``error`` naming the first property not in ``valid``."""
    for name in props.keys():
        if name not in valid:
            raise error(f"unknown property '{name}' (valid: {', '.join(valid)})")


def register_plugin(kind: str, name: str, make_class: Callable, variant: str | None = None
                    ) -> None:
    """Register ``make_class(mi, dr)`` as Mitsuba plugin ``name`` of ``kind`` ('sampler' or
    'emitter') for ``variant`` (default: the active one), once per variant."""
    import drjit as dr
    import mitsuba as mi
    if variant is not None:
        mi.set_variant(variant)
    active = mi.variant()
    if active is None:
        raise RuntimeError("no Mitsuba variant is active: call mi.set_variant(...) first")
    if (name, active) in _registered:
        return
    cls = make_class(mi, dr)
    getattr(mi, f"register_{kind}")(name, lambda props: cls(props))
    _registered.add((name, active))
