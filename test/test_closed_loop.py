"""Closed loop over real ROS 2 topics in lockstep sim time: controller + simulator in-process.

Both nodes run on one executor of an isolated context; the controller uses
use_sim_time and the simulator publishes /clock, so the run is deterministic and
about ten times faster than real time.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from ros_helpers import core_pipeline, run_loop

DEG = math.pi / 180.0


def test_transformation_ends_upright_and_at_rest_by_10_s(ros):
    sim, ctrl, u = run_loop(ros, 10.0)
    q1, _q2, q3, _dq1, dq2, _dq3 = sim.x
    assert abs(q1) < 1.0 * DEG
    assert abs(q3) < 1.0 * DEG
    assert abs(dq2) < 1.0 * DEG
    assert sim.summary["upright"] and sim.summary["command_timeouts"] == 0
    assert ctrl.supervisor_state.mode == 2  # LQR after the switch
    assert len(u) >= 999


@pytest.mark.slow  # a closed-loop run over DDS and its core twin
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
    # the held plant idles one period per wall period until the controller's publisher is
    # matched, which the machine times: a later match releases the plant later, with the
    # noise drawn in between. Two runs released at the same tick are compared.
    runs = []
    for _attempt in range(3):
        for node in list(ros.nodes):
            ros.executor.remove_node(node)
            node.destroy_node()
        ros.nodes.clear()
        sim, _ctrl, u = run_loop(ros, 3.0, sim_params=params)
        runs.append((sim.release_t_s, sim.x, u))
        released = [r[0] for r in runs]
        if len(set(released)) < len(released):
            break
    else:
        pytest.fail(f"no two runs released the plant at the same tick: {released}")
    if len(runs) > 2:
        warnings.warn(
            f"lockstep runs released at {released} s; compared the equal ones", stacklevel=1
        )
    t_release = next(t for t in released if released.count(t) > 1)
    (_, x1, u1), (_, x2, u2) = [r for r in runs if r[0] == t_release][:2]
    assert len(u1) == len(u2)
    np.testing.assert_array_equal(u1, u2)
    assert x2 == x1
    # and the noise did reach the controller: a noiseless run commands differently
    assert not np.allclose(u1, core_pipeline(len(u1)), atol=1e-6)


@pytest.mark.parametrize("q3_0_deg", [-60.0])
def test_other_initial_arm_angle(ros, q3_0_deg):
    _sim, _ctrl, u = run_loop(ros, 4.0, sim_params={"initial_q3_deg": q3_0_deg})
    np.testing.assert_allclose(u[:400], core_pipeline(min(len(u), 400), q3_0_deg), atol=1e-9)
