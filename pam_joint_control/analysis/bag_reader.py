"""Read a pam_joint bag into numpy arrays (rosbags; no rclpy).

Float64MultiArray payloads are read straight from the CDR bytes: the
float64 sequence is the message's tail, and its length is fixed by the
topic's layout, so no per-message deserialisation is needed. Other types go
through the rosbags typestore.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from pam_joint_control.core.joint_names import default_joint_name
from pam_joint_msgs_py.topics import JOINT_STATES, ArrayLayout, all_topics

RUN_DESCRIPTION_KEY = "pam_joint.run"


class BagError(Exception):
    """The path is not a readable pam_joint bag (message says what is wrong)."""


@dataclass
class TopicSeries:
    """Messages of one topic: receive times [ns], message stamps [ns], values (rows)."""

    receive_ns: np.ndarray
    stamp_ns: np.ndarray
    values: np.ndarray
    fields: tuple = ()

    def column(self, name: str) -> np.ndarray:
        return self.values[:, self.fields.index(name)]


@dataclass
class BagContents:
    path: Path
    storage: str = ""
    topics: dict = field(default_factory=dict)  # resolved name -> TopicSeries
    types: dict = field(default_factory=dict)  # resolved name -> type name
    description: dict = field(default_factory=dict)
    namespace: str = "/"
    malformed: dict = field(
        default_factory=dict
    )  # resolved name -> messages not of the contract's layout

    def resolve(self, relative_name: str) -> str:
        if relative_name.startswith("/"):
            return relative_name
        name = self.namespace.rstrip("/") + "/" + relative_name
        if name not in self.topics and "/" + relative_name in self.topics:
            return "/" + relative_name  # one the joints share, remapped to the root: /joint_states
        return name

    def has(self, relative_name: str) -> bool:
        name = self.resolve(relative_name)
        return name in self.topics and self.topics[name].stamp_ns.size > 0

    def series(self, relative_name: str) -> TopicSeries:
        name = self.resolve(relative_name)
        if name not in self.topics or self.topics[name].stamp_ns.size == 0:
            raise BagError(
                f"{self.path}: topic {name} missing from the bag "
                "(not a pam_joint run of this kind?)"
            )
        return self.topics[name]


def _metadata(path: Path) -> dict:
    from ruamel.yaml import YAML

    try:
        return (
            YAML(typ="safe")
            .load((path / "metadata.yaml").read_text())
            .get("rosbag2_bagfile_information", {})
        )
    except Exception as error:
        raise BagError(f"{path}: metadata.yaml is not rosbag2 metadata: {error}") from error


def _run_description(path: Path) -> dict:
    custom = _metadata(path).get("custom_data") or {}
    try:
        return json.loads(custom.get(RUN_DESCRIPTION_KEY, "{}"))
    except json.JSONDecodeError as error:
        raise BagError(
            f"{path}: custom data {RUN_DESCRIPTION_KEY} is not JSON: {error}"
        ) from error


def _storage_of(path: Path) -> str:
    return str(_metadata(path).get("storage_identifier", "unknown"))


def _namespace_of(names) -> str:
    for name in names:
        if name.endswith("/plant/true_state"):
            return name[: -len("/plant/true_state")] or "/"
    return "/"


def read_bag(path, relative_topics=None, progress: bool = False) -> BagContents:
    """Load the listed topics (relative names; default all of the contract) from a bag folder.

    ``progress``: show a progress bar on stderr (tqdm) while reading.
    """
    path = Path(path)
    if not (path / "metadata.yaml").is_file():
        raise BagError(f"{path}: not a rosbag2 folder (no metadata.yaml)")
    try:
        reader = Reader(path)
        reader.open()
    except Exception as error:  # rosbags raises several types for a damaged bag
        raise BagError(f"{path}: cannot open bag: {error}") from error
    contents = BagContents(path, description=_run_description(path), storage=_storage_of(path))
    contents.namespace = contents.description.get("namespace") or _namespace_of(
        [c.topic for c in reader.connections]
    )
    typestore = get_typestore(Stores.ROS2_JAZZY)
    contract = {t.name: t for t in all_topics()}
    wanted_relative = set(relative_topics) if relative_topics is not None else set(contract)

    # The joint this bag is of, in JointStates: on a /joint_states that joints share (bringup
    # --shared-joint-states) the bag holds the others' messages too.
    joint_name = contents.description.get("joint_name") or default_joint_name(contents.namespace)

    def relative(name: str) -> str:
        if name == "/clock":
            return name
        if name == "/" + JOINT_STATES.name:  # shared by the joints (or the root namespace's)
            return JOINT_STATES.name
        prefix = contents.namespace.rstrip("/") + "/"
        return name[len(prefix) :] if name.startswith(prefix) else name

    connections = [c for c in reader.connections if relative(c.topic) in wanted_relative]
    raw = {c.topic: ([], []) for c in connections}
    messages = (
        reader.messages(connections=connections) if connections else []
    )  # [] would mean "all"
    if progress:
        from tqdm import tqdm

        messages = tqdm(
            messages,
            total=sum(c.msgcount for c in connections),
            unit="msg",
            desc=f"reading {path.name}",
            leave=False,
            mininterval=0.5,
        )
    for connection, timestamp, data in messages:
        times, payloads = raw[connection.topic]
        times.append(timestamp)
        payloads.append(data)
    reader.close()
    for connection in connections:
        topic = contract.get(relative(connection.topic))
        contents.types[connection.topic] = connection.msgtype
        times, payloads = raw[connection.topic]
        receive = np.asarray(times, dtype=np.int64)
        if topic is not None and topic.layout is not None:
            # Only messages of the contract's layout count, or of an earlier version of it;
            # anything else (a foreign or broken publisher) is left out and counted in
            # ``malformed``.
            versions = _layout_versions(topic.layout)
            good, rows = [], []
            for i, payload in enumerate(payloads):
                row = _row_of_layout(versions, payload)
                if row is not None:
                    good.append(i)
                    rows.append(row)
            if len(good) < len(payloads):
                contents.malformed[connection.topic] = len(payloads) - len(good)
            values = np.array(rows).reshape(-1, len(topic.layout.fields))
            stamps = values[:, 0].astype(np.int64) * 1_000_000_000 + values[:, 1].astype(np.int64)
            contents.topics[connection.topic] = TopicSeries(
                receive[good], stamps, values[:, 2:], topic.layout.fields[2:]
            )
        else:
            # A message rosbags cannot decode (a hostile publisher's; rosbags is stricter about
            # trailing padding than rmw) is left out and counted in ``malformed`` as well.
            decoded = []
            for index, payload in enumerate(payloads):
                try:
                    decoded.append((index, typestore.deserialize_cdr(payload, connection.msgtype)))
                except Exception:  # rosbags raises several types for a damaged message
                    contents.malformed[connection.topic] = (
                        contents.malformed.get(connection.topic, 0) + 1
                    )
            receive = receive[np.asarray([i for i, _ in decoded], dtype=np.int64)]
            contents.topics[connection.topic] = _decode(
                connection.msgtype, receive, [m for _, m in decoded], joint_name
            )
    return contents


def _row_of_layout(versions: tuple, payload: bytes) -> np.ndarray | None:
    """Return a layout's values in one serialized message, or None if it is not of it.

    ``versions``: _layout_versions of the layout. A message of an earlier version, one with only
    its leading fields (a bag recorded before fields were appended), gives NaN for the fields it
    lacks: its label names its fields, so none is misread.
    """
    full_width = versions[0][0]
    for width, prefix in versions:
        if len(payload) == len(prefix) + 8 * width and payload.startswith(prefix):
            values = np.frombuffer(payload, dtype="<f8", offset=len(prefix))
            if width == full_width:
                return values
            row = np.full(full_width, np.nan)
            row[:width] = values
            return row
    return None


def _layout_versions(layout: ArrayLayout) -> tuple:
    """(width, CDR prefix) of the layout, then of each of its leading parts (past the stamp)."""
    return tuple(
        (width, ArrayLayout(layout.fields[:width], layout.units[:width])._cdr_prefix)
        for width in range(len(layout.fields), 2, -1)
    )


def _decode(msgtype: str, receive: np.ndarray, messages: list, joint_name: str) -> TopicSeries:
    if msgtype == "sensor_msgs/msg/JointState":
        # Only this joint's entries; another joint's messages are left out, never misread.
        kept, stamps, values = [], [], []
        for position_in_bag, message in enumerate(messages):
            names = list(message.name)
            if joint_name not in names:
                continue
            index = names.index(joint_name)
            kept.append(position_in_bag)
            stamps.append(message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec)
            values.append(
                tuple(
                    float(a[index]) if index < len(a) else float("nan")
                    for a in (message.position, message.velocity, message.effort)
                )
            )
        receive = receive[np.asarray(kept, dtype=np.int64)]
        fields = ("position", "velocity", "effort")
    elif msgtype == "rosgraph_msgs/msg/Clock":
        stamps = [m.clock.sec * 1_000_000_000 + m.clock.nanosec for m in messages]
        values = [() for _ in messages]
        fields = ()
    else:
        stamps, values, fields = [0] * len(messages), [() for _ in messages], ()
    return TopicSeries(
        receive,
        np.asarray(stamps, dtype=np.int64),
        np.asarray(values, dtype=float).reshape(len(stamps), len(fields)),
        fields,
    )


@dataclass
class DiagnosticRecord:
    receive_ns: int
    node: str
    level: int
    message: str
    values: dict


def read_diagnostics(path) -> list:
    """Every DiagnosticStatus recorded on /diagnostics, in receive order."""
    path = Path(path)
    typestore = get_typestore(Stores.ROS2_JAZZY)
    records = []
    reader = Reader(path)
    reader.open()
    try:
        connections = [c for c in reader.connections if c.topic == "/diagnostics"]
        for connection, timestamp, data in (
            reader.messages(connections=connections) if connections else []
        ):
            array = typestore.deserialize_cdr(data, connection.msgtype)
            for status in array.status:
                level = (
                    status.level
                    if isinstance(status.level, int)
                    else int.from_bytes(bytes(status.level), "little")
                )
                records.append(
                    DiagnosticRecord(
                        timestamp,
                        status.name,
                        level,
                        status.message,
                        {kv.key: kv.value for kv in status.values},
                    )
                )
    finally:
        reader.close()
    return sorted(records, key=lambda r: r.receive_ns)
