"""The gains a committed v1 agent sets over one episode, beside the feedback law's and the best
constant gains (docs/figures/v1_gains.png, docs/v1_agents.md).

    .venv/bin/python examples/v1_gains_figure.py [--agent results/agents/n25_collective_noimitation_s1] [--seed 1000000]
    .venv/bin/python examples/v1_gains_figure.py --agent results/agents/n25_individual_noimitation_s0 \
        --out docs/figures/v1_gains_individual.png

Each policy runs the same held-out swarm (deterministic actions): the agent in its own id
(``AESFlock-v1``, or ``AESFlockIndividual-v1`` for an individual agent: the same swarm, the
same seed), the baselines in ``AESFlock-v1``; beside an individual agent, the local feedback
law too (results/v1/local_law.json, gains per robot, in the agent's id). The panels show k, beta and alpha at each
decision (an individual agent's mean over the robots, with the band from its lowest to its
highest robot) and the polarisation, with a mark where each policy's swarm counts as flocked
(v1's criterion); the first 400 time units of 1000. Seconds.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import sb3_flocking  # noqa: F401  (registers the ids)
from sb3_flocking.envs.episodes import as_time
from sb3_flocking.feedback import FeedbackLaw
from sb3_flocking.local_feedback import LocalFeedbackLaw
from sb3_flocking.envs.registry import registered_id
from sb3_flocking.modelspec import FlockModelSpec, load_flock_model
from sb3_flocking.settings import EVAL

ROOT = Path(__file__).resolve().parents[1]


def episode(env_id: str, seed: int, act) -> dict:
    env = gym.make(env_id)
    obs, info = env.reset(seed=seed)
    gains, pol, t = [], [], []
    done = False
    while not done:
        a = act(obs, info, env)
        obs, _, term, trunc, info = env.step(a)
        gains.append(np.asarray(a, np.float64).reshape(-1, 3))  # the action is the gains
        pol.append(info["polarisation"])
        t.append(info["time"])
        done = term or trunc
    g = np.array(gains)  # (decisions, robots or 1, 3)
    return {"t": np.array(t), "gains": g.mean(axis=1), "low": g.min(axis=1), "high": g.max(axis=1),
            "polarisation": np.array(pol), "flocked_at": as_time(info["time_to_flock"])}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    ap.add_argument("--agent", type=Path, default=ROOT / "results" / "agents" / "n25_collective_noimitation_s1")
    ap.add_argument("--seed", type=int, default=EVAL.seed)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "figures" / "v1_gains.png")
    args = ap.parse_args(argv)
    if not (args.agent / "model.zip").is_file():
        ap.error(f"--agent {args.agent}: no model.zip there (a folder of results/agents/)")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import torch

    torch.set_num_threads(1)
    env_id = "AESFlock-v1"
    found = json.loads((ROOT / "results" / "v1" / "baselines_n25.json").read_text())["searches"]
    law = FeedbackLaw.from_dict(found["feedback law"]["law"])
    best = np.asarray(found["grid"]["gains"], np.float32)
    model = load_flock_model(args.agent / "model.zip")
    config = FlockModelSpec.from_model(model).config
    if config.n_robots != 25:  # its rivals are the baselines searched at N = 25
        ap.error(f"--agent {args.agent}: an agent of N = 25, whose baselines this draws "
                 f"beside it; this one has N = {config.n_robots}")
    agent_id = registered_id(config)
    runs = {
        f"DDPG ({args.agent.name})": episode(
            agent_id, args.seed, lambda obs, info, env: model.predict(obs, deterministic=True)[0]),
        "feedback law": episode(env_id, args.seed, lambda obs, info, env: law.act(info)),
        "best constant": episode(env_id, args.seed, lambda obs, info, env: best),
    }
    if model.action_space.shape[0] > 3:  # gains per robot: the local law is their rival
        local = LocalFeedbackLaw.load(ROOT / "results" / "v1" / "local_law.json")
        runs["local feedback law"] = episode(agent_id, args.seed,
                                             lambda obs, info, env: local.act(env))
    fig, axes = plt.subplots(2, 2, figsize=(9, 5.6), sharex=True)
    names = ["k (spring)", "beta (turning)", "alpha (moving)", "polarisation"]
    for (label, r), style in zip(runs.items(), ("-", "--", ":", "-.")):
        series = [r["gains"][:, 0], r["gains"][:, 1], r["gains"][:, 2], r["polarisation"]]
        for i, (ax, y, name) in enumerate(zip(axes.flat, series, names)):
            line, = ax.step(r["t"], y, style, where="post", label=label)
            if i < 3 and (r["high"][:, i] > r["low"][:, i]).any():  # robots of their own
                ax.fill_between(r["t"], r["low"][:, i], r["high"][:, i], step="post",
                                color=line.get_color(), alpha=0.25, lw=0,
                                label="its robots, lowest to highest" if i == 0 else None)
            if r["flocked_at"] >= 0:
                ax.axvline(r["flocked_at"], color=line.get_color(), lw=0.8, alpha=0.6)
            ax.set_title(name, fontsize=10)
    for ax in axes[1]:
        ax.set_xlabel("time (time units); a vertical line: flocked from then on")
    axes[0, 0].set_xlim(0, 400)  # the gains barely move after t = 400
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"AESFlock-v1, held-out swarm {args.seed}: the gains of one episode", fontsize=11)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=100)
    for label, r in runs.items():
        print(f"{label}: flocked at {r['flocked_at']}")
    print(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
