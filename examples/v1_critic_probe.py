"""What a committed v1 agent's critic says about alpha, one decision at a time
(docs/v1_agents.md, "Why the N = 100 collective agents miss"; docs/data/v1_critic_probe.md).

    .venv/bin/python examples/v1_critic_probe.py [--agent results/agents/n100_collective_noimitation_s0]

The agent runs held-out swarms (deterministic actions) in its own id; at decisions 0, 10 and
25 the critic is asked for Q(s, (k, beta, alpha)) with the policy's k and beta and alpha
across the box: the value of changing alpha for that one decision, the policy after it. The
table gives each state's polarisation, the policy's alpha, and Q at alpha = 0, 0.035 and
0.07 with the spread of Q over alpha next to Q itself. Seconds.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import sb3_flocking  # noqa: F401  (registers the ids)
from sb3_flocking.envs.episodes import as_time
from sb3_flocking.envs.registry import registered_id
from sb3_flocking.modelspec import FlockModelSpec, load_flock_model

ROOT = Path(__file__).resolve().parents[1]
DECISIONS = (0, 10, 25)
ALPHAS = np.linspace(0.0, 0.07, 8)


def q_of_alpha(model, obs: np.ndarray, action: np.ndarray) -> np.ndarray:
    """Q(obs, the action with alpha replaced by each of :data:`ALPHAS`) (every robot's alpha)."""
    import torch as th

    acts = np.repeat(action[None].astype(np.float32), len(ALPHAS), axis=0)
    acts.reshape(len(ALPHAS), -1, 3)[:, :, 2] = ALPHAS[:, None]
    scaled = model.policy.scale_action(acts)
    obs_t = model.policy.obs_to_tensor(np.repeat(obs[None], len(ALPHAS), axis=0))[0]
    with th.no_grad():
        return model.critic(obs_t, th.as_tensor(scaled))[0].numpy().ravel()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    ap.add_argument("--agent", type=Path, default=ROOT / "results" / "agents" / "n100_collective_noimitation_s0")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1_000_000, 1_000_008, 1_000_012])
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "data" / "v1_critic_probe.md")
    args = ap.parse_args(argv)
    if not (args.agent / "model.zip").is_file():
        ap.error(f"--agent {args.agent}: no model.zip there (a folder of results/agents/)")
    import torch

    torch.set_num_threads(1)
    model = load_flock_model(args.agent / "model.zip")
    config = FlockModelSpec.from_model(model).config
    env_id = registered_id(config)
    lines = [f"`{args.agent.name}` in {env_id}: Q of one decision's alpha, the policy's k and "
             "beta, the policy after it.", "",
             "| held-out swarm | decision (time) | polarisation | policy's alpha | "
             "Q(alpha = 0) | Q(0.035) | Q(0.07) | spread over alpha / Q | flocked at |",
             "|---|---|---|---|---|---|---|---|---|"]
    for seed in args.seeds:
        env = gym.make(env_id)
        obs, info = env.reset(seed=seed)
        rows, done, step = [], False, 0
        while not done:
            action = model.predict(obs, deterministic=True)[0]
            if step in DECISIONS:
                q = q_of_alpha(model, obs, action)
                alpha = float(np.mean(action.reshape(-1, 3)[:, 2]))
                rows.append((step, info["polarisation"], alpha, q))
            obs, _, term, trunc, info = env.step(action)
            step += 1
            done = term or trunc
        flocked = as_time(info["time_to_flock"])
        for step, phi, alpha, q in rows:
            lines.append(
                f"| {seed:,} | {step} ({step * config.time_per_step:g}) | {phi:.2f} | {alpha:.3f} | {q[0]:.1f} | "
                f"{np.interp(0.035, ALPHAS, q):.1f} | {q[-1]:.1f} | "
                f"{(q.max() - q.min()) / abs(q.mean()):.1%} | "
                f"{'never' if flocked < 0 else flocked} |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
