"""The type of a JSON document optcal writes: nested mappings and sequences of numbers, text and null."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TypeAlias

__all__ = ["JsonObject", "JsonValue"]

JsonValue: TypeAlias = "bool | int | float | str | Sequence[JsonValue] | Mapping[str, JsonValue] | None"
"""A value :func:`json.dumps` writes as it is (a NumPy bool or integer is not one: convert it)."""

JsonObject: TypeAlias = "Mapping[str, JsonValue]"
"""A JSON object: what every ``to_json()`` returns (read-only: a ``Mapping``, so that a
``dict[str, float]`` is one too)."""
