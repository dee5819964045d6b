"""Save and restore the mutable state of a core object (an estimator and its parts), to undo a step computed ahead.

``save_state(obj)`` records every attribute of ``obj`` and of every gearcan object it holds (not frozen dataclasses,
which cannot change): numbers, strings, tuples, frozen objects and read-only arrays (``freeze``) by reference;
writeable ndarrays, lists and dicts also by a copy of their contents. ``restore_state(saved)`` puts every attribute
back and copies the contents back into the original containers, so aliases (views, shared arrays) stay intact.
Any estimator built from plain objects is covered without per-class code (``tests/unit/core/test_state.py`` checks
every registered method).

The walk (which objects, which of their attributes hold containers) is found once per root object and reused while
every object is still held by the same attribute of its parent; an attribute is assumed to keep its kind of value
(a number stays a number, an array an array). So a save is a few dict and array copies: it runs every tick.
"""

from __future__ import annotations

import dataclasses
import weakref
from typing import Any

import numpy as np

_Record = tuple[Any, dict[str, Any], dict[str, Any]]
"""(object, attributes as found, copies of the contents of its mutable containers)."""

_Plan = tuple[list[tuple[Any, tuple[str, ...]]], list[tuple[Any, str, Any]]]
"""(objects with the attributes holding mutable containers, edges parent.key is child)."""

_PLANS: weakref.WeakKeyDictionary[Any, _Plan] = weakref.WeakKeyDictionary()


def freeze(obj: Any, *names: str) -> None:
    """Mark the named ndarray attributes of ``obj`` read-only: constants, which ``save_state`` leaves alone (and
    which now raise if anything writes to them)."""
    for name in names:
        getattr(obj, name).setflags(write=False)


def _is_core_object(v: Any) -> bool:
    cls = type(v)
    if not cls.__module__.startswith("gearcan.") or not hasattr(v, "__dict__"):
        return False
    return not (dataclasses.is_dataclass(v) and cls.__dataclass_params__.frozen)


def _is_mutable_container(v: Any) -> bool:
    return isinstance(v, (list, dict)) or (isinstance(v, np.ndarray) and v.flags.writeable)


def _plan(obj: Any) -> _Plan:
    nodes: list[tuple[Any, tuple[str, ...]]] = []
    edges: list[tuple[Any, str, Any]] = []
    seen: set[int] = set()
    stack = [obj]
    while stack:
        o = stack.pop()
        if id(o) in seen:
            continue
        seen.add(id(o))
        d = o.__dict__
        nodes.append((o, tuple(k for k, v in d.items() if _is_mutable_container(v))))
        for k, v in d.items():
            if _is_core_object(v):
                edges.append((o, k, v))
                stack.append(v)
    return nodes, edges


def save_state(obj: Any) -> list[_Record]:
    """The mutable state of ``obj`` and of the gearcan objects it holds, for ``restore_state``."""
    plan = _PLANS.get(obj)
    if plan is None or any(parent.__dict__.get(k) is not child for parent, k, child in plan[1]):
        plan = _plan(obj)
        _PLANS[obj] = plan
    out: list[_Record] = []
    for o, keys in plan[0]:
        attrs = o.__dict__.copy()
        contents: dict[str, Any] = {}
        for k in keys:
            v = attrs.get(k)
            if v is not None:
                contents[k] = v.copy()  # ndarray, list and dict all copy their contents with .copy()
        out.append((o, attrs, contents))
    return out


def restore_state(saved: list[_Record]) -> None:
    """Undo everything done to the objects since ``save_state``: attributes rebound, containers refilled."""
    for o, attrs, contents in saved:
        d: dict[str, Any] = o.__dict__
        for k in [k for k in d if k not in attrs]:
            del d[k]
        d.update(attrs)
        for k, c in contents.items():
            v = attrs[k]
            if isinstance(v, np.ndarray):
                v[...] = c
            elif isinstance(v, list):
                v[:] = c
            else:
                v.clear()
                v.update(c)
