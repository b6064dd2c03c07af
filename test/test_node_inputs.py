"""Standard state streams into the controller node (in-process, real DDS).

ros2_control's joint_state_broadcaster publishes every joint with velocities; a robot
with one IMU publishes orientation and rate in one message, in the IMU's own frame.
"""

from __future__ import annotations

import math

import pytest
from ros_helpers import PERIOD_NS, ScriptedRobot, make_controller

from wheelarm_control.conventions import ImuMount, pitch_quaternion, wheel_encoder_from_q2

SMC, FAULT = 1, 3
JSB_NAMES = ["caster_left", "wheel_left", "arm_right", "wheel_right", "caster_right", "arm_left"]


def jsb_joints(robot, t_ns, q1, q2, q3, wheel_rate=0.0, arm_rate=0.0):
    """joint_states as a joint_state_broadcaster gives it: every joint, in its order."""
    wheel = wheel_encoder_from_q2(q2, q1)
    by_name = {
        "caster_left": (0.7, 3.0),
        "caster_right": (-0.2, -1.0),
        "wheel_left": (wheel, wheel_rate),
        "wheel_right": (wheel, wheel_rate),
        "arm_left": (q3, arm_rate),
        "arm_right": (q3, arm_rate),
    }
    robot.joints(
        t_ns,
        0.0,
        0.0,
        names=JSB_NAMES,
        position=[by_name[n][0] for n in JSB_NAMES],
        velocity=[by_name[n][1] for n in JSB_NAMES],
    )


@pytest.mark.parametrize("use_velocities", [False, True])
def test_joint_state_broadcaster_stream_with_extra_joints(ros, use_velocities):
    make_controller(ros, params={"use_encoder_velocities": use_velocities})
    robot = ScriptedRobot(ros)
    robot.wait_connected()
    q1, q3, dq1 = math.pi / 2, math.radians(-120.0), 0.05
    st = None
    for k in range(1, 5):
        t = k * PERIOD_NS
        robot.imu(t, q1)
        robot.gyro(t, dq1)
        jsb_joints(robot, t, q1, 0.01 * k, q3, wheel_rate=0.4, arm_rate=0.2)
        st = robot.advance(t)
    assert st.mode == SMC, st.fault_reason
    assert st.q_rad[2] == pytest.approx(q3)
    if use_velocities:  # dq2 = wheel rate (relative to the body) + dq1
        assert st.dq_rad_s[1] == pytest.approx(0.4 + dq1)
        assert st.dq_rad_s[2] == pytest.approx(0.2)
    else:  # difference quotients of the angles: q2 grows 0.01 rad per 10 ms
        assert st.dq_rad_s[1] == pytest.approx(1.0, abs=1e-6)
        assert st.dq_rad_s[2] == pytest.approx(0.0, abs=1e-9)


def test_a_missing_configured_joint_still_faults(ros):
    make_controller(ros)
    robot = ScriptedRobot(ros)
    robot.wait_connected()
    t = PERIOD_NS
    robot.imu(t, 1.0)
    robot.gyro(t, 0.0)
    robot.joints(
        t, 0, 0, names=["caster", "wheel_left", "wheel_right", "arm_left"], position=[0.0] * 4
    )
    st = robot.advance(t)
    assert st.mode == FAULT and "missing ['arm_right']" in st.fault_reason


def test_one_combined_imu_no_gyro_topic(ros):
    """rate_from_imu: orientation and angular velocity from imu/data alone."""
    make_controller(ros, params={"rate_from_imu": True})
    robot = ScriptedRobot(ros)
    pubs = (robot.imu_pub, robot.joint_pub, robot.clock_pub)
    ros.wait_for(lambda: all(p.get_subscription_count() > 0 for p in pubs), 10.0, "subscriptions")
    assert robot.gyro_pub.get_subscription_count() == 0  # nobody listens to gyro/data
    st = None
    for k in range(1, 4):
        t = k * PERIOD_NS
        robot.imu(t, math.pi / 2, rate=(0.0, 0.3, 0.0))
        robot.joints(t, wheel_encoder_from_q2(0.0, math.pi / 2), math.radians(-120.0))
        st = robot.advance(t)
    assert st.mode == SMC, st.fault_reason
    assert st.dq_rad_s[0] == pytest.approx(0.3)


@pytest.mark.parametrize(
    ("rpy_deg", "told"),
    [((0.0, 0.0, 180.0), True), ((0.0, 0.0, 180.0), False), ((90.0, 0.0, 0.0), True)],
)
def test_a_rotated_imu(ros, rpy_deg, told):
    """An IMU mounted turned about z (or x): right signs only with its mounting given."""
    params = {"rate_from_imu": True}
    if told:
        params["imu_mount_rpy_deg"] = list(rpy_deg)
    make_controller(ros, params=params)
    robot = ScriptedRobot(ros)
    pubs = (robot.imu_pub, robot.joint_pub, robot.clock_pub)
    ros.wait_for(lambda: all(p.get_subscription_count() > 0 for p in pubs), 10.0, "subscriptions")
    mount = ImuMount(*(math.radians(v) for v in rpy_deg))
    q1, dq1 = math.radians(60.0), 0.25
    st = None
    for k in range(1, 4):
        t = k * PERIOD_NS
        robot.imu(t, q1, quat=mount.imu_quaternion(*pitch_quaternion(q1)), rate=mount.imu_rate(dq1))
        robot.joints(t, wheel_encoder_from_q2(0.0, q1), math.radians(-120.0))
        st = robot.advance(t)
    if told:
        assert st.q_rad[0] == pytest.approx(q1, abs=1e-9)
        assert st.dq_rad_s[0] == pytest.approx(dq1, abs=1e-9)
    else:
        assert abs(st.q_rad[0] - q1) > 0.1 or abs(st.dq_rad_s[0] - dq1) > 0.1


def test_imu_frame_id_is_checked_when_given(ros):
    make_controller(ros, params={"imu_frame_id": "imu_link"})
    robot = ScriptedRobot(ros)
    robot.wait_connected()
    st = robot.tick(PERIOD_NS)  # the scripted robot's IMU carries no frame_id
    assert st.mode == FAULT and "frame_id" in st.fault_reason
