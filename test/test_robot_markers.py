"""robot_markers: the robot drawn from (q1, q2, q3) with the robot file's sizes
(wheelarm_sim.robot_markers, pure), and its MarkerArray publisher (wheelarm_sim.marker_pub)."""

from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wheelarm_control.params import load_robot_params
from wheelarm_control.share import config_file
from wheelarm_sim.robot_markers import (
    CUBE,
    CYLINDER,
    ESTIMATE_RGBA,
    LINE_STRIP,
    RobotDrawing,
    Trail,
)

ROBOT = load_robot_params(config_file("robot.yaml"))
ANGLE = st.floats(-math.pi, math.pi, allow_nan=False)
TOL_M = 1e-12  # a few roundings of lengths below 1 m


def rotate(q: tuple[float, float, float, float], v: tuple[float, float, float]) -> tuple:
    """v turned by the unit quaternion q = (x, y, z, w) (the rotation matrix, written out)."""
    x, y, z, w = q
    m = (
        (1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
        (2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
        (2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)),
    )
    return tuple(sum(m[i][j] * v[j] for j in range(3)) for i in range(3))


def by_name(drawing: RobotDrawing, q1: float, q2: float, q3: float) -> dict:
    return {
        part.name: (part, pose)
        for part, pose in zip(drawing.parts, drawing.poses(q1, q2, q3), strict=False)
    }


def lowest_z(part, pose) -> float:
    """The lowest corner of a box part at its pose [m]."""
    sx, sy, sz = (0.5 * s for s in part.scale)
    q = (pose.qx, pose.qy, pose.qz, pose.qw)
    corners = [
        rotate(q, (a * sx, b * sy, c * sz)) for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)
    ]
    return pose.z + min(c[2] for c in corners)


def test_upright_robot_stands_on_its_axle_with_the_arms_up():
    parts = by_name(RobotDrawing(ROBOT), 0.0, 0.0, 0.0)
    r, l1, length = ROBOT.r, ROBOT.l1, ROBOT.L
    body, pose = parts["body"]
    assert body.shape == CUBE and body.scale[2] == pytest.approx(2 * l1)
    assert (pose.x, pose.z) == pytest.approx((0.0, r + l1))
    _, tip = parts["front_wheel_left"]
    assert (tip.x, tip.z) == pytest.approx((0.0, r + length))
    _, arm = parts["arm_right"]
    assert (arm.x, arm.z) == pytest.approx((0.0, r + 0.5 * length))
    assert parts["wheel_left"][1].y > 0 > parts["wheel_right"][1].y  # y left (REP-103)


def test_lying_start_body_rests_on_the_floor_arms_up_and_back():
    """q1 = 90 deg, q3 = -120 deg (conventions: the arms 30 deg behind the vertical)."""
    parts = by_name(RobotDrawing(ROBOT), math.radians(90), 0.0, math.radians(-120))
    assert lowest_z(*parts["body"]) == pytest.approx(0.0, abs=TOL_M)
    assert parts["body"][1].x == pytest.approx(ROBOT.l1)  # lies along +x
    _, tip = parts["front_wheel_left"]
    a = math.radians(-30)
    assert (tip.x, tip.z) == pytest.approx((ROBOT.L * math.sin(a), ROBOT.r + ROBOT.L * math.cos(a)))
    floor, fpose = parts["floor"]
    assert fpose.z + 0.5 * floor.scale[2] == pytest.approx(0.0)  # its top face is z = 0


@settings(max_examples=200, deadline=None)
@given(q1=ANGLE, q2=st.floats(-50.0, 50.0), q3=ANGLE)
def test_any_state_keeps_the_robot_file_lengths_and_unit_quaternions(q1, q2, q3):
    parts = by_name(RobotDrawing(ROBOT), q1, q2, q3)
    _, wheel = parts["wheel_left"]
    assert (wheel.x, wheel.z) == pytest.approx((ROBOT.r * q2, ROBOT.r), abs=1e-9)  # rolling
    for side in ("left", "right"):
        _, arm = parts[f"arm_{side}"]
        _, tip = parts[f"front_wheel_{side}"]
        assert math.hypot(tip.x - wheel.x, tip.z - wheel.z) == pytest.approx(ROBOT.L)
        # the arm cylinder's axis (its z) points from the axle to the front wheel
        axis = rotate((arm.qx, arm.qy, arm.qz, arm.qw), (0.0, 0.0, 1.0))
        assert axis[0] * ROBOT.L == pytest.approx(tip.x - wheel.x, abs=1e-9)
        assert axis[2] * ROBOT.L == pytest.approx(tip.z - wheel.z, abs=1e-9)
    _, body = parts["body"]
    assert math.hypot(body.x - wheel.x, body.z - wheel.z) == pytest.approx(ROBOT.l1)
    for _, pose in parts.values():
        assert math.hypot(pose.qx, pose.qy, pose.qz, pose.qw) == pytest.approx(1.0)
    # a wheel's axis lies along the axle whatever the state; its spoke turns with q2
    _, spoke = parts["wheel_spoke_left"]
    along = rotate((spoke.qx, spoke.qy, spoke.qz, spoke.qw), (1.0, 0.0, 0.0))
    assert (along[0], along[2]) == pytest.approx((math.cos(q2), -math.sin(q2)), abs=1e-9)
    axis = rotate((wheel.qx, wheel.qy, wheel.qz, wheel.qw), (0.0, 0.0, 1.0))
    assert abs(axis[1]) == pytest.approx(1.0)


def test_sizes_come_from_the_robot_file():
    big = dataclasses.replace(ROBOT, r=0.3, L=0.7, l1=0.25)
    parts = {p.name: p for p in RobotDrawing(big).parts}
    assert parts["wheel_left"].shape == CYLINDER
    assert parts["wheel_left"].scale[:2] == (0.6, 0.6)
    assert parts["front_wheel_right"].scale[:2] == (0.6, 0.6)
    assert parts["arm_left"].scale[2] == 0.7
    assert parts["body"].scale == pytest.approx((0.6, parts["body"].scale[1], 0.5))


def test_estimate_is_translucent_without_a_floor_and_ends_in_the_trail():
    truth, est = RobotDrawing(ROBOT), RobotDrawing(ROBOT, estimate=True)
    names = [p.name for p in truth.parts]
    assert names[0] == "floor" and "floor" not in [p.name for p in est.parts]
    assert all(p.rgba == ESTIMATE_RGBA for p in est.parts) and ESTIMATE_RGBA[3] < 1.0
    assert all(p.rgba[3] == 1.0 for p in truth.parts)
    for d in (truth, est):
        assert d.parts[-1].shape == LINE_STRIP and d.parts[-1].name == "trail"
        assert len(d.poses(0.1, 0.2, 0.3)) == len(d.parts) - 1


def test_trail_keeps_a_point_per_step_bounded_and_refuses_nan():
    trail = Trail(step_m=0.25, max_points=5)
    kept = [trail.add(0.125 * i) for i in range(40)]  # 0 .. 4.875 m (exact in binary)
    assert sum(kept) == 20 and len(trail.points) == 5  # 20 kept, the oldest 15 dropped
    assert [p[0] for p in trail.points] == [3.75, 4.0, 4.25, 4.5, 4.75]
    assert not trail.add(math.nan) and not trail.add(math.inf)
    trail.clear()
    assert trail.points == [] and trail.add(1.0)
    with pytest.raises(ValueError, match="step_m"):
        Trail(step_m=0.0)


class _FakePub:
    topic_name = "/robot_markers"

    def __init__(self) -> None:
        self.sent: list = []

    def publish(self, msg) -> None:
        from rclpy.serialization import serialize_message

        self.sent.append((msg, serialize_message(msg)))


class _FakeNode:
    def __init__(self) -> None:
        self.pub = _FakePub()

    def create_publisher(self, msg_type, topic, qos, **kwargs):
        assert topic == "robot_markers"
        return self.pub


def test_publisher_draws_at_30_hz_of_the_stamps_one_reused_message_decodable():
    from rosbags.typesys import Stores, get_typestore

    from wheelarm_sim.marker_pub import MarkerPublisher

    node = _FakeNode()
    pub = MarkerPublisher(node, ROBOT, ns="true")
    for k in range(301):  # 3 s of a 100 Hz state
        pub.update(k * 10_000_000, 0.5, 0.01 * k, -0.5)
    sent = node.pub.sent
    assert 89 <= len(sent) <= 91  # 30 Hz of sim time, not per call
    assert all(msg is sent[0][0] for msg, _ in sent)  # built once, updated in place
    ts = get_typestore(Stores.ROS2_JAZZY)
    last = ts.deserialize_cdr(sent[-1][1], "visualization_msgs/msg/MarkerArray")
    assert {m.ns for m in last.markers} == {"true"}
    assert [m.id for m in last.markers] == list(range(len(last.markers)))
    body = last.markers[1]
    k = (body.header.stamp.sec * 10**9 + body.header.stamp.nanosec) // 10_000_000
    assert body.header.frame_id == "world" and k >= 297
    q2 = 0.01 * k
    assert body.pose.position.x == pytest.approx(ROBOT.r * q2 + ROBOT.l1 * math.sin(0.5))
    trail = last.markers[-1]
    assert trail.type == LINE_STRIP and len(trail.points) >= 2  # the wheel moved 0.6 m
    assert trail.points[-1].x == pytest.approx(ROBOT.r * q2, abs=0.01)


def test_publisher_skips_a_nan_estimate_and_restarts_on_time_going_back():
    from wheelarm_sim.marker_pub import MarkerPublisher

    node = _FakeNode()
    pub = MarkerPublisher(node, ROBOT, ns="estimate", estimate=True)
    assert not pub.update(0, math.nan, 0.0, 0.0)
    assert pub.update(10_000_000, 0.0, 0.0, 0.0)
    assert pub.update(50_000_000, 0.0, 1.0, 0.0)
    assert len(node.pub.sent[-1][0].markers[-1].points) == 2
    assert pub.update(0, 0.0, 0.0, 0.0)  # a new run: drawn at once, the trail restarted
    assert len(node.pub.sent[-1][0].markers[-1].points) == 1
