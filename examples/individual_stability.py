"""Why the individual mode diverges: gradient norms, Q, action saturation, during training.

    python examples/individual_stability.py --out runs/stab-paper --seed 1 --steps 27000
    python examples/individual_stability.py --out runs/stab-clip --seed 1 --steps 27000 --max-grad-norm 1

Trains ``sb3-flocking train``'s DDPG (the paper's settings unless told otherwise) and, every
``--every`` steps, writes one row of ``diagnostics.csv``: the norms of the gradients that the
critic's and the actor's optimisers applied (mean and max since the last row), the critic's
Q on a replay minibatch and its TD target, the minibatch's reward, the fraction of the actor's
tanh outputs within 0.02 of a bound (|tanh| > 0.98: saturated), the largest pre-tanh
activation and the weight norms. The run stops at the first non-finite weight.
docs/training.md shows the table.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from sb3_flocking.envs import FlockConfig
from sb3_flocking.ddpg import build_model
from sb3_flocking.train_config import TrainConfig
from sb3_flocking.cli.options import int_at_least


def grad_norm(params) -> float:
    sq = [p.grad.detach().pow(2).sum() for p in params if p.grad is not None]
    return float(th.sqrt(th.stack(sq).sum())) if sq else 0.0


def record_steps(optimizer: th.optim.Optimizer, sink: list[float]) -> None:
    """Wrap ``optimizer.step`` so that each call first records the norm of its gradients."""
    step = optimizer.step
    params = [p for g in optimizer.param_groups for p in g["params"]]

    def wrapped(*args, **kwargs):
        sink.append(grad_norm(params))
        return step(*args, **kwargs)

    optimizer.step = wrapped  # type: ignore[method-assign]


class Diagnostics(BaseCallback):
    def __init__(self, path: Path, every: int) -> None:
        super().__init__()
        self.path, self.every = path, every
        self.critic_g: list[float] = []
        self.actor_g: list[float] = []
        self.rows: list[dict[str, float]] = []

    def _on_training_start(self) -> None:
        record_steps(self.model.critic.optimizer, self.critic_g)
        record_steps(self.model.actor.optimizer, self.actor_g)

    def _on_step(self) -> bool:
        m = self.model
        finite = all(th.isfinite(p).all() for p in m.policy.parameters())
        if self.num_timesteps % self.every and finite:
            return True
        if m.replay_buffer.size() < 256:
            return True
        state = np.random.get_state()  # the replay buffer samples with numpy's global RNG:
        with th.no_grad():  # restored below, so that the run is the one without diagnostics
            d = m.replay_buffer.sample(256)
            q = m.critic.q1_forward(d.observations, d.actions)
            nxt = m.critic_target.q1_forward(d.next_observations, m.actor_target(d.next_observations))
            target = d.rewards + (1 - d.dones) * m.gamma * nxt
            feats = m.actor.extract_features(d.observations, m.actor.features_extractor)
            pre = m.actor.mu[:-1](feats)
            act = th.tanh(pre)
        np.random.set_state(state)
        row = dict(
            step=self.num_timesteps,
            critic_grad_mean=float(np.mean(self.critic_g)) if self.critic_g else math.nan,
            critic_grad_max=float(np.max(self.critic_g)) if self.critic_g else math.nan,
            actor_grad_mean=float(np.mean(self.actor_g)) if self.actor_g else math.nan,
            actor_grad_max=float(np.max(self.actor_g)) if self.actor_g else math.nan,
            q=float(q.mean()), td_target=float(target.mean()), reward=float(d.rewards.mean()),
            td_error=float((q - target).abs().mean()),
            saturated=float((act.abs() > 0.98).float().mean()),
            max_pre_tanh=float(pre.abs().max()),
            critic_weight_norm=float(th.sqrt(sum(p.detach().pow(2).sum() for p in m.critic.parameters()))),
            actor_weight_norm=float(th.sqrt(sum(p.detach().pow(2).sum() for p in m.actor.parameters()))),
        )
        self.critic_g.clear()
        self.actor_g.clear()
        self.rows.append(row)
        with open(self.path, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(row))
            w.writeheader()
            w.writerows(self.rows)
        if not finite:
            print(f"non-finite at step {self.num_timesteps}", file=sys.stderr)
            return False
        return True


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--robots", type=int, default=25)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--steps", type=int_at_least(1), default=27_000)
    ap.add_argument("--every", type=int_at_least(1), default=250)
    ap.add_argument("--max-grad-norm", type=float, default=None)
    ap.add_argument("--reward", default="paper")
    args = ap.parse_args()
    th.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    cfg = TrainConfig(
        env=FlockConfig(n_robots=args.robots, action_mode="individual", reward=args.reward),
        total_steps=args.steps, seed=args.seed, max_grad_norm=args.max_grad_norm)
    model = build_model(cfg)
    diag = Diagnostics(args.out / "diagnostics.csv", args.every)
    try:
        model.learn(args.steps, callback=diag)
    except ValueError as e:  # the env refuses the NaN actions of diverged weights
        print(f"stopped at step {model.num_timesteps}: {e}"[:200], file=sys.stderr)
        diag._on_step()
    print(f"wrote {args.out / 'diagnostics.csv'} ({len(diag.rows)} rows)")


if __name__ == "__main__":
    main()
