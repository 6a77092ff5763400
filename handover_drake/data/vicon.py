"""Vicon segment-pose exports of people handing over (format ``vicon``): one reach per clip.

``load_vicon(path, frame="body")`` reads the clips of ``data/human_robot_animations``
(Thumm et al., ICRA 2024) or any folder laid out the same way, and returns one
:class:`~handover_drake.data.demonstration.Demonstration` per clip: the reach of the
hand holding the object, ending still at its own final pose, which is its target.

**Files.** Each clip is ``NAME.csv`` (or ``NAME.csv.gz``) with ``NAME_info.json`` beside
it. The CSV is Vicon Nexus's export of global segment poses: five header rows (``Objects``;
the frame rate in Hz; the segment names, ``Global Angle SUBJECT:SEGMENT`` every sixth
column from the third; ``Frame, Sub Frame`` then ``RX RY RZ TX TY TZ`` per segment; the
units, ``rad`` ×3 and ``mm`` ×3), then one row per frame with consecutive frame numbers.
``R*`` is the segment's orientation as a rotation vector (rad), ``T*`` its origin (mm), in
the capture volume's frame (z up). A segment Vicon lost in a frame has empty fields
there. The info file gives ``object_holding_hand`` (``left`` or ``right``: the segment
``left_hand`` or ``right_hand`` is the demonstration) and ``keyframes``, the two row
indices (counted from the first data row, 0) between which the person presents the
object and holds still. Other keys are ignored. An info file without a CSV beside it is
skipped: the shipped ``RobotHumanHandover/0..7`` are the recordings stored once in
``HumanRobotHandover/`` (see the set's README).

**Units and rotations.** Positions are converted to metres; rotation vectors to
scalar-first unit quaternions (``[cos θ/2, k sin θ/2]``, sign-continuous).

**Tracking faults.** A frame with any empty field is untracked. A step between two
tracked frames that turns the segment by more than :data:`MAX_TURN_PER_FRAME` or moves
it by more than :data:`MAX_MOVE_PER_FRAME` per frame is a tracking jump (Vicon flipping
the segment onto its markers the wrong way round, the segment origin jumping with it);
a stretch of at most :data:`GLITCH_DURATION` between two jumps is a glitch and is
treated as untracked (a one-frame glitch is the shortest such stretch). Gaps of
at most :data:`MAX_GAP_DURATION` with tracked frames on both sides are filled:
positions linearly, orientations by slerp; ``meta["filled_rows"]`` lists the filled rows
of the reach. A longer gap, or a jump that is left, within the reach is an error naming
the rows; faults outside the reach do not matter.

**The body frame.** In most clips the person walks up to the robot while raising the
hand, so the hand's path in the capture volume is mostly the walk. With ``frame="body"``
(the default) the reach is the hand's motion relative to the pelvis (the ``hip``
segment's origin): the recorded hand position minus the recorded hip position, placed
so that it ends where the recorded hand does; the pelvis's travel is removed, its turning
and the trunk's bending are kept, and orientations are the hand's as recorded. This is
the reach of the arm and trunk, as a person standing where this one stopped makes it,
which a robot arm on a fixed base can reproduce. ``frame="world"`` keeps the hand's path
as recorded, the last steps included.

**The reach** (a speed rule, checked against the keyframes). A speed is the norm of the
central-difference velocity averaged over :data:`SPEED_WINDOW`. The reach peaks at the
last frame before the middle of the present phase at which the recorded hand moves
faster than :data:`REACH_SPEED`; it ends at the first frame after that from which the
recorded hand stays slower than :data:`STILL_SPEED` for :data:`STILL_DURATION` (it has
come to rest at the spot it presents); it starts, on the path of its frame, at the later
of the last frame before the peak at which the hand was slower than :data:`STILL_SPEED`
(at rest) and the frame where it began its final approach (going back from the end, the
distance to the end pose grows until it falls by :data:`APPROACH_HYSTERESIS` below its
largest value: the hand came from closer by there, e.g. a stroke of an earlier task).
The end must lie within the present phase, or at most :data:`PRESENT_TOLERANCE` before
it. Each reach's target is its own final pose.

**The hand frame.** The package's hand frame H (the paper's section 3: z out of the
palm, y up, x = y × z) is the frame the pose DS sees and the gripper's approach frame in
the simulation: z is the axis the hand approaches along, toward the other hand at the
exchange, and y points up when the object is presented upright. Vicon's hand segment
has x along the hand (from the wrist toward the fingers for the right hand, toward the
wrist for the left, Vicon mirrors the left side), y toward the thumb and z out of the
back of the hand. H maps to it as: z toward the fingers (the hand approaches and
presents along it), y toward the thumb (up in the upright presentation, thumb on top),
x = y × z, toward the person's left in that presentation for either hand; that is the
segment frame turned by +90° (right hand) or −90° (left hand) about its y axis
(:data:`HAND_FRAME_IN_SEGMENT`). With it the mirror image (eq. 12, 14) of a left-hand
reach is a right-hand one. A hand presented palm down has H's y horizontal (toward the
body's midline): the target frame of such a reach is the hand's own, turned about the
approach axis from the upright one.

Every problem raises :class:`~handover_drake.errors.DataError` naming the file, and the
row where there is one.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from handover_drake import geometry
from handover_drake.data.csvfiles import csv_files, csv_stem, is_csv, read_csv_rows
from handover_drake.data.demonstration import MIN_SAMPLES, Demonstration
from handover_drake.errors import DataError

#: The header rows of a Vicon export, before the first frame.
HEADER_ROWS = 5
#: The columns of one segment and their units.
POSE_COLUMNS = ("RX", "RY", "RZ", "TX", "TY", "TZ")
POSE_UNITS = ("rad", "rad", "rad", "mm", "mm", "mm")
#: The name prefix of a segment column in the header's third row.
SEGMENT_PREFIX = "Global Angle "
HANDS = ("left", "right")
INFO_SUFFIX = "_info.json"

#: The hand frame H in the Vicon hand segment's frame (scalar-first quaternions): a
#: quarter turn about the segment's y axis, +90° for the right hand, −90° for the left.
HAND_FRAME_IN_SEGMENT = {
    "right": np.array([math.sqrt(0.5), 0.0, math.sqrt(0.5), 0.0]),
    "left": np.array([math.sqrt(0.5), 0.0, -math.sqrt(0.5), 0.0]),
}

#: Tracking faults: a larger step between two tracked frames, per frame apart, is a jump.
MAX_TURN_PER_FRAME = math.radians(30.0)  # rad; a hand turns far slower at 100 Hz
MAX_MOVE_PER_FRAME = 0.05  # m; 5 m/s at 100 Hz, above any hand's speed
#: Tracked stretches at most this long between jumps are glitches (s).
GLITCH_DURATION = 0.15
#: Untracked gaps at most this long with tracked frames on both sides are filled (s).
MAX_GAP_DURATION = 0.15

#: The frames a reach is given in: the pelvis's travel removed, or as recorded.
FRAMES = ("body", "world")
#: The segment whose travel the body frame removes.
BODY_SEGMENT = "hip"

#: The reach's speed rule (see the module docstring).
SPEED_WINDOW = 0.1  # s, moving average of the speed
REACH_SPEED = 0.4  # m/s, the reach moves at least this fast
STILL_SPEED = 0.08  # m/s, below it the hand is at rest
STILL_DURATION = 0.1  # s, the rest that ends the reach
APPROACH_HYSTERESIS = 0.05  # m
PRESENT_TOLERANCE = 0.5  # s, how long before the present phase the reach may end


@dataclass(frozen=True)
class ViconClip:
    """The segment poses of one Vicon export.

    ``rotvec[name]`` and ``position[name]``: ``(N, 3)`` rotation vectors (rad) and
    origins (m) per frame, NaN where the segment was not tracked; ``first_frame`` is
    the frame number of row 0.
    """

    path: Path
    rate_hz: float
    first_frame: int
    rotvec: dict
    position: dict

    @property
    def n_rows(self) -> int:
        return int(next(iter(self.position.values())).shape[0])


@dataclass(frozen=True)
class ClipInfo:
    """What a clip's ``_info.json`` says: the presenting hand and the present phase."""

    path: Path
    hand: str
    keyframes: tuple[int, int]


# ---------------------------------------------------------------------------
# Reading the files
# ---------------------------------------------------------------------------


def read_vicon_csv(path) -> ViconClip:
    """Read a Vicon Nexus segment export (see the module docstring), checking its header."""
    path = Path(path)
    rows = read_csv_rows(path)
    if len(rows) < HEADER_ROWS or not rows[0] or rows[0][0].strip() != "Objects":
        first = rows[0][0].strip() if rows and rows[0] else ""
        raise DataError(f"{path}: line 1 is {first!r}, expected 'Objects': not a Vicon Nexus "
                        "segment export (five header rows, then one row per frame)")
    rate = _header_rate(rows[1], path)
    names = _header_segments(rows[2:5], path)
    width = 2 + 6 * len(names)
    data = [(i, r) for i, r in enumerate(rows[HEADER_ROWS:], start=HEADER_ROWS + 1)
            if any(field.strip() for field in r)]
    if not data:
        raise DataError(f"{path}: the header is complete but there are no frames")
    values = np.empty((len(data), width))
    for k, (line, row) in enumerate(data):
        if len(row) != width:
            raise DataError(f"{path}: line {line} has {len(row)} fields but the header has "
                            f"{width} (truncated or malformed file)")
        try:  # the common row, every field a number
            values[k] = [float(field) for field in row]
        except ValueError:  # an empty (untracked) or malformed field: one at a time
            values[k] = [_number(field, path, line, j) for j, field in enumerate(row)]
    frames = values[:, 0]
    if not np.all(np.isfinite(frames)) or np.any(np.diff(frames) != 1):
        k = int(np.argmax(~np.isfinite(frames[1:]) | (np.diff(frames) != 1))) + 1
        raise DataError(f"{path}: line {data[k][0]}: frame {frames[k]:g} after {frames[k - 1]:g};"
                        " frames must be numbered consecutively (is a row missing?)")
    rotvec = {n: values[:, 2 + 6 * s: 5 + 6 * s] for s, n in enumerate(names)}
    position = {n: values[:, 5 + 6 * s: 8 + 6 * s] / 1000.0 for s, n in enumerate(names)}
    return ViconClip(path, rate, int(frames[0]), rotvec, position)


def _header_rate(row, path) -> float:
    try:
        rate = float(row[0])
    except (IndexError, ValueError):
        rate = float("nan")
    if not (math.isfinite(rate) and rate > 0):
        raise DataError(f"{path}: line 2 must hold the frame rate in Hz; got "
                        f"{','.join(row)!r}")
    return rate


def _header_segments(rows, path) -> list[str]:
    """Segment names from header rows 3-5, checking the column names and units."""
    names_row, columns_row, units_row = ([f.strip() for f in r] for r in rows)
    if columns_row[:2] != ["Frame", "Sub Frame"]:
        raise DataError(f"{path}: line 4 must start with 'Frame,Sub Frame'; got "
                        f"{','.join(columns_row[:2])!r}")
    n = (len(columns_row) - 2) // 6
    if n < 1 or len(columns_row) != 2 + 6 * n:
        raise DataError(f"{path}: line 4 must list RX,RY,RZ,TX,TY,TZ per segment after "
                        f"'Frame,Sub Frame'; it has {len(columns_row)} columns")
    names = []
    for s in range(n):
        j = 2 + 6 * s
        label = names_row[j] if j < len(names_row) else ""
        if not label.startswith(SEGMENT_PREFIX):
            raise DataError(f"{path}: line 3, column {j + 1}: expected a segment named "
                            f"'{SEGMENT_PREFIX}SUBJECT:SEGMENT'; got {label!r}")
        if tuple(columns_row[j: j + 6]) != POSE_COLUMNS:
            raise DataError(f"{path}: line 4: segment {label!r} must have the columns "
                            f"{','.join(POSE_COLUMNS)}; got {','.join(columns_row[j: j + 6])}")
        if tuple(units_row[j: j + 6]) != POSE_UNITS:
            raise DataError(f"{path}: line 5: segment {label!r} must be in "
                            f"{','.join(POSE_UNITS)}; got {','.join(units_row[j: j + 6])}")
        names.append(label[len(SEGMENT_PREFIX):].rpartition(":")[2])
    if len(set(names)) != len(names):
        raise DataError(f"{path}: line 3 names a segment twice: {', '.join(names)}")
    return names


def _number(field: str, path, line: int, column: int) -> float:
    text = field.strip()
    if not text:
        if column < 2:
            raise DataError(f"{path}: line {line}: the frame number is missing")
        return math.nan
    try:
        return float(text)
    except ValueError:
        raise DataError(f"{path}: line {line}, column {column + 1}: {text!r} is not a "
                        "number") from None


def read_clip_info(path, n_rows: int) -> ClipInfo:
    """Read a clip's ``_info.json``: ``object_holding_hand`` and the two ``keyframes``."""
    path = Path(path)
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DataError(f"{path} not found: each Vicon clip needs its info file beside it "
                        "(object_holding_hand and keyframes)") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DataError(f"{path}: not valid JSON ({exc})") from None
    except OSError as exc:
        raise DataError(f"{path}: cannot read: {exc.strerror}") from None
    if not isinstance(info, dict):
        raise DataError(f"{path}: expected a JSON object with object_holding_hand and keyframes")
    hand = info.get("object_holding_hand")
    if hand not in HANDS:
        raise DataError(f"{path}: object_holding_hand must be 'left' or 'right'; got {hand!r}")
    keys = info.get("keyframes")
    ok = (isinstance(keys, list) and len(keys) == 2
          and all(isinstance(k, int) and not isinstance(k, bool) for k in keys))
    if not ok or not 0 <= keys[0] < keys[1] < n_rows:
        raise DataError(f"{path}: keyframes must be two increasing row indices within the clip's "
                        f"{n_rows} frames (the start and end of the present phase); got {keys!r}")
    return ClipInfo(path, hand, (keys[0], keys[1]))


def info_path(csv_path) -> Path:
    """The info file beside a clip: ``NAME_info.json`` for ``NAME.csv(.gz)``."""
    csv_path = Path(csv_path)
    return csv_path.with_name(csv_stem(csv_path) + INFO_SUFFIX)


def clip_files(path) -> list[Path]:
    """The clips under ``path``: the CSV itself, or every CSV in or below the folder."""
    path = Path(path)
    if path.is_file():
        if not is_csv(path):
            raise DataError(f"{path}: the vicon format reads a clip NAME.csv or NAME.csv.gz "
                            "(or a folder of them), not this file")
        return [path]
    files = csv_files(path, recursive=True)
    if not files:
        raise DataError(f"{path}: no Vicon clips found: expected NAME.csv or NAME.csv.gz with "
                        "NAME_info.json beside it, in this folder or below")
    return files


# ---------------------------------------------------------------------------
# Tracking faults
# ---------------------------------------------------------------------------


def clean_track(rotvec, position, rate_hz: float):
    """Clean one segment's track: ``(p, Q, filled, jumps)``.

    ``p (N, 3)`` and ``Q (N, 4)`` (scalar-first, the segment's own frame) with glitches
    removed and short gaps filled, NaN where a gap is left; ``filled`` marks the filled
    rows; ``jumps`` lists the rows ``i`` whose step from the previous tracked row is a
    jump left in the track (see the module docstring).
    """
    rotvec, p = np.asarray(rotvec, float), np.array(position, float)
    tracked = np.all(np.isfinite(rotvec), axis=1) & np.all(np.isfinite(p), axis=1)
    if tracked.sum() < 2:
        raise DataError("tracked in fewer than two frames")
    glitch_rows = GLITCH_DURATION * rate_hz
    jumps = _jumps(rotvec, p, tracked)
    idx = np.flatnonzero(tracked)
    starts = np.r_[0, np.searchsorted(idx, jumps)]
    stops = np.r_[starts[1:], idx.size]
    if starts.size > 1:  # drop the short stretches between jumps
        for a, b in zip(starts, stops, strict=True):
            if idx[b - 1] - idx[a] + 1 <= glitch_rows:
                tracked[idx[a:b]] = False
    filled = _fillable(tracked, MAX_GAP_DURATION * rate_hz)
    idx = np.flatnonzero(tracked)
    if idx.size < 2:
        raise DataError("the track is all glitches")
    rot = Rotation.from_rotvec(rotvec[idx])
    Q = np.full((p.shape[0], 4), np.nan)
    Q[idx] = rot.as_quat(scalar_first=True)
    rows = np.flatnonzero(filled)
    if rows.size:
        Q[rows] = Slerp(idx, rot)(rows).as_quat(scalar_first=True)
        for j in range(3):
            p[rows, j] = np.interp(rows, idx, p[idx, j])
    p[~(tracked | filled)] = np.nan
    return p, Q, filled, _jumps(rotvec, p, tracked)


def _jumps(rotvec, p, tracked) -> np.ndarray:
    """Rows whose step from the previous tracked row turns or moves the segment too far."""
    idx = np.flatnonzero(tracked)
    rot = Rotation.from_rotvec(rotvec[idx])
    turn = (rot[1:] * rot[:-1].inv()).magnitude()
    move = np.linalg.norm(np.diff(p[idx], axis=0), axis=1)
    apart = np.diff(idx)
    return idx[1:][(turn > MAX_TURN_PER_FRAME * apart) | (move > MAX_MOVE_PER_FRAME * apart)]


def _fillable(tracked, max_rows: float) -> np.ndarray:
    """Untracked rows in gaps of at most ``max_rows`` with tracked rows on both sides."""
    out = np.zeros_like(tracked)
    missing = np.flatnonzero(~tracked)
    if missing.size == 0:
        return out
    breaks = np.flatnonzero(np.diff(missing) > 1)
    for a, b in zip(np.r_[missing[0], missing[breaks + 1]], np.r_[missing[breaks], missing[-1]],
                    strict=True):
        if a > 0 and b < tracked.size - 1 and b - a + 1 <= max_rows:
            out[a: b + 1] = True
    return out


# ---------------------------------------------------------------------------
# The reach
# ---------------------------------------------------------------------------


def hand_speed(p, rate_hz: float) -> np.ndarray:
    """The speed (m/s) of a position track, averaged over :data:`SPEED_WINDOW`; gaps are
    bridged linearly for the speed only."""
    p = np.array(p, float)
    ok = np.all(np.isfinite(p), axis=1)
    rows = np.arange(p.shape[0])
    for j in range(3):
        p[:, j] = np.interp(rows, rows[ok], p[ok, j])
    v = np.gradient(p, 1.0 / rate_hz, axis=0)
    window = max(1, round(SPEED_WINDOW * rate_hz))
    return np.linalg.norm(geometry.moving_average(v, window), axis=1)


def reach_rows(p, rate_hz: float, keyframes, path=None) -> tuple[int, int]:
    """``(start, end)``, the first and last row of the reach (see the module docstring).

    ``p``: the hand's positions as recorded, which give the peak and the rest at the end;
    ``path``: the positions the reach is learned from (default ``p``; the body frame's),
    which give its start.
    """
    path = p if path is None else path
    speed = hand_speed(p, rate_hz)
    k0, k1 = keyframes
    middle = (k0 + k1) // 2
    fast = np.flatnonzero(speed[:middle] > REACH_SPEED)
    if fast.size == 0:
        raise DataError(f"the hand never moves faster than {REACH_SPEED} m/s before the middle "
                        f"of the present phase (row {middle}): no reach to learn from")
    peak = int(fast[-1])
    n_still = max(1, round(STILL_DURATION * rate_hz))
    rest = np.convolve(speed < STILL_SPEED, np.ones(n_still, dtype=int), mode="valid") == n_still
    after = np.flatnonzero(rest[peak:])
    if after.size == 0:
        raise DataError(f"the hand never comes to rest after its reach (row {peak}): no "
                        f"{STILL_DURATION} s below {STILL_SPEED} m/s")
    end = peak + int(after[0])
    if end > k1 or end < k0 - PRESENT_TOLERANCE * rate_hz:
        raise DataError(f"the reach comes to rest at row {end}, outside the present phase "
                        f"(rows {k0}-{k1}, keyframes); check the keyframes")
    before = np.flatnonzero(hand_speed(path, rate_hz)[:peak] < STILL_SPEED)
    start = max(int(before[-1]) if before.size else 0, _approach_start(path, end))
    return start, end


def _approach_start(p, end: int) -> int:
    """The row where the hand began its final approach to ``p[end]`` (see the docstring)."""
    d = np.linalg.norm(p[: end + 1] - p[end], axis=1)
    farthest, row = 0.0, end
    for i in range(end, -1, -1):
        if d[i] > farthest:
            farthest, row = float(d[i]), i
        elif d[i] < farthest - APPROACH_HYSTERESIS:
            break
    return row


# ---------------------------------------------------------------------------
# Clips to demonstrations
# ---------------------------------------------------------------------------


def reach_demonstration(clip: ViconClip, info: ClipInfo, frame: str = "body") -> Demonstration:
    """The reach of ``info.hand`` in ``clip`` as a demonstration toward its final pose, with
    the pelvis's travel removed (``frame="body"``) or as recorded (``"world"``)."""
    if frame not in FRAMES:
        raise DataError(f"frame must be one of {', '.join(FRAMES)}; got {frame!r}")
    segment = f"{info.hand}_hand"
    p, Q_seg, filled, jumps = _track(clip, segment, info)
    tracks = {segment: p}
    if frame == "body":
        tracks[BODY_SEGMENT] = _track(clip, BODY_SEGMENT, info)[0]
    body = p - tracks.get(BODY_SEGMENT, 0.0)  # the hand relative to the pelvis (body frame)
    try:
        start, end = reach_rows(p, clip.rate_hz, info.keyframes, body)
    except DataError as exc:
        raise DataError(f"{clip.path}: {segment}: {exc}") from None
    rows = slice(start, end + 1)
    for name, track in tracks.items():
        lost = np.flatnonzero(~np.all(np.isfinite(track[rows]), axis=1))
        if lost.size:
            raise DataError(f"{clip.path}: {name} is not tracked in rows {start + lost[0]}-"
                            f"{start + lost[-1]} of the reach (rows {start}-{end}); gaps longer "
                            f"than {MAX_GAP_DURATION} s are not filled")
    # the reach relative to the pelvis, placed where the recorded hand ends it; or as recorded
    p_reach = body[rows] - body[end] + p[end] if frame == "body" else p[rows]
    left = jumps[(jumps > start) & (jumps <= end)]
    if left.size:
        raise DataError(f"{clip.path}: {segment}'s tracking jumps at row {left[0]}, within the "
                        f"reach (rows {start}-{end}); mark those frames untracked")
    if end + 1 - start < MIN_SAMPLES:
        raise DataError(f"{clip.path}: the reach has only {end + 1 - start} frames")
    Q = geometry.quaternion_product(Q_seg[rows], HAND_FRAME_IN_SEGMENT[info.hand])
    return Demonstration(
        t=np.arange(end + 1 - start) / clip.rate_hz, p=p_reach, Q=Q, target_p=p_reach[-1],
        target_Q=Q[-1], source=f"{clip.path} [reach, rows {start}-{end}]",
        meta={"format": "vicon", "rate_hz": clip.rate_hz, "hand": info.hand, "frame": frame,
              "clip": f"{clip.path.parent.name}/{csv_stem(clip.path)}",
              "info_file": str(info.path), "rows": (start, end), "keyframes": info.keyframes,
              "filled_rows": (start + np.flatnonzero(filled[rows])).tolist()},
    )


def _track(clip: ViconClip, segment: str, info: ClipInfo):
    """:func:`clean_track` of one segment of ``clip``, naming the file in every error."""
    if segment not in clip.position:
        why = (f"the object_holding_hand of {info.path.name}" if segment.endswith("_hand")
               else "the body frame removes its travel; read with frame='world' without it")
        raise DataError(f"{clip.path}: no segment {segment!r} ({why}); the clip has "
                        f"{', '.join(clip.position)}")
    try:
        return clean_track(clip.rotvec[segment], clip.position[segment], clip.rate_hz)
    except DataError as exc:
        raise DataError(f"{clip.path}: {segment}: {exc}") from None


def load_vicon(path, *, frame: str = "body") -> list[Demonstration]:
    """One reach per Vicon clip under ``path``; see the module docstring."""
    demos = []
    for f in clip_files(path):
        clip = read_vicon_csv(f)
        info = read_clip_info(info_path(f), clip.n_rows)
        demos.append(reach_demonstration(clip, info, frame))
    return demos
