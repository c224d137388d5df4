"""``sensor_msgs/JointState`` messages from ROS 1 bags, ROS 2 bags and MCAP files.

========================  =======================================  ==========================
source                    recognised by                            read with
========================  =======================================  ==========================
ROS 1 bag                 a ``.bag`` file                          ``rosbags``
ROS 2 bag                 a folder with ``metadata.yaml`` (sqlite3  ``rosbags``
                          ``.db3`` or ``.mcap`` storage), or its
                          ``.db3`` file
MCAP file                 a ``.mcap`` file (ROS 1 or ROS 2          ``mcap`` with
                          encoding)                                 ``mcap-ros1-support`` /
                                                                    ``mcap-ros2-support``
========================  =======================================  ==========================

These packages are the optional extra ``ros`` (``pip install 'mfid[ros]'``), imported only when a
bag is read.  Each message gives one sample: its time stamp in integer nanoseconds (the header
stamp, or the time the message was logged with ``stamp="log"``), its joint names and its
``position`` [rad], ``velocity`` [rad/s] and ``effort`` [N m] lists in the order of the names.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from mfid.errors import DatasetError

__all__ = ["BAG_FORMATS", "FIELDS", "JointStateMessages", "bag_format", "read_joint_states"]

BAG_FORMATS = ("rosbag1", "rosbag2", "mcap")
#: JointState fields read, in order, with the block each one fills
FIELDS = {"position": "q", "velocity": "qd", "effort": "tau"}
JOINT_STATE = "sensor_msgs/JointState"
_INSTALL = "install the optional packages with: pip install 'mfid[ros]'"


@dataclass
class JointStateMessages:
    """JointState messages of one topic, in file order.

    ``stamps_ns`` ``(N,)`` int64 [ns]; ``names`` one tuple of joint names per message; ``fields`` maps
    ``position``/``velocity``/``effort`` to one float64 array per message; ``format`` is one of
    :data:`BAG_FORMATS`.
    """

    stamps_ns: np.ndarray
    names: list[tuple[str, ...]]
    fields: dict[str, list[np.ndarray]]
    format: str
    topic: str


def bag_format(path: Path) -> str | None:
    """``"rosbag1"``, ``"rosbag2"`` or ``"mcap"`` for a bag path, None for anything else."""
    suffix = path.suffix.lower()
    if path.is_dir() and (path / "metadata.yaml").is_file():
        return "rosbag2"
    if suffix == ".bag":
        return "rosbag1"
    if suffix == ".mcap":
        return "mcap"
    if suffix == ".db3":
        return "rosbag2"
    return None


def _stamp_ns(stamp: Any) -> int:
    """``builtin_interfaces/Time`` (``sec``, ``nanosec``) or ROS 1 time (``secs``, ``nsecs``) -> ns."""
    if hasattr(stamp, "nanosec"):
        return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
    return int(stamp.secs) * 1_000_000_000 + int(stamp.nsecs)


def _normalise(msgtype: str) -> str:
    return msgtype.replace("/msg/", "/")


def _no_topic(path: Path, topic: str, topics: dict[str, str]) -> DatasetError:
    shown = ", ".join(f"{name} ({_normalise(kind)})" for name, kind in sorted(topics.items())) or "none"
    return DatasetError(f"{path}: no topic {topic}; the file has {shown}; pass --topic with one of these")


def _check_type(path: Path, topic: str, msgtype: str) -> None:
    if _normalise(msgtype) != JOINT_STATE:
        raise DatasetError(f"{path}: topic {topic} carries {_normalise(msgtype)}; expected {JOINT_STATE} "
                           f"(choose another --topic)")


def _collect(path: Path, topic: str, fmt: str, messages: Iterable[tuple[int, Any]], stamp: str) -> JointStateMessages:
    stamps: list[int] = []
    names: list[tuple[str, ...]] = []
    fields: dict[str, list[np.ndarray]] = {f: [] for f in FIELDS}
    for log_ns, msg in messages:
        stamps.append(_stamp_ns(msg.header.stamp) if stamp == "header" else int(log_ns))
        names.append(tuple(str(x) for x in msg.name))
        for f in FIELDS:
            fields[f].append(np.asarray(getattr(msg, f), dtype=np.float64).reshape(-1))
    if not stamps:
        raise DatasetError(f"{path}: topic {topic} has no messages; expected {JOINT_STATE} samples")
    ns = np.asarray(stamps, dtype=np.int64)
    if stamp == "header" and len(ns) > 1 and not ns.any():
        raise DatasetError(f"{path}: every header stamp on {topic} is zero (the publisher did not set them); "
                           f"use --stamp log for the time each message was recorded")
    return JointStateMessages(ns, names, fields, fmt, topic)


def _read_rosbags(path: Path, fmt: str, topic: str, stamp: str) -> JointStateMessages:
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise DatasetError(f"{path}: reading {fmt} files needs the package rosbags; {_INSTALL}") from None
    if fmt == "rosbag2" and path.suffix.lower() == ".db3":
        if not (path.parent / "metadata.yaml").is_file():
            raise DatasetError(f"{path}: a ROS 2 .db3 file needs its bag folder with metadata.yaml; "
                               f"pass the folder")
        path = path.parent
    store = get_typestore(Stores.ROS2_HUMBLE if fmt == "rosbag2" else Stores.ROS1_NOETIC)
    try:
        with AnyReader([path], default_typestore=store) as reader:
            topics = {c.topic: c.msgtype for c in reader.connections}
            if topic not in topics:
                raise _no_topic(path, topic, topics)
            _check_type(path, topic, topics[topic])
            connections = [c for c in reader.connections if c.topic == topic]
            messages = ((ns, reader.deserialize(raw, conn.msgtype))
                        for conn, ns, raw in reader.messages(connections=connections))
            return _collect(path, topic, fmt, messages, stamp)
    except DatasetError:
        raise
    except Exception as exc:  # the readers raise their own families plus OSError, KeyError, struct.error
        reason = " ".join(str(exc).split())[:160] or type(exc).__name__
        raise DatasetError(f"{path}: cannot read this {fmt} file ({reason}); expected a complete, "
                           f"uncorrupted bag") from None


def _read_mcap(path: Path, topic: str, stamp: str) -> JointStateMessages:
    try:
        from mcap.reader import make_reader
        from mcap_ros1.decoder import DecoderFactory as Ros1Decoder
        from mcap_ros2.decoder import DecoderFactory as Ros2Decoder
    except ImportError:
        raise DatasetError(f"{path}: reading MCAP files needs the packages mcap, mcap-ros1-support and "
                           f"mcap-ros2-support; {_INSTALL}") from None
    try:
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[Ros1Decoder(), Ros2Decoder()])
            summary = reader.get_summary()
            if summary is not None and summary.channels:
                channels = summary.channels.values()
                schemas = summary.schemas
            else:  # no summary section: scan the records once
                seen = {}
                schemas = {}
                for schema, channel, _ in reader.iter_messages():
                    seen[channel.id] = channel
                    if schema is not None:
                        schemas[schema.id] = schema
                channels = seen.values()
                f.seek(0)
                reader = make_reader(f, decoder_factories=[Ros1Decoder(), Ros2Decoder()])
            topics = {c.topic: (schemas[c.schema_id].name if c.schema_id in schemas else "(no schema)")
                      for c in channels}
            if topic not in topics:
                raise _no_topic(path, topic, topics)
            _check_type(path, topic, topics[topic])
            messages = ((message.log_time, decoded)
                        for _, _, message, decoded in reader.iter_decoded_messages(topics=[topic]))
            return _collect(path, topic, "mcap", messages, stamp)
    except DatasetError:
        raise
    except Exception as exc:  # mcap raises McapError subclasses plus struct/EOF errors on truncation
        reason = " ".join(str(exc).split())[:160] or type(exc).__name__
        raise DatasetError(f"{path}: cannot read this MCAP file ({reason}); expected a complete MCAP file "
                           f"with ROS 1 or ROS 2 messages") from None


def read_joint_states(path: str | Path, topic: str = "/joint_states", *, stamp: str = "header") -> JointStateMessages:
    """Every ``sensor_msgs/JointState`` message on ``topic`` in one bag or MCAP file.

    ``path``: a ROS 1 ``.bag`` file, a ROS 2 bag folder (with ``metadata.yaml``) or a ``.mcap`` file;
    ``topic``: the JointState topic. ``stamp`` (keyword-only) = ``"header"`` takes each message's
    ``header.stamp``; ``"log"`` the time it was recorded; anything else raises DatasetError.

    Raises
    ------
    DatasetError : not a bag (see the module table), missing packages, unreadable file, no such
        topic (the message lists the topics present with their types), a topic of another type,
        no messages, or all header stamps zero.
    """
    path = Path(path)
    fmt = bag_format(path)
    if fmt is None:
        raise DatasetError(f"{path}: not a ROS bag or MCAP file; expected a .bag file, a ROS 2 bag folder "
                           f"(metadata.yaml) or a .mcap file")
    if stamp not in ("header", "log"):
        raise DatasetError(f"unknown stamp {stamp!r}; expected header (the message header stamps) or log "
                           f"(the recording times)")
    if fmt == "mcap":
        return _read_mcap(path, topic, stamp)
    return _read_rosbags(path, fmt, topic, stamp)
