"""Monte-Carlo sweeps of handovers: randomised episodes in parallel, resumable, on one
machine (joblib processes) or on a Dask cluster.

:func:`run_sweep` runs ``episodes`` variations of one scenario. Episode ``i``'s inputs
(initial arm configurations and base positions, speed scales, the object and so its
mass, a fault) are drawn from ``numpy.random.default_rng([seed, i])``, so they depend only
on ``(seed, i)``: a resumed or re-run sweep reproduces them exactly, whatever the order
or the process the episodes ran in.

Output folder ``out``:

* ``episodes.csv`` — one row per finished episode (its inputs, the outcome, the release
  time, the exchange pose, the peak wrist loads), appended and flushed as each episode
  finishes, so an interrupted sweep keeps every finished row. Running again with the
  same ``out`` resumes: finished episode indices are skipped.
* ``sweep.json`` — the settings (scenario, seed, randomisation); a resume must match them.
* ``summary.json`` — success rate, drop count, outcome counts, every outcome's rate with
  its 95 % Wilson confidence interval (``rates``, overall, per fault kind and over the
  episodes whose receiver cooperates, ``cooperative``: ``draws.COOPERATIVE_FAULTS``),
  release-time statistics, episodes per second; written atomically at the end (and
  when interrupted).

An episode function maps ``(scenario, inputs) -> dict`` of :data:`OUTCOME_COLUMNS`;
:func:`simulate_episode` (the real contact simulation) is the default and
:func:`kinematic_episode` a fast physics-free one (both hands as pure DS, Theorem 2).

Modules: :mod:`.draws` (what varies), :mod:`.episodes` (one episode), :mod:`.executors`
(serial, joblib, Dask), :mod:`.store` (the files, the resume), :mod:`.summary` (the rates);
their names that callers use are importable from here.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from tqdm import tqdm

from handover_drake.apps.sweep import draws, executors, store
from handover_drake.apps.sweep.draws import (
    FAULT_KINDS,
    NO_RANDOMIZATION,
    Randomization,
    apply_inputs,
    episode_inputs,
    episode_scenario,
    fault_config,
    supported_fault_kinds,
)
from handover_drake.apps.sweep.episodes import (
    EPISODE_FUNCTIONS,
    OUTCOME_COLUMNS,
    classify_outcome,
    episode_row,
    kinematic_episode,
    recordings_summary,
    simulate_episode,
)
from handover_drake.apps.sweep.store import CSV_NAME, read_rows
from handover_drake.apps.sweep.summary import RATE_NAMES, summarize
from handover_drake.ds import PoseDS, load_model
from handover_drake.errors import HandoverError
from handover_drake.fileio import write_json
from handover_drake.resources import default_model_path
from handover_drake.scenario.config import Scenario, load_scenario
from handover_drake.scenario.preflight import preflight
from handover_drake.scenario.simulate import check_pose_model


@dataclasses.dataclass
class SweepResult:
    """What :func:`run_sweep` produced: the output folder, every row, the summary."""

    out: Path
    rows: list[dict]
    summary: dict

    @property
    def csv_path(self) -> Path:
        return self.out / CSV_NAME


def run_sweep(
    scenario,
    episodes: int,
    jobs: int = 1,
    seed: int = 0,
    out=None,
    dask_scheduler: str | None = None,
    randomize: Randomization | bool | None = True,
    episode: str | Callable = "simulate",
    model=None,
    progress: bool = True,
    record: bool = False,
) -> SweepResult:
    """Run ``episodes`` randomised episodes of ``scenario``; see the module docstring.

    ``scenario``: a Scenario, preset name or YAML path. ``jobs``: parallel processes
    (joblib/loky; 1 runs in this process). ``dask_scheduler``: address of an existing
    Dask scheduler to run the episodes on instead. ``randomize``: a
    :class:`Randomization`, ``True`` for the default one, ``False``/``None`` for none.
    ``episode``: ``"simulate"``, ``"kinematic"`` or a picklable function
    ``(scenario, inputs, model=None) -> dict``. ``model``: path of the pose DS (None =
    the shipped default). ``record``: write each new episode's MCAP log to
    ``out/recordings/episode_NNNNN.mcap`` (simulated episodes only; episodes finished
    before, when resuming, keep what they have: the summary lists those without a log).
    Returns a :class:`SweepResult`.
    """
    for name, value, least in (("episodes", episodes, 1), ("jobs", jobs, 1), ("seed", seed, 0)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < least:
            kind = "a positive" if least else "a non-negative"
            raise HandoverError(f"{name} must be {kind} integer; got {value!r}")
    if out is None:
        raise HandoverError("a sweep needs an output folder (out=...)")
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    preflight(scenario)  # before any episode: a scenario that cannot run fails once
    if randomize is True:
        randomize = Randomization()
    elif randomize in (False, None):
        randomize = NO_RANDOMIZATION
    randomize = draws.supported_randomization(draws.check_randomization(randomize), scenario)
    episode_name, episode_fn = _episode_function(episode)
    if record and episode_name != "simulate":
        raise HandoverError("--record writes the simulation's logs; it needs --episode "
                            f"simulate, not {episode_name}")
    model = _checked_model(model, episode_name)

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise HandoverError(f"--out {out} is a file; give a folder")
    settings = store.sweep_settings(scenario, seed, randomize, episode_name, model)
    store.check_resume(out, settings)
    columns = list(episode_inputs(randomize, seed, 0)) + list(OUTCOME_COLUMNS)
    csv_path = out / CSV_NAME
    done = {int(r["episode"]) for r in read_rows(csv_path) if r.get("episode", "").isdigit()}
    todo = [i for i in range(int(episodes)) if i not in done]
    if record:
        episode_fn = functools.partial(simulate_episode,
                                       record_dir=str(out / store.RECORDINGS_NAME))
    tasks = [(episode_fn, scenario, episode_inputs(randomize, seed, i), model) for i in todo]
    client = executors.connect_dask(dask_scheduler) if dask_scheduler and tasks else None
    if not (out / store.SETTINGS_NAME).exists():
        write_json(out / store.SETTINGS_NAME, settings)
    f = store.open_csv(csv_path, columns)
    results, backend = executors.run_episodes(tasks, jobs, client, dask_scheduler)

    writer = csv.writer(f)
    n_new = 0
    t0 = time.perf_counter()
    interrupted = False
    try:
        with tqdm(total=len(tasks), desc=f"sweep {settings['scenario']}", unit="episode",
                  disable=not progress or not tasks) as bar:
            for row in results:
                writer.writerow([store.csv_cell(row.get(c)) for c in columns])
                f.flush()
                n_new += 1
                bar.update(1)
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        f.close()
        if hasattr(results, "close"):
            results.close()
        wall = time.perf_counter() - t0
        # The summary describes every row of the CSV beside it, also when a resume asked
        # for fewer episodes than an earlier run wrote.
        rows = sorted(read_rows(csv_path), key=lambda r: int(r["episode"]))
        summary = summarize(rows, episodes, n_new, wall, scenario=settings["scenario"],
                            seed=int(seed), backend=backend, jobs=int(jobs),
                            episode_function=episode_name, interrupted=interrupted,
                            episodes_csv=CSV_NAME,
                            **recordings_summary(out, rows, record))
        write_json(out / store.SUMMARY_NAME, summary)
    return SweepResult(out=out, rows=rows, summary=summary)


def _episode_function(episode: str | Callable) -> tuple[str, Callable]:
    """``(its name in sweep.json, the function)`` of a run_sweep ``episode`` argument."""
    if not isinstance(episode, str):
        return f"{episode.__module__}.{episode.__qualname__}", episode
    if episode not in EPISODE_FUNCTIONS:
        raise HandoverError(
            f"unknown episode kind {episode!r}; use one of {sorted(EPISODE_FUNCTIONS)}"
        )
    return episode, EPISODE_FUNCTIONS[episode]


def _checked_model(model, episode_name: str) -> str | None:
    """The pose DS path as a string (None: the shipped one), loaded once now for the built-in
    episode functions so that a bad model fails here, not once per episode."""
    if model is not None and not isinstance(model, str | os.PathLike):
        raise HandoverError("model must be a path to a saved pose DS (.npz) for a sweep")
    model = None if model is None else str(model)
    if episode_name in EPISODE_FUNCTIONS:
        PoseDS(load_model(model or default_model_path()))
        if episode_name == "simulate":
            check_pose_model(model)
    return model
