"""``handover-drake compare``: the paper's giver policy against its rivals in the same station.

Every policy of :data:`~handover_drake.policies.POLICY_NAMES` (or those asked for) runs on the
same scenes (:func:`comparison_scenes`), the scenario changed in ``giver.policy`` alone, so the
receiver stays what each scene says (a DS arm, an arm going to a fixed site, a replayed
person, a scripted hand):

- the three target cases of Table 2 (the ``moving``, ``mixed`` and ``fixed`` presets);
- ``replay_human`` with the shipped KTH sample's receiver and with the receivers of
  ``receivers`` STL KTH handovers, one of each of as many participant pairs
  (:mod:`handover_drake.data.stl_receivers` says which and how they are made); each of these
  scenes has its recorded human giver, placed in the world as the receiver is
  (:func:`~handover_drake.scenario.receiver_controller.replay_giver_path`);
- ``pose_changes`` (the receiver changes its hand pose three times).

Each run is a contact simulation (:func:`~handover_drake.scenario.simulate.simulate`, ended once
its outcome is settled) whose figures are those of
:func:`~handover_drake.evaluation.comparison.run_metrics`; the scenes' runs go in parallel
processes. Then, per policy, a fault sweep of ``episodes`` episodes of ``sweep_scenario``
(:func:`~handover_drake.apps.sweep.run_sweep`, simulated episodes, the default randomisation
and faults): episode ``i`` draws the same inputs for every policy, so the sweeps are paired
too.

The comparison (:func:`build_summary`): per policy and scene the figures and the verdict's
reason; per policy the hand-over rate over the scenes and over the sweep's episodes with a
cooperating receiver, each with its 95 % Wilson interval, and the paired tests against
:data:`REFERENCE` (exact McNemar of the outcomes; Wilcoxon signed-rank of each figure over
the scenes and of the time to the joint grasp over the sweep). Files: see
:func:`run_comparison`; the table is :mod:`handover_drake.apps.compare_table`'s, the
figures :mod:`handover_drake.apps.compare_figures`'.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed
from tqdm import tqdm

from handover_drake.apps.sweep import run_sweep
from handover_drake.apps.sweep.draws import COOPERATIVE_FAULTS
from handover_drake.data.stl_receivers import (
    DEFAULT_RECEIVERS,
    GRASP_GAP,
    REPLAY_RATE,
    select_handovers,
    stl_folder,
    write_replay_file,
)
from handover_drake.errors import HandoverError
from handover_drake.evaluation.comparison import (
    approach_samples,
    compare_policies,
    mcnemar_exact,
    run_metrics,
    wilcoxon_signed_rank,
)
from handover_drake.evaluation.statistics import CONFIDENCE, CONFIDENCE_METHOD, rate_with_interval
from handover_drake.policies import POLICY_DESCRIPTIONS, POLICY_NAMES
from handover_drake.provenance import load_average, run_stamp
from handover_drake.resources import repository_data_path
from handover_drake.scenario.approach import hand_speeds, smoothed
from handover_drake.scenario.checks import validate
from handover_drake.scenario.config import load_scenario
from handover_drake.scenario.receiver_controller import replay_giver_path, replay_placement
from handover_drake.scenario.simulate import simulate

#: The policy the others are tested against (the paper's).
REFERENCE = "pose_ds"
#: The scenes' presets, in table order: Table 2's three target cases, the replayed human
#: receivers, the receiver's pose changes.
SCENE_PRESETS = ("moving", "mixed", "fixed", "replay_human", "pose_changes")
#: The scene of the shipped KTH sample's receiver (the ``replay_human`` preset as it is).
SAMPLE_SCENE = "replay_human/kth_sample"
#: Fault-sweep episodes per policy unless asked otherwise (the full comparison's count).
DEFAULT_EPISODES = 200
#: The scenario of the fault sweeps unless asked otherwise.
DEFAULT_SWEEP_SCENARIO = "moving"
#: Folders of the output: the replay files of the STL receivers, the sweeps (one per policy).
RECEIVERS_FOLDER = "receivers"
SWEEPS_FOLDER = "sweeps"
#: Where the STL KTH handovers are in a checkout.
STL_DATA = ("stl_kth_handovers",)


@dataclasses.dataclass(frozen=True)
class Scene:
    """One scene of the comparison: a preset, and for a replayed receiver its recording."""

    id: str  #: unique, e.g. ``moving``, ``replay_human/P1_S1_handover_50``
    preset: str
    replay_file: str = ""  #: a replayed receiver's recording ("": the preset's)
    replay_start_frame: int | None = None  #: its first frame played (None: the preset's)

    @property
    def has_human_giver(self) -> bool:
        """Whether the scene replays a recorded handover, whose giver the robot's is compared
        with."""
        return self.preset == "replay_human"


def check_policies(policies) -> tuple[str, ...]:
    """``policies`` in the catalogue's order, each known and given once, the reference among
    them; else a :class:`HandoverError` saying what is wrong."""
    policies = list(policies)
    unknown = [p for p in policies if p not in POLICY_NAMES]
    if unknown:
        raise HandoverError(f"unknown giver policy {unknown[0]!r}; use some of "
                            f"{', '.join(POLICY_NAMES)}")
    if len(set(policies)) != len(policies):
        raise HandoverError(f"--policies names a policy twice: {' '.join(policies)}")
    if REFERENCE not in policies:
        raise HandoverError(f"--policies must include {REFERENCE}, the policy the others are "
                            "tested against")
    return tuple(p for p in POLICY_NAMES if p in policies)


def check_scene_presets(presets) -> tuple[str, ...]:
    """``presets`` (a subset of :data:`SCENE_PRESETS`) in table order, or a HandoverError."""
    presets = list(presets)
    unknown = [p for p in presets if p not in SCENE_PRESETS]
    if unknown:
        raise HandoverError(f"unknown scene {unknown[0]!r}; use some of "
                            f"{', '.join(SCENE_PRESETS)}")
    return tuple(p for p in SCENE_PRESETS if p in presets)


def default_stl_folder() -> Path:
    """The repository's STL KTH handovers (``data/stl_kth_handovers``)."""
    return repository_data_path(*STL_DATA)


def comparison_scenes(presets=SCENE_PRESETS, receivers: int = DEFAULT_RECEIVERS,
                      stl=None, receivers_dir=None) -> list[Scene]:
    """The scenes of ``presets`` in table order; ``replay_human`` is the shipped sample's
    receiver and those of ``receivers`` STL KTH handovers (from ``stl``, default the
    repository's), whose replay files are written into ``receivers_dir``."""
    scenes = []
    for preset in check_scene_presets(presets):
        if preset != "replay_human":
            scenes.append(Scene(preset, preset))
            continue
        scenes.append(Scene(SAMPLE_SCENE, preset))
        if receivers <= 0:
            continue
        folder = Path(stl) if stl is not None else default_stl_folder()
        if not folder.is_dir():
            raise HandoverError(f"the STL KTH handovers are not at {folder}; give --kth FOLDER "
                                "(data/stl_kth_handovers of a checkout) or --receivers 0")
        if receivers_dir is None:
            raise HandoverError("the STL receivers need a folder for their replay files")
        for source in select_handovers(stl_folder(folder), receivers):
            name = source.name.split(".")[0]
            path = write_replay_file(source, Path(receivers_dir) / f"{name}.npz")
            scenes.append(Scene(f"replay_human/{name}", preset, str(path), 0))
    return scenes


def scene_scenario(scene: Scene, policy: str, duration: float | None = None):
    """The scenario of ``scene`` with the giver's ``policy`` (and ``duration``, if given)."""
    s = load_scenario(scene.preset)
    s.name = scene.id
    s.giver.policy = policy
    if scene.replay_file:
        s.receiver.replay_file = scene.replay_file
    if scene.replay_start_frame is not None:
        s.receiver.replay_start_frame = scene.replay_start_frame
    if duration is not None:
        s.duration = float(duration)
    return validate(s)


def human_giver(scenario) -> dict:
    """The recorded human giver of a replayed scene, placed as its receiver: ``t`` (s, from
    the replay's start), ``p`` (T, 3) (m, world) and its smoothed ``speed`` (m/s)."""
    r = scenario.receiver
    t, p = replay_giver_path(r.replay_file or None, *replay_placement(scenario),
                             r.replay_start_frame)
    t = t / r.replay_speed
    speed = np.linalg.norm(np.gradient(p, t, axis=0), axis=1)
    return {"t": t, "p": p, "speed": smoothed(speed, t)}


def run_scene(scene: Scene, policy: str, duration: float | None = None) -> dict:
    """One policy on one scene: :func:`run_metrics`' figures with ``scene``, ``policy``, the
    verdict, the events and what the figures draw (``trace``: the giver's approach ``t``,
    ``p`` and smoothed ``speed``; ``human``: the recorded giver, or None). A run the
    simulation cannot finish is a failed run whose reason is the error."""
    scenario = scene_scenario(scene, policy, duration)
    human = human_giver(scenario) if scene.has_human_giver else None
    drake_log = logging.getLogger("drake")  # keep per-plant warnings off the progress bar
    level = drake_log.level
    drake_log.setLevel(logging.ERROR)
    t0 = time.perf_counter()
    try:
        result = simulate(scenario, stop_when_settled=True)
    except HandoverError as exc:
        return {"scene": scene.id, "policy": policy, "success": False,
                "failure_reason": "error", "verdict": {"status": "failed", "reason": str(exc)},
                "events": {}, "trace": None, "human": human,
                "wall_s": round(time.perf_counter() - t0, 2)}
    finally:
        drake_log.setLevel(level)
    summary = result.summary()
    t, pose = result.logs["t"], result.logs["giver_pose"]
    metrics = run_metrics(summary, t, pose, None if human is None else human["p"])
    n = approach_samples(t, summary["events"].get("joint_grasp"))
    speed = smoothed(hand_speeds(t[:n], pose[:n])[0], t[:n])
    return {"scene": scene.id, "policy": policy, **metrics, "verdict": summary["verdict"],
            "events": summary["events"], "handed_over_at": summary["events"].get("release"),
            "trace": {"t": t[:n], "p": pose[:n, :3], "speed": speed}, "human": human,
            "wall_s": round(time.perf_counter() - t0, 2)}


def run_scenes(scenes, policies, jobs: int = 1, duration: float | None = None,
               progress: bool = True) -> list[dict]:
    """Every policy on every scene (:func:`run_scene`), in ``jobs`` processes, in the order
    of ``policies`` then ``scenes``."""
    tasks = [(scene, policy) for policy in policies for scene in scenes]
    if jobs > 1 and len(tasks) > 1:
        runs = Parallel(n_jobs=jobs, return_as="generator_unordered", backend="loky")(
            delayed(run_scene)(scene, policy, duration) for scene, policy in tasks)
    else:
        runs = (run_scene(scene, policy, duration) for scene, policy in tasks)
    done = {}
    with tqdm(total=len(tasks), desc="compare: scenes", unit="run",
              disable=not progress) as bar:
        for run in runs:
            done[(run["scene"], run["policy"])] = run
            bar.set_postfix_str(f"{run['policy']} on {run['scene']}")
            bar.update(1)
    return [done[(scene.id, policy)] for scene, policy in tasks]


def run_policy_sweeps(policies, scenario=DEFAULT_SWEEP_SCENARIO, episodes: int = 1,
                      jobs: int = 1, seed: int = 0, out=None, duration: float | None = None,
                      progress: bool = True) -> dict:
    """Per policy the rows of its fault sweep of ``scenario`` with ``giver.policy`` set
    (``out/<policy>``, :func:`~handover_drake.apps.sweep.run_sweep`, simulated episodes):
    ``{policy: {"rows": [...], "summary": {...}}}``."""
    sweeps = {}
    for policy in policies:
        s = load_scenario(scenario)
        s.name = f"{s.name}:{policy}"
        s.giver.policy = policy
        if duration is not None:
            s.duration = float(duration)
        result = run_sweep(validate(s), episodes, jobs=jobs, seed=seed,
                           out=Path(out) / policy, episode="simulate", progress=progress)
        sweeps[policy] = {"rows": result.rows, "summary": result.summary}
    return sweeps


def _truth(value) -> bool:
    return str(value).lower() in ("true", "1")


def _number(value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def sweep_comparison(sweeps: dict, reference: str = REFERENCE) -> dict:
    """Per policy, over its sweep's rows: the hand-over rate over the episodes whose receiver
    cooperates (the goal) and over all of them, the giver's drops and early releases, the
    outcomes counted, and against ``reference`` the McNemar test of the cooperative
    episodes' outcomes and the Wilcoxon test of the time to the joint grasp (episodes
    paired by index)."""
    by_episode = {p: {int(r["episode"]): r for r in s["rows"]} for p, s in sweeps.items()}
    out = {}
    for policy, rows in by_episode.items():
        cooperative = [r for r in rows.values() if r["fault"] in COOPERATIVE_FAULTS]
        summary = sweeps[policy]["summary"]
        entry = {
            "episodes": len(rows),
            "handover_rate": rate_with_interval(sum(_truth(r["success"]) for r in cooperative),
                                                len(cooperative)),
            "handover_rate_all": rate_with_interval(
                sum(_truth(r["success"]) for r in rows.values()), len(rows)),
            "giver_drops": summary["giver_drop_count"],
            "released_early": summary["released_early_count"],
            "errors": summary["error_count"],
            "outcomes": summary["outcomes"],
        }
        if policy != reference and reference in by_episode:
            ref = by_episode[reference]
            paired = sorted(set(rows) & set(ref))
            coop = [i for i in paired if rows[i]["fault"] in COOPERATIVE_FAULTS]
            entry["against_" + reference] = {
                "episodes": len(paired),
                "outcome": mcnemar_exact([_truth(rows[i]["success"]) for i in coop],
                                         [_truth(ref[i]["success"]) for i in coop]),
                "time_to_joint_grasp": wilcoxon_signed_rank(
                    [_number(rows[i]["joint_grasp_time"]) for i in paired],
                    [_number(ref[i]["joint_grasp_time"]) for i in paired]),
            }
        out[policy] = entry
    return out


def _scene_entry(run: dict) -> dict:
    """What ``summary.json`` keeps of one run (no traces)."""
    return {k: v for k, v in run.items() if k not in ("trace", "human", "scene", "policy")}


def build_summary(scenes, policies, runs, sweeps, settings: dict) -> dict:
    """The comparison's ``summary.json`` body (module docstring): ``settings``, ``scenes``
    (per scene its preset, recording and per policy its run), ``policies`` (per policy its
    description, ``scenes``: :func:`~handover_drake.evaluation.comparison.compare_policies`'
    entry, ``failures``: the scenes it did not hand over in and why, ``sweep``:
    :func:`sweep_comparison`'s entry)."""
    by_policy = {p: [r for r in runs if r["policy"] == p] for p in policies}
    compared = compare_policies(by_policy, REFERENCE)
    sweep = sweep_comparison(sweeps) if sweeps else {}
    scene_table = {}
    for scene in scenes:
        scene_table[scene.id] = {
            "preset": scene.preset,
            "recording": Path(scene.replay_file).name if scene.replay_file else None,
            "human_giver": scene.has_human_giver,
            "runs": {r["policy"]: _scene_entry(r) for r in runs if r["scene"] == scene.id},
        }
    out = {}
    for policy in policies:
        failures = [{"scene": r["scene"], "reason": r["verdict"]["reason"]}
                    for r in by_policy[policy] if not r["success"]]
        out[policy] = {"description": POLICY_DESCRIPTIONS[policy], "scenes": compared[policy],
                       "failures": failures, "sweep": sweep.get(policy)}
    return {"settings": settings, "reference": REFERENCE,
            "confidence": {"level": CONFIDENCE, "method": CONFIDENCE_METHOD},
            "scenes": scene_table, "policies": out}


def run_comparison(out, policies=POLICY_NAMES, episodes: int = DEFAULT_EPISODES,
                   jobs: int = 1, receivers: int = DEFAULT_RECEIVERS,
                   presets=SCENE_PRESETS, duration: float | None = None, seed: int = 0,
                   stl=None, sweep_scenario: str = DEFAULT_SWEEP_SCENARIO,
                   sweep_duration: float | None = None, progress: bool = True) -> dict:
    """Run the comparison into the folder ``out`` (it must exist; the command stages it) and
    return its summary. Writes ``summary.json``, ``table.md``, ``table.csv``, ``paths.png``
    and ``speeds.png`` (each with an ``.svg``), ``receivers/`` (the STL receivers' replay
    files) and ``sweeps/<policy>/`` (each policy's sweep). ``duration`` overrides the scenes'
    simulated time, ``sweep_duration`` the sweep episodes' (default: ``duration``)."""
    # lazy import: matplotlib is slow to import and only the figures need it
    from handover_drake.apps.compare_figures import plot_paths, plot_speeds
    from handover_drake.apps.compare_table import write_table
    from handover_drake.fileio import write_json

    policies = check_policies(policies)
    for name, value, least in (("episodes", episodes, 1), ("jobs", jobs, 1),
                               ("receivers", receivers, 0), ("seed", seed, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < least:
            raise HandoverError(f"{name} must be an integer >= {least}; got {value!r}")
    stamp = run_stamp(Path(__file__).resolve().parents[2])
    out = Path(out)
    t0 = time.perf_counter()
    scenes = comparison_scenes(presets, receivers, stl, out / RECEIVERS_FOLDER)
    runs = run_scenes(scenes, policies, jobs, duration, progress)
    t_scenes = time.perf_counter() - t0
    sweep_duration = duration if sweep_duration is None else sweep_duration
    sweeps = run_policy_sweeps(policies, sweep_scenario, episodes, jobs, seed,
                               out / SWEEPS_FOLDER, sweep_duration, progress)
    settings = {
        "policies": list(policies), "scenes": [s.id for s in scenes],
        "receivers": {"count": receivers, "rule": receiver_rule(),
                      "files": [f"{RECEIVERS_FOLDER}/{Path(s.replay_file).name}"
                                for s in scenes if s.replay_file]},
        "sweep": {"scenario": sweep_scenario, "episodes": episodes, "seed": seed,
                  "episode": "simulate", "randomization": "default (apps.sweep.Randomization)",
                  "duration_s": sweep_duration, "folder": SWEEPS_FOLDER},
        "duration_s": duration, "jobs": jobs,
    }
    summary = build_summary(scenes, policies, runs, sweeps, settings)
    stamp["load_average_end"] = load_average()
    summary["stamp"] = stamp
    summary["timing"] = {"wall_s": round(time.perf_counter() - t0, 1),
                         "scenes_wall_s": round(t_scenes, 1),
                         "sweeps_wall_s": round(time.perf_counter() - t0 - t_scenes, 1),
                         "runs": len(runs), "sweep_episodes": episodes * len(policies)}
    summary = json_ready(summary)
    files = {"table": "table.md", "table_csv": "table.csv"}
    write_table(summary, out / "table.md", out / "table.csv")
    for name, plot in (("paths", plot_paths), ("speeds", plot_speeds)):
        png, svg = plot(runs, scenes, policies, out / f"{name}.png")
        files[name], files[f"{name}_svg"] = png.name, svg.name
    summary["files"] = files
    write_json(out / "summary.json", summary)
    return summary


def receiver_rule() -> str:
    """The STL receivers' choice and making, in one sentence (for the summary)."""
    return ("participant pairs in the order of their number, the first ones with set-S1 "
            "handovers; of each, the S1 handover whose grasp (the wrists within "
            f"{100 * GRASP_GAP:g} cm of their closest) comes at the pair's median time; "
            f"replayed from the start of the reach to the grasp at {REPLAY_RATE:g} Hz")


def results_json(summary: dict) -> dict:
    """The compact results the docs render: the summary without its file names and the
    runs' event times (the figures keep the time to the joint grasp and the hand-over),
    floats to six significant digits."""
    compact = {k: v for k, v in summary.items() if k != "files"}
    compact["scenes"] = {
        scene: {**entry, "runs": {policy: {k: v for k, v in run.items() if k != "events"}
                                  for policy, run in entry["runs"].items()}}
        for scene, entry in summary["scenes"].items()}
    return json_ready(compact, digits=6)


def json_ready(value, digits: int | None = None):
    """``value`` with numpy scalars as Python numbers, NaN and infinities as None (JSON has
    neither) and, with ``digits``, floats to that many significant digits."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        if not math.isfinite(value):
            return None
        return float(f"{value:.{digits}g}") if digits else value
    if isinstance(value, dict):
        return {str(k): json_ready(v, digits) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(v, digits) for v in value]
    return value
