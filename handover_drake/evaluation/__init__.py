"""Evaluation as in the paper: DTW (eq. 17-18), metrics M1-M3 (eq. 19-20), the mirroring test
(section 3.2), figures and their style, rate statistics. The experiments of section 4.3 that
run them (and simulations) are in :mod:`handover_drake.apps.experiments`."""

from handover_drake.evaluation.dtw import (
    Alignment,
    align_cost_matrix,
    align_poses,
    normalized_distance,
    orientation_distance,
    pose_cost_matrix,
)
from handover_drake.evaluation.metrics import (
    REST_SPEED,
    Metrics,
    Trajectory,
    TrajectoryComparison,
    compare_trajectories,
    cosine_distance,
    demonstration_trajectory,
    distance_metrics,
    evaluate_pairs,
    pose_distance,
    quaternion_cosine_distance,
    trajectory_in_target_frame,
    velocity_direction_distance,
    velocity_distance,
)
