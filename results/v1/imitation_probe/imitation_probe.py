"""Can the paper's individual actor (the CNN and the shared robot head) hold the local law,
and does DDPG keep it? A probe (not a package feature), run from the repository root:

    .venv/bin/python results/v1/imitation_probe/imitation_probe.py          # ~8 CPU-minutes
    .venv/bin/python results/v1/imitation_probe/imitation_probe.py 100      # N = 100, clone only

1. The recipe's agent, ``paper_ddpg("AESFlockIndividual-v1", seed=0)`` (the one-liner, the
   same agent as ``sb3-flocking train``).
2. Its actor fitted (behaviour cloning, MSE on the scaled actions) to the actions of the
   committed local feedback law (results/v1/local_law.json) on the observations of the law's
   own episodes: the first 20 decisions of 300 swarms (seeds 8,000,000-).
3. Judged on the 100 held-out swarms as every agent is (``sb3-flocking evaluate``): the
   cloned actor before any DDPG update (``cloned.zip``), then after 30,000 env steps of the
   recipe's DDPG from it, the actor target set to it, the best of 6 judgements on the 50
   validation swarms kept (``SelectBest``, as every run's).
Writes results/v1/imitation_probe/result.json and the two models' evaluation files.

Superseded by the package's option, ``--imitation-law`` (:mod:`sb3_flocking.imitation`),
whose committed runs are results/agents/*_imitation_*; kept as it ran.
"""
import json, subprocess, sys, time
from pathlib import Path
import numpy as np, torch as th
import gymnasium as gym
import sb3_flocking  # noqa: F401
from sb3_flocking.ddpg import paper_ddpg
from sb3_flocking.local_feedback import LocalFeedbackLaw
from sb3_flocking.runfiles import save_small_model
from sb3_flocking.selection import SelectBest

ROOT = Path(__file__).resolve().parents[3]
OUT = Path(__file__).resolve().parent
N = int(sys.argv[1]) if len(sys.argv) > 1 else 25
ENV = {25: "AESFlockIndividual-v1", 100: "AESFlock100Individual-v1"}[N]
SUFFIX = "" if N == 25 else f"_n{N}"  # the N = 25 files keep their names
th.manual_seed(0)
t0 = time.process_time()
law = LocalFeedbackLaw.from_dict(json.loads((ROOT / "results/v1/local_law.json").read_text())["law"])
model = paper_ddpg(ENV, seed=0)
env = gym.make(ENV)
obs_l, act_l = [], []
for s in range(8_000_000, 8_000_300):
    obs, _ = env.reset(seed=s)
    for t in range(20):
        a = law.act(env)
        obs_l.append(obs); act_l.append(model.policy.scale_action(a))
        obs, r, term, trunc, _ = env.step(a)
        if term or trunc:
            break
X = th.tensor(np.array(obs_l), dtype=th.float32); Y = th.tensor(np.array(act_l), dtype=th.float32)
opt = th.optim.Adam(model.actor.parameters(), 1e-3)
losses = []
for epoch in range(40):
    perm = th.randperm(len(X))
    for i in range(0, len(X), 64):
        b = perm[i:i + 64]
        loss = ((model.actor(X[b]) - Y[b]) ** 2).mean()
        opt.zero_grad(); loss.backward(); opt.step()
    losses.append(float(loss.detach()))
model.actor_target.load_state_dict(model.actor.state_dict())
save_small_model(model, OUT / f"cloned{SUFFIX}.zip")  # no replay buffer or optimiser state

def evaluate(path):
    cmd = [str(Path(sys.executable).parent / "sb3-flocking"), "evaluate", str(path), "--seed",
           "1000000", "--episodes", "100", "--json"]
    ev = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
    t = np.array([e["time_to_flock"] for e in ev["episodes"]["policy"]], float)
    return ev, {"flocked": int((t >= 0).sum()), "time_to_flock": float(t[t >= 0].mean()) if (t >= 0).any() else None}

ev, cloned = evaluate(OUT / f"cloned{SUFFIX}.zip")
(OUT / f"cloned{SUFFIX}_evaluation.json").write_text(json.dumps(ev) + "\n")
print("cloned", cloned, flush=True)
if N != 25:  # the clone only: imitation_term_probe.py continues from it
    (OUT / f"result{SUFFIX}.json").write_text(json.dumps({
        "states": len(X), "bc_final_loss": losses[-1], "cloned": cloned,
        "cpu_s": round(time.process_time() - t0, 1)}, indent=1) + "\n")
    sys.exit(0)
run = ROOT / "runs" / "imitation_probe"
run.mkdir(parents=True, exist_ok=True)
model.learn(30_000, callback=SelectBest(5_000, 50, run))
ev, tuned = evaluate(run / "best_model.zip")
(OUT / "tuned_evaluation.json").write_text(json.dumps(ev) + "\n")
(OUT / "tuned_selection.csv").write_text((run / "selection.csv").read_text())
print("tuned", tuned, flush=True)
(OUT / "result.json").write_text(json.dumps({
    "states": len(X), "bc_final_loss": losses[-1], "cloned": cloned, "tuned": tuned,
    "cpu_s": round(time.process_time() - t0, 1)}, indent=1) + "\n")
