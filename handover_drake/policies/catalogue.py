"""The giver policies a scenario can choose (``giver.policy``) and what the rivals learn from.

Every policy turns the giver's hand pose and its DS target (the perceived receiver hand
composed with the target offset, or the exchange site) into a desired world twist
``V = [v; ω]`` for the differential IK, with the same release logic after it:

- ``pose_ds``: the paper's policy, the shipped pose DS (a stable GMR, Algorithm 1);
- ``dmp``: a Cartesian DMP whose goal follows the receiver's current hand
  (:mod:`handover_drake.policies.dmp`);
- ``min_jerk_predicted``: a minimum-jerk reach to an exchange site predicted from the
  receiver's hand motion, re-planned when the prediction moves
  (:mod:`handover_drake.policies.min_jerk`);
- ``linear_ds``: the best single stable linear DS, an ablation of the mixture
  (:mod:`handover_drake.policies.linear_ds`).

The rivals are fitted to the demonstrations the default model is learned from
(:func:`training_demonstrations`: the training half of the ``default`` preset;
:mod:`handover_drake.policies.fitting`).
"""

from __future__ import annotations

from handover_drake.data.presets import preset_demonstrations

#: The values of ``giver.policy``, the paper's first.
POLICY_NAMES = ("pose_ds", "dmp", "min_jerk_predicted", "linear_ds")

#: One line per policy, for tables and summaries.
POLICY_DESCRIPTIONS = {
    "pose_ds": "stable GMR pose DS targeting the receiver's current hand (the paper)",
    "dmp": "Cartesian DMP whose goal follows the receiver's current hand (Prada et al. 2014)",
    "min_jerk_predicted": "minimum-jerk reach to the exchange site predicted from the "
                          "receiver's motion, re-planned (Flash and Hogan; Widmann 2016)",
    "linear_ds": "best single stable linear DS (the mixture's ablation)",
}


def training_demonstrations(preset: str = "default", seed: int = 0) -> list:
    """The demonstrations a preset's model is trained on (the rivals' training set)."""
    return preset_demonstrations(preset, seed)[0]
