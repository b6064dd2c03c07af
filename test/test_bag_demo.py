"""The main job end to end, and what a recorded run is good for: report, re-run, replay.

One demo run (controller, simulator, recorder as processes, lockstep, 10 s sim time)
is shared by the tests of this module.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_helpers import demo_failure

from wheelarm_bag.player import Player, play, select_topics
from wheelarm_bag.reader import iter_raw, topic_types
from wheelarm_bag.rerun import analyse
from wheelarm_bag.series import load_run, run_params, run_robot
from wheelarm_bag.topics import SENSOR_TOPICS

DURATION_S = 10.0

pytestmark = pytest.mark.slow  # one shared demo run: controller, simulator, recorder


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    runs = tmp_path_factory.mktemp("runs")
    from conftest import next_domain_id

    out = subprocess.run(
        [str(Path(sys.prefix) / "lib" / "wheelarm_tools" / "demo"), "--duration-s", str(DURATION_S),
         "--runs-dir", str(runs), "--domain-id", str(next_domain_id()), "--json",
         "--keep-failed"],
        capture_output=True, timeout=240, check=False,
    )  # fmt: skip
    assert out.returncode == 0, demo_failure(out, runs)
    return json.loads(out.stdout)


def test_demo_writes_run_dir_with_bag_figure_and_summary(demo_run):
    run = Path(demo_run["run_dir"])
    for key in ("figure", "json", "markdown", "bag"):
        assert Path(demo_run["files"][key]).exists(), key
    assert (run / "bag" / "metadata.yaml").is_file()
    assert sorted(p.name for p in (run / "bag" / "params").iterdir()) == [
        "controller.yaml", "robot.yaml", "simulator.yaml",
    ]  # fmt: skip
    summary = json.loads((run / "summary.json").read_text())
    assert summary["faults"] == []
    assert [s["to"] for s in summary["mode_switches"]] == ["LQR"]
    assert (
        abs(summary["final_state"]["q1_deg"]) < 0.5 and abs(summary["final_state"]["q3_deg"]) < 0.5
    )
    # the whole transformation is in the bag: one command and one state per period
    topics = demo_run["recorded_topics"]
    assert topics["/motor_command"] == topics["/controller/state"] >= round(DURATION_S * 100)
    assert demo_run["simulator"]["upright"] is True


def test_demo_bag_counts_match_the_simulator(demo_run):
    """Every published message of the run is in the bag (sim: one sample per period)."""
    bag = Path(demo_run["files"]["bag"])
    run = load_run(bag)
    # after the first command, the simulator published exactly one sample per period
    live = run.true.stamp_ns >= run.state.stamp_ns[run.state.mode != 0][0]
    assert np.all(np.diff(run.true.stamp_ns[live]) == 10_000_000)
    assert np.all(np.diff(run.state.stamp_ns) == 10_000_000)  # no controller tick missing


def test_report_agrees_with_the_core_simulation(demo_run):
    from wheelarm_control.controller_config import make_config
    from wheelarm_sim.closed_loop import simulate
    from wheelarm_sim.plant import initial_state

    bag = Path(demo_run["files"]["bag"])
    run = load_run(bag)
    robot = run_robot(run)
    ctrl, _ = run_params(run)
    sim = simulate(make_config(robot, ctrl), initial_state(math.radians(-120.0)), DURATION_S)
    from wheelarm_control.metrics import transformation_metrics

    core = transformation_metrics(sim.t, sim.q, sim.dq, sim.u, sim.mode, r_m=robot.r).to_json()
    rep = demo_run
    assert rep["max_wheel_angle_deg"] == pytest.approx(core["max_wheel_angle_deg"], abs=1.0)
    assert rep["max_travel_m"] == pytest.approx(core["max_travel_m"], abs=0.005)
    assert rep["peak_arm_current_a"] == pytest.approx(core["peak_arm_current_a"], rel=0.02)
    assert rep["peak_wheel_current_a"] == pytest.approx(core["peak_wheel_current_a"], rel=0.02)
    assert rep["switch_time_s"] == pytest.approx(core["switch_time_s"], abs=0.021)
    assert rep["final_q1_deg"] == pytest.approx(core["final_q1_deg"], abs=0.05)
    assert rep["final_q3_deg"] == pytest.approx(core["final_q3_deg"], abs=0.05)


def test_the_stack_over_dds_is_the_lockstep_loop_without_ros(demo_run):
    """Three processes over DDS make the commands of run_lockstep, the nodes' loop in one
    process, from the release on: the same mode and current every period. The plant's
    release once hung on the machine's load (a hold that ran on beside the controller's
    first commands: a loaded run switched at 3.32 s, 3 periods late)."""
    import yaml

    from wheelarm_control.controller_config import make_config
    from wheelarm_control.params import ros_parameters
    from wheelarm_control.supervisor import Mode
    from wheelarm_sim.lockstep import run_lockstep
    from wheelarm_sim.sim_params import SimulatorParams
    from wheelarm_sim.sim_run import SimConfig

    run = load_run(Path(demo_run["files"]["bag"]))
    robot = run_robot(run)
    ctrl, _ = run_params(run)
    values = SimulatorParams.defaults().to_mapping()
    for key, value in ros_parameters(yaml.safe_load(run.params["simulator.yaml"])).items():
        nested = value if isinstance(value, dict) else {}  # plant_scale: as ROS flattens it
        values.update({f"{key}.{k}": v for k, v in nested.items()} if nested else {key: value})
    values.update(clock_mode="lockstep", duration_s=DURATION_S)  # the demo's -p overrides
    sim = SimConfig.from_params(SimulatorParams.from_mapping(values), robot)
    twin: list[tuple[int, float, float]] = []
    _, info = run_lockstep(
        sim, make_config(robot, ctrl), on_period=lambda _r, o: twin.append((o.mode, *o.u_a))
    )
    live = (int(Mode.SMC), int(Mode.LQR))
    tw = np.array(twin)
    tw = tw[np.isin(tw[:, 0], live).argmax() :]
    cmd = run.command
    first = np.isin(cmd.mode, live).argmax()
    modes, u = cmd.mode[first:], cmd.u[first:]
    assert len(modes) == len(tw) == round(DURATION_S * 100)
    assert np.array_equal(modes, tw[:, 0].astype(np.int64))
    assert np.abs(u - tw[:, 1:]).max() <= 1e-9  # (t - epoch) rounds apart: 1e-13 A
    assert demo_run["switch_time_s"] == pytest.approx(info["switch_time_s"], abs=1e-9)


def test_rerun_is_deterministic_and_changed_gains_differ(demo_run):
    run = load_run(Path(demo_run["files"]["bag"]))
    result = analyse(run, {"lambda1": 3.0, "k1": 4.0}, closed_loop=True)
    # the supervisor on the recorded estimates, and the whole pipeline on the recorded
    # sensors, give the recorded commands
    for check in ("supervisor", "pipeline"):
        assert result[check]["max_abs_du_arm_a"] <= 1e-9, check
        assert result[check]["max_abs_du_wheel_a"] <= 1e-9, check
        assert result[check]["mode_agreement"] == 1.0
    assert result["rerun_switch_time_s"] == pytest.approx(result["recorded_switch_time_s"])
    # other gains on the same data: other commands (open loop: same trajectory) ...
    what_if = result["what_if"]
    assert what_if["max_abs_du_wheel_a"] > 0.1
    assert "open loop" in what_if["note"]
    # ... and, closed loop, another response: a larger lambda1/k1 ratio travels further
    cl = result["closed_loop"]
    assert cl["new_gains"]["max_wheel_angle_deg"] < cl["recorded_gains"]["max_wheel_angle_deg"] - 10


def test_replay_drives_the_controller_to_the_recorded_commands(demo_run, ros, ros_env, tmp_path):
    """Player (recorded sensors + recorded /clock) -> controller process -> same commands."""
    from wheelarm_msgs.msg import MotorCommand

    bag = Path(demo_run["files"]["bag"])
    run = load_run(bag)
    recorded = {int(s): u for s, u in zip(run.state.stamp_ns, run.state.u, strict=True)}
    params = bag / "params" / "controller.yaml"
    ctl = subprocess.Popen(
        [str(Path(sys.prefix) / "lib" / "wheelarm_control" / "controller"), "--ros-args",
         "--params-file", str(params), "-p", "use_sim_time:=true"],
        env=ros_env(ros.domain_id), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        topics = select_topics(topic_types(bag), [*SENSOR_TOPICS, "/clock"])
        player = ros.add(Player(topics, context=ros.context))
        sink = ros.add(Node("replay_sink", context=ros.context))
        got: dict[int, tuple[float, float]] = {}

        def on_cmd(m):
            got[m.header.stamp.sec * 10**9 + m.header.stamp.nanosec] = (
                m.arm_current_a, m.wheel_current_a,
            )  # fmt: skip

        sink.create_subscription(
            MotorCommand, "motor_command", on_cmd,
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE),
        )  # fmt: skip
        ros.wait_for(
            lambda: player.matched() and sink.count_publishers("/motor_command") > 0,
            30.0,
            "the player and the controller process to be matched",
        )
        # Played in lockstep, as the simulator runs: a period's records, then its /clock,
        # then wait for the controller's command of that period before the next one. (At
        # wall-clock timing a loaded machine skips ticks: the controller's /clock
        # subscription is best effort, depth 1.) From just before the first command:
        # what was recorded before the recorder's first /clock is stamped 0 (no sim time).
        from wheelarm_bag.reader import decode
        from wheelarm_bag.typestore import make_typestore

        ts = make_typestore()
        start_ns = int(run.state.stamp_ns[run.state.mode != 0][0]) - 50_000_000
        for rec in iter_raw(bag, topics):
            if rec.timestamp_ns < start_ns:
                continue
            play(player, [rec], rate=1.0)
            if rec.topic == "/clock":
                c = decode(ts, rec).clock
                t_ns = c.sec * 10**9 + c.nanosec
                # a tick the recorded controller did not make has no command: go on after 1 s
                ros.spin_until(lambda t=t_ns: t in got, 1.0)
        ros.settle(lambda: len(got), quiet_s=0.5, timeout_s=10.0, what="motor_command")
    finally:
        ctl.terminate()
        ctl.wait(timeout=20)
    live = [s for s in recorded if run.state.mode[np.searchsorted(run.state.stamp_ns, s)] != 0]
    both = [s for s in live if s in got]
    du = np.array([np.abs(np.subtract(got[s], recorded[s])) for s in both]).max(axis=1)
    # In lockstep every recorded tick is replayed; a tick whose samples arrived after
    # its /clock may still differ (by one period's change of the command); the typical
    # tick reproduces the recorded command.
    assert len(both) >= 0.7 * len(live)
    p50, p90 = np.percentile(du, [50, 90])
    assert p50 <= 1e-3, (p50, p90)
    assert p90 <= 0.5, (p50, p90)


def test_demo_bag_is_one_file_that_mcap_alone_decodes(demo_run):
    """What Foxglove opens: the run's one .mcap file, decoded from its own schemas."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    bag = Path(demo_run["files"]["bag"])
    files = sorted(bag.glob("*.mcap"))
    assert len(files) == 1 and demo_run["files"]["bag_file"] == str(files[0])
    assert Path(demo_run["files"]["foxglove_layout"]).is_file()
    counts: dict[str, int] = {}
    with files[0].open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/controller/state":
                assert hasattr(msg, "theta_g_rad")
    recorded = demo_run["recorded_topics"]
    assert counts == {t: n for t, n in recorded.items() if n}, (counts, recorded)
    assert counts["/motor_command"] >= 1000


def test_report_video_draws_a_run_of_the_numpy_plant(demo_run, tmp_path):
    """``report --video`` on the main job's bag (physics: model): the video and the strip
    from sim/true_state, every key frame of the transformation in them."""
    from PIL import Image

    from wheelarm_tools.video import KEY_EVENTS, LABEL_BAND_PX, PANEL_SIZE

    out = subprocess.run(
        [str(Path(sys.prefix) / "lib" / "wheelarm_tools" / "report"), demo_run["files"]["bag"],
         "-o", str(tmp_path / "new"), "--video", "--json"],
        capture_output=True, text=True, timeout=180, check=False,
    )  # fmt: skip
    assert out.returncode == 0 and out.stderr == "", out.stderr
    rep = json.loads(out.stdout)
    names = [k["name"] for k in rep["video"]["key_frames"]]
    assert names == list(KEY_EVENTS)
    assert Path(rep["files"]["video"]).name in ("video.mp4", "video.gif")
    assert Path(rep["files"]["video"]).stat().st_size > 10_000
    with Image.open(rep["files"]["frames"]) as strip:
        assert strip.size == (5 * PANEL_SIZE[0], PANEL_SIZE[1] + LABEL_BAND_PX)


def test_demo_bag_draws_the_robot_truth_and_estimate_decodable_from_the_file(demo_run):
    """robot_markers (visualization_msgs/MarkerArray) in the one .mcap file, decoded from
    its own schema (as Foxglove's 3D panel reads it): the simulator's truth and the
    controller's estimate, in the fixed frame, ending where the run ended."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from wheelarm_sim.robot_markers import FRAME_ID

    bag = Path(demo_run["files"]["bag_file"])
    last: dict[str, object] = {}
    schema_names = set()
    with bag.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for schema, _, _, msg in reader.iter_decoded_messages(topics=["/robot_markers"]):
            schema_names.add((schema.name, schema.encoding))
            (ns,) = {m.ns for m in msg.markers}
            assert {m.header.frame_id for m in msg.markers} == {FRAME_ID}
            last[ns] = msg
    assert schema_names == {("visualization_msgs/msg/MarkerArray", "ros2msg")}
    assert set(last) == {"true", "estimate"}
    # the run started only once estimate_markers had matched the controller's state (a
    # late match under load drew the trail from 2.66 s on: 6 points, a CI failure)
    from wheelarm_sim.robot_markers import ESTIMATE_MATCHED_LINE

    log = bag.parents[1] / "logs" / "estimate_markers.log"
    assert ESTIMATE_MATCHED_LINE in log.read_text(encoding="utf-8")
    n = demo_run["recorded_topics"]["/robot_markers"]
    assert n >= 2 * 25 * DURATION_S  # about 30 Hz of sim time from each
    from wheelarm_control.params import load_robot_params
    from wheelarm_control.share import config_file

    r_m = load_robot_params(config_file("robot.yaml")).r
    q2_end = math.radians(demo_run["final_state"]["q2_deg"])
    for msg in last.values():
        trail = msg.markers[-1]
        assert trail.type == 4 and len(trail.points) >= 10  # LINE_STRIP: the wheel's path
        # the last trail point is where the wheel ended (r q2), within the trail's step
        assert abs(trail.points[-1].x - r_m * q2_end) <= 0.011


def test_demo_with_the_robust_design_and_a_mismatched_simulator(tmp_path):
    """The main job with --params-file and --sim-params-file: the files it is given run."""
    import yaml

    from conftest import next_domain_id
    from wheelarm_control.share import config_file

    controller = config_file("controller_robust.yaml", "wheelarm_control")
    simulator = config_file("simulator_mismatch.yaml", "wheelarm_sim")
    # 15 s: on this plant the robust design is upright (dq2 within 0.5 deg/s for good) from
    # about 11.6 s; its wheel creeps back to q2(ts) slowly
    out = subprocess.run(
        [str(Path(sys.prefix) / "lib" / "wheelarm_tools" / "demo"), "--duration-s", "15",
         "--runs-dir", str(tmp_path), "--domain-id", str(next_domain_id()), "--json",
         "--keep-failed", "--params-file", str(controller), "--sim-params-file", str(simulator)],
        capture_output=True, timeout=240, check=False,
    )  # fmt: skip
    assert out.returncode == 0, demo_failure(out, tmp_path)
    summary = json.loads(out.stdout)
    params = Path(summary["run_dir"]) / "bag" / "params"
    ctrl = yaml.safe_load((params / "controller.yaml").read_text())["/**"]["ros__parameters"]
    sim = yaml.safe_load((params / "simulator.yaml").read_text())["/**"]["ros__parameters"]
    assert ctrl["level1_law"] == "robust" and ctrl["dq2_source"] == "gyro"
    assert sim["plant_scale"]["n1"] == 0.92 and sim["plant_scale"]["Kt1"] == 0.92
    assert summary["faults"] == [] and summary["simulator"]["upright"] is True
    assert [s["to"] for s in summary["mode_switches"]] == ["LQR"]
