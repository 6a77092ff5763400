"""Motion-capture-to-robot calibration: the mocap frame M in the giver's base frame B.

A motion-capture system reports hand poses X_MH in its own frame M (Optitrack's is y-up,
on the floor, wherever the calibration square lay). The controller needs them in the
world frame W of the scenario, in which the giver's base B stands at ``giver.base_xyz``:
``X_WH = X_WB · X_BM · X_MH``. ``X_BM`` is read from a small YAML file::

    # handover-drake mocap calibration: the mocap frame M in the giver's base frame B
    mocap_in_base:
      xyz: [1.0, -0.5, -0.6]        # m
      rpy_deg: [90.0, 0.0, 150.0]   # roll-pitch-yaw, degrees (Drake's convention)
    hand_body: receiver_hand        # the tracked rigid body that is the receiver's hand
    rms_residual: 0.0008            # m, of the fit that produced it (informative)
    num_points: 6

and estimated by :func:`estimate_rigid_transform` from a few recorded point pairs: the
same physical points (a marker held at the gripper's grasp point while the arm is jogged
to them) measured in M by the mocap and in B by the robot's forward kinematics.
"""

# No ``from __future__ import annotations``: Drake's YAML reader needs real field types.
import dataclasses
import math
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from handover_drake.errors import HandoverError
from handover_drake.fileio import write_text
from handover_drake.scenario.config import PoseConfig
from handover_drake.scenario.frames import pose_from_config

#: The tracked body that is the receiver's hand, unless the calibration file names another.
DEFAULT_HAND_BODY = "receiver_hand"


class CalibrationError(HandoverError):
    """A calibration file or a set of calibration point pairs is unusable."""


@dataclasses.dataclass
class MocapCalibration:
    """X_BM, the mocap frame in the giver's base frame, and the hand's rigid-body name."""

    mocap_in_base: PoseConfig = dataclasses.field(default_factory=PoseConfig)
    hand_body: str = DEFAULT_HAND_BODY
    rms_residual: float = 0.0
    num_points: int = 0

    @property
    def X_BM(self) -> RigidTransform:
        return pose_from_config(self.mocap_in_base.xyz, self.mocap_in_base.rpy_deg)

    @staticmethod
    def from_transform(X_BM: RigidTransform, hand_body: str = DEFAULT_HAND_BODY,
                       rms_residual: float = 0.0, num_points: int = 0) -> "MocapCalibration":
        rpy = np.degrees(RollPitchYaw(X_BM.rotation()).vector())
        return MocapCalibration(
            PoseConfig([float(v) for v in X_BM.translation()], [float(v) for v in rpy]),
            hand_body, float(rms_residual), int(num_points),
        )


#: The calibration that the mock processes use by default (and ``hardware`` with no
#: ``--calibration``): a y-up mocap frame on the floor in front of the giver, turned, so
#: that a missing or wrong transform shows at once.
DEFAULT_CALIBRATION = MocapCalibration(PoseConfig([1.0, -0.5, -0.6], [90.0, 0.0, 150.0]))


def load_calibration(path) -> MocapCalibration:
    """Read a calibration YAML file (unknown keys and wrong types are errors)."""
    path = Path(path)
    if not path.is_file():
        raise CalibrationError(
            f"calibration file {path} not found; estimate one with `handover-drake calibrate "
            "--points PAIRS.csv --out FILE.yaml`"
        )
    text = path.read_text()
    if not text.strip():
        raise CalibrationError(f"calibration file {path} is empty")
    try:
        cal = yaml_load_typed(schema=MocapCalibration, data=text)
    except (RuntimeError, TypeError, ValueError) as exc:
        msg = (str(exc).splitlines() or [type(exc).__name__])[0]
        raise CalibrationError(
            f"calibration file {path} is malformed: {msg}. It needs mocap_in_base: "
            "{xyz: [x, y, z], rpy_deg: [r, p, y]} and optionally hand_body"
        ) from None
    for name, v in (("xyz", cal.mocap_in_base.xyz), ("rpy_deg", cal.mocap_in_base.rpy_deg)):
        if len(v) != 3 or not all(math.isfinite(x) for x in v):
            raise CalibrationError(
                f"calibration file {path}: mocap_in_base.{name} must be 3 finite numbers; "
                f"got {v}"
            )
    if not cal.hand_body:
        raise CalibrationError(f"calibration file {path}: hand_body must name a rigid body")
    return cal


def save_calibration(cal: MocapCalibration, path) -> None:
    """Write ``cal`` as YAML, atomically."""
    header = "# handover-drake mocap calibration: the mocap frame M in the giver's base frame B\n"
    write_text(path, header + yaml_dump_typed(cal))


def estimate_rigid_transform(p_M, p_B) -> tuple[RigidTransform, float]:
    """Least-squares rigid transform X_BM with p_B ≈ R p_M + t, and its RMS residual (m).

    Kabsch's (Umeyama's without scale) solution: with the centroids removed,
    H = Σ (p_M - p̄_M)(p_B - p̄_B)ᵀ = U S Vᵀ, R = V diag(1, 1, det(V Uᵀ)) Uᵀ (the sign
    fix keeps det R = +1, never a reflection), t = p̄_B - R p̄_M. ``p_M`` and ``p_B`` are
    (n_points, 3) arrays of the same physical points; at least 3 not on one line.
    """
    p_M = np.asarray(p_M, float)
    p_B = np.asarray(p_B, float)
    if p_M.ndim != 2 or p_M.shape[1] != 3 or p_M.shape != p_B.shape:
        raise CalibrationError(
            f"point pairs must be two (n, 3) arrays of equal shape; got {p_M.shape} and "
            f"{p_B.shape}"
        )
    if p_M.shape[0] < 3:
        raise CalibrationError(
            f"{p_M.shape[0]} point pairs are too few; record at least 3 points that are not "
            "on one line (5 or more spread over the workspace give a better fit)"
        )
    if not (np.all(np.isfinite(p_M)) and np.all(np.isfinite(p_B))):
        raise CalibrationError("the point pairs contain NaN or inf")
    c_M, c_B = p_M.mean(axis=0), p_B.mean(axis=0)
    A, B = p_M - c_M, p_B - c_B
    sv_M = np.linalg.svd(A, compute_uv=False)
    if sv_M[1] < 1e-3 * max(sv_M[0], 1e-12) or sv_M[0] < 1e-6:
        raise CalibrationError(
            "the calibration points lie (almost) on one line or at one spot, so the rotation "
            "about that line is undetermined; record points spread in at least two directions"
        )
    U, _, Vt = np.linalg.svd(A.T @ B)
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    t = c_B - R @ c_M
    residual = p_B - (p_M @ R.T + t)
    rms = float(np.sqrt(np.mean(np.sum(residual**2, axis=1))))
    return RigidTransform(RotationMatrix(R), t), rms


def read_point_pairs(path) -> tuple[np.ndarray, np.ndarray]:
    """Point pairs from a CSV file with header ``mx,my,mz,bx,by,bz`` (m): mocap M, base B."""
    path = Path(path)
    if not path.is_file():
        raise CalibrationError(f"point-pair file {path} not found")
    lines = [ln.strip() for ln in path.read_text().splitlines() if ln.strip()]
    lines = [ln for ln in lines if not ln.startswith("#")]
    if not lines:
        raise CalibrationError(f"point-pair file {path} is empty")
    header = [h.strip() for h in lines[0].split(",")]
    want = ["mx", "my", "mz", "bx", "by", "bz"]
    if header != want:
        raise CalibrationError(
            f"{path}: the header must be {','.join(want)} (mocap point, then the same point in "
            f"the robot base frame, m); got {','.join(header)}"
        )
    rows = []
    for i, ln in enumerate(lines[1:], start=2):
        fields = ln.split(",")
        if len(fields) != 6:
            raise CalibrationError(f"{path}: line {i} has {len(fields)} fields, not 6")
        try:
            rows.append([float(f) for f in fields])
        except ValueError:
            raise CalibrationError(f"{path}: line {i} has a field that is not a number") from None
    a = np.array(rows, float).reshape(-1, 6)
    return a[:, :3], a[:, 3:]


def calibrate_from_file(points_path, out_path, hand_body: str = DEFAULT_HAND_BODY) -> dict:
    """Estimate X_BM from a point-pair CSV, write the calibration YAML, return a summary."""
    p_M, p_B = read_point_pairs(points_path)
    X_BM, rms = estimate_rigid_transform(p_M, p_B)
    cal = MocapCalibration.from_transform(X_BM, hand_body, rms, p_M.shape[0])
    save_calibration(cal, out_path)
    per_point = np.linalg.norm(p_B - (p_M @ X_BM.rotation().matrix().T + X_BM.translation()),
                               axis=1)
    return {
        "calibration": str(out_path),
        "num_points": int(p_M.shape[0]),
        "rms_residual_m": rms,
        "max_residual_m": float(per_point.max()),
        "mocap_in_base": {"xyz": cal.mocap_in_base.xyz, "rpy_deg": cal.mocap_in_base.rpy_deg},
    }
