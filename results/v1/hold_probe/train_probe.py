"""Probe (not kept): DDPG deciding every 20 time units (each action held two v1 decisions)."""
import sys
from sb3_flocking.train_config import TrainConfig
from sb3_flocking.training import run_training
from dataclasses import replace
n, seed, interval = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
env_id = {25: "AESFlock-v1", 100: "AESFlock100-v1"}[n]
cfg = TrainConfig.for_env(env_id, seed=seed)
k = int(round(interval / 10.0))
cfg = replace(cfg, env=replace(cfg.env, decision_interval=interval), episode_steps=cfg.episode_steps // k)
print(cfg.env.decision_interval, cfg.episode_steps, cfg.total_steps, file=sys.stderr)
run_training(cfg, sys.argv[4], progress_bar=False)
