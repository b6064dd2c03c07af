"""Bag -> arrays: the step between reading a run and reporting or re-running it.

Decodes the topics of a wheelarm run (``controller/state``, ``motor_command``,
``sim/true_state``, the three sensor topics) into NumPy arrays. Times are the
messages' ``header.stamp`` (sim time in lockstep), in ns (``*_ns``, int64) or in s
relative to ``t0_ns`` (``t``). Nothing here interprets the arrays further.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import yaml
from numpy.typing import NDArray

from wheelarm_control.conventions import JointMap, stamp_ns
from wheelarm_control.node_params import NODE_DEFAULTS
from wheelarm_control.param_schema import CONTROLLER_KEYS
from wheelarm_control.params import ControllerParams, RobotParams, load_robot_params, ros_parameters
from wheelarm_control.sensor_decoding import SensorSetup, decode_sensor
from wheelarm_control.share import config_file
from wheelarm_control.tick import Samples, TickConfig

from .errors import BagError
from .metadata import read_metadata
from .reader import read_messages

F = NDArray[np.float64]
I64 = NDArray[np.int64]

STATE_TOPIC = "/controller/state"
COMMAND_TOPIC = "/motor_command"
TRUE_TOPIC = "/sim/true_state"
IMU_TOPIC = "/imu/data"
GYRO_TOPIC = "/gyro/data"
JOINT_TOPIC = "/joint_states"


class StateSeries(NamedTuple):
    """``controller/state`` as arrays: what the controller estimated and commanded.

    Satisfies ``wheelarm_tools.plots.TransformationSeries`` (t, q, u, s, theta_g, mode).
    """

    stamp_ns: I64  # (T,) tick times [ns]
    t: F  # (T,) s since t0_ns
    q: F  # (T, 3) estimate [rad]
    dq: F  # (T, 3) estimate [rad/s]
    theta_g: F  # (T,) rad
    dtheta_g: F  # (T,) rad/s
    s: F  # (T, 2) s1, s2 [rad/s]
    det_b: F  # (T,)
    u: F  # (T, 2) arm, wheel current [A] after saturation
    saturated: NDArray[np.bool_]  # (T,)
    mode: NDArray[np.int64]  # (T,) Mode values
    switch_time_s: F  # (T,) as the controller reports it (nan before)
    fault_reason: tuple[str, ...]  # (T,)


class CommandSeries(NamedTuple):
    """``motor_command`` as arrays."""

    stamp_ns: I64
    u: F  # (T, 2) [A]
    mode: NDArray[np.int64]


class TrueSeries(NamedTuple):
    """``sim/true_state`` (the plant's state, q1 q2 q3) as arrays."""

    stamp_ns: I64
    t: F
    q: F  # (T, 3) rad
    dq: F  # (T, 3) rad/s


class SensorStream(NamedTuple):
    """The recorded sensor messages as the controller got them, in stamp order.

    ``topic`` is the controller's name of each message's topic (``imu/data``,
    ``gyro/data``, ``joint_states``); decode them with
    :func:`wheelarm_control.sensor_decoding.decode_sensor` (:func:`sensor_series`,
    ``rerun``), which applies the run's sensor setup.
    """

    stamp_ns: I64  # (N,) header stamps [ns]
    rx_ns: I64  # (N,) the recorder's receive times [ns]
    topic: tuple[str, ...]  # (N,)
    msgs: tuple[Any, ...]  # (N,) sensor_msgs/Imu or JointState


class SensorSeries(NamedTuple):
    """The sensor stream decoded into the model's variables, one row per accepted sample.

    From :func:`sensor_series`: q1 (pitch of base_link, the IMU's mounting applied),
    dq1 (from gyro/data, or from imu/data with a combined IMU), the four encoder angles
    (and velocities, NaN when the message has none) in the slots of
    ``conventions.JOINT_SLOTS`` (wheel L/R, arm L/R), by the configured joint names.
    ``refused`` holds (stamp [ns], reason) of each message the node would refuse.
    """

    imu_stamp_ns: I64
    q1: F  # [rad]
    gyro_stamp_ns: I64
    dq1: F  # [rad/s]
    joint_stamp_ns: I64
    joint_pos: F  # (N, 4) [rad]
    joint_vel: F  # (N, 4) [rad/s]
    refused: tuple[tuple[int, str], ...]


class BagRun(NamedTuple):
    """Everything of one run that a report or a re-run needs (None: topic not recorded)."""

    t0_ns: int
    state: StateSeries | None
    command: CommandSeries | None
    true: TrueSeries | None
    sensors: SensorStream | None
    params: dict[str, str]  # params file name -> text (stored beside the bag)


def _ns(stamp) -> int:
    return int(stamp_ns(stamp))


def _state(msgs, t0_ns: int) -> StateSeries:
    st = [m for _, m in msgs]
    stamp = np.array([_ns(m.header.stamp) for m in st], dtype=np.int64)
    return StateSeries(
        stamp_ns=stamp,
        t=(stamp - t0_ns) * 1e-9,
        q=np.array([m.q_rad for m in st], dtype=np.float64).reshape(-1, 3),
        dq=np.array([m.dq_rad_s for m in st], dtype=np.float64).reshape(-1, 3),
        theta_g=np.array([m.theta_g_rad for m in st], dtype=np.float64),
        dtheta_g=np.array([m.dtheta_g_rad_s for m in st], dtype=np.float64),
        s=np.array([(m.s1, m.s2) for m in st], dtype=np.float64).reshape(-1, 2),
        det_b=np.array([m.det_b for m in st], dtype=np.float64),
        u=np.array([(m.arm_current_a, m.wheel_current_a) for m in st], dtype=np.float64).reshape(
            -1, 2
        ),
        saturated=np.array([m.saturated for m in st], dtype=bool),
        mode=np.array([m.mode for m in st], dtype=np.int64),
        switch_time_s=np.array([m.switch_time_s for m in st], dtype=np.float64),
        fault_reason=tuple(m.fault_reason for m in st),
    )


def _stream(msgs: dict) -> SensorStream | None:
    """The three sensor topics merged in stamp order (None: imu/data or joint_states not
    recorded; gyro/data may be missing: a combined IMU)."""
    if not (msgs.get(IMU_TOPIC) and msgs.get(JOINT_TOPIC)):
        return None
    rows = [
        (_ns(m.header.stamp), t, topic.lstrip("/"), m)
        for topic in (IMU_TOPIC, GYRO_TOPIC, JOINT_TOPIC)
        for t, m in msgs.get(topic, ())
    ]
    rows.sort(key=lambda r: r[0])  # stable: within a topic, arrival order on a tie
    return SensorStream(
        np.array([r[0] for r in rows], dtype=np.int64),
        np.array([r[1] for r in rows], dtype=np.int64),
        tuple(r[2] for r in rows),
        tuple(r[3] for r in rows),
    )


def sensor_series(stream: SensorStream, setup: SensorSetup, tc: TickConfig) -> SensorSeries:
    """Decode ``stream`` as the node does (:func:`decode_sensor`), each sample counted as
    received at its stamp; a refused message is listed in ``refused``, not raised."""
    joints = JointMap(setup.joint_names)
    sm = Samples()
    imu: list[tuple[int, float]] = []
    gyro: list[tuple[int, float]] = []
    jst: list[int] = []
    pos: list[list[float]] = []
    vel: list[list[float]] = []
    refused: list[tuple[int, str]] = []
    for stamp, topic, msg in zip(stream.stamp_ns, stream.topic, stream.msgs, strict=True):
        seen = (sm.imu_rx_ns, sm.gyro_rx_ns, sm.joint_rx_ns)
        sm.imu_rx_ns = sm.gyro_rx_ns = sm.joint_rx_ns = None
        bad = decode_sensor(setup, tc, joints, sm, topic, msg, int(stamp))
        if bad:
            refused.append((int(stamp), f"{topic}: {bad}"))
        if sm.imu_rx_ns is not None:
            imu.append((int(stamp), sm.q1_rad))
        if sm.gyro_rx_ns is not None:
            gyro.append((int(stamp), sm.dq1_rad_s))
        if sm.joint_rx_ns is not None:
            jst.append(sm.joint_stamp_ns)
            pos.append(list(sm.joint_pos_rad))
            vel.append(list(sm.joint_vel_rad_s) if sm.joint_has_vel else [math.nan] * 4)
        sm.imu_rx_ns, sm.gyro_rx_ns, sm.joint_rx_ns = (
            new if new is not None else old
            for new, old in zip((sm.imu_rx_ns, sm.gyro_rx_ns, sm.joint_rx_ns), seen, strict=True)
        )
    return SensorSeries(
        imu_stamp_ns=np.array([r[0] for r in imu], dtype=np.int64),
        q1=np.array([r[1] for r in imu], dtype=np.float64),
        gyro_stamp_ns=np.array([r[0] for r in gyro], dtype=np.int64),
        dq1=np.array([r[1] for r in gyro], dtype=np.float64),
        joint_stamp_ns=np.array(jst, dtype=np.int64),
        joint_pos=np.array(pos, dtype=np.float64).reshape(-1, 4),
        joint_vel=np.array(vel, dtype=np.float64).reshape(-1, 4),
        refused=tuple(refused),
    )


def _params(bag: Path) -> dict[str, str]:
    meta = read_metadata(bag) or {}
    custom = (meta.get("rosbag2_bagfile_information") or {}).get("custom_data") or {}
    out = {}
    for key, rel in custom.items():
        if key.startswith("wheelarm.params."):
            path = bag / rel
            if path.is_file():
                out[path.name] = path.read_text(encoding="utf-8")
    return out


def load_run(bag: Path | str) -> BagRun:
    """Read and decode a run from ``bag``.

    ``t0_ns`` is the stamp of the first ``controller/state`` (the controller's epoch),
    else of the first true state, else 0. The sensor messages stay as recorded
    (:class:`SensorStream`): how to decode them is the run's node parameters
    (:func:`run_params`, :func:`wheelarm_control.node_params.sensor_setup`).

    Raises
    ------
    BagError
        The bag cannot be read.
    """
    bag = Path(bag)
    wanted = (STATE_TOPIC, COMMAND_TOPIC, TRUE_TOPIC, IMU_TOPIC, GYRO_TOPIC, JOINT_TOPIC)
    msgs = read_messages(bag, wanted)
    for topic in msgs:  # by stamp (arrival order may differ slightly)
        msgs[topic].sort(key=lambda tm: _ns(tm[1].header.stamp))
    if msgs.get(STATE_TOPIC):
        t0 = _ns(msgs[STATE_TOPIC][0][1].header.stamp)
    elif msgs.get(TRUE_TOPIC):
        t0 = _ns(msgs[TRUE_TOPIC][0][1].header.stamp)
    else:
        t0 = 0
    state = _state(msgs[STATE_TOPIC], t0) if msgs.get(STATE_TOPIC) else None
    command = None
    if msgs.get(COMMAND_TOPIC):
        c = [m for _, m in msgs[COMMAND_TOPIC]]
        command = CommandSeries(
            np.array([_ns(m.header.stamp) for m in c], dtype=np.int64),
            np.array([(m.arm_current_a, m.wheel_current_a) for m in c], dtype=np.float64),
            np.array([m.mode for m in c], dtype=np.int64),
        )
    true = None
    if msgs.get(TRUE_TOPIC):
        tr = [m for _, m in msgs[TRUE_TOPIC]]
        for k, m in enumerate(tr):
            if len(m.position) < 3 or len(m.velocity) < 3:
                raise BagError(
                    f"{TRUE_TOPIC}: message {k} has {len(m.position)} positions and "
                    f"{len(m.velocity)} velocities, expected 3 each (q1, q2, q3)"
                )
        stamp = np.array([_ns(m.header.stamp) for m in tr], dtype=np.int64)
        true = TrueSeries(
            stamp,
            (stamp - t0) * 1e-9,
            np.array([m.position[:3] for m in tr], dtype=np.float64).reshape(-1, 3),
            np.array([m.velocity[:3] for m in tr], dtype=np.float64).reshape(-1, 3),
        )
    return BagRun(t0, state, command, true, _stream(msgs), _params(bag))


def run_robot(run: BagRun) -> RobotParams:
    """The robot of the run: ``robot.yaml`` stored with the bag, else the installed default."""
    text = run.params.get("robot.yaml")
    if text is not None:
        try:
            return RobotParams.from_mapping(yaml.safe_load(text))
        except yaml.YAMLError as err:
            raise BagError(f"robot.yaml stored with the bag: {err}") from None
    return load_robot_params(config_file("robot.yaml"))


def run_params(run: BagRun) -> tuple[ControllerParams, dict[str, Any]]:
    """The run's parameters: ``controller.yaml`` stored with the bag over the defaults.

    Returns
    -------
    ControllerParams
        The law's parameters.
    dict
        The node's own parameters (:data:`wheelarm_control.node_params.NODE_DEFAULTS`
        with the recorded values on top), and any other key the file carries.
    """
    values = ControllerParams.defaults().to_mapping()
    node: dict[str, Any] = dict(NODE_DEFAULTS)
    text = run.params.get("controller.yaml")
    if text is not None:
        try:
            data = ros_parameters(yaml.safe_load(text))
        except yaml.YAMLError as err:
            raise BagError(f"controller.yaml stored with the bag: {err}") from None
        if isinstance(data, dict):
            values.update({k: v for k, v in data.items() if k in CONTROLLER_KEYS})
            node.update({k: v for k, v in data.items() if k not in CONTROLLER_KEYS})
    return ControllerParams.from_mapping(values), node
