"""Reproduce the paper's Figure 3 and test its claim against constant-gain baselines.

    python examples/reproduce.py                 # figures + table from the committed results/
    python examples/reproduce.py --train         # first train the runs that are missing
    python examples/reproduce.py --train --out DIR   # everything from scratch, in a new folder
    python examples/reproduce.py --baselines     # (re)run the baseline searches
    python examples/reproduce.py --quick         # a tiny version of everything, in a temp folder

Runs live in ``results/runs/<case>_s<seed>/`` (what ``sb3-flocking train`` writes:
``episodes.csv``, ``config.json``, ``model.zip``; this script adds ``evaluation.json``, the
final policy on the held-out seeds, which stands in for a model file too large to commit).
From them this script draws

- ``results/figure3.png``: (a) episode return, (b) mean global force, (c) Q-value per
  episode for the four paper cases (mean over the seeds that reached an episode, band =
  min..max), and (d) the global force for w_a in {0, 1, 3} (N=25, collective);
- ``results/table.md`` and ``results/table.json``: every trained policy and every baseline on
  the same 20 held-out seeds.

The baseline searches (CMA-ES and random search, ``sb3_flocking.baselines``) are cached in
``results/baselines.json`` with the gains they found and the steps they spent, so the table is
regenerated from committed data; ``--baselines`` runs them again.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sb3_flocking.atomic import atomic_write_text
from sb3_flocking import baselines as bl
from sb3_flocking.envs import ACTION_HIGH, MID_GAINS, FlockConfig
from sb3_flocking.envs.episodes import EpisodeResult, json_safe, summarise
from sb3_flocking.settings import EVAL

from _quick import run_quick  # examples/ is on sys.path

ROOT = Path(__file__).resolve().parents[1]
EVAL_SEED_BASE = EVAL.seed  # sb3-flocking evaluate's held-out seeds; never a training reset seed


@dataclass(frozen=True)
class Case:
    name: str
    robots: int
    mode: str
    w_action: float = 1.0
    lr: float | None = None  # None: the paper's 1e-4

    @property
    def label(self) -> str:
        return (f"N={self.robots} {self.mode}" + (f", w_a={self.w_action:g}" if self.w_action != 1 else "")
                + (f", lr {self.lr:g}" if self.lr is not None else ""))


PAPER_CASES = (
    Case("n25_collective", 25, "collective"),
    Case("n25_individual", 25, "individual"),
    Case("n100_collective", 100, "collective"),
    Case("n100_individual", 100, "individual"),
)
ACTION_WEIGHT_CASES = (
    Case("n25_collective_wa0", 25, "collective", 0.0),
    PAPER_CASES[0],
    Case("n25_collective_wa3", 25, "collective", 3.0),
)
#: Not the paper's settings: the individual mode diverged in every run at lr 1e-4.
DEVIATION_CASES = (Case("n25_individual_lr3e-05", 25, "individual", lr=3e-5),)


@dataclass(frozen=True)
class Plan:
    """Budgets of the full experiment, or of ``--quick``."""

    seeds: tuple[int, ...] = (0, 1, 2)  # at least two per case, three where time allowed
    steps: int = 100_000
    episode_steps: int = 1000
    eval_episodes: int = 20
    search_budget: int = 100  # episodes: DDPG's 100,000 steps
    large_budget: int = 10_000  # 100x
    train_extra: tuple[str, ...] = ()


FULL = Plan()
QUICK = Plan(seeds=(0,), steps=300, episode_steps=100, eval_episodes=2, search_budget=4,
             large_budget=8, train_extra=("--learning-starts", "100", "--checkpoint-every", "0"))


def run_dir(results: Path, case: Case, seed: int) -> Path:
    return results / "runs" / f"{case.name}_s{seed}"


# ------------------------------------------------------------------------------ training


def train_missing(results: Path, plan: Plan, cases: tuple[Case, ...], workers: int = 2) -> None:
    """Train every (case, seed) that has no result yet, ``workers`` at a time, one thread each.

    A run has a result when it has a final model, an early-stopped ``model_step*.zip`` or an
    ``evaluation.json``. A run that stops early (the individual mode's NaN weights) keeps its
    last checkpoint's model as ``model_step<N>.zip``, as the committed runs do."""
    def done(run: Path) -> bool:
        return final_model(run) is not None or (run / "evaluation.json").exists()

    todo = [(c, s) for c in cases for s in plan.seeds if not done(run_dir(results, c, s))]
    running: list[tuple[subprocess.Popen, Path]] = []
    while todo or running:
        while todo and len(running) < workers:
            case, seed = todo.pop(0)
            out = run_dir(results, case, seed)
            resume = ["--resume", str(out)] if (out / "config.json").exists() else ["--out", str(out)]
            cmd = [sys.executable, "-m", "sb3_flocking.cli", "train", "--robots", str(case.robots),
                   "--mode", case.mode, "--seed", str(seed), "--steps", str(plan.steps),
                   "--w-action", str(case.w_action), "--episode-steps", str(plan.episode_steps),
                   "--no-progress", *(["--lr", str(case.lr)] if case.lr is not None else []),
                   *plan.train_extra, *resume]
            print("train:", " ".join(cmd[3:]), flush=True)
            out.parent.mkdir(parents=True, exist_ok=True)
            running.append((subprocess.Popen(cmd), out))
        time.sleep(0.5)
        for proc, out in list(running):
            if proc.poll() is not None:
                running.remove((proc, out))
                if proc.returncode != 0 and not keep_last_checkpoint(out):
                    raise SystemExit(f"training {out} failed with exit code {proc.returncode}")


def keep_last_checkpoint(run: Path) -> bool:
    """Copy the newest checkpoint's model of a run that stopped early to ``model_step<N>.zip``."""
    found = sorted((run / "checkpoints").glob("step-*/model.zip"))
    if not found:
        return False
    steps = int(found[-1].parent.name.split("-")[1])
    shutil.copy(found[-1], run / f"model_step{steps}.zip")
    print(f"{run.name} stopped early: its row uses the checkpoint at {steps:,} steps", flush=True)
    return True


# ------------------------------------------------------------------------------ figure 3


def read_episodes(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]} if rows else {}


def curves(results: Path, case: Case, seeds: tuple[int, ...], key: str) -> np.ndarray | None:
    """(seeds, episodes) of ``key``, NaN after a run's end (a run that stopped early); None if
    no run has data."""
    runs = [read_episodes(p) for s in seeds if (p := run_dir(results, case, s) / "episodes.csv").exists()]
    runs = [r[key] for r in runs if r]
    if not runs:
        return None
    out = np.full((len(runs), max(len(r) for r in runs)), np.nan)
    for row, r in zip(out, runs):
        row[: len(r)] = r
    return out


def figure3(results: Path, plan: Plan, out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, grid = plt.subplots(2, 2, figsize=(10, 7.4))  # 2x2: readable in the docs' column
    axes = grid.ravel()
    panels = (("return", "(a) episode return"), ("mean_global_force", "(b) mean global force"),
              ("q_value", "(c) Q-value (critic on visited states)"))
    # a diverging run falls to returns of -7000 and forces of 0.8: panels (a) and (b) are
    # clipped so that the others stay readable, and their titles say how far the clipped go
    limits = ((-1500, 1800), (0.0, 0.2), None)
    for ax, (key, title), lim in zip(axes, panels, limits):
        beyond = []
        for case in PAPER_CASES:
            data = curves(results, case, plan.seeds, key)
            _band(ax, data, case.label)
            if data is None or lim is None:
                continue
            if np.nanmin(data) < lim[0]:
                beyond.append(f"{case.label} to {np.nanmin(data):.0f}")
            elif np.nanmax(data) > lim[1]:
                beyond.append(f"{case.label} to {np.nanmax(data):.2f}")
        if lim is not None:
            ax.set_ylim(*lim)
        if beyond:
            ax.set_title(f"{title}\n(clipped: {'; '.join(beyond)})", fontsize=10)
        else:
            ax.set_title(title)
    for case in ACTION_WEIGHT_CASES:
        _band(axes[3], curves(results, case, plan.seeds, "mean_global_force"), f"w_a={case.w_action:g}")
    axes[3].set_title("(d) global force vs w_a (N=25 collective)")
    for ax in axes:
        ax.set_xlabel("episode")
        if ax.lines:
            ax.legend(fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def _band(ax, data: np.ndarray | None, label: str) -> None:
    """Mean over the seeds that reached each episode; band = their min..max."""
    if data is None:
        return
    x = np.arange(1, data.shape[1] + 1)
    ax.plot(x, np.nanmean(data, axis=0), label=f"{label} ({len(data)} seed{'s' * (len(data) > 1)})")
    if len(data) > 1:
        ax.fill_between(x, np.nanmin(data, axis=0), np.nanmax(data, axis=0), alpha=0.2)


# ------------------------------------------------------------------------------ table


def search_baselines(plan: Plan, sizes: tuple[int, ...], episode_steps: int) -> dict:
    """Run the baseline searches for each swarm size; returns the JSON-able cache."""
    cache = {}
    for n in sizes:
        cfg = FlockConfig(n_robots=n)
        found = {
            "middle of the box": bl.constant("middle of the box", MID_GAINS),
            "top of the box": bl.constant("top of the box", ACTION_HIGH),
            f"CMA-ES ({plan.search_budget} episodes)": bl.cma_es(cfg, plan.search_budget, 0, episode_steps=episode_steps),
            f"CMA-ES ({plan.large_budget} episodes)": bl.cma_es(cfg, plan.large_budget, 0, episode_steps=episode_steps, popsize=50),
            f"random search ({plan.search_budget} episodes)": bl.random_search(cfg, plan.search_budget, 0, episode_steps=episode_steps),
        }
        cache[str(n)] = {k: {"gains": [float(g) for g in v.gains], "env_steps": v.env_steps,
                             "episodes": v.episodes} for k, v in found.items()}
        print(f"baselines N={n}:", json.dumps(cache[str(n)]), flush=True)
    return cache


def summary(episodes: Sequence[EpisodeResult]) -> dict:
    """A table row: the means of :func:`~sb3_flocking.envs.episodes.summarise`, the return's
    std, and the time to flock over the flocked episodes (None if none flocked)."""
    s = summarise(episodes)
    return json_safe({
        "return": s["return"]["mean"], "return_std": s["return"]["std"],
        "final_global_force": s["final_global_force"]["mean"],
        "final_alignment": s["final_alignment"]["mean"],
        "final_polarisation": s["final_polarisation"]["mean"],
        "time_to_flock": s["time_to_flock"]["mean"],
        "flocked_fraction": s["flocked"]["mean"],
    })


#: A run's ``evaluation.json`` holds a list per field (time to flock -1 for never), no lengths.
EPISODE_FIELDS = ("return", "time_to_flock", "final_global_force", "final_alignment",
                  "final_polarisation")


def cached_episodes(data: dict) -> list[EpisodeResult]:
    """The episodes of a run's ``evaluation.json`` (see :func:`policy_episodes`)."""
    columns = zip(data["seeds"], *(data[k] for k in EPISODE_FIELDS))
    return [EpisodeResult(seed=seed, episode_return=ret, length=None, final_global_force=force,
                          final_alignment=psi, final_polarisation=phi, time_to_flock=ttf)
            for seed, ret, ttf, force, psi, phi in columns]


def policy_episodes(run: Path, seeds: list[int], episode_steps: int) -> dict | None:
    """The run's final policy on the held-out ``seeds``: evaluated when its model file is
    here, and then cached in ``evaluation.json`` beside it, so that a run whose model file is
    too large to commit (N=100: 12 to 14 MB) still has its row in a fresh clone."""
    from sb3_flocking.evaluation import run_episodes
    from sb3_flocking.modelspec import FlockModelSpec, load_flock_model

    cache = run / "evaluation.json"
    path = final_model(run)
    if path is None:
        if not cache.exists():
            return None
        data = json.loads(cache.read_text())
        if data["seeds"] != seeds or data["episode_steps"] != episode_steps:
            raise SystemExit(f"{cache} was made on other seeds or episode lengths; "
                             f"retrain {run.name} with --train to evaluate it again")
        return data
    model = load_flock_model(path)
    spec = FlockModelSpec.from_model(model)
    eps = run_episodes(lambda o: model.predict(o, deterministic=True)[0], spec, seeds, episode_steps)
    data = {"model": path.name, "env_steps": int(model.num_timesteps), "seeds": seeds,
            "episode_steps": episode_steps,
            "return": [e.episode_return for e in eps], "time_to_flock": [e.time_to_flock for e in eps],
            "final_global_force": [e.final_global_force for e in eps],
            "final_alignment": [e.final_alignment for e in eps],
            "final_polarisation": [e.final_polarisation for e in eps]}
    tmp = cache.with_suffix(".json.tmp")  # a crash never leaves a half-written cache
    tmp.write_text(json.dumps(data, indent=1))
    tmp.replace(cache)
    return data


def evaluate_policies(results: Path, plan: Plan, cases: tuple[Case, ...], seeds: list[int]) -> dict:
    rows = {}
    for case in cases:
        runs = [d for s in plan.seeds
                if (d := policy_episodes(run_dir(results, case, s), seeds, plan.episode_steps))]
        if not runs:
            continue
        pooled = [e for d in runs for e in cached_episodes(d)]
        s = summary(pooled)
        steps = [d["env_steps"] for d in runs]
        s.update(env_steps=min(steps), runs=len(runs), episodes=len(pooled))
        partial = "" if min(steps) >= plan.steps else f", stopped at {min(steps):,} steps"
        lr = "" if case.lr is None else f", lr {case.lr:g} (not the paper's)"
        rows[(case.robots, f"DDPG, {case.mode}{lr} ({len(runs)} run{'s' * (len(runs) > 1)}{partial})")] = s
    return rows


def final_model(run: Path) -> Path | None:
    """The run's model.zip or, for a run that stopped early, its newest ``model_step*.zip``
    (a checkpoint's model copied out of the ignored checkpoints folder)."""
    if (run / "model.zip").exists():
        return run / "model.zip"
    partial = sorted(run.glob("model_step*.zip"), key=lambda p: int(p.stem.split("step")[1]))
    return partial[-1] if partial else None


def evaluate_baselines(cache: dict, plan: Plan, seeds: list[int]) -> dict:
    rows = {}
    for n, found in cache.items():
        cfg = FlockConfig(n_robots=int(n))
        for name, b in found.items():
            ret, r = bl.evaluate_gains(cfg, np.array([b["gains"]]), seeds, episode_steps=plan.episode_steps)
            s = summary(r.episodes(returns=ret))  # eq. 6's returns, the action term included
            g = ", ".join(f"{x:.3g}" for x in b["gains"])
            s.update(env_steps=b["env_steps"], gains=b["gains"])
            rows[(int(n), f"{name}: ({g})")] = s
    return rows


def format_table(rows: dict, n_seeds: int) -> str:
    """The markdown table of ``rows``, one section per swarm size, each row on the same
    ``n_seeds`` held-out seeds."""
    out = []
    for n in sorted({n for n, _ in rows}):
        out += [f"\n**N = {n}** ({n_seeds} held-out seeds each; DDPG rows pool their runs)\n",
                "| policy | return | final global force | final alignment | final polarisation "
                "| time to flock | flocked | env steps spent |",
                "|---|---|---|---|---|---|---|---|"]
        for (m, name), s in rows.items():
            if m != n:
                continue
            ttf = "never" if s["time_to_flock"] is None else f"{s['time_to_flock']:.0f}"
            out.append(f"| {name} | {s['return']:.1f} ± {s['return_std']:.1f} | "
                       f"{s['final_global_force']:.4f} | {s['final_alignment']:.3f} | "
                       f"{s['final_polarisation']:.3f} | {ttf} | {s['flocked_fraction']:.0%} | "
                       f"{s['env_steps']:,} |")
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None,
                    help="results folder (default: the repository's results/; with --quick a new "
                         "temporary folder, so that a smoke test never touches real runs)")
    ap.add_argument("--train", action="store_true", help="train the runs that are missing first")
    ap.add_argument("--baselines", action="store_true", help="run the baseline searches again")
    ap.add_argument("--quick", action="store_true", help="tiny budgets everywhere (a smoke test)")
    args = ap.parse_args(argv)
    if args.quick:  # a smoke test leaves nothing, and never overwrites the committed files
        return run_quick(ap, args.out, "--out", "reproduce-quick-", lambda d: run(args, d))
    return run(args, ROOT / "results" if args.out is None else args.out)


def run(args: argparse.Namespace, results: Path) -> int:
    """Everything of :func:`main`, into the results folder ``results``."""
    plan = QUICK if args.quick else FULL
    if results.exists() and not results.is_dir():
        print(f"reproduce.py: error: --out {results} is a file, not a folder", file=sys.stderr)
        return 2
    results.mkdir(parents=True, exist_ok=True)
    cases = PAPER_CASES if args.quick else PAPER_CASES + ACTION_WEIGHT_CASES[::2] + DEVIATION_CASES
    if args.quick:
        cases = PAPER_CASES[:2]
    if args.train or args.quick:
        train_missing(results, plan, cases)
    print("wrote", figure3(results, plan, results / "figure3.png"))

    cache_path = results / "baselines.json"
    sizes = tuple(sorted({c.robots for c in cases}))
    if args.baselines or args.quick or not cache_path.exists():
        atomic_write_text(  # a cache that the next run reads
            cache_path, json.dumps(search_baselines(plan, sizes, plan.episode_steps), indent=1))
    cache = json.loads(cache_path.read_text())
    seeds = list(range(EVAL_SEED_BASE, EVAL_SEED_BASE + plan.eval_episodes))
    rows = evaluate_policies(results, plan, tuple(c for c in cases if c.w_action == 1.0), seeds)
    rows.update(evaluate_baselines(cache, plan, seeds))
    table = format_table(rows, len(seeds))
    (results / "table.md").write_text(table)
    (results / "table.json").write_text(json.dumps(
        [{"robots": n, "policy": name, **s} for (n, name), s in rows.items()], indent=1))
    print(table)
    print("wrote", results / "table.md")
    if results.resolve() == (ROOT / "results").resolve():  # what docs/results.md shows
        shutil.copy(results / "figure3.png", ROOT / "docs" / "figures" / "figure3.png")
        shutil.copy(results / "table.md", ROOT / "docs" / "data" / "results_table.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
