"""A flooding sensor topic faults the controller with 'flood' and loses its subscription."""

from __future__ import annotations

from wheelarm_control.flood import FLOOD_MAX_RATE_HZ, FLOOD_WINDOW_S, FloodGate

FAULT = 3


def test_flood_gate_counts_per_window():
    gate = FloodGate(max_rate_hz=100.0, window_s=0.1)  # 10 a window
    assert all(gate.arrive(0.0 + 0.001 * i) == "" for i in range(10))
    assert gate.arrive(0.011).startswith("flood: more than 10 messages in 0.1 s")
    # a new window starts over: a steady 90 Hz never floods
    gate = FloodGate(max_rate_hz=100.0, window_s=0.1)
    assert all(gate.arrive(i / 90.0) == "" for i in range(1000))
    # the defaults: a 1 kHz IMU is far from the limit
    gate = FloodGate()
    assert FLOOD_MAX_RATE_HZ * FLOOD_WINDOW_S == 200
    assert all(gate.arrive(0.001 * i) == "" for i in range(5000))


def test_a_flood_faults_closes_the_topic_and_reset_reopens_it(ros, monkeypatch):
    """The node's own callback at 10 kHz (a fake wall clock: 100 us a message)."""
    from sensor_msgs.msg import Imu
    from std_srvs.srv import Trigger

    import wheelarm_control.ros.node_inputs as node_inputs
    from wheelarm_control.ros.node import ControllerNode

    ctrl = ros.add(ControllerNode(context=ros.context))  # active, waiting for its sensors
    assert ctrl.lifecycle_state() == "active" and "imu/data" in ctrl._subs
    now = [1000.0]

    def fake_monotonic() -> float:
        now[0] += 1e-4
        return now[0]

    monkeypatch.setattr(node_inputs.time, "monotonic", fake_monotonic)
    msg = Imu()
    msg.orientation.w = 1.0
    for _ in range(1000):  # 0.1 s of a 10 kHz flood
        ctrl._on_imu(msg)
    monkeypatch.undo()
    ros.wait_for(lambda: ctrl.supervisor_state.mode == FAULT, 5.0, "the flood FAULT")
    reason = ctrl.supervisor_state.fault_reason
    assert reason.startswith("imu/data: flood: more than 200 messages in 0.1 s"), reason
    assert reason.endswith("its subscription is closed until ~/reset")
    # the tick closed that subscription (the executor gets its time back); the others stay
    assert "imu/data" not in ctrl._subs
    assert {"gyro/data", "joint_states"} <= ctrl._subs.keys()
    # ~/reset: the subscription is open again, and the fault cleared
    res = ctrl._srv_reset(Trigger.Request(), Trigger.Response())
    assert res.success, res.message
    assert "imu/data" in ctrl._subs
    ros.spin_until(lambda: False, timeout_s=0.2)
    assert ctrl.supervisor_state.mode != FAULT, ctrl.supervisor_state


def test_a_steady_1khz_imu_is_no_flood(ros, monkeypatch):
    from sensor_msgs.msg import Imu

    import wheelarm_control.ros.node_inputs as node_inputs
    from wheelarm_control.ros.node import ControllerNode

    ctrl = ros.add(ControllerNode(context=ros.context))
    now = [1000.0]

    def fake_monotonic() -> float:
        now[0] += 1e-3
        return now[0]

    monkeypatch.setattr(node_inputs.time, "monotonic", fake_monotonic)
    msg = Imu()
    msg.orientation.w = 1.0
    for _ in range(3000):  # 3 s at 1 kHz
        ctrl._on_imu(msg)
    monkeypatch.undo()
    assert not ctrl._flooded and "imu/data" in ctrl._subs
