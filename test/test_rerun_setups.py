"""``rerun`` and ``series`` decode every robot setup the controller node accepts.

Each case records one short demo run (controller, simulator, recorder as processes,
lockstep) with the robot's sensors set up another way, told to the controller by its
parameters, which the bag stores (the simulator publishes gyro/data in every case;
the combined IMU's case drops it, as that robot has none). The re-run of the
recorded sensors through the pure decoding and tick must give the recorded commands
exactly (max |du| = 0) at every tick whose samples reached the node in time, and the
decoded series must give the controller's recorded q1.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from ros_helpers import demo_failure

from conftest import next_domain_id
from wheelarm_bag.rerun import analyse, rerun
from wheelarm_bag.series import BagRun, load_run, run_params, run_robot, sensor_series
from wheelarm_control.controller_config import make_config
from wheelarm_control.node_params import sensor_setup
from wheelarm_control.tick import tick_config

DURATION_S = 4.5

#: case -> (simulator parameters, controller parameters) on top of the shipped files. Two
#: recorded runs cover every setup the node accepts: each feature is in one of them, and the
#: shipped one (the simulator's own joint_states, velocities from positions) is test_bag_demo's.
SETUPS = {
    "one combined IMU rolled 180 and turned 90 deg, no gyro/data, broadcaster-shaped "
    "joint_states with encoder velocities": (
        {"imu_mount_rpy_deg": [180.0, 0.0, 90.0], "joint_states_style": "broadcaster"},
        {
            "rate_from_imu": True,
            "imu_mount_rpy_deg": [180.0, 0.0, 90.0],
            "use_encoder_velocities": True,
        },
    ),
    "IMU mounted upside down with gyro/data, broadcaster-shaped joint_states, velocities "
    "from positions": (
        {"imu_mount_rpy_deg": [180.0, 0.0, 0.0], "joint_states_style": "broadcaster"},
        {"imu_mount_rpy_deg": [180.0, 0.0, 0.0]},
    ),
}


def _params_file(path: Path, params: dict) -> Path:
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": params}}))
    return path


#: Short test ids (pytest falls back to "recorded0" for the first description).
IDS = ["combined IMU turned, encoder velocities", "IMU upside down, gyro, position velocities"]


@pytest.fixture(scope="module", params=list(SETUPS), ids=IDS)
def recorded(request, tmp_path_factory):
    sim, ctrl = SETUPS[request.param]
    d = tmp_path_factory.mktemp("setup")
    cmd = [str(Path(sys.prefix) / "lib" / "wheelarm_tools" / "demo"),
           "--duration-s", str(DURATION_S), "--runs-dir", str(d / "runs"),
           "--domain-id", str(next_domain_id()), "--json", "--keep-failed",
           "--sim-params-file", str(_params_file(d / "sim.yaml", sim))]  # fmt: skip
    if ctrl:
        cmd += ["--params-file", str(_params_file(d / "ctl.yaml", ctrl))]
    out = subprocess.run(cmd, capture_output=True, timeout=240, check=False)
    # 0 upright, 6 not yet inside the band at the end: either way a whole recorded run
    assert out.returncode in (0, 6), demo_failure(out, d / "runs")
    return request.param, _recorded_part(load_run(Path(json.loads(out.stdout)["files"]["bag"])))


def _recorded_part(run: BagRun) -> BagRun:
    """The run up to the last tick the bag has every sensor's samples for.

    The recorder is stopped once the simulator has exited; the sensor samples of the
    last few periods may still be on their way to it (the controller got them), so
    the ticks after the last recorded sample of a topic cannot be re-run.
    """
    setup = sensor_setup(run_params(run)[1])
    topics = np.array(run.sensors.topic)
    end = min(run.sensors.stamp_ns[topics == t].max() for t in setup.topics())
    keep = run.state.stamp_ns <= end
    state = type(run.state)(*(np.asarray(a)[keep] for a in run.state))
    sensors = run.sensors
    if setup.rate_from_imu:  # a robot with one combined IMU has no gyro/data to record
        mine = np.flatnonzero(topics != "gyro/data")
        sensors = type(sensors)(
            sensors.stamp_ns[mine],
            sensors.rx_ns[mine],
            tuple(sensors.topic[i] for i in mine),
            tuple(sensors.msgs[i] for i in mine),
        )
    return run._replace(state=state, sensors=sensors)


#: Of a run's live ticks, the share at most whose sample of some sensor reached the node
#: after the tick, or never (its sensor subscriptions are best effort; the recorder's are
#: reliable and have it): the node used the sample before, the re-run uses the bag's. The
#: node's estimate then differs at that tick and, from positions, at the next one. A run
#: beside a busy suite (3 workers on 2 cores) had such ticks; a decoding that differs from
#: the node's differs at every tick.
LATE_SAMPLE_TICKS = 0.02


def test_rerun_reproduces_the_recorded_commands_exactly(recorded):
    """Exactly the recorded command at every tick whose samples the node had in time (its
    estimate, recorded on controller/state, is the re-run's to the last bit)."""
    case, run = recorded
    result = analyse(run, {})
    pipe = result["pipeline"]
    assert pipe["ticks"] > 0.5 * DURATION_S * 100, case
    assert pipe["mode_agreement"] == 1.0, case
    assert result["rerun_switch_time_s"] == result["recorded_switch_time_s"], case
    ctrl, node = run_params(run)
    setup = sensor_setup(node)
    tc = tick_config(make_config(run_robot(run), ctrl), setup.use_encoder_velocities)
    state = run.state
    base = rerun(tc, setup, run.sensors, state.stamp_ns, int(state.stamp_ns[0]))
    live = state.mode != 0
    same = live & np.all(base.x == np.column_stack([state.q, state.dq]), axis=1)
    late = np.count_nonzero(live & ~same)
    assert late <= LATE_SAMPLE_TICKS * np.count_nonzero(live), (case, late)
    np.testing.assert_array_equal(base.u[same], state.u[same], err_msg=case)


def test_the_series_decodes_the_q1_the_controller_used(recorded):
    """With q1_filter_tau_s = 0 the estimate's q1 is the newest decoded IMU sample."""
    case, run = recorded
    ctrl, node = run_params(run)
    assert ctrl.q1_filter_tau_s == 0.0
    setup = sensor_setup(node)
    tc = tick_config(make_config(run_robot(run), ctrl), setup.use_encoder_velocities)
    series = sensor_series(run.sensors, setup, tc)
    assert series.refused == ()
    state = run.state
    live = np.flatnonzero(state.mode != 0)
    i = np.searchsorted(series.imu_stamp_ns, state.stamp_ns[live], side="right") - 1
    assert np.all(i >= 1)
    newest = series.q1[i] == state.q[live, 0]
    # a tick whose newest sample reached the node late used the one before it
    assert np.all(newest | (series.q1[i - 1] == state.q[live, 0])), case
    assert np.count_nonzero(~newest) <= LATE_SAMPLE_TICKS * live.size, case
    if setup.use_encoder_velocities:
        assert np.all(np.isfinite(series.joint_vel))
    # near upright at the end: the decoded pitch is the body's, whatever the mounting
    assert abs(series.q1[-1]) < math.radians(5.0), case
