"""The recorded training set: real reaches from the repository's ``data/``, split by clip.

A recipe of :mod:`handover_drake.data.presets` whose ``"source"`` is ``"recorded"``
learns from people only. :func:`recorded_demonstrations` builds its demonstrations:

1. **Vicon reaches** (``data/human_robot_animations``, the ``vicon`` format): one reach
   per clip of a person presenting an object to a robot or taking one from it, toward a
   spot where the hand comes to rest; each reach's target is its own final hand pose,
   as in section 4.1 (a still receiver hand). They give the 6-D shape of the pose DS:
   positions, orientations and speeds, all recorded.
2. **Split by clip.** Whole clips are held out for testing, never parts of one:
   :func:`split_by_clip` draws (seeded) a fraction of the clips of each group for the
   test set, the groups being the recording folder (presenting or taking) and whether
   the object is presented upright (the hand frame's y within 60° of up at the target)
   or not, so that both sets hold every kind of reach.
3. **The training half-space** (section 3, eq. 12-16): a training reach that starts at
   ``x̂ > 0`` of its target frame is replaced by its mirror image, which starts at
   ``x̂ < 0``; the DS runs with mirroring, so that half-space is the one it evaluates.
   The held-out reaches are kept as recorded, on both sides (Figure 5 takes those at
   ``x̂ > 0``).

``meta["mirrored"]`` marks the mirrored training reaches. Everything is deterministic
for a seed; the sources, their files and their sample counts are returned with the
demonstrations (:class:`DemonstrationSet`) for the model's summary.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from handover_drake import geometry
from handover_drake.data.preprocessing import mirror_demonstration, start_side, trim_still
from handover_drake.data.vicon import load_vicon
from handover_drake.errors import DataError
from handover_drake.resources import repository_data_path

#: A reach is presented upright when its hand frame's y is within this of up at the end.
UPRIGHT_ANGLE = np.radians(60.0)


@dataclass
class DemonstrationSet:
    """Training and test demonstrations of a recipe, with the sources they came from
    (one dict per source: name, path, what it contributes, sample counts)."""

    train: list
    test: list
    sources: list = field(default_factory=list)


def presented_upright(demo) -> bool:
    """Whether the hand frame's y points within :data:`UPRIGHT_ANGLE` of up at the target
    (the capture frame's z is up)."""
    R = geometry.quaternion_to_rotation_matrix(demo.target_quaternions()[0])
    return bool(R[2, 1] > np.cos(UPRIGHT_ANGLE))


def clip_group(demo) -> tuple[str, bool]:
    """The stratum of a Vicon reach for the split: its folder and whether it is upright."""
    return demo.meta["clip"].split("/")[0], presented_upright(demo)


def split_by_clip(demos, test_fraction: float, seed: int = 0):
    """``(train, test)``: whole clips, a seeded ``test_fraction`` of each group tests.

    Each group (:func:`clip_group`) of ``n`` clips gives ``round(test_fraction · n)`` to
    the test set (none from a group of one); the order of the input is kept.
    """
    if not 0.0 < test_fraction < 1.0:
        raise DataError(f"test_fraction must be between 0 and 1; got {test_fraction}")
    rng = np.random.default_rng(seed)
    groups: dict[tuple, list[int]] = {}
    for i, d in enumerate(demos):
        groups.setdefault(clip_group(d), []).append(i)
    test = set()
    for key in sorted(groups):
        members = groups[key]
        n = round(test_fraction * len(members)) if len(members) > 1 else 0
        test.update(rng.choice(np.array(members), size=n, replace=False).tolist())
    return ([d for i, d in enumerate(demos) if i not in test],
            [d for i, d in enumerate(demos) if i in test])


def into_training_half_space(demos) -> list:
    """Each reach, mirrored (eq. 12, 14) if it starts at ``x̂ > 0`` of its target frame."""
    out = []
    for d in demos:
        mirrored = start_side(d) > 0.0
        m = mirror_demonstration(d) if mirrored else d
        out.append(replace(m, meta={**d.meta, "mirrored": mirrored}))
    return out


def recorded_demonstrations(cfg: dict, seed: int = 0) -> DemonstrationSet:
    """The demonstrations of a recorded recipe ``cfg`` (see the module docstring)."""
    folder = repository_data_path(cfg["vicon"])
    if not folder.is_dir():
        raise DataError(f"{folder} not found: the recorded recipe reads the Vicon clips in the "
                        "repository's data/ folder (a checkout has it)")
    reaches = [trim_still(d, cfg["still_fraction"]) for d in load_vicon(folder)]
    train, test = split_by_clip(reaches, cfg["test_fraction"], seed=seed)
    train = into_training_half_space(train)
    source = {
        "name": "Vicon reaches (Thumm et al., ICRA 2024)",
        "path": f"data/{cfg['vicon']}",
        "format": "vicon",
        "contributes": "the 6-D shape of every training pair: positions, orientations and "
                       "speeds of real reaches toward a still target",
        "clips_train": [d.meta["clip"] for d in train],
        "clips_test": [d.meta["clip"] for d in test],
        "clips_mirrored": [d.meta["clip"] for d in train if d.meta["mirrored"]],
        "n_demos_train": len(train),
        "n_demos_test": len(test),
        "n_samples_train": int(sum(d.n_samples for d in train)),
        "n_samples_test": int(sum(d.n_samples for d in test)),
    }
    return DemonstrationSet(train, test, [source])
