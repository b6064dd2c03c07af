"""Bag -> arrays: the step between reading a run and reporting or re-running it.

Decodes the topics of a wheelarm run (``controller/state``, ``motor_command``,
``sim/true_state``, the three sensor topics) into NumPy arrays. Times are the
messages' ``header.stamp`` (sim time in lockstep), in ns (``*_ns``, int64) or in s
relative to ``t0_ns`` (``t``). Nothing here interprets the arrays further.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import numpy as np
import yaml
from numpy.typing import NDArray

from wheelarm_control.conventions import JointMap, pitch_from_quaternion, stamp_ns
from wheelarm_control.params import RobotParams, load_robot_params
from wheelarm_control.share import config_file

from .errors import BagError
from .metadata import read_metadata
from .reader import read_messages, topic_types
from .typestore import make_typestore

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


class SensorSeries(NamedTuple):
    """The sensor stream the controller consumes, already in the model's variables.

    ``rx_ns`` are the recorder's receive times, ``stamp_ns`` the sample times.
    ``joint_pos`` has columns in ``joint_names`` order (wheel L/R, arm L/R).
    """

    imu_stamp_ns: I64
    imu_rx_ns: I64
    q1: F  # pitch from the orientation quaternion [rad]
    gyro_stamp_ns: I64
    gyro_rx_ns: I64
    dq1: F  # angular_velocity.y [rad/s]
    joint_stamp_ns: I64
    joint_rx_ns: I64
    joint_pos: F  # (N, 4) [rad]


class BagRun(NamedTuple):
    """Everything of one run that a report or a re-run needs (None: topic not recorded)."""

    t0_ns: int
    state: StateSeries | None
    command: CommandSeries | None
    true: TrueSeries | None
    sensors: SensorSeries | None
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


def _sensors(msgs: dict, joint_names: tuple[str, ...]) -> SensorSeries | None:
    imu, gyro, joints = msgs.get(IMU_TOPIC), msgs.get(GYRO_TOPIC), msgs.get(JOINT_TOPIC)
    if not (imu and gyro and joints):
        return None
    pos = []
    decoder = JointMap(joint_names)
    for _, m in joints:
        row = [math.nan] * 4
        reason = decoder.decode(m, row)
        if reason:
            raise BagError(f"joint_states: {reason}")
        pos.append(row)
    return SensorSeries(
        imu_stamp_ns=np.array([_ns(m.header.stamp) for _, m in imu], dtype=np.int64),
        imu_rx_ns=np.array([t for t, _ in imu], dtype=np.int64),
        q1=np.array(
            [
                pitch_from_quaternion(
                    m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w
                )
                for _, m in imu
            ]
        ),
        gyro_stamp_ns=np.array([_ns(m.header.stamp) for _, m in gyro], dtype=np.int64),
        gyro_rx_ns=np.array([t for t, _ in gyro], dtype=np.int64),
        dq1=np.array([m.angular_velocity.y for _, m in gyro], dtype=np.float64),
        joint_stamp_ns=np.array([_ns(m.header.stamp) for _, m in joints], dtype=np.int64),
        joint_rx_ns=np.array([t for t, _ in joints], dtype=np.int64),
        joint_pos=np.array(pos, dtype=np.float64).reshape(-1, 4),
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


def load_run(
    bag: Path | str,
    joint_names: tuple[str, ...] = ("wheel_left", "wheel_right", "arm_left", "arm_right"),
) -> BagRun:
    """Read and decode a run from ``bag``.

    ``t0_ns`` is the stamp of the first ``controller/state`` (the controller's epoch),
    else of the first true state, else 0.

    Raises
    ------
    BagError
        The bag cannot be read, or a joint name is missing from joint_states.
    """
    bag = Path(bag)
    types = topic_types(bag)
    wanted = [
        t
        for t in (STATE_TOPIC, COMMAND_TOPIC, TRUE_TOPIC, IMU_TOPIC, GYRO_TOPIC, JOINT_TOPIC)
        if t in types
    ]
    msgs = read_messages(bag, wanted, make_typestore(tuple(types.values())), check=False)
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
    return BagRun(t0, state, command, true, _sensors(msgs, joint_names), _params(bag))


def run_robot(run: BagRun) -> RobotParams:
    """The robot of the run: ``robot.yaml`` stored with the bag, else the installed default."""
    text = run.params.get("robot.yaml")
    if text is not None:
        try:
            return RobotParams.from_mapping(yaml.safe_load(text))
        except yaml.YAMLError as err:
            raise BagError(f"robot.yaml stored with the bag: {err}") from None
    return load_robot_params(config_file("robot.yaml"))
