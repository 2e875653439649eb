"""Probe (not kept): a policy trained at a decision interval of K x 10 judged on v1 itself,
each action held K decisions; the 100 held-out swarms."""
import sys, json
from dataclasses import replace
import numpy as np
from sb3_flocking.modelspec import FlockModelSpec, load_flock_model
from sb3_flocking.evaluation import run_episodes
from sb3_flocking.envs.episodes import wilson_interval
model = load_flock_model(sys.argv[1])
spec = FlockModelSpec.from_model(model)
k = int(round(spec.config.decision_interval / 10.0))
v1 = replace(spec, config=replace(spec.config, decision_interval=10.0))
state = {"t": 0, "a": None}
def act(obs):
    if state["t"] % k == 0:
        state["a"] = model.predict(obs, deterministic=True)[0]
    state["t"] += 1
    return state["a"]
eps = run_episodes(act, v1, list(range(1_000_000, 1_000_100)), 100)
t = np.array([e.time_to_flock for e in eps], float)
lo, hi = wilson_interval(int((t >= 0).sum()), len(t))
print(json.dumps({"flocked": float((t >= 0).mean()), "ci": [lo, hi], "time": float(t[t >= 0].mean()), "times": t.tolist()}))
