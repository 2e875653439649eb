"""TD3 and SAC on the v1 task with DDPG's recipe: comparison rows, not the product (issue 19).

    .venv/bin/python examples/v1_comparison.py --algo td3 --seed 0
    .venv/bin/python examples/v1_comparison.py --algo sac --seed 0
    .venv/bin/python examples/v1_comparison.py --algo td3 --quick   # 200 steps, under runs/
    .venv/bin/python examples/v1_comparison.py --gains    # the committed agents' mean gains

The product is DDPG with the reward's recipe (``sb3-flocking train --env AESFlock-v1``,
:mod:`sb3_flocking.recipes`). This trains SB3's TD3 and SAC on the same task with the same
recipe as far as each algorithm takes it, and judges them as ``examples/v1_agents.py`` judges
the DDPG agents:

- the same env: :func:`~sb3_flocking.ddpg.make_flock_env` of the recipe's
  :class:`~sb3_flocking.train_config.TrainConfig` (``TrainConfig.for_env("AESFlock-v1")``:
  four swarms, w_a 0, 100 decisions), as :func:`~sb3_flocking.paper_ddpg` builds it, and the
  recipe's minibatch 32, buffer 100,000, 1,000 random steps first, gamma 0.99, tau 0.005,
  60,000 env steps, one torch thread, seed S (swarm i seeded S + i);
- **TD3**: the paper's networks (:class:`~sb3_flocking.FlockPolicy`, with its default two
  critics) and the recipe's optimiser settings (:func:`sb3_flocking.training.policy_kwargs`:
  Adam, the critic at 1e-3 and the actor at 1e-4, gradient clipping at 10, the saturation
  penalty 1), the recipe's Ornstein-Uhlenbeck noise (sigma 0.2), and TD3's own delayed actor
  updates (2) and target smoothing (0.2, clipped to 0.5);
- **SAC**: SB3's ``"MlpPolicy"`` with the paper's extractor and hidden layer
  (``features_extractor_class=FlockCNN, net_arch=[200], normalize_images=False``; two
  critics, separate extractors), its own Adam and automatic entropy coefficient, no action
  noise (its policy is stochastic), one learning rate of 3e-4 for every network
  (:data:`SAC_LEARNING_RATE` says why). SB3's SAC policy takes no gradient clipping, second
  actor rate or saturation penalty, so it has none;
- the model selection: :class:`~sb3_flocking.selection.SelectBest` every 5,000 env steps on
  the 50 validation swarms, the best policy kept as ``best_model.zip``;
- ``sb3-flocking evaluate RUN/best_model.zip --seed 1000000 --episodes 100 --json``: the 100
  held-out swarms of every row of ``results/agents/README.md``.

Writes ``runs/agents/n25_collective_<algo>_s<S>/`` (the run) and copies into
``results/agents/n25_collective_<algo>_s<S>/``: ``model.zip`` (the selected policy, without
replay buffer or optimiser state), ``config.json`` (the recipe's config and the algorithm's
settings as the model holds them), ``episodes.csv``, ``selection.csv``, ``evaluation.json``
and ``train.json`` (the commands and the CPU time). ``examples/v1_agents_table.py`` shows
them as "TD3 (comparison)" and "SAC (comparison)".
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_flocking import FlockCNN, FlockMetricsCallback, FlockPolicy
from sb3_flocking.ddpg import make_flock_env
from sb3_flocking.noise import make_action_noise
from sb3_flocking.modelspec import load_flock_model
from sb3_flocking.atomic import atomic_write_text
from sb3_flocking.runfiles import (BEST_MODEL_FILE, CONFIG_FILE, EPISODES_FILE, MODEL_FILE,
                                   SELECTION_FILE, save_small_model)
from sb3_flocking.selection import SelectBest
from sb3_flocking.settings import TRAIN
from sb3_flocking.train_config import TrainConfig
from sb3_flocking.training import policy_kwargs
from sb3_flocking.version import __version__
from v1_agents import HELD_OUT_EPISODES, HELD_OUT_SEED, ROOT, evaluate  # examples/ on sys.path

ENV_ID = "AESFlock-v1"
ALGOS: dict[str, type[BaseAlgorithm]] = {"td3": TD3, "sac": SAC}
#: TD3's own settings (Fujimoto et al. 2018, SB3's defaults): critic updates per actor
#: update, the target smoothing noise and its clip, in the normalised action space.
TD3_SETTINGS: dict[str, Any] = dict(policy_delay=2, target_policy_noise=0.2,
                                    target_noise_clip=0.5)
#: SAC's one learning rate, of the actor, both critics and the entropy coefficient: SB3's
#: default and Haarnoja et al.'s. SAC has no separate actor rate, so the recipe's pair (critic
#: 1e-3, actor 1e-4) cannot be had; one Adam rate of 1e-3 is what saturated the CNN actor of
#: DDPG on v1 (0 % flocked on two seeds, docs/v1_agents.md), and 3e-4 lies between the pair.
SAC_LEARNING_RATE = 3e-4
#: SAC's networks: the paper's extractor and hidden layer (sb3_flocking.policies).
SAC_POLICY_KWARGS: dict[str, Any] = dict(features_extractor_class=FlockCNN, net_arch=[200],
                                         normalize_images=False)


def run_name(algo: str, seed: int) -> str:
    """``n25_collective_<algo>_s<seed>``: the folder of a comparison run.

    :param algo: ``"td3"`` or ``"sac"``.
    :param seed: the run's seed.
    """
    return f"n25_collective_{algo}_s{seed}"


def recipe(seed: int, **changes: Any) -> TrainConfig:
    """The DDPG recipe's run of the v1 task, whose settings the comparison rows share: without
    imitation, which TD3 and SAC do not take here (their rows were run before the collective
    recipe imitated the best constant gains).

    :param seed: the run's seed.
    :param changes: other :class:`TrainConfig` values (a short test run).
    """
    return TrainConfig.for_env(ENV_ID, seed=seed, **{"imitation": False, **changes})


def build(algo: str, config: TrainConfig) -> BaseAlgorithm:
    """SB3's TD3 or SAC on ``config``'s env with its settings, the env spec attached as
    :func:`~sb3_flocking.paper_ddpg` attaches it (so ``sb3-flocking evaluate`` rebuilds the env
    from the model file).

    :param algo: ``"td3"`` or ``"sac"``.
    :param config: the recipe (:func:`recipe`).
    """
    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {', '.join(ALGOS)}, got {algo!r}")
    th.set_num_threads(config.threads)
    env, spec = make_flock_env(config.env, n_envs=config.n_envs,
                               action_weight=config.action_weight,
                               episode_steps=config.episode_steps)
    common = dict(batch_size=config.batch_size, buffer_size=config.buffer_size,
                  learning_starts=config.learning_starts, tau=TRAIN.tau, gamma=config.gamma,
                  device=config.device, seed=config.seed)
    if algo == "td3":
        noise = make_action_noise(config.noise, spec.config.action_size, config.noise_sigma,
                                  n_envs=env.num_envs)
        model: BaseAlgorithm = TD3(FlockPolicy, env, learning_rate=config.learning_rate,
                                   action_noise=noise, policy_kwargs=policy_kwargs(config),
                                   **TD3_SETTINGS, **common)
    else:
        model = SAC("MlpPolicy", env, learning_rate=SAC_LEARNING_RATE,
                    policy_kwargs=dict(SAC_POLICY_KWARGS), **common)
    seeds = tuple(range(config.seed, config.seed + env.num_envs))
    replace(spec, train_seeds=seeds).attach(model)
    return model


def settings(model: BaseAlgorithm, config: TrainConfig) -> dict[str, Any]:
    """What ``config.json`` records: the recipe's config and the algorithm's settings, read
    from the model.

    :param model: the model of :func:`build`.
    :param config: its recipe.
    """
    name = lambda v: getattr(v, "__name__", v)  # noqa: E731 (classes by name)
    own: dict[str, Any] = {
        "algorithm": type(model).__name__, "policy": type(model.policy).__name__,
        "learning_rate": model.learning_rate, "batch_size": model.batch_size,
        "buffer_size": model.buffer_size, "learning_starts": model.learning_starts,
        "tau": model.tau, "gamma": model.gamma, "n_envs": model.n_envs,
        "train_freq": [model.train_freq.frequency, model.train_freq.unit.value],
        "gradient_steps": model.gradient_steps, "seed": model.seed,
        "n_critics": len(model.policy.critic.q_networks),
        "policy_kwargs": {k: name(v) for k, v in model.policy_kwargs.items()},
        "action_noise": repr(model.action_noise),
        "threads": th.get_num_threads(),
    }
    if isinstance(model, TD3):
        own.update({k: getattr(model, k) for k in TD3_SETTINGS})
    else:
        own.update(ent_coef=model.ent_coef, target_entropy=float(model.target_entropy))
    return {"algorithm": own, "train": config.to_dict(), "version": __version__,
            "note": "train: the DDPG recipe's run (env, length, selection, seeds); "
                    "algorithm: what this run used of it, as the model holds it"}


def train(algo: str, config: TrainConfig, run_dir: Path) -> dict[str, float]:
    """Train ``algo`` on ``config`` in ``run_dir``: ``episodes.csv``, ``selection.csv`` and
    ``best_model.zip`` (:class:`SelectBest`), the last policy as ``model.zip`` and
    ``config.json``; returns the CPU and wall seconds.

    :param algo: ``"td3"`` or ``"sac"``.
    :param config: the recipe (:func:`recipe`).
    :param run_dir: the run's folder (new, or one without a finished run).
    """
    run_dir.mkdir(parents=True, exist_ok=True)
    for stale in (EPISODES_FILE, SELECTION_FILE, BEST_MODEL_FILE):
        (run_dir / stale).unlink(missing_ok=True)  # no resume: a run starts from step 0
    c0, t0 = time.process_time(), time.time()
    model = build(algo, config)
    atomic_write_text(run_dir / CONFIG_FILE, json.dumps(settings(model, config), indent=1) + "\n")
    callbacks = [FlockMetricsCallback(csv_path=run_dir / EPISODES_FILE),
                 SelectBest(config.select_every, config.select_episodes, run_dir)]
    model.learn(total_timesteps=config.total_steps, callback=callbacks)
    save_small_model(model, run_dir / MODEL_FILE)
    return {"cpu_s": round(time.process_time() - c0, 1), "wall_s": round(time.time() - t0, 1)}


def mean_gains(folder: Path, seeds: range = range(HELD_OUT_SEED, HELD_OUT_SEED + 5)
               ) -> tuple[int, np.ndarray]:
    """The selected step of a committed agent and its mean gains (k, beta, alpha) over every
    decision of the held-out swarms ``seeds`` (``examples/v1_gains_figure.py``'s episodes).

    :param folder: ``results/agents/<name>``.
    :param seeds: the swarms (default the first five held-out ones).
    """
    from v1_gains_figure import episode

    model = load_flock_model(folder / MODEL_FILE)
    act = lambda obs, info, env: model.predict(obs, deterministic=True)[0]  # noqa: E731
    gains = [episode(ENV_ID, s, act)["gains"].mean(axis=0) for s in seeds]
    return int(model.num_timesteps), np.mean(gains, axis=0)


def print_gains() -> None:
    """:func:`mean_gains` of the N = 25 collective grid agents: DDPG's and the comparison
    rows."""
    th.set_num_threads(1)
    agents = ROOT / "results" / "agents"
    for folder in sorted(agents.glob("n25_collective_noimitation_s[0-9]*")) + [
            f for algo in ALGOS for f in sorted(agents.glob(f"n25_collective_{algo}_s*"))]:
        step, (k, beta, alpha) = mean_gains(folder)
        print(f"{folder.name}: selected at {step:,} steps, mean gains (k, beta, alpha) = "
              f"({k:.2f}, {beta:.2f}, {alpha:.3f})")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--algo", choices=tuple(ALGOS))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None,
                    help="the run's folder (default runs/agents/n25_collective_<algo>_s<S>)")
    ap.add_argument("--quick", action="store_true",
                    help="a smoke run: 200 steps, 2 validation and 2 held-out swarms, "
                         "nothing copied into results/")
    ap.add_argument("--gains", action="store_true",
                    help="print the committed N = 25 grid agents' mean gains on five held-out "
                         "swarms (DDPG's and the comparison rows'), train nothing")
    args = ap.parse_args(argv)
    if args.gains:
        print_gains()
        return 0
    if args.algo is None:
        ap.error("--algo is required (or --gains)")
    name = run_name(args.algo, args.seed)
    if args.quick:
        config = recipe(args.seed, total_steps=200, learning_starts=100, select_every=100,
                        select_episodes=2)
        run_dir = args.out or ROOT / "runs" / "quick" / name
    else:
        config = recipe(args.seed)
        run_dir = args.out or ROOT / "runs" / "agents" / name
    times = train(args.algo, config, run_dir)
    ev = evaluate(run_dir / BEST_MODEL_FILE, 2 if args.quick else HELD_OUT_EPISODES)
    (run_dir / "evaluation.json").write_text(ev)
    if args.quick:
        print(run_dir)
        return 0
    out = ROOT / "results" / "agents" / name
    out.mkdir(parents=True, exist_ok=True)
    for f in (CONFIG_FILE, EPISODES_FILE, SELECTION_FILE, "evaluation.json"):
        shutil.copy2(run_dir / f, out / f)
    shutil.copy2(run_dir / BEST_MODEL_FILE, out / MODEL_FILE)
    # The folder as the command names it: from the repository root where it lies there.
    rel = (run_dir.resolve().relative_to(ROOT).as_posix()
           if ROOT in run_dir.resolve().parents else str(run_dir))
    given_out = f" --out {rel}" if args.out else ""
    (out / "train.json").write_text(json.dumps({
        "train": f".venv/bin/python examples/v1_comparison.py --algo {args.algo} --seed "
                 f"{args.seed}{given_out}",
        "evaluate": f"sb3-flocking evaluate {rel}/{BEST_MODEL_FILE} --seed {HELD_OUT_SEED} "
                    f"--episodes {HELD_OUT_EPISODES} --json > results/agents/{name}/evaluation.json",
        **times}, indent=1) + "\n")
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
