"""Demonstrations: loaders for recorded data, section 4.1 preprocessing, a synthetic demonstrator.

``load_demonstrations(path, format)`` reads ``kth``, ``stl``, ``robottasks``, ``lasa``,
``csv`` or ``vicon`` data (see :mod:`handover_drake.data.loaders` and
:mod:`handover_drake.data.vicon`); ``load_training_set`` turns them into target-frame
training pairs ``(ξ, V̂)`` split into the training half-space ``x̂ < 0`` and the rest;
``synthetic_handovers`` generates SYNTHETIC reaches for tests and the default model;
``presets.train_preset`` reproduces the shipped default model (``"default"``, also named
``"synthetic"``) or learns from recorded reaches only (``"recorded"``,
:mod:`handover_drake.data.recorded`).
"""

from handover_drake.data.demonstration import (
    MIN_SAMPLES,
    Demonstration,
    giver_target_pose,
)
from handover_drake.data.loaders import FORMATS, load_demonstrations, read_numeric_csv
from handover_drake.data.preprocessing import (
    TrainingSet,
    cut_at_closest,
    demonstration_state,
    demonstration_twists,
    load_training_set,
    make_training_set,
    mean_final_offset,
    mirror_demonstration,
    prepare,
    resample,
    shift_targets,
    split_half_space,
    start_side,
    training_pairs,
    trim_still,
)
from handover_drake.data.synthetic import synthetic_handovers
