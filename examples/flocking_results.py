"""Agents trained on reward="flocking" against constant and open-loop baselines.

    python examples/flocking_results.py                # table and figure from results/flocking/
    python examples/flocking_results.py --baselines    # run the baseline searches again first
    python examples/flocking_results.py --quick        # a tiny version, in a temporary folder
                                                       # removed at the end (unless --results)

The runs are ``sb3-flocking train --reward flocking --observation relative --max-grad-norm
10 --n-envs 4 --robots N --mode M --seed S`` (100,000 steps), each with ``sb3-flocking
evaluate DIR/model.zip --episodes 20 --json > DIR/evaluation.json`` (held-out seeds
1,000,000 to 1,000,019). Their folders are ``results/flocking/<n25|n100>_<mode>_s<seed>/``.

Every baseline is scored on the same held-out seeds by the same episode runner
(:func:`sb3_flocking.evaluation.run_episodes`):

- the middle of the box;
- the fastest constant triple of the reward study's grid, picked on these very seeds (so it
  is an optimistic, not an honest, baseline: the best constant gains there are);
- CMA-ES over constant gains at DDPG's budget (100 episodes = 100,000 env steps) and at 100x
  (10x at N = 100);
- random search at DDPG's budget;
- CMA-ES over open-loop schedules of 4 phases of 250 steps, at DDPG's budget and at 100x
  (10x at N = 100);
- the closed-loop feedback law of ``examples/feedback_law.py`` (``results/flocking/
  feedback_n<N>.json``), searched on training seeds, run here by its batched rollout (the very
  episodes of the env: tests/test_feedback.py).

A search scores each candidate on one episode of a fresh search seed (never a held-out one),
by the flocking return. The table lists time to flock (mean over the episodes that flocked)
and the flocked fraction first. Output: ``results/flocking/table.md`` (also ``docs/data/flocking_table.md``),
``table.json``, ``baselines.json`` and ``docs/figures/flocking_gains.png`` (learned against constant gains
over one held-out episode).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from sb3_flocking.atomic import atomic_write_text
from sb3_flocking.envs import MID_GAINS, FlockConfig
from sb3_flocking.envs.episodes import EpisodeResult, as_time, json_safe, summarise
from sb3_flocking.evaluation import EVAL_SEED_BASE, run_episodes
from sb3_flocking.feedback import FeedbackLaw
from sb3_flocking.modelspec import FlockModelSpec

from _quick import run_quick  # examples/ is on sys.path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results" / "flocking"
#: The fastest constant triples of examples/reward_study.py (docs/environment.md).
GRID_BEST = {25: (0.5, 1.0, 0.035), 100: (0.5, 1.0, 0.0525)}
DDPG_BUDGET = 100  # episodes of 1000 steps: DDPG's 100,000 env steps
PHASES = 4
MODES = ("collective", "individual")


def task(n: int, mode: str = "collective") -> FlockModelSpec:
    return FlockModelSpec(
        config=FlockConfig(n_robots=n, action_mode=mode, reward="flocking", observation="relative"),
        action_weight=0.0,
    )


def schedule_policy(schedule: np.ndarray, spec: FlockModelSpec, steps: int):
    """An ``act`` for run_episodes that plays a (P, 3) schedule of equal phases."""
    schedule = np.atleast_2d(np.asarray(schedule, dtype=np.float32))
    t = [0]

    def act(obs: np.ndarray) -> np.ndarray:
        g = schedule[min(t[0] * len(schedule) // steps, len(schedule) - 1)]
        t[0] += 1
        return np.tile(spec.config.actions.action(g, spec.config.n_robots), (len(obs), 1))

    return act


#: The large search budget, as a multiple of DDPG's: 100x at N = 25; 10x at N = 100, where one
#: 1000-step episode of 100 robots costs four times as much and 100x did not fit a session.
LARGE = {25: 100, 100: 10}


def run_searches(n: int, budget: int, steps: int, cache: Path, popsize: int | None = None,
                 large: int = 100) -> dict:
    """The searches of one swarm size; each result goes into ``cache`` (JSON) as it is found,
    and a search already there is not run again."""
    from sb3_flocking import baselines

    config = task(n).config
    stored = json.loads(cache.read_text()) if cache.is_file() else {}
    found = stored.setdefault(str(n), {})
    searches = {
        "CMA-ES, DDPG's budget": lambda: baselines.cma_es(config, budget, action_weight=0.0, episode_steps=steps),
        f"CMA-ES, {large}x budget": lambda: baselines.cma_es(
            config, large * budget, action_weight=0.0, episode_steps=steps, popsize=popsize),
        "random search, DDPG's budget": lambda: baselines.random_search(
            config, budget, action_weight=0.0, episode_steps=steps),
        f"CMA-ES schedule ({PHASES} phases), DDPG's budget": lambda: baselines.cma_es_schedule(
            config, budget, phases=PHASES, action_weight=0.0, episode_steps=steps),
        f"CMA-ES schedule ({PHASES} phases), {large}x budget": lambda: baselines.cma_es_schedule(
            config, large * budget, phases=PHASES, action_weight=0.0, episode_steps=steps, popsize=popsize),
    }
    for name, search in searches.items():
        if name in found:
            continue
        r = search()
        found[name] = {"gains": np.asarray(r.gains).round(6).tolist(), "env_steps": r.env_steps}
        atomic_write_text(cache, json.dumps(stored, indent=2) + "\n")  # read by the next run
        print(f"  N={n} {name}: {np.asarray(r.gains).round(3).tolist()} ({r.env_steps:,} steps)",
              file=sys.stderr, flush=True)
    return found


def summary(episodes: Sequence[EpisodeResult]) -> dict:
    """A table row from the episodes' :func:`~sb3_flocking.envs.episodes.summarise`: time to
    flock over the flocked episodes (None if none flocked), the flocked fraction first."""
    s = summarise(episodes)
    return json_safe({
        "time_to_flock": s["time_to_flock"]["mean"],
        "flocked": s["flocked"]["mean"],
        "episodes": len(episodes),
        "return_mean": s["return"]["mean"], "return_std": s["return"]["std"],
        "final_polarisation": s["final_polarisation"]["mean"],
    })


def agent_rows(results: Path, n: int, mode: str) -> tuple[list[EpisodeResult], list[str]]:
    """Every committed run of a case: its held-out episodes (pooled) and run names."""
    episodes, names = [], []
    for run in sorted(results.glob(f"n{n}_{mode}_s[0-9]*")):
        ev = run / "evaluation.json"
        if ev.is_file():
            policy = json.loads(ev.read_text())["episodes"]["policy"]
            episodes += [EpisodeResult.from_dict(d) for d in policy]
            names.append(run.name)
    return episodes, names


#: Run folders ``n<N>_<key>_s<seed>`` -> their row's label (runs of a key are pooled).
AGENTS: tuple[tuple[str, str], ...] = (
    *((m, m) for m in MODES),
    *((f"{m}_validated", f"{m}, best validation checkpoint") for m in MODES),
    *((f"{m}_order", f"{m}, observation='order'") for m in MODES),
    *((f"{m}_order_adam_g999", f"{m}, observation='order', Adam 1e-3, γ 0.999") for m in MODES),
)
LAW_ROW = "feedback law of the swarm's order (CMA-ES, closed loop; both modes)"


def paired_ratio(law: Sequence[EpisodeResult], other: Sequence[EpisodeResult]) -> float | None:
    """The law's mean time to flock over the seeds where both flocked, over the other's: a
    comparison of times on the same swarms (each row's own mean leaves out the swarms it did
    not flock, which are the slow ones). DDPG rows pool runs: each of their episodes is paired
    with the law's episode on its seed."""
    times = {e.seed: e.time_to_flock for e in law if e.flocked}
    pairs = [(times[e.seed], e.time_to_flock) for e in other if e.flocked and e.seed in times]
    if not pairs:
        return None
    ours, theirs = np.mean(pairs, axis=0)
    return float(ours / theirs)


def table(results: Path, sizes: tuple[int, ...], searches: dict, seeds: list[int], steps: int) -> tuple[str, dict]:
    lines, data = [], {}
    for n in sizes:
        spec = task(n)
        rows: dict[str, dict] = {}
        episodes: dict[str, list[EpisodeResult]] = {}
        for mode, label in AGENTS:
            eps, names = agent_rows(results, n, mode)
            if eps:
                name = f"DDPG, {label} ({len(names)} run{'s' if len(names) > 1 else ''})"
                rows[name] = dict(summary(eps), env_steps=100_000, runs=names)
                episodes[name] = eps
        consts = {"middle of the box": (MID_GAINS, 0),
                  "fastest grid triple (picked on these seeds)": (GRID_BEST[n], 0)}
        for name, found in searches.get(str(n), {}).items():
            consts[name] = (found["gains"], found["env_steps"])
        for name, (gains, spent) in consts.items():
            eps = run_episodes(schedule_policy(np.asarray(gains), spec, steps), spec, seeds, steps)
            rows[name] = dict(summary(list(eps)), env_steps=spent,
                              gains=np.asarray(gains).round(4).tolist())
            episodes[name] = list(eps)
        law = results / f"feedback_n{n}.json"
        if law.is_file():  # examples/feedback_law.py; both modes: every robot gets its gains
            found = json.loads(law.read_text())
            eps = FeedbackLaw.from_dict(found["law"]).rollout(spec.config, seeds, steps).episodes()
            rows[LAW_ROW] = dict(summary(list(eps)), env_steps=found["search"]["env_steps"])
            episodes[LAW_ROW] = list(eps)
            for name, row in rows.items():
                row["law_time_ratio"] = paired_ratio(episodes[LAW_ROW], episodes[name])
        data[str(n)] = rows
        lines += [f"\n**N = {n}** ({len(seeds)} held-out seeds, {steps}-step episodes; DDPG rows "
                  "pool their runs)\n",
                  "| policy | time to flock | flocked | return | final polarisation | env steps "
                  "spent | the law's time / this row's, same episodes |",
                  "|---|---|---|---|---|---|---|"]
        for name, r in rows.items():
            ttf = "never" if r["time_to_flock"] is None else f"{r['time_to_flock']:.0f}"
            ratio = r.get("law_time_ratio")
            lines.append(f"| {name} | {ttf} | {r['flocked']:.0%} | {r['return_mean']:.1f} ± "
                         f"{r['return_std']:.1f} | {r['final_polarisation']:.3f} | {r['env_steps']:,} "
                         f"| {'' if ratio is None else f'{ratio:.2f}'} |")
    return "\n".join(lines) + "\n", data


def gains_figure(results: Path, out: Path, seed: int, steps: int) -> Path | None:
    """Learned gains (N=25, both modes, seed 0) against constant ones over one episode."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import torch

    from sb3_flocking import AESFlockEnv
    from sb3_flocking.modelspec import load_flock_model

    torch.set_num_threads(1)
    models = [(m, results / f"n25_{m}_s0" / "model.zip") for m in MODES]
    models.append(("collective, order, γ 0.999",
                   results / "n25_collective_order_adam_g999_s0" / "model.zip"))
    models = [(m, p) for m, p in models if p.is_file()]
    if not models:
        return None
    fig, axes = plt.subplots(2, 3, figsize=(10.5, 6.4), sharex=True)
    names = ("k", "β", "α")

    def episode(act, config):
        env = AESFlockEnv(**config.to_dict())
        obs, info = env.reset(seed=seed)
        g, pol, strain = [], [], []
        for _ in range(steps):
            obs, _, term, _, info = env.step(act(obs, info))
            g.append(env.gains.mean(axis=0))
            pol.append(info["polarisation"])
            strain.append(info["mean_strain"])
            if term:
                break
        return np.array(g), pol, strain, as_time(info["time_to_flock"])

    runs = []
    for mode, path in models:
        model = load_flock_model(path)
        spec = FlockModelSpec.from_model(model)
        runs.append((f"DDPG {mode}", *episode(
            lambda o, i, m=model: m.predict(o, deterministic=True)[0], spec.config)))
    law = results / "feedback_n25.json"
    if law.is_file():
        runs.append(("feedback law (CMA-ES)", *episode(
            lambda o, i, f=FeedbackLaw.from_dict(json.loads(law.read_text())["law"]): f.act(i),
            task(25).config)))
    for label, gains in (("middle of the box", MID_GAINS), ("fastest grid triple", GRID_BEST[25])):
        runs.append((label, *episode(lambda o, i, g=gains: np.asarray(g, np.float32), task(25).config)))
    for label, g, pol, strain, ttf in runs:
        tag = f"{label} (flocks at {ttf})" if ttf >= 0 else f"{label} (never flocks)"
        for i in range(3):
            axes[0, i].plot(g[:, i], label=tag)
            axes[0, i].set_title(f"{names[i]} (mean over robots)")
        axes[1, 0].plot(pol, label=tag)
        axes[1, 1].plot(strain, label=tag)
    axes[1, 0].axhline(0.95, color="k", lw=0.6, ls=":")
    axes[1, 0].set_title("polarisation (flocked: ≥ 0.95)")
    axes[1, 1].axhline(0.05, color="k", lw=0.6, ls=":")
    axes[1, 1].set_title("mean strain (flocked: ≤ 0.05)")
    axes[1, 1].set_ylim(0, 0.2)
    axes[1, 2].axis("off")
    h, lab = axes[1, 0].get_legend_handles_labels()
    axes[1, 2].legend(h, lab, loc="center", fontsize=9)
    for ax in axes[1]:
        ax.set_xlabel("step")
    fig.suptitle(f"N = 25, held-out seed {seed}: learned against constant gains")
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baselines", action="store_true", help="run the baseline searches again")
    ap.add_argument("--quick", action="store_true",
                    help="tiny searches and evaluations, in a temporary folder removed at the end "
                         "(unless --results)")
    ap.add_argument("--results", type=Path, default=None,
                    help=f"results folder (default: {RESULTS.relative_to(ROOT)})")
    args = ap.parse_args(argv)
    if args.quick:  # a smoke test leaves nothing, and never overwrites the committed files
        return run_quick(ap, args.results, "--results", "flocking-results-",
                         lambda d: run(args, d))
    return run(args, RESULTS if args.results is None else args.results)


def run(args: argparse.Namespace, results: Path) -> int:
    """The searches that ``results`` lacks, then the table (and, in full, the docs' copy and
    the gains figure)."""
    sizes, steps, n_seeds, budget, popsize = (25, 100), 1000, 20, DDPG_BUDGET, 50
    if args.quick:
        sizes, steps, n_seeds, budget, popsize = (25,), 60, 2, 2, None
    results.mkdir(parents=True, exist_ok=True)
    cache = results / "baselines.json"
    if args.baselines and cache.is_file():
        cache.unlink()  # all again
    for n in sizes:  # whatever is not in the cache yet
        run_searches(n, budget, steps, cache, popsize, large=2 if args.quick else LARGE[n])
    searches = json.loads(cache.read_text())
    seeds = list(range(EVAL_SEED_BASE, EVAL_SEED_BASE + n_seeds))
    text, data = table(results, sizes, searches, seeds, steps)
    (results / "table.md").write_text(text)
    (results / "table.json").write_text(json.dumps(data, indent=2) + "\n")
    print(text)
    if not args.quick:
        (ROOT / "docs" / "data" / "flocking_table.md").write_text(text)
        fig = gains_figure(results, ROOT / "docs" / "figures" / "flocking_gains.png", seeds[0], steps)
        if fig is not None:
            print(f"figure: {fig}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
