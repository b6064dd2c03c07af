"""Worker pools next to live DDS threads: the sweep and the Monte Carlo run in
parallel from a process that holds an rclpy context (a node, a test harness), and
give the same answer as inline."""

from __future__ import annotations

import numpy as np

from wheelarm_sim import sweep


def test_sweep_workers_beside_a_live_ros_context(ros, robot, ctrl) -> None:
    import rclpy

    ros.add(rclpy.create_node("busy_neighbour", context=ros.context))
    ros.executor.spin_once(timeout_sec=0.01)  # DDS threads are up in this process
    cfg = sweep.section5_config(robot, ctrl)
    q3 = np.radians([-120.0, -100.0, -76.0, -30.0])
    inline = sweep.sweep(cfg, q3, duration_s=1.0, workers=1)
    pooled = sweep.sweep(cfg, q3, duration_s=1.0, workers=2)
    assert inline.counts()["runs"] == pooled.counts()["runs"] == 4
    for field in ("start_in_e", "entered_e", "left_e_after_entry"):
        np.testing.assert_array_equal(getattr(inline, field), getattr(pooled, field))
    np.testing.assert_array_equal(inline.final_x, pooled.final_x)
