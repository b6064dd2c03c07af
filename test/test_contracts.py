"""docs/CONTRACTS.md cannot drift: every name it lists exists, with the fields it lists."""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import re
from pathlib import Path

import pytest

CONTRACTS = Path(__file__).resolve().parents[1] / "docs" / "CONTRACTS.md"

#: `wheelarm_pkg.module.Name` or `wheelarm_pkg.module.Name(field, field, ...)`
_REF = re.compile(r"`(wheelarm_\w+(?:\.\w+)+)(?:\(([^`)]*)\))?`")


def references(text: str) -> list[tuple[str, tuple[str, ...] | None]]:
    """(dotted name, listed fields or parameters, or None) of each reference in text."""
    out = []
    for m in _REF.finditer(" ".join(text.split())):  # a reference may wrap a line
        listed = None
        if m.group(2) is not None:
            listed = tuple(n.strip() for n in m.group(2).split(",") if n.strip())
        out.append((m.group(1), listed))
    return out


def resolve(dotted: str):
    """The object a dotted name names: the longest importable module, then attributes."""
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for attr in parts[i:]:
            obj = getattr(obj, attr)
        return obj
    raise ImportError(dotted)


def fields_of(obj) -> tuple[str, ...] | None:
    """The fields of a record (NamedTuple, dataclass), else None."""
    if isinstance(obj, type) and hasattr(obj, "_fields"):
        return tuple(obj._fields)
    if dataclasses.is_dataclass(obj) and isinstance(obj, type):
        return tuple(f.name for f in dataclasses.fields(obj))
    return None


def problem(dotted: str, listed: tuple[str, ...] | None) -> str:
    """Why a reference does not hold ('' if it does)."""
    try:
        obj = resolve(dotted)
    except (ImportError, AttributeError) as err:
        return f"{dotted}: not found ({err})"
    if listed is None:
        return ""
    fields = fields_of(obj)
    if fields is not None:
        return "" if fields == listed else f"{dotted}: fields {fields}, listed {listed}"
    params = tuple(inspect.signature(obj).parameters)
    missing = [n for n in listed if n not in params]
    return f"{dotted}: no parameter {missing} (has {params})" if missing else ""


def test_the_checker_finds_a_missing_name_and_a_missing_field():
    refs = references(
        "`wheelarm_control.smc.NoSuch` and `wheelarm_control.smc.SmcGains(lambda1, c)` "
        "and `wheelarm_control.tick.tick(tc, samples,\n  state, now_ns, x_prev)`"
    )
    got = [problem(*r) for r in refs]
    assert "not found" in got[0]
    assert "fields" in got[1]
    assert "x_prev" in got[2]


def test_contracts_lists_only_what_exists():
    refs = references(CONTRACTS.read_text(encoding="utf-8"))
    assert len(refs) > 50
    bad = [p for p in (problem(*r) for r in refs) if p]
    assert bad == []


@pytest.mark.parametrize("name", ["ParamSpec", "ControllerConfig", "TickState", "BagRun"])
def test_the_records_between_packages_are_listed_with_their_fields(name):
    listed = {d.rsplit(".", 1)[1] for d, fields in references(CONTRACTS.read_text()) if fields}
    assert name in listed
