"""Giver policies that rival the paper's pose DS, as pure code (numpy, movement-primitives).

Each rival is fitted to the default model's demonstrations and has the pose DS's inputs
and output: the hand pose and the DS target in, a world twist ``[v; ω]`` out. The stateful
ones (the DMP, the minimum-jerk reach) are pure models on a flat state vector
(``initial_state``, ``updated``, ``reference``, ``twist``) that
:class:`handover_drake.systems.giver_policies.PolicyVelocitySource` keeps in a Drake
context. The modules, one per policy: :mod:`~handover_drake.policies.dmp`,
:mod:`~handover_drake.policies.min_jerk`, :mod:`~handover_drake.policies.linear_ds`; with
:mod:`~handover_drake.policies.speed_law` (the demonstrations' reach durations),
:mod:`~handover_drake.policies.poses` and :mod:`~handover_drake.policies.fitting` (a rival
by name).

Only the catalogue is imported here, so that a scenario's ``giver.policy`` can be checked
without loading the DMP library; import the policies from their modules.
"""

from handover_drake.policies.catalogue import (
    POLICY_DESCRIPTIONS,
    POLICY_NAMES,
    training_demonstrations,
)
