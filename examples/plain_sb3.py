"""The package's parts with plain Stable-Baselines3: DDPG, TD3 and SAC on the flocking env.

    .venv/bin/python examples/plain_sb3.py                 # 5,000 steps per algorithm
    .venv/bin/python examples/plain_sb3.py --steps 100     # a quick check
    .venv/bin/python examples/plain_sb3.py --quick          # 100 steps per algorithm
    SB3_FLOCKING_EXAMPLE_STEPS=100 .venv/bin/python examples/plain_sb3.py

``FlockPolicy`` is a ``TD3Policy`` (the paper's networks, init and SGD), so DDPG and TD3 take
it directly; SAC takes the paper's ``FlockCNN`` as its features extractor. Monitor goes
outside ActionMeanReward so that logged returns include eq. 6's action term. The DDPG model
is saved, loaded back with plain ``DDPG.load`` and run in ``sb3_flocking.env_for(path)``, the
env it was trained on rebuilt from the file (SB3 restores the networks, not the env).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import DDPG, SAC, TD3
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.noise import OrnsteinUhlenbeckActionNoise

import sb3_flocking  # noqa: F401  (registers AESFlock-v0 and friends)
from sb3_flocking import ActionMeanReward, FlockCNN, FlockMetricsCallback, FlockPolicy, env_for
from sb3_flocking.modelspec import spec_from_env
from sb3_flocking.cli.options import int_at_least


def make_env() -> gym.Env:
    return Monitor(ActionMeanReward(gym.make("AESFlock-v0", max_episode_steps=200), weight=1.0))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int_at_least(1),
                   default=int(os.environ.get("SB3_FLOCKING_EXAMPLE_STEPS", 5000)))
    p.add_argument("--quick", action="store_true", help="100 steps: a smoke run")
    p.add_argument("--out", type=Path, default=Path("runs/examples/plain_sb3"),
                   help="where the DDPG model is saved (default runs/examples/plain_sb3)")
    args = p.parse_args()
    if args.quick:
        args.steps = 100
    torch.set_num_threads(1)
    starts = min(100, args.steps)

    # DDPG as in the paper, spelled out.
    env = make_env()
    noise = OrnsteinUhlenbeckActionNoise(np.zeros(3), np.full(3, 0.2), theta=0.15)
    ddpg = DDPG(FlockPolicy, env, learning_rate=1e-4, batch_size=32, buffer_size=100_000,
                learning_starts=starts, action_noise=noise, seed=0)
    spec_from_env(env).attach(ddpg)  # the saved file then carries the env configuration
    cb = FlockMetricsCallback()
    ddpg.learn(args.steps, callback=cb)
    if cb.episodes:
        print("DDPG episodes:", [(r["episode"], round(r["return"], 2), round(r["q_value"], 4))
                                 for r in cb.episodes])
    else:  # --quick: fewer steps than one episode
        print(f"DDPG episodes: none finished in {args.steps} steps (an episode is "
              f"{env.spec.max_episode_steps} steps)")

    # TD3 takes the same policy (two critics, delayed actor updates, target smoothing).
    td3 = TD3(FlockPolicy, make_env(), learning_rate=1e-4, batch_size=32,
              learning_starts=starts, seed=0)
    td3.learn(args.steps)

    # SAC with the paper's extractor and hidden layer (SAC's own optimiser, Adam).
    sac = SAC("MlpPolicy", make_env(), learning_starts=starts, batch_size=32, seed=0,
              policy_kwargs=dict(features_extractor_class=FlockCNN, net_arch=[200],
                                 normalize_images=False))
    sac.learn(args.steps)

    obs, _ = env.reset(seed=123)
    for name, model in (("DDPG", ddpg), ("TD3", td3), ("SAC", sac)):
        action, _ = model.predict(obs, deterministic=True)
        print(f"{name}: gains (k, beta, alpha) = {np.round(action, 4)}")

    # The saved file rebuilds its env: load it with plain SB3, step it in env_for(path).
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "ddpg.zip"
    ddpg.save(path)
    loaded = DDPG.load(path)
    eval_env = env_for(path)  # gym.make of the model's env, its TimeLimit and w_a
    obs, _ = eval_env.reset(seed=1_000_000)
    total, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, _ = eval_env.step(
            loaded.predict(obs, deterministic=True)[0])
        total += reward
        done = terminated or truncated
    print(f"{path} in env_for({path}) ({eval_env.spec.id}, "
          f"{eval_env.spec.max_episode_steps} steps): return {total:.2f}")


if __name__ == "__main__":
    main()
