"""The live view: foxglove_server's core (rates, client messages, parameter names), and the
server as a Foxglove client meets it — a client written from the Foxglove WebSocket
protocol's spec (subprotocol foxglove.sdk.v1, JSON ops and binary frames over the
`websockets` library; none of the SDK's classes), against `irb1200 up --foxglove` and
against a bag played back."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import struct
import subprocess
import sys
import time

import pytest
from conftest import IRB1200, free_port, next_domain
from irb1200_foxglove import bridge

SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA, TIME = 1, 2  # the server's binary opcodes
CLIENT_MESSAGE_DATA = 1


def test_rates_streams_at_the_stream_rate_and_entries_override():
    rates = bridge.topic_rates(["/joint_states", "/clock"], 50.0, bridge.parse_rates(["/tf=10", "/clock=0"]))
    assert rates == {"/joint_states": 50.0, "/tf": 10.0}
    assert bridge.topic_rates(["/joint_states"], 0.0, {}) == {}
    for bad in ("/tf", "tf=10", "/tf=-1", "/tf=fast", "/tf=nan"):
        with pytest.raises(bridge.BridgeError, match="TOPIC=HZ"):
            bridge.parse_rates([bad])


def test_decimator_serves_the_first_message_then_one_per_period():
    d = bridge.Decimator({"/joint_states": 50.0})
    times = [i * 0.001 for i in range(100)]  # 1 kHz for 0.1 s
    served = [t for t in times if d.due("/joint_states", t)]
    assert len(served) == 5 and served[0] == 0.0
    assert all(b - a >= 0.02 - 1e-12 for a, b in zip(served, served[1:], strict=False))
    assert all(d.due("/tf", t) for t in times) and not d.limited("/tf")


def test_client_messages_become_ros_messages():
    from geometry_msgs.msg import PoseStamped
    from std_msgs.msg import String

    msg = bridge.client_message(String, "json", b'{"data": "{\\"task\\": \\"pick\\"}"}')
    assert isinstance(msg, String) and json.loads(msg.data) == {"task": "pick"}
    pose = bridge.client_message(PoseStamped, "json", b'{"header": {"frame_id": "base_link"}, '
                                                      b'"pose": {"position": {"x": 0.5}}}')
    assert pose.header.frame_id == "base_link" and pose.pose.position.x == 0.5
    assert bridge.client_message(String, "cdr", b"\x00\x01\x00\x00") == b"\x00\x01\x00\x00"
    with pytest.raises(bridge.BridgeError, match="no field 'text'"):
        bridge.client_message(String, "json", b'{"text": "pick"}')
    with pytest.raises(bridge.BridgeError, match="not JSON"):
        bridge.client_message(String, "json", b"pick")
    with pytest.raises(bridge.BridgeError, match="does not fit"):
        bridge.client_message(String, "json", b'{"data": 3}')
    with pytest.raises(bridge.BridgeError, match="does not fit"):  # JSON's true is no number here
        bridge.client_message(PoseStamped, "json", b'{"pose": {"position": {"x": true}}}')
    with pytest.raises(bridge.BridgeError, match="not served"):
        bridge.client_message(String, "protobuf", b"")


def test_parameter_names_are_node_dot_param():
    assert bridge.split_parameter("joint_controller.kp", ["joint_controller"]) == ("joint_controller", "kp")
    assert bridge.split_parameter("plant_simulator.a.b", ["plant_simulator"]) == ("plant_simulator", "a.b")
    for bad in ("kp", "encoder_quantizer.resolution_deg", "joint_controller."):
        with pytest.raises(bridge.BridgeError):
            bridge.split_parameter(bad, ["joint_controller"])


class FoxgloveClient:
    """The protocol as a client speaks it: JSON text frames and binary frames."""

    def __init__(self, ws):
        self.ws = ws
        self.info: dict = {}
        self.channels: dict[str, dict] = {}  # topic -> advertised channel
        self.subscriptions: dict[int, str] = {}  # subscription id -> topic
        self.frames: dict[str, list[tuple[int, bytes]]] = {}  # topic -> (log time, payload)
        self.times: list[int] = []
        self.replies: list[dict] = []  # everything else JSON, in order

    @classmethod
    async def connect(cls, url: str, deadline: float, server):
        """Connect once the server listens (`server`: its process, which must not exit first)."""
        import websockets

        while True:
            try:
                ws = await websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None, open_timeout=5)
                break
            except OSError:
                assert server.poll() is None, f"the server exited with {server.returncode}"
                if time.monotonic() > deadline:
                    raise
                await asyncio.sleep(0.5)
        assert ws.subprotocol == SUBPROTOCOL
        client = cls(ws)
        client.info = json.loads(await ws.recv())
        return client

    def handle(self, frame) -> None:
        if isinstance(frame, bytes):
            if frame[0] == MESSAGE_DATA:
                sub, log_time = struct.unpack_from("<IQ", frame, 1)
                self.frames.setdefault(self.subscriptions[sub], []).append((log_time, frame[13:]))
            elif frame[0] == TIME:
                self.times.append(struct.unpack_from("<Q", frame, 1)[0])
            return
        msg = json.loads(frame)
        if msg["op"] == "advertise":
            self.channels.update({c["topic"]: c for c in msg["channels"]})
        elif msg["op"] == "unadvertise":
            self.channels = {t: c for t, c in self.channels.items() if c["id"] not in msg["channelIds"]}
        else:
            self.replies.append(msg)

    async def until(self, condition, timeout: float, what: str):
        """Read frames until condition() holds (a value is returned) or the time is up."""
        end = time.monotonic() + timeout
        while (value := condition()) in (None, False, [], {}):
            left = end - time.monotonic()
            assert left > 0, f"no {what} within {timeout} s"
            try:
                self.handle(await asyncio.wait_for(self.ws.recv(), left))
            except TimeoutError:
                pass
        return value

    async def send(self, op: str, **fields) -> None:
        await self.ws.send(json.dumps({"op": op, **fields}))

    async def subscribe(self, *topics: str) -> None:
        subs = []
        for topic in topics:
            sid = len(self.subscriptions) + 1
            self.subscriptions[sid] = topic
            subs.append({"id": sid, "channelId": self.channels[topic]["id"]})
        await self.send("subscribe", subscriptions=subs)

    def reply(self, op: str, request: str | None = None):
        return next((r for r in self.replies if r["op"] == op and (request is None or r.get("id") == request)), None)


def decode(payload: bytes, type_name: str):
    from irb1200_bag.message_definitions import message_class
    from rclpy.serialization import deserialize_message

    return deserialize_message(payload, message_class(type_name))


def start(cmd, env, log_path):
    log = open(log_path, "w")  # noqa: SIM115 - the child's
    return subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, text=True), log


def stop(proc, timeout: float = 60) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise


@pytest.mark.cli
@pytest.mark.ros
def test_a_foxglove_client_watches_and_drives_irb1200_up(tmp_path):
    """`irb1200 up --inprocess --foxglove PORT`: serverInfo with client publish, parameters
    and time; every channel cdr/ros2msg with the bags' message definition; /robot_description
    to a client that subscribes late; /tf and /joint_states decoded from the binary frames
    with rclpy's deserializer; a goal published on /task_goal through the same connection
    runs, and /task_status says it succeeded; a parameter set and read back; a publish on a
    topic the server does not take refused with a status."""
    from irb1200_bag.message_definitions import message_definition

    port = free_port()
    env = dict(os.environ, ROS_DOMAIN_ID=str(next_domain()), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    proc, log = start([IRB1200, "up", "--inprocess", "--foxglove", str(port), "--real-time-factor", "0"], env,
                      tmp_path / "up.log")
    wanted = {"/robot_description": "std_msgs/msg/String", "/tf": "tf2_msgs/msg/TFMessage",
              "/tf_static": "tf2_msgs/msg/TFMessage", "/joint_states": "sensor_msgs/msg/JointState",
              "/task_status": "std_msgs/msg/String", "/cell/markers": "visualization_msgs/msg/MarkerArray",
              "/plant/status": "diagnostic_msgs/msg/DiagnosticStatus"}

    async def session():
        c = await FoxgloveClient.connect(f"ws://127.0.0.1:{port}", time.monotonic() + 90, proc)
        assert {"clientPublish", "parameters", "time"} <= set(c.info["capabilities"]), c.info
        await c.until(lambda: set(wanted) <= set(c.channels), 60, f"channels {sorted(wanted)}")
        for topic, channel in c.channels.items():
            assert channel["encoding"] == "cdr" and channel["schemaEncoding"] == "ros2msg", channel
            assert channel["schema"] == message_definition(channel["schemaName"]), topic
        for topic, type_name in wanted.items():
            assert c.channels[topic]["schemaName"] == type_name
        await asyncio.sleep(2.0)  # late: the description was published long before
        await c.subscribe("/robot_description", "/tf", "/tf_static", "/joint_states", "/task_status")
        urdf = await c.until(lambda: c.frames.get("/robot_description"), 20, "/robot_description")
        assert "<robot" in decode(urdf[0][1], "std_msgs/msg/String").data
        static = await c.until(lambda: c.frames.get("/tf_static"), 20, "/tf_static")
        assert {t.child_frame_id for t in decode(static[0][1], "tf2_msgs/msg/TFMessage").transforms}
        # a goal through the same connection
        await c.send("advertise", channels=[{"id": 1, "topic": "/task_goal", "encoding": "json",
                                             "schemaName": "std_msgs/msg/String"}])
        await asyncio.sleep(0.5)
        goal = json.dumps({"data": json.dumps({"task": "pick"})}).encode()
        await c.ws.send(struct.pack("<BI", CLIENT_MESSAGE_DATA, 1) + goal)

        def pick_done():
            states = [json.loads(decode(p, "std_msgs/msg/String").data) for _, p in c.frames.get("/task_status", [])]
            final = [s for s in states if s["task"] == "pick" and s["state"] in ("succeeded", "failed", "rejected")]
            return final

        final = await c.until(pick_done, 180, "pick's final status")
        assert final[0]["state"] == "succeeded", final
        states = [decode(p, "sensor_msgs/msg/JointState") for _, p in c.frames["/joint_states"]]
        assert len(states) >= 3 and all(len(s.position) == 6 for s in states)  # 50 Hz of wall time
        stamps = [s.header.stamp.sec * 10**9 + s.header.stamp.nanosec for s in states]
        assert stamps == sorted(stamps) and stamps[-1] > stamps[0]
        assert [t for t, _ in c.frames["/joint_states"]] == stamps  # log time: the message's own stamp
        tf = [decode(p, "tf2_msgs/msg/TFMessage") for _, p in c.frames["/tf"]]
        assert {"link_1", "link_6"} <= {t.child_frame_id for m in tf for t in m.transforms}
        assert c.times and c.times[-1] >= stamps[0]  # sim time from /clock
        # parameters: read, set, read back
        await c.send("getParameters", parameterNames=["joint_controller.kp"], id="g1")
        got = await c.until(lambda: c.reply("parameterValues", "g1"), 10, "parameterValues g1")
        assert got["parameters"] == [{"name": "joint_controller.kp", "type": "float64", "value": 2500.0}]
        await c.send("setParameters", id="s1", parameters=[{"name": "joint_controller.kp", "value": 1600,
                                                            "type": "float64"}])
        done = await c.until(lambda: c.reply("parameterValues", "s1"), 10, "parameterValues s1")
        assert done["parameters"][0]["value"] == 1600.0
        await c.send("getParameters", parameterNames=["joint_controller.kp"], id="g2")
        again = await c.until(lambda: c.reply("parameterValues", "g2"), 10, "parameterValues g2")
        assert again["parameters"][0]["value"] == 1600.0
        await c.send("setParameters", id="s2", parameters=[{"name": "joint_controller.kp", "value": "stiff"}])
        await c.until(lambda: c.reply("parameterValues", "s2"), 10, "parameterValues s2")
        refused = [r for r in c.replies if r["op"] == "status" and "kp is a double" in r["message"]]
        assert refused and refused[0]["level"] == 2
        # a parameter the plant reads only at start: refused with the reason, unchanged
        await c.send("setParameters", id="s3", parameters=[{"name": "plant_simulator.command_timeout", "value": 2.0,
                                                            "type": "float64"}])
        kept = await c.until(lambda: c.reply("parameterValues", "s3"), 10, "parameterValues s3")
        assert kept["parameters"][0]["value"] == 0.5
        assert [r for r in c.replies if r["op"] == "status" and "command_timeout" in r["message"]
                and "read-only" in r["message"]]
        # a topic clients may not publish on
        await c.send("advertise", channels=[{"id": 2, "topic": "/joint_commands", "encoding": "cdr",
                                             "schemaName": "sensor_msgs/msg/JointState"}])
        await c.until(lambda: [r for r in c.replies if r["op"] == "status" and "/joint_commands" in r["message"]],
                      10, "a refusal of /joint_commands")
        await c.ws.close()

    try:
        asyncio.run(session())
    finally:
        code = stop(proc)
        log.close()
    output = (tmp_path / "up.log").read_text()
    assert code == 0, output[-3000:]
    assert f"ws://localhost:{port}" in output and "irb1200_cell.json" in output


@pytest.mark.mission
def test_a_bag_played_back_is_served_the_same_way(missions, tmp_path):
    """The server does not care where messages come from: bag_player's are served as the
    graph's are, the description to a late subscriber, the joint states decoded."""
    port = free_port()
    env = dict(os.environ, ROS_DOMAIN_ID=str(next_domain()), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    bindir = os.path.dirname(sys.executable)
    server, slog = start([os.path.join(bindir, "foxglove_server"), "--ros-args", "-p", f"port:={port}"], env,
                         tmp_path / "server.log")
    player, plog = start([os.path.join(bindir, "bag_player"), "--ros-args", "-p", f"bag:={missions['torque']}",
                          "-p", "clock:=true", "-p", "loop:=true", "-p", "rate:=2.0"], env, tmp_path / "player.log")

    async def session():
        c = await FoxgloveClient.connect(f"ws://127.0.0.1:{port}", time.monotonic() + 60, server)
        await c.until(lambda: {"/robot_description", "/joint_states", "/clock"} <= set(c.channels), 60, "channels")
        await asyncio.sleep(1.0)
        await c.subscribe("/robot_description", "/joint_states")
        urdf = await c.until(lambda: c.frames.get("/robot_description"), 20, "/robot_description")
        assert "<robot" in decode(urdf[0][1], "std_msgs/msg/String").data
        states = await c.until(lambda: len(c.frames.get("/joint_states", [])) >= 20 and c.frames["/joint_states"],
                               30, "joint states")
        assert all(len(decode(p, "sensor_msgs/msg/JointState").position) == 6 for _, p in states)
        await c.until(lambda: c.times, 10, "a time frame")
        await c.ws.close()

    try:
        asyncio.run(session())
    finally:
        stop(player)
        code = stop(server)
        slog.close()
        plog.close()
    assert code == 0, (tmp_path / "server.log").read_text()[-3000:]
