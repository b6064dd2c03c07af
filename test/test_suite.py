"""The test suite's own rules: helpers live in helper modules, and the slow marks hold."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from conftest import SLOW_ELSEWHERE, domain_range, xdist_worker

TEST_DIR = Path(__file__).resolve().parent


def imported_modules(path: Path) -> set[str]:
    """Every module a file imports (top-level or inside a function)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
    return names


def test_no_test_module_imports_another():
    # shared helpers go in conftest.py, bag_helpers.py or ros_helpers.py: a test module
    # imported by another runs its module-level code twice under some import modes, and
    # its helpers are hidden among tests
    tests = {p.stem for p in TEST_DIR.glob("test_*.py")}
    found = {
        p.name: sorted(imported_modules(p) & tests)
        for p in sorted(TEST_DIR.glob("*.py"))
        if imported_modules(p) & tests
    }
    assert found == {}


def test_the_slow_tests_named_in_conftest_exist():
    # a renamed test would drop out of the slow set without a word
    for name, tests in SLOW_ELSEWHERE.items():
        tree = ast.parse((TEST_DIR / name).read_text())
        defined = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
        assert tests <= defined, (name, sorted(tests - defined))


def test_xdist_workers_get_disjoint_domain_ids():
    assert xdist_worker({}) is None
    assert xdist_worker({"PYTEST_XDIST_WORKER": "gw1", "PYTEST_XDIST_WORKER_COUNT": "2"}) == (1, 2)
    alone, _ = domain_range(None, 1234)
    assert alone == range(1, 201)
    slices = [set(domain_range(None, 1234, (i, 3))[0]) for i in range(3)]
    assert [len(s) for s in slices] == [66, 66, 66]
    assert len(set().union(*slices)) == 198 and set().union(*slices) <= set(alone)  # disjoint
    two = [domain_range("150-179", 1, (i, 2)) for i in range(2)]
    assert two == [(range(150, 165), 0), (range(165, 180), 0)]
    with pytest.raises(pytest.UsageError, match="2 ids for 3 workers"):
        domain_range("5-6", 1, (0, 3))
