"""The learned stable dynamical system (paper sections 2-3, Algorithm 1).

Pure numpy plus ``pydrake.solvers`` for learning; no simulator needed::

    from handover_drake.ds import fit_stable_ds, PoseDS, rollout, load_model

    model = fit_stable_ds(X, Y, n_components=4)      # X = ξ (N, d), Y = V (N, d)
    model.save("model.npz")
    v, w = PoseDS(load_model("model.npz")).twist(p, Q, p_d, Q_d)
"""

from handover_drake.ds.gmr import GMRDynamicalSystem
from handover_drake.ds.learning import (
    AUTO_COMPONENTS,
    fit_joint_gmm,
    fit_stable_ds,
    fit_unconstrained_gmr,
    make_solver,
    seds_objective,
    select_n_components,
)
from handover_drake.ds.model_io import load_model, save_model
from handover_drake.ds.pose_ds import PoseDS, Rollout, integrate_state, rollout
from handover_drake.ds.seds_mat import export_seds_mat, import_seds_mat
from handover_drake.ds.stability import (
    check_lyapunov_decrease,
    lyapunov_derivative,
    lyapunov_fixed_target,
    lyapunov_moving_targets,
    stability_margin,
)

__all__ = [
    "AUTO_COMPONENTS",
    "GMRDynamicalSystem",
    "PoseDS",
    "Rollout",
    "check_lyapunov_decrease",
    "export_seds_mat",
    "fit_joint_gmm",
    "fit_stable_ds",
    "fit_unconstrained_gmr",
    "import_seds_mat",
    "integrate_state",
    "load_model",
    "lyapunov_derivative",
    "lyapunov_fixed_target",
    "lyapunov_moving_targets",
    "make_solver",
    "rollout",
    "save_model",
    "seds_objective",
    "select_n_components",
    "stability_margin",
]
