"""Drake LeafSystems of the handover: thin adapters around the package's pure code.

Poses travel on vector ports as 7-vectors ``[x, y, z, qw, qx, qy, qz]`` (world
frame, metres), twists as 6-vectors ``[v; ω]`` (world frame, m/s and rad/s).
"""

from handover_drake.systems.conversions import (
    spatial_velocity_to_twist,
    twist_to_spatial_velocity,
)
from handover_drake.systems.coordinator import AddGiverCoordinator, GiverCoordinator
from handover_drake.systems.ds_source import AddDSVelocitySource, DSVelocitySource
from handover_drake.systems.gripper import (
    AddFingerSensor,
    AddGripperCommand,
    FingerSensor,
    GripperCommand,
)
from handover_drake.systems.hand_mount import (
    AddHandMountReference,
    HandMountReference,
    mount_coordinates,
)
from handover_drake.systems.hand_targets import (
    AddHandTarget,
    FixedSiteTarget,
    HandTargetSource,
    ReplayedHandTarget,
    ScriptedTarget,
    figure18_pose_changes,
)
from handover_drake.systems.load_estimator import (
    AddWristLoadEstimator,
    AddWristWrenchSensor,
    WristLoadEstimator,
    WristWrenchSensor,
)
from handover_drake.systems.poses import (
    AddFramePoseSource,
    AddPlantPoses,
    FramePoseSource,
    PlantPoses,
    checked_pose_vector,
    pose_from_vector,
    pose_vector,
)
from handover_drake.systems.receiver_grasp import (
    RECEIVER_EVENTS,
    AddReceiverGraspLogic,
    ReceiverGraspLogic,
    ReceiverGraspParameters,
    ReceiverGraspStateMachine,
    ReceiverPhase,
)
from handover_drake.systems.release import (
    RELEASE_EVENTS,
    AddReleaseLogic,
    ReleaseLogic,
    ReleaseOutputs,
    ReleaseParameters,
    ReleasePhase,
    ReleaseStateMachine,
)
from handover_drake.systems.velocity_filter import (
    AddVelocityFilter,
    VelocityFilter,
    lag_coefficient,
)
