"""A small Foxglove WebSocket protocol client for the tests (subprotocol foxglove.sdk.v1).

It speaks the protocol as the Foxglove app does, on the ``websockets`` package: JSON
text frames (serverInfo, advertise, subscribe, getParameters, setParameters, status,
advertiseServices, serviceCallFailure) and binary frames (message data: opcode 1, u32
subscription id, u64 log time, payload; time: opcode 2, u64; service call response:
opcode 3). Payloads are decoded with the advertised ``ros2msg`` schema by mcap_ros2's
dynamic decoder, which knows nothing of this project.
"""

from __future__ import annotations

import asyncio
import json
import struct
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import websockets
from mcap_ros2._dynamic import generate_dynamic

SUBPROTOCOL = "foxglove.sdk.v1"

#: How long after a channel's advertisement the client waits before subscribing to it [s].
#: foxglove-sdk 0.30's server can refuse a subscribe that follows a new channel's
#: advertisement at once ("attempted to subscribe to unknown channel: 11", no withdrawal
#: logged: test_live's '0 states' flake, 1 in 10 runs beside two busy loops). The app
#: subscribes on a user's action, long after.
SETTLE_S = 0.5


class FoxgloveClient:
    """One connection; :meth:`pump` reads frames into the lists until a condition holds."""

    def __init__(self, ws: Any) -> None:
        self.ws = ws
        self.server_info: dict[str, Any] = {}
        self.channels: dict[int, dict[str, Any]] = {}  # id -> advertised channel
        self.services: dict[str, dict[str, Any]] = {}  # name -> advertised service
        self.json: list[dict[str, Any]] = []  # every other JSON message, in order
        self.messages: list[tuple[int, int, bytes]] = []  # (subscription id, log time, data)
        self.times: list[int] = []  # server time broadcasts [ns]
        self.responses: list[tuple[int, int, str, bytes]] = []  # service call responses
        self._subs: dict[int, int] = {}  # subscription id -> channel id
        self._sub_topics: dict[int, str] = {}  # subscription id -> topic
        self._wanted: set[str] = set()  # the topics subscribed to, by name
        self._resubscribe: list[str] = []  # re-advertised under a new id: subscribe again
        self._advertised_at: dict[int, float] = {}  # channel id -> when it came [monotonic s]
        self._next = 1

    @classmethod
    async def connect(cls, url: str) -> FoxgloveClient:
        # close_timeout: the server answers a close frame only once the stream it is
        # sending ends (a lockstep run: 6 s); websockets would wait 10 s for that answer
        ws = await websockets.connect(
            url, subprotocols=[SUBPROTOCOL], max_size=None, close_timeout=1.0
        )
        client = cls(ws)
        await client.pump(lambda c: bool(c.server_info), 10.0)
        return client

    async def close(self) -> None:
        await self.ws.close()

    def _take(self, frame: str | bytes) -> None:
        if isinstance(frame, str):
            msg = json.loads(frame)
            op = msg.get("op")
            if op == "serverInfo":
                self.server_info = msg
            elif op == "advertise":
                for ch in msg["channels"]:
                    self.channels[ch["id"]] = ch
                    self._advertised_at[ch["id"]] = time.monotonic()
                    # as Foxglove's app does: a topic withdrawn and advertised again (a new
                    # channel id) is subscribed to again
                    if ch["topic"] in self._wanted and ch["id"] not in self._subs.values():
                        self._resubscribe.append(ch["topic"])
            elif op == "unadvertise":
                for cid in msg["channelIds"]:
                    self.channels.pop(cid, None)
            elif op == "advertiseServices":
                for svc in msg["services"]:
                    self.services[svc["name"]] = svc
            else:
                self.json.append(msg)
            return
        op = frame[0]
        if op == 1:
            sub, log_time = struct.unpack_from("<IQ", frame, 1)
            self.messages.append((sub, log_time, bytes(frame[13:])))
        elif op == 2:
            self.times.append(struct.unpack_from("<Q", frame, 1)[0])
        elif op == 3:
            service_id, call_id, n = struct.unpack_from("<III", frame, 1)
            encoding = frame[13 : 13 + n].decode()
            self.responses.append((service_id, call_id, encoding, bytes(frame[13 + n :])))

    async def pump(self, until: Callable[[FoxgloveClient], bool], timeout_s: float) -> bool:
        """Read frames until ``until(self)`` or ``timeout_s`` [s]; return whether it held."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        while not until(self):
            if self._resubscribe:
                topics, self._resubscribe = self._resubscribe, []
                await self.subscribe(topics)
            left = deadline - loop.time()
            if left <= 0:
                return False
            try:
                self._take(await asyncio.wait_for(self.ws.recv(), left))
            except TimeoutError:
                return until(self)
        return True

    def channel(self, topic: str) -> dict[str, Any] | None:
        """The newest advertised channel of ``topic`` (a withdrawn one may not be gone yet)."""
        found = [ch for ch in self.channels.values() if ch["topic"] == topic]
        return max(found, key=lambda ch: ch["id"]) if found else None

    async def subscribe(self, topics: list[str]) -> dict[str, int]:
        """Subscribe to each advertised topic of ``topics``; topic -> subscription id."""
        newest = max(
            (self._advertised_at.get(ch["id"], 0.0) for t in topics if (ch := self.channel(t))),
            default=0.0,
        )
        if (wait := newest + SETTLE_S - time.monotonic()) > 0:
            await self.pump(lambda c: False, wait)
        subs, out = [], {}
        for topic in topics:
            ch = self.channel(topic)
            assert ch is not None, f"{topic} not advertised: {sorted(self.topics())}"
            sid = self._next
            self._next += 1
            self._subs[sid] = ch["id"]
            self._sub_topics[sid] = topic
            self._wanted.add(topic)
            subs.append({"id": sid, "channelId": ch["id"]})
            out[topic] = sid
        await self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        return out

    def topics(self) -> set[str]:
        return {ch["topic"] for ch in self.channels.values()}

    def count(self, topic: str) -> int:
        """How many messages arrived on ``topic`` (cheap: for :meth:`pump`'s conditions)."""
        return sum(1 for sid, _, _ in self.messages if self._sub_topics.get(sid) == topic)

    def decoded(self, topic: str) -> list[tuple[int, Any]]:
        """(log time, message) of every message received on ``topic``, decoded from the
        channel's advertised schema."""
        ch = self.channel(topic)
        assert ch is not None and ch["encoding"] == "cdr" and ch["schemaEncoding"] == "ros2msg"
        decode = generate_dynamic(ch["schemaName"], ch["schema"])[ch["schemaName"]]
        return [
            (t, decode(data))
            for sid, t, data in self.messages
            if self._sub_topics.get(sid) == topic
        ]

    async def send_json(self, msg: dict[str, Any]) -> None:
        await self.ws.send(json.dumps(msg))

    def reply(self, op: str, request_id: str) -> dict[str, Any] | None:
        for msg in self.json:
            if msg.get("op") == op and msg.get("id") == request_id:
                return msg
        return None

    def statuses(self) -> list[dict[str, Any]]:
        return [m for m in self.json if m.get("op") == "status"]

    async def call_service(self, name: str, call_id: int, payload: bytes) -> None:
        svc = self.services[name]
        enc = svc["request"]["encoding"].encode()
        frame = struct.pack("<BIII", 2, svc["id"], call_id, len(enc)) + enc + payload
        await self.ws.send(frame)

    def response(self, name: str, call_id: int) -> Any:
        """The decoded response of call ``call_id`` to ``name`` (None if none yet)."""
        svc = self.services[name]
        for service_id, cid, encoding, data in self.responses:
            if service_id == svc["id"] and cid == call_id:
                assert encoding == "cdr"
                schema = svc["response"]
                return generate_dynamic(schema["schemaName"], schema["schema"])[
                    schema["schemaName"]
                ](data)
        return None


def run(coro: Any) -> Any:
    """Run a coroutine to its end (a test's client session)."""
    return asyncio.run(coro)


async def connected(url: str, topics: tuple[str, ...] = ()) -> FoxgloveClient:
    """A client connected to ``url`` once the server has advertised ``topics``."""
    client = await FoxgloveClient.connect(url)
    ok = await client.pump(lambda c: set(topics) <= c.topics(), 15.0)
    assert ok, f"not advertised: {set(topics) - client.topics()}"
    return client


def server_address(status: Path, procs: list[subprocess.Popen], timeout_s: float = 30.0) -> str:
    """The address a live server wrote to its status file; fails if one of ``procs`` dies."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            return json.loads(status.read_text())["address"]
        except (OSError, ValueError, KeyError):
            pass
        for p in procs:
            assert p.poll() is None, f"{p.args[0]} exited {p.returncode}"
        time.sleep(0.1)
    raise AssertionError(f"{status}: no address within {timeout_s} s")
