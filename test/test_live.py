"""``ros2 run wheelarm_tools live`` with a real Foxglove-protocol client (not a mock).

The simulator (lockstep, idling at wall pace until the controller runs), the controller
(unconfigured) and two live servers run as processes on a domain of their own: one
with the defaults on sim time, one with tight bounds. The client
(test/foxglove_client.py, on ``websockets``) reads serverInfo and the advertisements,
subscribes, decodes the binary message data with the advertised ros2msg schema, gets
and sets parameters and calls the controller's services, as the Foxglove app does.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import websockets
from foxglove_client import SUBPROTOCOL, connected, run, server_address
from ros_helpers import logs_tail

from wheelarm_tools.demo import stop

LIB = Path(sys.prefix) / "lib"
LIVE = LIB / "wheelarm_tools" / "live"
#: Sim time [ns] stays far below wall time since 1970 (1.8e18 ns): a sim-time stamp.
SIM_TIME_MAX_NS = 10**13


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    from conftest import next_domain_id

    tmp = tmp_path_factory.mktemp("live")
    domain = next_domain_id()
    env = dict(os.environ)
    env.update(
        ROS_DOMAIN_ID=str(domain),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        AMENT_PREFIX_PATH=sys.prefix,
        PYTHONUNBUFFERED="1",
    )
    procs: list[subprocess.Popen] = []

    def start(name: str, cmd: list[str]) -> subprocess.Popen:
        log = (tmp / f"{name}.log").open("wb")
        p = subprocess.Popen(cmd, env=env, stdout=log, stderr=log, stdin=subprocess.DEVNULL)
        procs.append(p)
        return p

    try:
        start(
            "simulator",
            [str(LIB / "wheelarm_sim" / "simulator"), "--ros-args",
             "-p", "clock_mode:=lockstep", "-p", "duration_s:=300.0"],
        )  # fmt: skip
        # 300 s of plant time from ~/start: 50 s of wall time or more at the lockstep pace,
        # so the state stream outlasts the live server's match of its new subscription
        # under load (a 6 s run sent no state to the client in a loaded run, and a 30 s
        # one, 5 s of wall time, none in a CI run); the module's end stops it
        start(
            "controller",
            [str(LIB / "wheelarm_control" / "controller"), "--ros-args",
             "-p", "use_sim_time:=true", "-p", "autostart:=false"],
        )  # fmt: skip
        start("live", [str(LIVE), "--use-sim-time", "--port", "0", "--status-file", str(tmp / "a")])
        start(
            "live_tight",
            [str(LIVE), "--port", "0", "--status-file", str(tmp / "b"),
             "--max-subscriptions", "2", "--max-message-bytes", "1024"],
        )  # fmt: skip
        yield {
            "url": server_address(tmp / "a", procs),
            "tight_url": server_address(tmp / "b", procs),
            "tight_status": tmp / "b",
            "domain": domain,
            "tmp": tmp,
        }
    finally:
        for p in reversed(procs):
            stop(p)


def test_subprotocol_sdk_v1_is_accepted_and_websocket_v1_refused_with_400(stack):
    async def go():
        async with websockets.connect(stack["url"], subprotocols=[SUBPROTOCOL]) as ws:
            assert ws.subprotocol == SUBPROTOCOL
            assert json.loads(await ws.recv())["op"] == "serverInfo"
        with pytest.raises(websockets.InvalidStatus) as err:
            async with websockets.connect(stack["url"], subprotocols=["foxglove.websocket.v1"]):
                pass
        assert err.value.response.status_code == 400

    run(go())


def test_server_info_and_every_topic_advertised_with_its_ros2msg_schema(stack):
    from wheelarm_bag.typestore import make_typestore, msgdef_and_hash

    topics = ("/imu/data", "/joint_states", "/sim/true_state", "/clock", "/robot_markers")

    async def go():
        client = await connected(stack["url"], topics)
        await client.close()
        return client

    client = run(go())
    caps = set(client.server_info["capabilities"])
    assert {"parameters", "services", "time"} <= caps
    assert "clientPublish" not in caps  # clients cannot publish unless --allow-publish
    assert stack["url"].startswith("ws://127.0.0.1:")  # loopback only by default
    ts = make_typestore()
    for topic in topics:
        ch = client.channel(topic)
        assert ch["encoding"] == "cdr" and ch["schemaEncoding"] == "ros2msg", ch
        # the schema the bags carry (the .msg text with its dependencies), as Foxglove reads it
        assert ch["schema"] == msgdef_and_hash(ts, ch["schemaName"])[0]
    assert client.channel("/robot_markers")["schemaName"] == "visualization_msgs/msg/MarkerArray"


def test_subscribed_topics_arrive_as_raw_cdr_decoded_from_the_schema_on_sim_time(stack):
    async def go():
        client = await connected(stack["url"], ("/robot_markers", "/sim/true_state"))
        await client.subscribe(["/robot_markers", "/sim/true_state"])
        ok = await client.pump(
            lambda c: (
                c.count("/robot_markers") >= 3
                and c.count("/sim/true_state") >= 3
                and len(c.times) >= 3
            ),
            20.0,
        )
        await client.close()
        assert ok, (len(client.messages), len(client.times))
        return client

    client = run(go())
    for t, msg in client.decoded("/robot_markers"):
        assert {m.ns for m in msg.markers} == {"true"}
        assert {m.header.frame_id for m in msg.markers} == {"world"}
        assert 0 <= t < SIM_TIME_MAX_NS  # stamped with sim time (/clock)
    for _, msg in client.decoded("/sim/true_state"):
        assert list(msg.name) == ["q1", "q2", "q3"]
        assert msg.position[0] == pytest.approx(math.pi / 2)  # held on its four wheels
    # the server's time is sim time, and it goes forward
    assert all(0 <= t < SIM_TIME_MAX_NS for t in client.times)
    assert client.times == sorted(client.times)


def _direct_set(domain: int, name: str, value: float) -> tuple[bool, str, float]:
    """What ``ros2 param set /controller name value`` does: the node's own
    set_parameters service; (successful, reason, the value afterwards)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    try:
        node = rclpy.create_node("param_check", context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        client = AsyncParameterClient(node, "/controller")
        assert client.wait_for_services(timeout_sec=10.0)
        fut = client.set_parameters([Parameter(name, value=value)])
        ex.spin_until_future_complete(fut, timeout_sec=10.0)
        (result,) = fut.result().results
        fut = client.get_parameters([name])
        ex.spin_until_future_complete(fut, timeout_sec=10.0)
        (after,) = fut.result().values
        ex.shutdown()
        node.destroy_node()
        return result.successful, result.reason, after.double_value
    finally:
        rclpy.try_shutdown(context=ctx)


def test_parameters_set_and_refused_as_ros2_param_set_would(stack):
    async def go():
        client = await connected(stack["url"])
        # the nodes start with the stack: a loaded machine may list the controller's
        # parameters a few seconds after the simulator's, as the panel fills in for a user
        deadline = time.monotonic() + 30.0
        for attempt in itertools.count():
            rid = f"all{attempt}"
            await client.send_json({"op": "getParameters", "parameterNames": [], "id": rid})
            assert await client.pump(lambda c, rid=rid: c.reply("parameterValues", rid), 15.0)
            replied = client.reply("parameterValues", rid)["parameters"]
            listed = {p["name"]: p for p in replied}
            if any(n.startswith("/controller.") for n in listed) or time.monotonic() > deadline:
                break
            await client.pump(lambda c: False, 0.5)
        names = ["/controller.k1", "/controller.lambda2"]
        await client.send_json({"op": "getParameters", "parameterNames": names, "id": "g"})
        assert await client.pump(lambda c: c.reply("parameterValues", "g"), 15.0)
        before = {p["name"]: p["value"] for p in client.reply("parameterValues", "g")["parameters"]}
        assert set(before) == set(names), client.statuses()  # an empty reply says why
        k1 = before["/controller.k1"] + 0.5
        # a JSON number that is whole (3 for 3.0, as JavaScript writes it) sets a double too
        await client.send_json(
            {"op": "setParameters", "parameters": [{"name": "/controller.k1", "value": k1}],
             "id": "s1"}
        )  # fmt: skip
        assert await client.pump(lambda c: c.reply("parameterValues", "s1"), 15.0)
        await client.send_json(
            {"op": "setParameters",
             "parameters": [{"name": "/controller.lambda2", "value": 1.5}], "id": "s2"}
        )  # fmt: skip
        assert await client.pump(lambda c: c.reply("parameterValues", "s2") and c.statuses(), 15.0)
        await client.close()
        return client, listed, before, k1

    client, listed, before, k1 = run(go())
    # the Parameters panel lists the controller's and the simulator's parameters
    assert "/controller.k1" in listed and listed["/controller.k1"]["type"] == "float64"
    assert any(n.startswith("/simulator.") for n in listed)
    (set_k1,) = client.reply("parameterValues", "s1")["parameters"]
    assert set_k1["name"] == "/controller.k1" and set_k1["value"] == pytest.approx(k1)
    (kept,) = client.reply("parameterValues", "s2")["parameters"]
    assert kept["value"] == before["/controller.lambda2"]  # refused: the old value stays
    (status,) = [s for s in client.statuses() if "lambda2" in s["message"]]
    assert status["level"] == 2  # an error, shown in the app
    # the same two sets through the node's own path (ros2 param set): same outcome, reason
    ok, reason, after = _direct_set(stack["domain"], "lambda2", 1.5)
    assert not ok and reason and reason in status["message"]
    assert after == before["/controller.lambda2"]
    ok, _, after = _direct_set(stack["domain"], "k1", k1)
    assert ok and after == pytest.approx(k1)  # the value the client's set left


def test_bounds_refuse_subscriptions_over_the_limit_and_drop_large_messages(stack):
    topics = ["/sim/true_state", "/robot_markers", "/imu/data"]

    async def go():
        client = await connected(stack["tight_url"], tuple(topics))
        await client.subscribe(topics)  # --max-subscriptions 2: the third is refused
        ok = await client.pump(lambda c: c.count("/sim/true_state") >= 5 and c.statuses(), 15.0)
        await client.pump(lambda c: False, 1.0)  # markers would have come by now
        await client.close()
        assert ok
        return client

    client = run(go())
    assert client.decoded("/robot_markers") == []  # 4 kB > --max-message-bytes 1024
    assert any("--max-subscriptions" in s["message"] for s in client.statuses())
    assert client.decoded("/imu/data") == []
    deadline = time.monotonic() + 10.0  # the status file is rewritten once a second
    status = json.loads(stack["tight_status"].read_text())
    while status["dropped_large"] == 0 and time.monotonic() < deadline:
        time.sleep(0.2)
        status = json.loads(stack["tight_status"].read_text())
    assert status["dropped_large"] > 0 and status["refused_subscriptions"] >= 1


def test_a_client_cannot_advertise_by_default_and_nothing_reaches_motor_command(stack):
    async def go():
        client = await connected(stack["url"])
        await client.send_json(
            {"op": "advertise", "channels": [
                {"id": 1, "topic": "/motor_command", "encoding": "cdr",
                 "schemaName": "wheelarm_msgs/msg/MotorCommand", "schemaEncoding": "ros2msg"}]}
        )  # fmt: skip
        await client.pump(lambda c: c.statuses(), 5.0)
        await client.close()
        return client

    client = run(go())
    assert client.statuses(), "the server said nothing to a refused advertise"
    import rclpy

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=stack["domain"])
    try:
        node = rclpy.create_node("graph_check", context=ctx)
        time.sleep(1.0)
        writers = {i.node_name for i in node.get_publishers_info_by_topic("/motor_command")}
        assert "wheelarm_live" not in writers
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_services_start_and_reset_called_from_the_client(stack):
    """Last in the module: ~/start runs the transformation (the module's end stops it).

    The controller is configured first (as ``ros2 lifecycle set`` would), and the client
    subscribes to the state that the configure advertises before it calls ~/start: the
    server's discovery of a new topic under load took longer than a short lockstep run
    (subscribed after ~/start, a CI run got 0 states).
    """
    from lifecycle_msgs.msg import Transition
    from rclpy.serialization import serialize_message
    from std_srvs.srv import Trigger

    from wheelarm_tools.demo import Lifecycle

    empty = serialize_message(Trigger.Request())
    lifecycle = Lifecycle(stack["domain"])
    try:
        lifecycle.change(Transition.TRANSITION_CONFIGURE)
    finally:
        lifecycle.close()

    async def go():
        client = await connected(stack["url"])
        want = {"/controller/start", "/controller/stop", "/controller/reset"}
        assert await client.pump(lambda c: want <= set(c.services), 15.0)
        for name in want:
            assert client.services[name]["type"] == "std_srvs/srv/Trigger"
        # the controller's state appears once configured; it decodes from its schema
        assert await client.pump(lambda c: "/controller/state" in c.topics(), 15.0)
        await client.subscribe(["/controller/state"])
        await client.pump(lambda c: False, 1.0)  # the server's ROS subscription matches
        await client.call_service("/controller/start", 1, empty)
        assert await client.pump(lambda c: c.response("/controller/start", 1), 15.0)
        await client.pump(lambda c: c.count("/controller/state") >= 5, 45.0)
        await client.call_service("/controller/reset", 2, empty)
        assert await client.pump(lambda c: c.response("/controller/reset", 2), 15.0)
        await client.close()
        return client

    client = run(go())
    start = client.response("/controller/start", 1)
    assert (start.success, start.message) == (True, "activated")
    states = [m for _, m in client.decoded("/controller/state")]
    why = logs_tail(stack["tmp"] / f"{name}.log" for name in ("simulator", "controller", "live"))
    assert len(states) >= 5 and all(len(m.q_rad) == 3 for m in states), (len(states), why)
    assert {m.mode for m in states} & {1, 2}, why  # SMC or LQR: the run went
    reset = client.response("/controller/reset", 2)
    assert reset.success is True, reset.message
