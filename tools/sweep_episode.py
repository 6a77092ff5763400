"""Rebuild and simulate episodes of a fault sweep alone (the same draw as the sweep).

    .venv/bin/python tools/sweep_episode.py 7 52 [--seed 0] [--scenario moving]
        [--duration S] [--save DIR]

prints each episode's inputs, its outcome row (as ``episodes.csv`` would hold it), the
events and the failure reason; ``--save DIR`` writes each run's logs to
``DIR/episode_N.npz`` (``HandoverResult.save_log``) for a closer look.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from handover_drake.apps.sweep import episode_row, episode_scenario
from handover_drake.scenario.simulate import simulate


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("episodes", type=int, nargs="+")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--scenario", default="moving")
    p.add_argument("--duration", type=float, default=None)
    p.add_argument("--save", type=Path, default=None)
    a = p.parse_args()
    for i in a.episodes:
        s, inputs = episode_scenario(a.scenario, i, a.seed)
        result = simulate(s, duration=a.duration)
        row = episode_row(result)
        ev = {k: round(v, 3) for k, v in result.events.items() if math.isfinite(v)}
        print(f"episode {i}: {json.dumps(inputs)}")
        print(f"  outcome {row['outcome']}  reason {result.outcome.get('failure_reason')}"
              f"  release {row['release_time']}  events {ev}")
        if a.save is not None:
            a.save.mkdir(parents=True, exist_ok=True)
            result.save_log(a.save / f"episode_{i}.npz")


if __name__ == "__main__":
    main()
