"""One run as an MCAP file (``run.mcap``) that Foxglove, ``ros2 bag`` tools and PlotJuggler
open: :func:`write_run_mcap` writes a :class:`RunRecord` with the ``mcap`` library.

Schemas: Foxglove's own, protobuf-encoded (``foxglove-schemas-protobuf``), wherever Foxglove
has one — ``foxglove.FrameTransforms``, ``foxglove.PoseInFrame``, ``foxglove.JointStates``,
``foxglove.Log``. Signals Foxglove has no schema for are JSON messages with a JSON schema of
this package's (:data:`JSON_SCHEMAS`, written into the file): ``handover_drake.Twist``,
``handover_drake.Wrench``, ``handover_drake.Gripper``, ``handover_drake.Phase``,
``handover_drake.Perception``, ``handover_drake.WallClock``. Every JSON message has a
``timestamp`` ``{sec, nsec}`` equal to its log time, as Foxglove's schemas do.

The topics (:data:`TOPICS`; ``ARM`` is ``giver`` or ``receiver``; a run writes those it has
data for):

=====================================  =============================  ============================
topic                                  schema                         what
=====================================  =============================  ============================
``/tf``                                foxglove.FrameTransforms       every frame each sample:
                                                                      ``world`` → ``giver_hand``,
                                                                      ``receiver_hand``,
                                                                      ``object``; ``ARM_hand`` →
                                                                      ``ARM_wrist`` (the flange)
``/ARM/hand_pose``, ``/object/pose``   foxglove.PoseInFrame           the same poses, ``world``
``/giver/perceived_receiver_hand``     foxglove.PoseInFrame           the receiver's hand as the
                                                                      giver sees it (late,
                                                                      noisy, held in dropouts)
``/giver/perception``                  handover_drake.Perception      ``tracking``, ``age`` (s)
``/ARM/joint_states``                  foxglove.JointStates           rad, rad/s (a floating
                                                                      mount: m and rad)
``/ARM/wrist_wrench``                  handover_drake.Wrench          N, N·m at the flange,
                                                                      world; load along gravity
``/ARM/gripper``                       handover_drake.Gripper         width, finger positions (m)
``/ARM/ds_twist``, ``/ARM/hand_twist`` handover_drake.Twist           commanded and measured
                                                                      twist (m/s, rad/s), speed
``/giver/release_phase``,              handover_drake.Phase           the phase number and name
``/receiver/grasp_phase``
``/events``                            foxglove.Log                   one message per event, at
                                                                      its time; the verdict last
``/wall_clock``                        handover_drake.WallClock       the wall time (robot runs)
=====================================  =============================  ============================

One clock: every message's log time (and its ``timestamp``) is the run's own clock, the
simulation's or the robot's, in ns from its start. On a robot the wall time (ns since the
Unix epoch) is each message's publish time and the ``/wall_clock`` topic; in a simulation
the publish time equals the log time.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer
from mcap_protobuf.schema import register_schema

from handover_drake import __version__
from handover_drake.errors import HandoverError
from handover_drake.fileio import atomic_path

#: The fixed frame every pose is expressed in.
WORLD = "world"
#: The pose topic of a frame of :attr:`RunRecord.frames` (other frames: ``/FRAME/pose``).
POSE_TOPICS = {"giver_hand": "/giver/hand_pose", "receiver_hand": "/receiver/hand_pose",
               "object": "/object/pose"}
PERCEIVED_HAND_TOPIC = "/giver/perceived_receiver_hand"
EVENTS_TOPIC = "/events"

_TIME = {"type": "object", "description": "the run's clock", "properties": {
    "sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0}}}


def _vector(unit: str) -> dict:
    return {"type": "object", "description": unit,
            "properties": {k: {"type": "number"} for k in "xyz"}}


def _schema(title: str, description: str, properties: dict) -> dict:
    return {"title": title, "description": description, "type": "object",
            "properties": {"timestamp": _TIME, **properties}}


#: The JSON schemas of this package's messages (schema name -> JSON schema).
JSON_SCHEMAS = {
    "handover_drake.Twist": _schema(
        "handover_drake.Twist", "A hand's twist [v; ω] in frame_id (world)",
        {"frame_id": {"type": "string"}, "linear": _vector("m/s"), "angular": _vector("rad/s"),
         "speed": {"type": "number", "description": "|linear|, m/s"},
         "angular_speed": {"type": "number", "description": "|angular|, rad/s"}}),
    "handover_drake.Wrench": _schema(
        "handover_drake.Wrench", "The wrench on the gripper at the wrist flange, in frame_id",
        {"frame_id": {"type": "string"}, "force": _vector("N"), "torque": _vector("N·m"),
         "load_along_gravity": {"type": ["number", "null"], "description":
                                "the wrist's load estimate along gravity, N (positive while "
                                "the hand carries the object)"}}),
    "handover_drake.Gripper": _schema(
        "handover_drake.Gripper", "A gripper's opening",
        {"width": {"type": "number", "description": "distance between the pads, m"},
         "finger_positions": {"type": "array", "items": {"type": "number"},
                              "description": "each pad's distance from the grasp plane, m"}}),
    "handover_drake.Phase": _schema(
        "handover_drake.Phase", "A state machine's phase",
        {"phase": {"type": "integer"}, "name": {"type": "string"}}),
    "handover_drake.Perception": _schema(
        "handover_drake.Perception", "How the giver sees the receiver's hand",
        {"tracking": {"type": "boolean", "description": "false while the hand is not seen"},
         "age": {"type": "number", "description": "time since the pose seen was captured, s"}}),
    "handover_drake.WallClock": _schema(
        "handover_drake.WallClock", "The wall time at a time of the run's clock",
        {"wall_time": {**_TIME, "description": "since the Unix epoch"}}),
}

#: Every topic a run can have and its schema (``ARM``: giver or receiver).
TOPICS = {
    "/tf": "foxglove.FrameTransforms",
    "/ARM/hand_pose": "foxglove.PoseInFrame",
    "/object/pose": "foxglove.PoseInFrame",
    PERCEIVED_HAND_TOPIC: "foxglove.PoseInFrame",
    "/giver/perception": "handover_drake.Perception",
    "/ARM/joint_states": "foxglove.JointStates",
    "/ARM/wrist_wrench": "handover_drake.Wrench",
    "/ARM/gripper": "handover_drake.Gripper",
    "/ARM/ds_twist": "handover_drake.Twist",
    "/ARM/hand_twist": "handover_drake.Twist",
    "/giver/release_phase": "handover_drake.Phase",
    "/receiver/grasp_phase": "handover_drake.Phase",
    EVENTS_TOPIC: "foxglove.Log",
    "/wall_clock": "handover_drake.WallClock",
}


@dataclasses.dataclass
class RunRecord:
    """The arrays of one run, each sampled at ``t`` (s, the run's clock, increasing).

    Poses are ``[x, y, z, qw, qx, qy, qz]`` (m, unit quaternion scalar-first) in the world;
    twists ``[v; ω]`` and wrenches ``[torque; force]`` in the world. Dictionaries keyed by
    ``arm`` take ``"giver"`` and ``"receiver"``.
    """

    t: np.ndarray
    #: frame id -> (T, 7) pose in the world (``giver_hand``, ``receiver_hand``, ``object``).
    frames: dict = dataclasses.field(default_factory=dict)
    #: child frame id -> (parent frame id, 7-vector pose in the parent), constant.
    fixed_frames: dict = dataclasses.field(default_factory=dict)
    #: arm -> (joint names, positions (T, n), velocities (T, n) or None).
    joints: dict = dataclasses.field(default_factory=dict)
    #: arm -> (T, 6) wrist wrench ``[torque; force]``, N·m and N.
    wrenches: dict = dataclasses.field(default_factory=dict)
    #: arm -> (T,) load estimate along gravity, N (written inside its wrist wrench).
    loads: dict = dataclasses.field(default_factory=dict)
    #: arm -> ((T,) width between the pads, (T, k) finger positions or None), m.
    grippers: dict = dataclasses.field(default_factory=dict)
    #: arm -> (T, 6) the DS's (filtered) twist command.
    ds_twists: dict = dataclasses.field(default_factory=dict)
    #: arm -> (T, 6) the hand's measured twist.
    hand_twists: dict = dataclasses.field(default_factory=dict)
    #: topic -> ((T,) phase numbers, {number: name}).
    phases: dict = dataclasses.field(default_factory=dict)
    #: ((T, 7) pose, (T,) tracking flag, (T,) age in s) of the giver's view of the receiver.
    perceived_hand: tuple | None = None
    #: (time s, name, text[, level]) of every event that happened, in any order; level
    #: ``"info"`` (default) or ``"warning"``.
    events: list = dataclasses.field(default_factory=list)
    #: (T,) wall-clock time of each sample, s since the Unix epoch (robot runs).
    wall_time: np.ndarray | None = None
    #: MCAP metadata records: name -> {key: value} (strings).
    metadata: dict = dataclasses.field(default_factory=dict)


def to_ns(seconds) -> np.ndarray:
    """Times in s as integer ns (int64), rounded to the nearest ns."""
    return np.rint(np.asarray(seconds, float) * 1e9).astype(np.int64)


def write_run_mcap(path, record: RunRecord) -> Path:
    """Write ``record`` to ``path`` (``.mcap``, zstd chunks) atomically; returns the path.

    Raises :class:`~handover_drake.errors.HandoverError` if an array does not have one row
    per sample of ``record.t`` or ``t`` is not increasing."""
    path = Path(path)
    t = np.asarray(record.t, float)
    _check_record(record, t)
    with atomic_path(path, suffix=".mcap") as tmp, open(tmp, "wb") as stream:
        writer = Writer(stream, compression=CompressionType.ZSTD)
        writer.start(profile="", library=f"handover_drake {__version__}")
        _RunWriter(writer, record, t).write()
        writer.finish()
    return path


def _check_record(record: RunRecord, t: np.ndarray) -> None:
    if t.ndim != 1 or (t.size > 1 and np.any(np.diff(t) <= 0)) or not np.all(np.isfinite(t)):
        raise HandoverError("a run's log times must be finite and increasing")
    arrays = {f"frames[{k}]": v for k, v in record.frames.items()}
    arrays.update({f"{name}[{k}]": v for name in ("wrenches", "loads", "ds_twists",
                                                   "hand_twists")
                   for k, v in getattr(record, name).items()})
    arrays.update({f"grippers[{k}]": v[0] for k, v in record.grippers.items()})
    arrays.update({f"joints[{k}]": v[1] for k, v in record.joints.items()})
    arrays.update({f"phases[{k}]": v[0] for k, v in record.phases.items()})
    if record.perceived_hand is not None:
        arrays.update({f"perceived_hand[{i}]": a for i, a in enumerate(record.perceived_hand)})
    if record.wall_time is not None:
        arrays["wall_time"] = record.wall_time
    for name, a in arrays.items():
        if len(a) != t.size:
            raise HandoverError(f"the run's {name} has {len(a)} samples, its clock {t.size}")


def _finite_lists(a) -> list:
    """``a.tolist()`` with every non-finite entry as None (JSON has no NaN)."""
    a = np.asarray(a, float)
    if np.all(np.isfinite(a)):
        return a.tolist()
    return np.where(np.isfinite(a), a, None).tolist()


class _RunWriter:
    """Writes the topics of one record, sample by sample, in log-time order."""

    def __init__(self, writer: Writer, record: RunRecord, t: np.ndarray):
        self.w, self.r, self.ns = writer, record, to_ns(t)
        self.publish = (self.ns if record.wall_time is None else to_ns(record.wall_time))
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}

    # -- channels -------------------------------------------------------------------------

    def _channel(self, topic: str, schema: str, protobuf_class=None) -> int:
        if topic in self._channels:
            return self._channels[topic]
        if schema not in self._schemas:
            if protobuf_class is not None:
                self._schemas[schema] = register_schema(self.w, protobuf_class)
            else:
                self._schemas[schema] = self.w.register_schema(
                    schema, SchemaEncoding.JSONSchema,
                    json.dumps(JSON_SCHEMAS[schema]).encode())
        encoding = MessageEncoding.Protobuf if protobuf_class else MessageEncoding.JSON
        self._channels[topic] = self.w.register_channel(topic, encoding, self._schemas[schema])
        return self._channels[topic]

    # -- the samples ----------------------------------------------------------------------

    def write(self) -> None:
        r = self.r
        writers = self._sample_writers()
        events = sorted((float(e[0]), str(e[1]), str(e[2]), e[3] if len(e) > 3 else "info")
                        for e in r.events)
        events_ns = to_ns([e[0] for e in events]) if events else np.zeros(0, np.int64)
        k = 0
        for i, ns in enumerate(self.ns.tolist()):
            while k < len(events) and events_ns[k] <= ns:
                self._event(events[k], int(events_ns[k]))
                k += 1
            for write_sample in writers:
                write_sample(i, ns, int(self.publish[i]))
        for j in range(k, len(events)):
            self._event(events[j], int(events_ns[j]))
        for name, data in r.metadata.items():
            self.w.add_metadata(name, {str(a): str(b) for a, b in data.items()})

    def _event(self, event, ns: int) -> None:
        _, name, text, level = event
        msg = Log(level=Log.WARNING if level == "warning" else Log.INFO,
                  message=text or name, name=name, file="handover_drake")
        msg.timestamp.seconds, msg.timestamp.nanos = divmod(ns, 1_000_000_000)
        channel = self._channel(EVENTS_TOPIC, "foxglove.Log", Log)
        self.w.add_message(channel, ns, msg.SerializeToString(), self._publish_at(ns))

    def _publish_at(self, ns: int) -> int:
        if self.r.wall_time is None or self.ns.size == 0:
            return ns
        return int(np.rint(np.interp(ns, self.ns, self.publish.astype(float))))

    def _sample_writers(self) -> list:
        r = self.r
        out = []
        if r.frames or r.fixed_frames:
            out.append(self._tf_writer())
        for frame, pose in r.frames.items():
            out.append(self._pose_writer(POSE_TOPICS.get(frame, f"/{frame}/pose"), pose))
        if r.perceived_hand is not None:
            pose, tracking, age = r.perceived_hand
            out.append(self._pose_writer(PERCEIVED_HAND_TOPIC, pose))
            tracking = [bool(v > 0.5) for v in np.asarray(tracking, float).ravel()]
            ages = _finite_lists(np.ravel(age))
            out.append(self._json_writer("/giver/perception", "handover_drake.Perception",
                                         lambda i, tr=tracking, a=ages:
                                         {"tracking": tr[i], "age": a[i]}))
        for arm, (names, q, v) in r.joints.items():
            out.append(self._joints_writer(f"/{arm}/joint_states", names, q, v))
        for arm, wrench in r.wrenches.items():
            out.append(self._wrench_writer(arm, wrench, r.loads.get(arm)))
        for arm, (width, fingers) in r.grippers.items():
            width = _finite_lists(np.ravel(width))
            fl = [[]] * len(width) if fingers is None else _finite_lists(fingers)
            out.append(self._json_writer(f"/{arm}/gripper", "handover_drake.Gripper",
                                         lambda i, w=width, fl=fl:
                                         {"width": w[i], "finger_positions": fl[i]}))
        for kind, twists in (("ds_twist", r.ds_twists), ("hand_twist", r.hand_twists)):
            for arm, V in twists.items():
                out.append(self._twist_writer(f"/{arm}/{kind}", V))
        for topic, (phase, names) in r.phases.items():
            p = np.rint(np.asarray(phase, float)).astype(int).tolist()
            out.append(self._json_writer(topic, "handover_drake.Phase",
                                         lambda i, p=p, n=names:
                                         {"phase": p[i], "name": n.get(p[i], str(p[i]))}))
        if r.wall_time is not None:
            wall = self.publish.tolist()
            out.append(self._json_writer("/wall_clock", "handover_drake.WallClock",
                                         lambda i, wall=wall: {"wall_time": _time(wall[i])}))
        return out

    def _tf_writer(self):
        r = self.r
        channel = self._channel("/tf", "foxglove.FrameTransforms", FrameTransforms)
        msg = FrameTransforms()
        rows = []
        for frame, pose in r.frames.items():
            tf = msg.transforms.add(parent_frame_id=WORLD, child_frame_id=frame)
            rows.append((tf, np.asarray(pose, float).tolist()))
        for child, (parent, pose) in r.fixed_frames.items():
            tf = msg.transforms.add(parent_frame_id=parent, child_frame_id=child)
            _set_pose(tf.translation, tf.rotation, np.asarray(pose, float).tolist())
            rows.append((tf, None))

        def write(i, ns, pub):
            sec, nsec = divmod(ns, 1_000_000_000)
            for tf, poses in rows:
                tf.timestamp.seconds, tf.timestamp.nanos = sec, nsec
                if poses is not None:
                    _set_pose(tf.translation, tf.rotation, poses[i])
            self.w.add_message(channel, ns, msg.SerializeToString(), pub)
        return write

    def _pose_writer(self, topic: str, pose):
        channel = self._channel(topic, "foxglove.PoseInFrame", PoseInFrame)
        msg = PoseInFrame(frame_id=WORLD)
        rows = np.asarray(pose, float).tolist()

        def write(i, ns, pub):
            msg.timestamp.seconds, msg.timestamp.nanos = divmod(ns, 1_000_000_000)
            _set_pose(msg.pose.position, msg.pose.orientation, rows[i])
            self.w.add_message(channel, ns, msg.SerializeToString(), pub)
        return write

    def _joints_writer(self, topic: str, names, q, v):
        channel = self._channel(topic, "foxglove.JointStates", JointStates)
        msg = JointStates()
        joints = [msg.joints.add(name=str(n)) for n in names]
        q = np.asarray(q, float).tolist()
        v = None if v is None else np.asarray(v, float).tolist()

        def write(i, ns, pub):
            msg.timestamp.seconds, msg.timestamp.nanos = divmod(ns, 1_000_000_000)
            for j, joint in enumerate(joints):
                joint.position = q[i][j]
                if v is not None:
                    joint.velocity = v[i][j]
            self.w.add_message(channel, ns, msg.SerializeToString(), pub)
        return write

    def _json_writer(self, topic: str, schema: str, fields):
        channel = self._channel(topic, schema)

        def write(i, ns, pub):
            body = {"timestamp": _time(ns), **fields(i)}
            self.w.add_message(channel, ns, json.dumps(body, allow_nan=False).encode(), pub)
        return write

    def _wrench_writer(self, arm: str, wrench, load):
        W = _finite_lists(wrench)
        load = None if load is None else _finite_lists(np.ravel(load))
        return self._json_writer(
            f"/{arm}/wrist_wrench", "handover_drake.Wrench",
            lambda i: {"frame_id": WORLD, "torque": _xyz(W[i][:3]), "force": _xyz(W[i][3:]),
                       "load_along_gravity": None if load is None else load[i]})

    def _twist_writer(self, topic: str, V):
        V = np.asarray(V, float)
        rows = _finite_lists(V)
        speed = _finite_lists(np.linalg.norm(V[:, :3], axis=1))
        turn = _finite_lists(np.linalg.norm(V[:, 3:], axis=1))
        return self._json_writer(
            topic, "handover_drake.Twist",
            lambda i: {"frame_id": WORLD, "linear": _xyz(rows[i][:3]),
                       "angular": _xyz(rows[i][3:]), "speed": speed[i],
                       "angular_speed": turn[i]})


def _time(ns: int) -> dict:
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def _xyz(v) -> dict:
    return {"x": v[0], "y": v[1], "z": v[2]}


def _set_pose(position, orientation, pose) -> None:
    """Set a Foxglove position (Vector3 or Point3) and Quaternion from ``[x y z qw qx qy qz]``."""
    position.x, position.y, position.z = pose[0], pose[1], pose[2]
    orientation.w, orientation.x, orientation.y, orientation.z = pose[3], pose[4], pose[5], \
        pose[6]
