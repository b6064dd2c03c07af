"""A property test of the whole controller node (issue 20): whatever it is asked, it
answers and goes on, and nothing unsafe reaches the wire.

Random sequences of lifecycle requests (valid and invalid, through the change_state
service's callback as the executor calls it), Trigger requests, parameter sets
(through the set_parameters service: any type, NaN, huge, wrong sizes, valid changes),
sensor messages (through the subscription callbacks: NaN, huge, odd stamps, wrong
joint names) and control ticks (the timer callback, at a sim time the test sets) are
driven at an in-process controller. No callback may raise (the executor would end
the process), every service answers with its own response type, and every command
published (``Publisher.publish`` recorded) is finite, within the current limits in
force, and zero unless the mode is SMC or LQR.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import next_domain_id

PERIOD_NS = 10_000_000
SMC, LQR = 1, 2
EFFORT_TOPIC = "/effort_controller/commands"


@pytest.fixture(scope="module")
def context():
    import rclpy

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=next_domain_id())
    yield ctx
    rclpy.try_shutdown(context=ctx)


# ------------------------------------------------------------------ strategies

_floats = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, 1e300, -1e300, 1e155, math.nan, math.inf]),
)
_VALID = [
    ("dq2_source", "gyro"), ("dq2_source", "angle"), ("q1_filter_tau_s", 0.05),
    ("i_max_wheel_a", 5.0), ("i_max_arm_a", 1.0), ("k1", 10.0), ("switch_enabled", False),
    ("gyro_rate_limit_deg_s", 100.0), ("velocity_filter_tau_s", 0.02),
    ("use_encoder_velocities", True), ("level1_law", "robust"), ("eso_bandwidth_rad_s", 20.0),
    ("reaching_i_frac", 0.5), ("q_lq", [1.0] * 6), ("c", 0.0), ("gyro_accel_limit_deg_s2", 10.0),
    ("sensor_timeout_periods", 2.0), ("wheel_joints", ["a", "b"]),
]  # fmt: skip


def _names():
    from wheelarm_control.node_params import SCHEMA

    return [*SCHEMA, "no_such", ""]


_any_value = st.one_of(
    _floats,
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.booleans(),
    st.text(max_size=20),
    st.lists(_floats, max_size=8),
    st.lists(st.text(max_size=8), max_size=6),
    st.just(None),  # unset
    st.just("type99"),  # a type rclpy does not know
)

lifecycle = st.tuples(st.just("lifecycle"), st.sampled_from([0, 1, 2, 3, 4, 5, 6, 7, 8, 10, 99]))
trigger = st.tuples(st.just("trigger"), st.sampled_from(["start", "stop", "reset"]))
param = st.one_of(
    st.tuples(st.just("param"), st.sampled_from(_names()), _any_value),
    st.sampled_from(_VALID).map(lambda kv: ("param", *kv)),
)
imu = st.tuples(
    st.just("imu"),
    st.one_of(st.floats(0.0, math.pi), _floats),  # q1
    st.sampled_from([None, None, None, (1.0, 1.0, 0.0, 0.0), (math.nan, 0.0, 0.0, 1.0)]),
    st.sampled_from([0, 0, 0, -1, 10**12]),  # stamp offset [ns] (-1: unset)
)
gyro = st.tuples(
    st.just("gyro"), st.one_of(st.floats(-5.0, 5.0), _floats), st.sampled_from([0, 0, -1, 10**12])
)
joints = st.tuples(
    st.just("joints"),
    st.one_of(st.floats(-3.0, 3.0), _floats),  # wheel
    st.one_of(st.floats(-3.0, 0.0), _floats),  # arm
    st.sampled_from(["ok", "ok", "ok", "missing", "twice", "short", "extra"]),
    st.sampled_from([0, 0, 0, -1, 10**12]),
)
# periods on; 0: the executor calling the timer again at the same clock reading
tick = st.tuples(st.just("tick"), st.sampled_from([0, 1, 1, 1, 1, 2, 5, 30]))
# a period of good data: the three sensors near the four-wheeled pose, then a tick
good = st.tuples(
    st.just("good"),
    st.floats(1.0, 1.6),  # q1 [rad]
    st.floats(-0.5, 0.5),  # dq1 [rad/s]
    st.floats(-0.2, 0.2),  # wheel [rad]
    st.floats(-2.2, -1.8),  # arm [rad]
)
watch = st.just(("watch",))
steps = st.lists(
    st.one_of(
        good,  # (3 in 5 steps, and the simplest: the controller drives between the others)
        good,
        good,
        st.one_of(lifecycle, trigger, param, imu, gyro, joints, tick, watch),
        st.just(("trigger", "reset")),  # out of a FAULT, to drive again
    ),
    min_size=20,
    max_size=80,
)


# ------------------------------------------------------------------ driving


def _parameter_value(value):
    from rcl_interfaces.msg import ParameterType, ParameterValue

    t = ParameterType
    if value is None:
        return ParameterValue(type=t.PARAMETER_NOT_SET)
    if value == "type99":
        return ParameterValue(type=99)
    if isinstance(value, bool):
        return ParameterValue(type=t.PARAMETER_BOOL, bool_value=value)
    if isinstance(value, int):
        return ParameterValue(type=t.PARAMETER_INTEGER, integer_value=value)
    if isinstance(value, float):
        return ParameterValue(type=t.PARAMETER_DOUBLE, double_value=value)
    if isinstance(value, str):
        return ParameterValue(type=t.PARAMETER_STRING, string_value=value)
    if all(isinstance(v, str) for v in value) and value:
        return ParameterValue(type=t.PARAMETER_STRING_ARRAY, string_array_value=value)
    return ParameterValue(type=t.PARAMETER_DOUBLE_ARRAY, double_array_value=list(value))


class Driver:
    """Calls the node's callbacks as the executor would, and records the wire."""

    def __init__(self, node) -> None:
        from rclpy.time import Time

        self.node = node
        self.t_ns = 1_000_000_000
        self.Time = Time
        self.services = {s.srv_name.rsplit("/", 1)[-1]: s for s in node.services}
        self.set_time(self.t_ns)

    def set_time(self, t_ns: int) -> None:
        clock = self.node.get_clock()
        clock._set_ros_time_is_active(True)
        clock.set_ros_time_override(self.Time(nanoseconds=t_ns, clock_type=clock.clock_type))

    def service(self, name: str, request):
        srv = self.services[name]
        response = srv.callback(request, srv.srv_type.Response())
        assert isinstance(response, srv.srv_type.Response), (name, response)
        return response

    def step(self, s) -> None:
        from lifecycle_msgs.srv import ChangeState
        from rcl_interfaces.msg import Parameter as ParameterMsg
        from rcl_interfaces.srv import SetParameters
        from std_srvs.srv import Trigger

        kind = s[0]
        node = self.node
        configured = bool(node._subs)
        if kind == "lifecycle":
            req = ChangeState.Request()
            req.transition.id = s[1]
            self.service("change_state", req)
        elif kind == "trigger":
            self.service(s[1], Trigger.Request())
        elif kind == "param":
            msg = ParameterMsg(name=s[1], value=_parameter_value(s[2]))
            res = self.service("set_parameters", SetParameters.Request(parameters=[msg]))
            assert len(res.results) == 1
        elif kind == "tick":
            self.t_ns += s[1] * PERIOD_NS
            self.set_time(self.t_ns)
            if node._timer is not None:
                node._on_tick()
        elif kind == "watch":
            node._watch.check()
        elif kind == "good":
            _, q1, dq1, wheel, arm = s
            if configured:
                self._sensor(("imu", q1, None, 0))
                self._sensor(("gyro", dq1, 0))
                self._sensor(("joints", wheel, arm, "ok", 0))
            self.step(("tick", 1))
        elif configured:
            self._sensor(s)

    def _stamp(self, offset: int, msg) -> None:
        from wheelarm_control.conventions import set_stamp

        if offset >= 0:
            set_stamp(msg.header.stamp, self.t_ns + offset)

    def _sensor(self, s) -> None:
        from sensor_msgs.msg import Imu, JointState

        from wheelarm_control.conventions import pitch_quaternion

        node = self.node
        if s[0] == "imu":
            m = Imu()
            try:
                quat = s[2] if s[2] is not None else pitch_quaternion(s[1])
            except (ValueError, OverflowError):
                quat = (math.nan, 0.0, 0.0, 1.0)
            o = m.orientation
            o.x, o.y, o.z, o.w = quat
            self._stamp(s[3], m)
            node._on_imu(m)
        elif s[0] == "gyro":
            m = Imu()
            m.orientation_covariance[0] = -1.0
            m.angular_velocity.y = s[1]
            self._stamp(s[2], m)
            node._on_gyro(m)
        else:
            _, wheel, arm, names, offset = s
            m = JointState()
            base = ["wheel_left", "wheel_right", "arm_left", "arm_right"]
            pos = [wheel, wheel, arm, arm]
            if names == "missing":
                base, pos = base[:3], pos[:3]
            elif names == "twice":
                base = [*base[:3], "arm_left"]
            elif names == "short":
                pos = pos[:2]
            elif names == "extra":
                base, pos = [*base, "caster"], [*pos, 0.0]
            m.name, m.position = base, pos
            self._stamp(offset, m)
            node._on_joints(m)


def _check_wire(wire) -> None:
    """Every command finite, within the limits in force, zero unless SMC or LQR."""
    from wheelarm_msgs.msg import ControllerState, MotorCommand

    for i, (msg, rt) in enumerate(wire):
        if isinstance(msg, MotorCommand):
            u = (msg.arm_current_a, msg.wheel_current_a)
            assert all(math.isfinite(v) for v in u), msg
            if rt is None or msg.mode not in (SMC, LQR):
                assert u == (0.0, 0.0), msg
            else:
                ctrl = rt.cfg.ctrl
                assert abs(u[0]) <= ctrl.i_max_arm_a and abs(u[1]) <= ctrl.i_max_wheel_a, msg
        elif not isinstance(msg, ControllerState):  # effort: no mode of its own
            data = list(msg.data)
            assert len(data) == 4 and all(math.isfinite(v) for v in data), data
            after = wire[i + 1][0] if i + 1 < len(wire) else None
            live = isinstance(after, ControllerState) and after.mode in (SMC, LQR)
            if rt is None or not live:
                assert data == [0.0] * 4, (data, after)
            else:
                ctrl, em = rt.cfg.ctrl, rt.effort
                bound = {0: em.arm_nm_per_a * ctrl.i_max_arm_a,
                         1: em.wheel_nm_per_a * ctrl.i_max_wheel_a}  # fmt: skip
                for v, k in zip(data, em.kinds, strict=True):
                    assert abs(v) <= bound[k] * (1 + 1e-12), (data, bound)


@settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(
    interface=st.sampled_from(["motor_command", "effort"]),
    autostart=st.sampled_from([True, True, True, False]),
    sequence=steps,
)
def test_no_request_kills_the_node_and_the_wire_stays_safe(context, interface, autostart, sequence):
    import rclpy.publisher
    from rclpy.parameter import Parameter

    from wheelarm_control.ros.node import ControllerNode
    from wheelarm_msgs.msg import ControllerState, MotorCommand

    wire: list = []
    node_box: list = []
    original = rclpy.publisher.Publisher.publish

    def record(pub, msg):
        if isinstance(msg, MotorCommand | ControllerState) or pub.topic_name == EFFORT_TOPIC:
            node = node_box[0] if node_box else None
            copy = type(msg)()
            if isinstance(msg, MotorCommand):
                copy.arm_current_a, copy.wheel_current_a = msg.arm_current_a, msg.wheel_current_a
                copy.mode = msg.mode
            elif isinstance(msg, ControllerState):
                copy.mode = msg.mode
            else:
                copy.data = list(msg.data)
            wire.append((copy, node.runtime if node is not None else None))
        return original(pub, msg)

    rclpy.publisher.Publisher.publish = record
    node = None
    try:
        node = ControllerNode(
            context=context,
            parameter_overrides=[
                Parameter("use_sim_time", value=True),
                Parameter("autostart", value=autostart),
                Parameter("command_interface", value=interface),
            ],
        )
        node_box.append(node)
        driver = Driver(node)
        for s in sequence:
            driver.step(s)
            assert node.lifecycle_state() in ("unconfigured", "inactive", "active", "finalized")
    finally:
        rclpy.publisher.Publisher.publish = original
        if node is not None:
            node.destroy_node()
    _check_wire(wire)
