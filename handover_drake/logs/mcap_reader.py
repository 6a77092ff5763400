"""MCAP files read back: the topics of a file (:func:`topics`), a topic's decoded messages
(:func:`read_messages`) and a pose topic as arrays (:func:`read_pose_topic`).

Messages are decoded with the ``mcap`` reader and the decoder factories of
``mcap-protobuf-support`` (protobuf, e.g. Foxglove's schemas), ``mcap-ros2-support`` (ROS 2
CDR, what ``ros2 bag record -s mcap`` writes) and a JSON decoder of this module's (JSON
messages with a JSON schema). A pose topic may have one of the schemas of
:data:`POSE_SCHEMAS` (any encoding of them): the pose topics of this package's ``run.mcap``
(``foxglove.PoseInFrame``), a single ``foxglove.FrameTransform`` per message, or ROS 2's
``geometry_msgs/msg/PoseStamped`` and ``geometry_msgs/msg/TransformStamped`` (a motion-capture
driver's topics). Each message's time is its log time (the recording's clock).

Every problem (no such file, not an MCAP file, a truncated one, no such topic, a topic that
is not a pose) raises :class:`~handover_drake.errors.DataError` in one line naming the file
and what to do.
"""

from __future__ import annotations

import dataclasses
import json
import struct
from pathlib import Path

import numpy as np
from mcap.decoder import DecoderFactory
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.well_known import MessageEncoding
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory

from handover_drake.errors import DataError

#: Schemas read as poses, and where their pose is: (frame field, position, orientation).
POSE_SCHEMAS = {
    "foxglove.PoseInFrame": ("frame_id", ("pose", "position"), ("pose", "orientation")),
    "foxglove.FrameTransform": ("parent_frame_id", ("translation",), ("rotation",)),
    "geometry_msgs/msg/PoseStamped": (("header", "frame_id"), ("pose", "position"),
                                      ("pose", "orientation")),
    "geometry_msgs/msg/TransformStamped": (("header", "frame_id"), ("transform", "translation"),
                                           ("transform", "rotation")),
}


@dataclasses.dataclass
class TopicInfo:
    """A topic of an MCAP file: its schema's name, message encoding and message count."""

    schema: str
    encoding: str
    count: int


@dataclasses.dataclass
class PoseTrack:
    """A pose topic's samples: ``t (N,)`` s since its first message (``log_time_ns`` are
    the messages' log times, ns, as recorded: a wall clock's count from 1970 would lose its
    sub-microsecond digits as seconds in a double), ``p (N, 3)`` m, ``Q (N, 4)`` quaternions
    scalar-first as recorded, and the frame they are expressed in."""

    t: np.ndarray
    p: np.ndarray
    Q: np.ndarray
    frame_id: str
    log_time_ns: np.ndarray


class JsonDecoderFactory(DecoderFactory):
    """Decodes JSON-encoded messages into dictionaries."""

    def decoder_for(self, message_encoding, schema):
        if message_encoding != MessageEncoding.JSON:
            return None
        return lambda data: json.loads(data)


def _decoders():
    return [ProtobufDecoderFactory(), Ros2DecoderFactory(), JsonDecoderFactory()]


def _open(path):
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no such MCAP file")
    with open(path, "rb") as f:
        magic = f.read(8)
    if magic != b"\x89MCAP0\r\n":
        raise DataError(f"{path}: not an MCAP file (it does not start with the MCAP magic); "
                        "give a .mcap recording")
    return path


def _not_readable(path, exc) -> DataError:
    return DataError(f"{path}: not a readable MCAP file ({type(exc).__name__}: {exc}); it may "
                     "be truncated: record it again or repair it with `mcap recover`")


def topics(path) -> dict[str, TopicInfo]:
    """Every topic of the MCAP file ``path``: name -> :class:`TopicInfo`."""
    path = _open(path)
    try:
        with open(path, "rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            if summary is not None and summary.statistics is not None:
                counts = summary.statistics.channel_message_counts
                return {c.topic: TopicInfo(
                    summary.schemas[c.schema_id].name if c.schema_id else "",
                    c.message_encoding, int(counts.get(cid, 0)))
                    for cid, c in summary.channels.items()}
            out: dict[str, TopicInfo] = {}
            for schema, channel, _ in reader.iter_messages():
                info = out.setdefault(channel.topic, TopicInfo(
                    schema.name if schema else "", channel.message_encoding, 0))
                info.count += 1
            return out
    except (McapError, struct.error, ValueError, EOFError) as exc:
        raise _not_readable(path, exc) from None


def read_messages(path, topic: str) -> list[tuple[int, int, object]]:
    """``(log time ns, publish time ns, decoded message)`` of every message of ``topic``,
    in log-time order (protobuf messages as objects, JSON and ROS 2 ones as the decoders
    give them)."""
    path = _open(path)
    known = topics(path)
    if topic not in known:
        raise DataError(f"{path} has no topic {topic!r}; its topics: "
                        f"{', '.join(sorted(known)) or 'none'}")
    try:
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=_decoders())
            return [(m.log_time, m.publish_time, decoded)
                    for _, _, m, decoded in reader.iter_decoded_messages(topics=[topic])]
    except (McapError, struct.error, ValueError, EOFError) as exc:
        raise _not_readable(path, exc) from None


def _field(message, names):
    for name in names:
        message = message[name] if isinstance(message, dict) else getattr(message, name)
    return message


def _get(message, name: str, default=0.0):
    if isinstance(message, dict):
        return message.get(name, default)
    return getattr(message, name)


def read_pose_topic(path, topic: str) -> PoseTrack:
    """The poses of ``topic`` of the MCAP file ``path`` as arrays (see the module docstring).

    Needs a topic of a schema of :data:`POSE_SCHEMAS`, with every pose in one frame and at
    least two messages at increasing log times."""
    path = _open(path)
    known = topics(path)
    if topic in known and known[topic].schema not in POSE_SCHEMAS:
        poses = sorted(t for t, i in known.items() if i.schema in POSE_SCHEMAS)
        raise DataError(
            f"{path}: topic {topic!r} has schema {known[topic].schema or 'none'}, not a pose "
            f"({', '.join(POSE_SCHEMAS)}); its pose topics: {', '.join(poses) or 'none'}")
    messages = read_messages(path, topic)
    frame_field, position, orientation = POSE_SCHEMAS[known[topic].schema]
    frame_field = (frame_field,) if isinstance(frame_field, str) else frame_field
    n = len(messages)
    ns = np.array([m[0] for m in messages], np.int64)
    p, Q, frames = np.empty((n, 3)), np.empty((n, 4)), set()
    for i, (_, _, msg) in enumerate(messages):
        pos, rot = _field(msg, position), _field(msg, orientation)
        p[i] = [_get(pos, "x"), _get(pos, "y"), _get(pos, "z")]
        Q[i] = [_get(rot, "w", 1.0), _get(rot, "x"), _get(rot, "y"), _get(rot, "z")]
        frames.add(str(_field(msg, frame_field)))
    if n < 2:
        raise DataError(f"{path}: topic {topic!r} has {n} message(s); a recording needs at "
                        "least two poses")
    if np.any(np.diff(ns) <= 0):
        i = int(np.argmax(np.diff(ns) <= 0)) + 1
        raise DataError(f"{path}: topic {topic!r}: message {i} is not later than the one "
                        "before it; each pose needs its own log time")
    if len(frames) > 1:
        raise DataError(f"{path}: topic {topic!r} has poses in several frames "
                        f"({', '.join(sorted(frames))}); give a topic of one frame")
    bad = ~(np.all(np.isfinite(p), axis=1) & np.all(np.isfinite(Q), axis=1))
    if np.any(bad):
        raise DataError(f"{path}: topic {topic!r}: message {int(np.argmax(bad))} holds a NaN "
                        "or infinite pose")
    return PoseTrack((ns - ns[0]) * 1e-9, p, Q, frames.pop(), ns)
