"""Shared pytest fixtures: an isolated ROS 2 world per test.

Each test that asks for `ros` gets its own rclpy Context on a domain id of its
own, and a single-threaded executor, all torn down afterwards, so tests do not
cross-talk over DDS. Math tests never ask for it and never import rclpy.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
CONFIG_DIR = REPO_ROOT / "config"

# DDS discovery on loopback only; tests never reach another host.
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

# Domain ids: spread over pytest-xdist-free runs and parallel CI jobs on one machine.
_DOMAIN_BASE = 10 + (os.getpid() % 20) * 10
_domain_counter = iter(range(_DOMAIN_BASE, _DOMAIN_BASE + 10_000))


def next_domain_id() -> int:
    """A ROS domain id no other test of this session uses (0..232 wrap)."""
    return next(_domain_counter) % 200 + 1


@dataclass
class RosWorld:
    """An isolated rclpy context with its executor; nodes made here are cleaned up."""

    context: Any
    domain_id: int
    executor: Any
    nodes: list[Any] = field(default_factory=list)

    def add(self, node: Any) -> Any:
        """Register a node with the executor (and for teardown); return it."""
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin_until(
        self, predicate: Callable[[], bool], timeout_s: float = 10.0, step_s: float = 0.01
    ) -> bool:
        """Spin the executor until predicate() is true or timeout_s (wall) passes."""
        import time

        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=step_s)
        return predicate()


@pytest.fixture
def ros() -> Iterator[RosWorld]:
    import rclpy

    from wheelarm_control.spin import default_executor, make_executor

    context = rclpy.Context()
    domain_id = next_domain_id()
    rclpy.init(context=context, domain_id=domain_id)
    # the executor the node executables use ($WHEELARM_EXECUTOR, else their default)
    executor = make_executor(default_executor(), context=context)
    world = RosWorld(context=context, domain_id=domain_id, executor=executor)
    try:
        yield world
    finally:
        for node in reversed(world.nodes):
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)


@pytest.fixture
def ros_env() -> Callable[[int], dict[str, str]]:
    """Environment for child processes: this venv, loopback discovery, a given domain."""

    def make(domain_id: int) -> dict[str, str]:
        env = dict(os.environ)
        env["ROS_DOMAIN_ID"] = str(domain_id)
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        env["AMENT_PREFIX_PATH"] = sys.prefix
        env["PYTHONUNBUFFERED"] = "1"
        return env

    return make
