"""foxglove_server: the graph live in Foxglove, over the Foxglove WebSocket protocol (docs/design.md §10).

Serves every topic it discovers (or the `topics` it is given; topics that appear later too)
with foxglove-sdk's WebSocket server on `address`:`port`: each topic a channel with message
encoding `cdr` and schema encoding `ros2msg` (the concatenated message definition, as a bag
carries it), its messages the CDR bytes they came as (raw subscriptions, nothing decoded). A
latched topic's last message is sent again to each client that subscribes to it, however
late. The 1 kHz streams are read in batches off the graph's executor (the bus's inboxes in
one process, DDS readers no executor spins otherwise) and served at `stream_rate`, their
latest message each period; nothing the server does waits for a client (the SDK queues, and
drops for, a slow one). Log times are sim time: a message's own stamp, else the last /clock.

Clients may publish on the `client_topics` (JSON fields or CDR; /task_goal: goals), get and
set the parameters of the `parameter_nodes` (NODE.PARAM), and see sim time (/clock). Anyone
who reaches the port can do all of that: the default address is 127.0.0.1.
"""

from __future__ import annotations

import functools
import os
import queue
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import foxglove
from foxglove.websocket import Capability, ServerListener
from irb1200_bag.clocks import LogClock
from irb1200_bag.message_definitions import message_class, message_definition, opens_with_stamp
from irb1200_bag.qos import qos_profile, request_qos
from irb1200_plumbing.cdr import leading_stamp_ns
from irb1200_plumbing.common import (
    CLOCK,
    EVENT_QOS,
    STREAMS,
    Inbox,
    declare,
    default_to_sim_time,
    run_node,
    typed_parameter_value,
    wall_timer,
)
from irb1200_plumbing.intra import IntraProcess
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden

from irb1200_foxglove.bridge import BridgeError, Decimator, client_message, parse_rates, split_parameter, topic_rates

DISCOVERY_PERIOD_S = 0.5
POLL_PERIOD_S = 0.01  # the streams' batches, and what clients sent, every 10 ms of wall time
PARAMETER_TIMEOUT_S = 2.0
# a stream reader that never makes the writer wait: best effort, a few periods deep
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.VOLATILE)


@dataclass
class Served:
    topic: str
    type_name: str
    channel: foxglove.Channel
    stamped: bool
    latched: bool
    inbox: object = None  # a stream's batch reader
    last: tuple[bytes, int] | None = None  # a latched topic's last message and its log time


class Listener(ServerListener):
    """The SDK's callbacks, on its own threads: hand work to the node, never block the graph."""

    def __init__(self, node: FoxgloveServer):
        self.node = node

    def on_subscribe(self, client, channel) -> None:
        self.node.replay_latched(channel.id)

    def on_client_advertise(self, client, channel) -> None:
        self.node.todo.put(functools.partial(self.node.advertised, client.id, channel))

    def on_client_unadvertise(self, client, client_channel_id: int) -> None:
        self.node.todo.put(functools.partial(self.node.unadvertised, client.id, client_channel_id))

    def on_message_data(self, client, client_channel_id: int, data: bytes) -> None:
        self.node.todo.put(functools.partial(self.node.client_published, client.id, client_channel_id, bytes(data)))

    def on_get_parameters(self, client, param_names, request_id=None):
        return self.node.get_foxglove_parameters(list(param_names))

    def on_set_parameters(self, client, parameters, request_id=None):
        return self.node.set_foxglove_parameters(list(parameters))


class FoxgloveServer(Node):
    def __init__(self, intra_process: IntraProcess | None = None, server_cpus: set[int] | None = None,
                 **node_options):
        """intra_process: the bus of the graph whose executor this node shares; server_cpus:
        the CPUs of the SDK's own threads (encoding, sending), off that executor's core."""
        super().__init__("foxglove_server", **node_options)
        default_to_sim_time(self)
        self.bus = intra_process
        self.server_cpus = server_cpus
        port = declare(self, "port", 8765, "WebSocket port (0: any free one; the log says which)")
        address = declare(self, "address", "127.0.0.1", "address to listen on: whoever reaches it can publish "
                          "goals and set parameters")
        topics = self.declare_parameter("topics", Parameter.Type.STRING_ARRAY, ParameterDescriptor(read_only=True,
            description="topics to serve; empty: every topic discovered, also those that appear later")).value
        stream_rate = declare(self, "stream_rate", 50.0, "Hz of wall time the 1 kHz streams are served at (0: all)")
        max_rate = self.declare_parameter("max_rate", Parameter.Type.STRING_ARRAY, ParameterDescriptor(read_only=True,
            description="TOPIC=HZ: serve a topic at most this often (0: as published)")).value
        self.client_topics = set(declare(self, "client_topics", ["/task_goal"], "topics clients may publish on"))
        self.parameter_nodes = list(declare(self, "parameter_nodes", ["joint_controller", "plant_simulator"],
                                            "nodes whose parameters clients may get and set (NODE.PARAM)"))
        self.decimator = Decimator(topic_rates(STREAMS, float(stream_rate), parse_rates(max_rate)))
        self.wanted = {self.resolve_topic_name(t) for t in topics or []}
        self.served: dict[str, Served] = {}
        self.by_channel: dict[int, Served] = {}
        self.skipped: set[str] = set()
        self.log_clock = LogClock(self.get_parameter("use_sim_time").value, lambda: self.get_clock().now().nanoseconds)
        self.todo: queue.SimpleQueue = queue.SimpleQueue()  # what the SDK's threads leave for the executor's
        # (client, its channel id) -> (publisher, message class, encoding, topic)
        self.client_channels: dict[tuple[int, int], tuple[object, type, str, str]] = {}
        self.client_publishers: dict[str, object] = {}
        self.parameter_clients = {name: AsyncParameterClient(self, name) for name in self.parameter_nodes}
        self.context_fg = foxglove.Context()
        self.address, self.port = address, int(port)
        self.server = None  # listening from the first spin on: a node made and not spun binds no port
        self.start_timer = wall_timer(self, 0.001, self.start)
        wall_timer(self, DISCOVERY_PERIOD_S, self.discover)
        wall_timer(self, POLL_PERIOD_S, self.poll)

    def start(self) -> None:
        self.start_timer.cancel()
        # started from a thread on server_cpus: the threads the SDK starts inherit them
        pin = functools.partial(os.sched_setaffinity, 0, self.server_cpus) if self.server_cpus else None
        try:
            with ThreadPoolExecutor(max_workers=1, initializer=pin) as starter:
                self.server = starter.submit(
                    foxglove.start_server, name="irb1200_cell", host=self.address, port=self.port,
                    context=self.context_fg, capabilities=[Capability.ClientPublish, Capability.Parameters,
                                                           Capability.Time],
                    supported_encodings=["cdr", "json"], server_listener=Listener(self)).result()
        except (RuntimeError, OSError, ValueError) as err:  # the port taken, an address not this machine's
            self.get_logger().error(f"cannot serve on {self.address}:{self.port}: {err}")
            return
        self.port = self.server.port
        self.discover()
        self.get_logger().info(f"serving the graph at ws://{self.address}:{self.port} (Foxglove WebSocket)")

    # -- the graph's topics -----------------------------------------------------------
    def discover(self) -> None:
        if self.server is None:
            return
        for topic, types in self.get_topic_names_and_types():
            if topic in self.served or topic in self.skipped:
                continue
            if not (topic in self.wanted if self.wanted else not topic_or_service_is_hidden(topic)):
                continue
            offers = [qos_profile(p.qos_profile) for p in self.get_publishers_info_by_topic(topic)]
            if not offers:
                continue
            if len(types) != 1:
                self.skipped.add(topic)
                self.get_logger().warning(f"not serving {topic}: published with several types {types}")
                continue
            try:
                self.serve(topic, types[0], offers)
            except (ImportError, AttributeError, ValueError, OSError) as err:
                self.skipped.add(topic)
                self.get_logger().warning(f"not serving {topic} ({types[0]}): {err}")

    def serve(self, topic: str, type_name: str, offers: list[dict]) -> None:
        msg_type = message_class(type_name)
        schema = foxglove.Schema(name=type_name, encoding="ros2msg", data=message_definition(type_name).encode())
        channel = foxglove.Channel(topic, message_encoding="cdr", schema=schema, context=self.context_fg)
        reliability, durability = request_qos(offers)
        served = Served(topic, type_name, channel, opens_with_stamp(type_name), durability == "transient_local")
        if topic in STREAMS:
            if self.bus is not None and self.bus.carries(topic):
                served.inbox = self.bus.create_inbox(self, msg_type, topic, STREAM_QOS)
            else:
                served.inbox = Inbox(self, msg_type, topic, STREAM_QOS)
        else:
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                             reliability=ReliabilityPolicy[reliability.upper()],
                             durability=DurabilityPolicy[durability.upper()])
            self.create_subscription(msg_type, topic, functools.partial(self.on_message, served), qos, raw=True)
        self.served[topic] = served
        self.by_channel[channel.id()] = served
        self.get_logger().info(f"serving {topic} ({type_name})")

    def log(self, served: Served, data: bytes) -> None:
        log_time = self.log_clock.log_time(served.channel.id(), time.time_ns(), data if served.stamped else None)
        if served.latched:
            served.last = (data, log_time)
        served.channel.log(data, log_time=log_time)

    def on_message(self, served: Served, data: bytes) -> None:
        if self.decimator.due(served.topic, time.monotonic()):
            self.log(served, data)

    def poll(self) -> None:
        """The streams' batches (the latest message when a topic's period is up; /clock's
        latest as the server's time) and what clients sent since the last poll."""
        if self.server is None:
            return
        now = time.monotonic()
        for served in self.served.values():
            if served.inbox is None:
                continue
            batch = served.inbox.take()
            if not batch:
                continue
            if served.topic == CLOCK:
                self.log_clock.on_clock(batch[-1])
                self.server.broadcast_time(leading_stamp_ns(batch[-1]))
            if not self.decimator.limited(served.topic):
                for data in batch:
                    self.log(served, data)
            elif self.decimator.due(served.topic, now):
                self.log(served, batch[-1])
        while True:
            try:
                job = self.todo.get_nowait()
            except queue.Empty:
                break
            job()

    def replay_latched(self, channel_id: int) -> None:
        """A client subscribed: a latched topic's last message again (the SDK sends it to every
        subscriber of the channel, the new one among them)."""
        served = self.by_channel.get(channel_id)
        if served is not None and served.last is not None:
            data, log_time = served.last
            served.channel.log(data, log_time=log_time)

    # -- what clients publish -----------------------------------------------------------
    def advertised(self, client_id: int, channel) -> None:
        topic = channel.topic
        if topic not in self.client_topics:
            allowed = ", ".join(sorted(self.client_topics))
            self.refuse(f"publishing on {topic} is not allowed (client_topics: {allowed})")
            return
        served = self.served.get(topic)
        type_name = channel.schema_name or (served.type_name if served else "")
        if served is not None and type_name != served.type_name:
            self.refuse(f"{topic} carries {served.type_name}, not {type_name}")
            return
        try:
            msg_class = message_class(type_name)
        except (ImportError, AttributeError, ValueError) as err:
            self.refuse(f"{topic}: unknown message type {type_name!r} ({err})")
            return
        if channel.encoding not in ("cdr", "json"):
            self.refuse(f"{topic}: encoding {channel.encoding!r} is not served (cdr or json)")
            return
        publisher = self.client_publishers.get(topic)
        if publisher is None:
            publisher = self.client_publishers[topic] = self.create_publisher(msg_class, topic, EVENT_QOS)
        self.client_channels[client_id, channel.id] = (publisher, msg_class, channel.encoding, topic)

    def unadvertised(self, client_id: int, channel_id: int) -> None:
        self.client_channels.pop((client_id, channel_id), None)

    def client_published(self, client_id: int, channel_id: int, data: bytes) -> None:
        entry = self.client_channels.get((client_id, channel_id))
        if entry is None:
            return  # refused when advertised
        publisher, msg_class, encoding, topic = entry
        try:
            publisher.publish(client_message(msg_class, encoding, data))
        except BridgeError as err:
            self.refuse(f"{topic}: {err}")

    def refuse(self, reason: str) -> None:
        self.get_logger().warning(reason)
        self.server.publish_status(reason, foxglove.StatusLevel.Error)

    # -- parameters (on the SDK's threads: they wait for the executor's replies) -----------
    def _wait(self, future):
        done = threading.Event()
        future.add_done_callback(lambda _: done.set())
        if not done.wait(PARAMETER_TIMEOUT_S) or future.result() is None:
            raise BridgeError("no answer from the node's parameter services")
        return future.result()

    def _values(self, node: str, names: list[str]) -> list[foxglove.Parameter]:
        client = self.parameter_clients[node]
        if not names:
            names = list(self._wait(client.list_parameters()).result.names)
        values = self._wait(client.get_parameters(names)).values
        return [foxglove.Parameter(f"{node}.{name}", value=parameter_value_to_python(value))
                for name, value in zip(names, values, strict=True) if value.type != 0]

    def get_foxglove_parameters(self, full_names: list[str]) -> list[foxglove.Parameter]:
        wanted: dict[str, list[str]] = {}
        try:
            for full in full_names:
                node, name = split_parameter(full, self.parameter_nodes)
                wanted.setdefault(node, []).append(name)
            out = []
            for node in (wanted if full_names else self.parameter_nodes):
                try:
                    out += self._values(node, wanted.get(node, []))
                except BridgeError as err:
                    if full_names:
                        raise BridgeError(f"{node}: {err}") from None
            return out
        except BridgeError as err:
            self.refuse(str(err))
            return []

    def set_foxglove_parameters(self, parameters) -> list[foxglove.Parameter]:
        names = []
        for p in parameters:
            try:
                node, name = split_parameter(p.name, self.parameter_nodes)
                client = self.parameter_clients[node]
                kind = self._wait(client.describe_parameters([name])).descriptors[0].type
                if kind == 0:
                    raise BridgeError(f"{node} has no parameter {name!r}")
                value = typed_parameter_value(p.get_value(), kind, p.name)
                result = self._wait(client.set_parameters([Parameter(name, Parameter.Type(kind), value)])).results[0]
                if not result.successful:
                    raise BridgeError(f"{p.name}: {result.reason or 'refused'}")
                self.get_logger().info(f"a client set {p.name} to {value!r}")
            except (BridgeError, ValueError) as err:
                self.refuse(str(err))
            names.append(p.name)
        return self.get_foxglove_parameters(names)

    def destroy_node(self) -> None:
        if self.server is not None:
            self.server.stop()
        for served in self.served.values():
            if served.inbox is not None:
                served.inbox.destroy()
        super().destroy_node()


def main(args=None) -> int:
    return run_node(FoxgloveServer, args)
