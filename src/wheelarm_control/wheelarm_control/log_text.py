"""Log lines and reasons of a sane length, whatever a message held (no ROS import).

A message of 1e5 values or names must not become a 500 kB log line or a fault reason
that ``controller/state`` repeats every tick: :func:`cut` bounds a text, and
:func:`values_text` shows the first few values of a sequence and how many there were.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

__all__ = ["LOG_LINE_MAX", "cut", "values_text"]

#: Longest log line or fault reason [characters] (a few lines of a terminal).
LOG_LINE_MAX = 600


def cut(text: str, limit: int = LOG_LINE_MAX) -> str:
    """``text`` if it is at most ``limit`` characters, else its start and the length."""
    if len(text) <= limit:
        return text
    tail = f"... ({len(text)} characters)"
    return text[: max(0, limit - len(tail))] + tail


def values_text(values: Sequence[Any], shown: int = 6) -> str:
    """``[v0, v1, ...]`` with at most ``shown`` values, then ``... (n values)``."""
    n = len(values)
    head = ", ".join(f"{v:.4g}" if isinstance(v, float) else repr(v) for v in values[:shown])
    return f"[{head}{f', ... ({n} values)' if n > shown else ''}]"
