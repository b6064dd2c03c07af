"""Closed loop over real ROS 2 topics in lockstep sim time: controller + simulator in-process.

Both nodes run on one executor of an isolated context; the controller uses
use_sim_time and the simulator publishes /clock, so the run is deterministic and
about ten times faster than real time.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

DEG = math.pi / 180.0


def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def run_loop(ros, duration_s=10.0, sim_params=None, ctrl_params=None):
    """Run controller + simulator until the simulator's duration; return (sim, ctrl, commands)."""
    import rclpy
    from rclpy.parameter import Parameter

    from wheelarm_control.ros.node import ControllerNode
    from wheelarm_control.ros.qos import COMMAND_QOS
    from wheelarm_msgs.msg import MotorCommand
    from wheelarm_sim.node import SimulatorNode

    ctrl = ros.add(
        ControllerNode(
            context=ros.context,
            parameter_overrides=[Parameter("use_sim_time", value=True)]
            + [Parameter(k, value=v) for k, v in (ctrl_params or {}).items()],
        )
    )
    probe = ros.add(rclpy.create_node("probe", context=ros.context))
    commands: list = []
    probe.create_subscription(MotorCommand, "motor_command", commands.append, COMMAND_QOS)
    sim = ros.add(
        SimulatorNode(
            context=ros.context,
            parameter_overrides=[
                Parameter("clock_mode", value="lockstep"),
                Parameter("duration_s", value=duration_s),
            ]
            + [Parameter(k, value=v) for k, v in (sim_params or {}).items()],
        )
    )
    ros.wait_for(lambda: sim.done, 120.0, "the lockstep run to finish")
    # the command of the controller's last tick may still be on its way to the probe: it is
    # stamped with the controller's clock, which /clock no longer advances once the run is done
    last_tick_ns = ctrl.get_clock().now().nanoseconds
    ros.wait_for(
        lambda: bool(commands) and _stamp_ns(commands[-1]) >= last_tick_ns,
        10.0,
        lambda: (
            f"the command of the last tick (t = {last_tick_ns} ns), last received "
            f"{_stamp_ns(commands[-1]) if commands else None} ns"
        ),
    )
    live = [(c.arm_current_a, c.wheel_current_a) for c in commands if c.mode in (1, 2)]
    return sim, ctrl, np.array(live)


def core_pipeline(n_periods: int, q3_0_deg: float = -120.0) -> np.ndarray:
    """The node's data path rebuilt from the core alone: RK4 1 kHz, estimator, supervisor."""
    from wheelarm_control.controller_config import make_config
    from wheelarm_control.estimator import estimate, initial_estimator_state
    from wheelarm_control.model import model_constants
    from wheelarm_control.params import ControllerParams, load_robot_params
    from wheelarm_control.share import config_file
    from wheelarm_control.supervisor import initial_state, step
    from wheelarm_sim.plant import rk4_steps

    cfg = make_config(load_robot_params(config_file("robot.yaml")), ControllerParams.defaults())
    k = model_constants(cfg.robot)
    x = (math.pi / 2, 0.0, q3_0_deg * DEG, 0.0, 0.0, 0.0)
    est, st, us = initial_estimator_state(), initial_state(), []
    for i in range(n_periods):
        t = i * 0.01
        xm, est = estimate(est, x[0], x[3], x[1], x[2], t, 0.0)
        out = step(cfg, st, xm, t)
        st = out.state
        us.append(out.u_a)
        x = rk4_steps(k, x, out.u_a, 1e-3, 10)
    return np.array(us)


def test_transformation_ends_upright_and_at_rest_by_10_s(ros):
    sim, ctrl, u = run_loop(ros, 10.0)
    q1, _q2, q3, _dq1, dq2, _dq3 = sim.x
    assert abs(q1) < 1.0 * DEG
    assert abs(q3) < 1.0 * DEG
    assert abs(dq2) < 1.0 * DEG
    assert sim.summary["upright"] and sim.summary["command_timeouts"] == 0
    assert ctrl.supervisor_state.mode == 2  # LQR after the switch
    assert len(u) >= 999


def test_commands_agree_with_the_core(ros):
    """Node commands against the core's own simulation of the same run, same 100 Hz sampling.

    1. Against the node's data path rebuilt from core functions only (RK4 at 1 kHz,
       difference-quotient estimator, supervisor): the same arithmetic, so they agree to
       rounding (the quaternion round trip q1 -> (sin, cos) -> atan2 and the wheel
       encoder's q2 - q1 + q1 cost ~1e-16 rad): tolerance 1e-9 A.
    2. Against ``closed_loop.simulate`` (the batched closed loop, which feeds the controller the
       true state): the node's dq2, dq3 are 10 ms backward differences of the encoder
       angles, as on the robot, so they lag the true velocities by about 5 ms. Measured:
       max |du| about 0.08 A on commands up to 8.6 A, rms under 0.01 A, final angles
       within 0.001 deg (q1, q3) and 0.2 deg (q2). Tolerances: max 0.2 A, rms 0.02 A,
       final q1, q3 within 0.01 deg, q2 within 1 deg.
    """
    from wheelarm_control.controller_config import make_config
    from wheelarm_control.params import ControllerParams, load_robot_params
    from wheelarm_control.share import config_file
    from wheelarm_sim.closed_loop import simulate
    from wheelarm_sim.plant import initial_state

    sim, _ctrl, u_node = run_loop(ros, 10.0)
    n = min(len(u_node), 1000)
    assert n >= 999
    u_core = core_pipeline(n)
    np.testing.assert_allclose(u_node[:n], u_core, rtol=0, atol=1e-9)

    cfg = make_config(load_robot_params(config_file("robot.yaml")), ControllerParams.defaults())
    res = simulate(cfg, initial_state(-120.0 * DEG), 10.0, rate_hz=100.0)
    u_sim = res.u[::10][:n]
    du = np.abs(u_node[:n] - u_sim)
    assert du.max() < 0.2
    assert np.sqrt((du**2).mean(axis=0)).max() < 0.02
    q_end = np.array(sim.x[:3])
    assert abs(q_end[0] - res.q[-1, 0]) < 0.01 * DEG
    assert abs(q_end[2] - res.q[-1, 2]) < 0.01 * DEG
    assert abs(q_end[1] - res.q[-1, 1]) < 1.0 * DEG


def test_seeded_sensor_models_are_reproducible(ros):
    """Noise, bias and quantisation on: the lockstep run is a function of the seed."""
    params = {
        "seed": 7,
        "imu_noise_std_rad": 0.002,
        "gyro_noise_std_rad_s": 0.005,
        "gyro_bias_rad_s": 0.002,
        "encoder_counts_per_rev": 40960,
    }
    sim1, _c1, u1 = run_loop(ros, 3.0, sim_params=params)
    x1 = sim1.x
    for node in list(ros.nodes):
        ros.executor.remove_node(node)
        node.destroy_node()
    ros.nodes.clear()
    sim2, _c2, u2 = run_loop(ros, 3.0, sim_params=params)
    assert len(u1) == len(u2)
    np.testing.assert_array_equal(u1, u2)
    assert sim2.x == x1
    # and the noise did reach the controller: a noiseless run commands differently
    assert not np.allclose(u1, core_pipeline(len(u1)), atol=1e-6)


@pytest.mark.parametrize("q3_0_deg", [-60.0])
def test_other_initial_arm_angle(ros, q3_0_deg):
    _sim, _ctrl, u = run_loop(ros, 4.0, sim_params={"initial_q3_deg": q3_0_deg})
    np.testing.assert_allclose(u[:400], core_pipeline(min(len(u), 400), q3_0_deg), atol=1e-9)
