"""The keys a problem file may have where it has an unknown one, for "did you mean ...?".

A misspelt key (`radious`) also leaves a required one missing (`radius`); the unknown key is
the likelier cause, so the loader reports it, with the closest key the schema allows there.
"""

import difflib
import types
from inspect import isclass
from typing import Annotated, Literal, Union, get_args, get_origin

from pydantic import BaseModel

__all__ = ["closest_key"]


def closest_key(model: type[BaseModel], loc: tuple, key: str) -> str | None:
    """The key of the table at `loc` (a pydantic error location, union tags included) of
    `model` that `key` most likely misspells, or None.

    >>> from toldesign.model.schema import ProblemFile
    >>> closest_key(ProblemFile, ("envelopes", 0, "sphere"), "radious")
    'radius'
    >>> closest_key(ProblemFile, ("workspace",), "colour") is None
    True
    """
    annotation: object = model
    for part in loc:
        annotation = _step(annotation, part)
        if annotation is None:
            return None
    known = [m for m in _members(annotation) if isclass(m) and issubclass(m, BaseModel)]
    keys = [k for m in known for k in m.model_fields]
    found = difflib.get_close_matches(key, keys, n=1, cutoff=0.75)
    return found[0] if found else None


def _members(annotation) -> list:
    """The types an annotation allows: Annotated and Optional unwrapped, unions split."""
    origin = get_origin(annotation)
    if origin is Annotated:
        return _members(get_args(annotation)[0])
    if origin in (Union, types.UnionType):
        return [m for a in get_args(annotation) for m in _members(a)]
    return [annotation]


def _step(annotation, part):
    """The annotation one location part further in: a field of a model, an item of a list
    or tuple, a value of a table, or the union member a tag names."""
    members = _members(annotation)
    for m in members:
        origin = get_origin(m)
        if isinstance(part, int) and origin in (list, tuple):
            return get_args(m)[0]
        if isinstance(part, str):
            if isclass(m) and issubclass(m, BaseModel) and part in m.model_fields:
                return m.model_fields[part].annotation
            if origin is dict:
                return get_args(m)[1]
    for m in members:  # a discriminated union's tag: the member whose Literal it is
        if isclass(m) and issubclass(m, BaseModel) and any(
                get_origin(f.annotation) is Literal and part in get_args(f.annotation)
                for f in m.model_fields.values()):
            return m
    return None
