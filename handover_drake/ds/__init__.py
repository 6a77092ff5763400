"""The learned stable dynamical system (paper sections 2-3, Algorithm 1).

Pure numpy plus ``pydrake.solvers`` for learning; no simulator needed::

    from handover_drake.ds import FitOptions, fit_stable_ds, PoseDS, rollout, load_model

    model = fit_stable_ds(X, Y, n_components=4)      # X = ξ (N, d), Y = V (N, d)
    model = fit_stable_ds(X, Y, options=FitOptions(reg_covar=1e-4))  # tuning options
    model.save("model.npz")
    v, w = PoseDS(load_model("model.npz")).twist(p, Q, p_d, Q_d)
"""

from handover_drake.ds.gmr import GMRDynamicalSystem
from handover_drake.ds.learning import fit_stable_ds, fit_unconstrained_gmr
from handover_drake.ds.mixtures import fit_joint_gmm, select_n_components
from handover_drake.ds.model_io import load_model, save_model
from handover_drake.ds.options import AUTO_COMPONENTS, FitOptions
from handover_drake.ds.pairs import seds_objective
from handover_drake.ds.pose_ds import PoseDS, Rollout, integrate_state, rollout
from handover_drake.ds.seds_mat import export_seds_mat, import_seds_mat
from handover_drake.ds.solvers import make_solver
from handover_drake.ds.stability import (
    check_lyapunov_decrease,
    lyapunov_derivative,
    lyapunov_fixed_target,
    lyapunov_moving_targets,
    stability_margin,
)
