"""The committed v1 agents against every v1 baseline, on the same 100 held-out swarms.

    .venv/bin/python examples/v1_agents_table.py     # results/agents/README.md, docs/data/v1_agents_n*.md

Reads each ``results/agents/<name>/evaluation.json`` (``sb3-flocking evaluate ... --seed
1000000 --episodes 100 --json``: the policy's and the middle of the box's episodes) of the
DDPG agents and of the TD3 and SAC comparison rows (``examples/v1_comparison.py``), and the
baselines that ``examples/v1_baselines.py`` found (results/v1/baselines_n<N>.json), which
are run again here on the same held-out swarms (seconds), so that every ratio is paired:
this row's mean time to flock over the other row's, on the swarms where both flocked (their
number in brackets; against the best constant gains with the 95 % interval of a paired
bootstrap over those swarms, which says whether a row is faster or slower than them). The
agents are not trained again. The lookahead controller's row
(``examples/v1_lookahead.py``, a policy that simulates the swarm; 3 to 15 CPU-minutes) is read
from its run's file, results/v1/lookahead_n<N>.json, on the same swarms, and so is the local
feedback law's (``examples/v1_local_law.py``, gains per robot; results/v1/local_law.json).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from collections.abc import Collection
from typing import Any

import numpy as np

from sb3_flocking import FlockConfig
from sb3_flocking.envs.episodes import wilson_interval
from sb3_flocking.envs.registry import ENV_KWARGS, EPISODE_STEPS
from v1_baselines import BEST, LAW, baseline_rows, rollout  # examples/ is on sys.path

ROOT = Path(__file__).resolve().parents[1]
ENV_OF = {25: "AESFlock-v1", 100: "AESFlock100-v1"}
#: The comparison rows (``examples/v1_comparison.py``): the tag of their folders' names and
#: their label.
COMPARISONS = {"td3": "TD3 (comparison)", "sac": "SAC (comparison)"}


def references(n: int, seeds: list[int], names: Collection[str] | None = None
               ) -> dict[str, np.ndarray]:
    """Per-swarm times (-1: never) of every baseline row of ``examples/v1_baselines.py``
    (or of the rows ``names``), run again on ``seeds`` by its own :func:`rollout`."""
    env_id = ENV_OF[n]
    stored = json.loads((ROOT / "results" / "v1" / f"baselines_n{n}.json").read_text())
    config, steps = FlockConfig(**ENV_KWARGS[env_id]), EPISODE_STEPS[env_id]
    return {name: rollout(config, kind, value, seeds, steps).time_to_flock.ravel()
            for name, (kind, value) in baseline_rows(stored["searches"]).items()
            if names is None or name in names}


#: Resamples of the paired bootstrap interval of a ratio (a fixed generator: the same table).
BOOTSTRAP = 2000


def paired_ratio(t: np.ndarray, ref: np.ndarray) -> tuple[float, float, float]:
    """Mean time over the reference's mean time on the swarms where both flocked (a time
    below 0 or NaN: never), and its 95 % paired bootstrap interval (the swarms resampled
    together).

    :raises ValueError: if no swarm flocked under both.
    """
    both = (t >= 0) & (ref >= 0)
    if not both.any():
        raise ValueError("no swarm flocked under both policies: their times have no ratio")
    a, b = t[both], ref[both]
    draw = np.random.default_rng(0).integers(0, len(a), size=(BOOTSTRAP, len(a)))
    lo, hi = np.percentile(a[draw].mean(axis=1) / b[draw].mean(axis=1), [2.5, 97.5])
    return float(a.mean() / b.mean()), float(lo), float(hi)


def paired(t: np.ndarray, ref: np.ndarray, interval: bool = False) -> str:
    """Mean time over the reference's mean time, on the swarms where both flocked; with
    ``interval``, its 95 % paired bootstrap interval too (:func:`paired_ratio`)."""
    both = (t >= 0) & (ref >= 0)
    if not both.any():
        return "-"
    a, b = t[both], ref[both]
    if interval and not np.array_equal(a, b):
        x, lo, hi = paired_ratio(t, ref)
        return f"{x:.2f} ({lo:.2f}-{hi:.2f}; {both.sum()})"
    return f"{a.mean() / b.mean():.2f} ({both.sum()})"


def comparison_of(name: str) -> str | None:
    """The algorithm tag (``"td3"``, ``"sac"``) of a comparison row's folder name, else None
    (a DDPG agent)."""
    return next((tag for tag in COMPARISONS if f"_{tag}_" in name), None)


def label(name: str) -> str:
    """A row's name: ``DDPG `<folder>` `` or ``TD3 (comparison) `<folder>` ``."""
    tag = comparison_of(name)
    return f"{COMPARISONS[tag] if tag else 'DDPG'} `{name}`"


def agent_times(evaluation: dict[str, Any]) -> tuple[list[int], np.ndarray]:
    """The held-out seeds and the policy's time to flock on each (NaN: never) of an agent's
    ``evaluation.json`` (``sb3-flocking evaluate --json``, which says "never" as null)."""
    episodes = evaluation["episodes"]["policy"]
    return ([e["seed"] for e in episodes],
            np.array([e["time_to_flock"] for e in episodes], float))


def agent_rows(n: int) -> list[dict]:
    """The committed agents at N = ``n``, DDPG's first and the comparison rows after them."""
    rows = []
    rank = {None: 0, **{tag: i + 1 for i, tag in enumerate(COMPARISONS)}}
    folders = sorted((ROOT / "results" / "agents").glob(f"n{n}_*"),
                     key=lambda d: (rank[comparison_of(d.name)], d.name))
    for d in folders:
        ev = json.loads((d / "evaluation.json").read_text())
        train = json.loads((d / "train.json").read_text()) if (d / "train.json").is_file() else {}
        seeds, t = agent_times(ev)
        rows.append({"name": label(d.name), "observation": ev["env"]["observation"],
                     "seeds": seeds, "t": t, "cpu_min": train.get("cpu_s", math.nan) / 60})
    return rows


def copies_range(n: int) -> tuple[float, float]:
    """The least and the greatest ratio of a copy of the best constant gains to them at
    N = ``n``, over every set of swarms that ``examples/v1_chaos_floor.py`` ran
    (results/v1/chaos_floor.json)."""
    floor = json.loads((ROOT / "results" / "v1" / "chaos_floor.json").read_text())
    ratios = []
    for found in floor["sizes"][str(n)]["sets"].values():
        t = np.array(found["times"], float)
        ratios += [paired_ratio(row, t[0])[0] for row in t[1:]]
    return min(ratios), max(ratios)


def evaluate_baseline(n: int) -> tuple[float, float]:
    """The flocked fraction and mean time of ``sb3-flocking evaluate``'s own baseline (the
    middle of the box as the env's float32 action) in the first committed agent's
    evaluation.json at N = ``n``."""
    first = sorted((ROOT / "results" / "agents").glob(f"n{n}_*"))[0]
    base = json.loads((first / "evaluation.json").read_text())["baseline"]
    return base["flocked"]["mean"], base["time_to_flock"]["mean"]


def table(n: int) -> str:
    agents = agent_rows(n)
    if not agents:
        return f"(no committed agents at N = {n})"
    seeds = agents[0]["seeds"]
    assert all(a["seeds"] == seeds for a in agents), "the agents met other swarms"
    refs = references(n, seeds)
    rows = agents + [{"name": name, "observation": "order" if name == LAW else "none (open loop)",
                      "t": t, "cpu_min": math.nan} for name, t in refs.items()]
    rows += local_law_row(n, seeds) + lookahead_row(n, seeds)
    lines = [f"{ENV_OF[n]}, {len(seeds)} held-out swarms (seeds {seeds[0]:,}-{seeds[-1]:,}), "
             f"{EPISODE_STEPS[ENV_OF[n]]} decisions of 10 time units, flocked by v1's "
             "criterion. Time: mean time to flock in time units over the flocked swarms; "
             "x: this row's mean time over the other's, on the swarms where both flocked "
             "(their number; against the best constant gains with its 95 % paired bootstrap "
             "interval). The baselines are run again here on the same swarms; the "
             f"lookahead's row is read from its run, results/v1/lookahead_n{n}.json, and the "
             "local law's from results/v1/local_law.json (with the fold repair: "
             "results/v1/fold_repair.json). The interval resamples the swarms, not the best "
             "constant gains' own luck: copies of them with alpha moved by about 1e-5 of "
             "itself take {:.2f} to {:.2f} times their time on three sets of swarms at "
             "this size (examples/v1_chaos_floor.py), so a ratio in that range can come "
             "from that luck alone. The rows here hold each baseline's gains in float64; "
             "`sb3-flocking evaluate` plays its baseline, the middle of the box, as the "
             "env's float32 action, as an agent's, and that rounding alone moves single "
             "swarms: its baseline in the agents' evaluation.json flocks {:.0%} in "
             "{:.0f}.".format(*copies_range(n), *evaluate_baseline(n)),
             "", "| policy | observation | flocked (95 % interval) | time to flock | "
             "x best constant | x feedback law | x middle | training CPU-min |",
             "|---|---|---|---|---|---|---|---|"]
    for a in rows:
        t, k = a["t"], int((a["t"] >= 0).sum())
        lo, hi = wilson_interval(k, len(t))
        mean = f"{t[t >= 0].mean():.0f}" if k else "never"
        cpu = "" if math.isnan(a["cpu_min"]) else f"{a['cpu_min']:.1f}"
        lines.append(f"| {a['name']} | {a['observation']} | {k / len(t):.0%} "
                     f"({lo:.0%}-{hi:.0%}) | {mean} | {paired(t, refs[BEST], interval=True)} | "
                     f"{paired(t, refs[LAW])} | {paired(t, refs['middle of the box'])} | "
                     f"{cpu} |")
    return "\n".join(lines)


def lookahead_row(n: int, seeds: list[int]) -> list[dict]:
    """The lookahead controller's row from its committed run, if there is one (on ``seeds``)."""
    path = ROOT / "results" / "v1" / f"lookahead_n{n}.json"
    if not path.is_file():
        return []
    run = json.loads(path.read_text())
    if run["seeds"] != seeds:
        raise ValueError(f"{path} ran on other swarms than the agents'")
    return [{"name": "lookahead (simulates the swarm, `examples/v1_lookahead.py`)",
             "observation": "the state", "t": np.array(run["time_to_flock"], float),
             "cpu_min": math.nan}]


def local_law_row(n: int, seeds: list[int]) -> list[dict]:
    """The local feedback law's row (``examples/v1_local_law.py``, gains per robot; searched at
    N = 25) from its committed run, if there is one (on ``seeds``)."""
    path = ROOT / "results" / "v1" / "local_law.json"
    if not path.is_file():
        return []
    run = json.loads(path.read_text())
    if run["seeds"] != seeds:
        raise ValueError(f"{path} ran on other swarms than the agents'")
    rows = [{"name": "local feedback law (per robot, CMA-ES at N = 25, "
                     "`examples/v1_local_law.py`)", "observation": "each robot's alignment",
             "t": np.array(run[f"n{n}"]["local_law"], float), "cpu_min": math.nan}]
    repaired = ROOT / "results" / "v1" / "fold_repair.json"
    if repaired.is_file():
        done = json.loads(repaired.read_text())
        t = np.array(done["held_out"][f"n{n}"]["law_repaired"]["time_to_flock"], float)
        if list(range(done["held_out_seed"], done["held_out_seed"] + len(t))) != seeds:
            raise ValueError(f"{repaired} ran on other swarms than the agents'")
        rows.append({"name": "local feedback law with the fold repair "
                             "(`examples/v1_fold_repair.py`)",
                     "observation": "each robot's alignment; the cells", "t": t,
                     "cpu_min": math.nan})
    return rows


def write_table(root: Path = ROOT) -> None:
    parts = ["# The committed DDPG agents on v1", "",
             "Written by `.venv/bin/python examples/v1_agents_table.py`; each folder by "
             "`.venv/bin/python examples/v1_agents.py --robots N --mode M --seed S`, the "
             "comparison rows (TD3 and SAC on DDPG's recipe) by `.venv/bin/python "
             "examples/v1_comparison.py --algo A --seed S` (each `train.json` has the commands "
             "and the CPU time). docs/v1_agents.md says what the numbers mean.", ""]
    for n in (25, 100):
        text = table(n)
        (root / "docs" / "data" / f"v1_agents_n{n}.md").write_text(text + "\n")
        parts += [f"## N = {n}", "", text, ""]
    (root / "results" / "agents" / "README.md").write_text("\n".join(parts))
    print("\n".join(parts))


if __name__ == "__main__":
    argparse.ArgumentParser(description=__doc__,  # --help, and no unknown arguments
                            formatter_class=argparse.RawDescriptionHelpFormatter).parse_args()
    write_table()
    sys.exit(0)
