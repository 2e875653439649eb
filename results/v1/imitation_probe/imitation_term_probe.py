"""Does DDPG keep the cloned local law when its actor also imitates the law? A probe (not a
package feature), run from the repository root:

    .venv/bin/python results/v1/imitation_probe/imitation_term_probe.py W   # W: 1, 10
    .venv/bin/python results/v1/imitation_probe/imitation_term_probe.py 10 100   # N = 100
    .venv/bin/python results/v1/imitation_probe/imitation_term_probe.py 10 25 1  # DDPG seed 1

From ``cloned.zip`` (``imitation_probe.py``: the recipe's individual agent, its actor cloned
from the local law), 30,000 env steps of the recipe's DDPG in which every actor step also
descends W times the imitation loss (the mean squared distance of the actor's scaled
actions to the law's) on a minibatch of 64 of the 6,000 observations of the law's episodes
that cloned it: the actor's loss is DDPG's plus W times that, as TD3+BC's (Fujimoto & Gu,
2021) with a fixed weight. A step pre-hook of the actor's optimiser adds the imitation
gradient. The start is judged too (step 0), then every 5,000 steps on the 50 validation
swarms (``SelectBest``); the best is judged on the 100 held-out swarms.
Writes results/v1/imitation_probe/term_w<W>.json and term_w<W>_selection.csv.

Superseded by the package's option, ``--imitation-law`` (:mod:`sb3_flocking.imitation`),
whose committed runs are results/agents/*_imitation_*; kept as it ran.
"""
import json, subprocess, sys, time
from pathlib import Path
import numpy as np, torch as th
import gymnasium as gym
import sb3_flocking  # noqa: F401
from sb3_flocking.ddpg import DDPG
from sb3_flocking.local_feedback import LocalFeedbackLaw
from sb3_flocking.selection import SelectBest

ROOT = Path(__file__).resolve().parents[3]
OUT = Path(__file__).resolve().parent
w = float(sys.argv[1])
N = int(sys.argv[2]) if len(sys.argv) > 2 else 25
ENV = {25: "AESFlockIndividual-v1", 100: "AESFlock100Individual-v1"}[N]
SEED = int(sys.argv[3]) if len(sys.argv) > 3 else 0  # DDPG's: its noise and minibatches
SUFFIX = ("" if N == 25 else f"_n{N}") + ("" if SEED == 0 else f"_s{SEED}")  # seed 0: as ran
th.manual_seed(SEED)
t0 = time.process_time()
law = LocalFeedbackLaw.from_dict(json.loads((ROOT / "results/v1/local_law.json").read_text())["law"])
env = gym.make(ENV)
recipe = sb3_flocking.ddpg.paper_ddpg(ENV, seed=SEED)
model = DDPG.load(OUT / ("cloned.zip" if N == 25 else f"cloned_n{N}.zip"), env=recipe.get_env())
if SEED:
    model.set_random_seed(SEED)  # seed 0's runs ran without this call
model.action_noise = recipe.action_noise  # a small model file keeps no noise: the recipe's
obs_l, act_l = [], []
for s in range(8_000_000, 8_000_300):  # the observations that cloned it
    obs, _ = env.reset(seed=s)
    for t in range(20):
        a = law.act(env)
        obs_l.append(obs); act_l.append(model.policy.scale_action(a))
        obs, r, term, trunc, _ = env.step(a)
        if term or trunc:
            break
X = th.tensor(np.array(obs_l), dtype=th.float32); Y = th.tensor(np.array(act_l), dtype=th.float32)
gen = th.Generator().manual_seed(1 + SEED)


def imitate(opt, args, kwargs):
    b = th.randint(0, len(X), (64,), generator=gen)
    params = [p for g in opt.param_groups for p in g["params"]]
    loss = w * ((model.actor(X[b]) - Y[b]) ** 2).mean()
    grads = th.autograd.grad(loss, params, allow_unused=True)
    for p, g in zip(params, grads):
        if g is not None:
            p.grad = g if p.grad is None else p.grad + g


class SelectFromStart(SelectBest):
    """SelectBest that judges the start as well."""

    def _on_training_start(self) -> None:
        super()._on_training_start()
        self.judge()


model.actor.optimizer.register_step_pre_hook(imitate)
run = ROOT / "runs" / f"imitation_term_w{sys.argv[1]}{SUFFIX}"
run.mkdir(parents=True, exist_ok=True)
select = SelectFromStart(5_000, 50, run)
model.learn(30_000, callback=select, reset_num_timesteps=True)


def evaluate(path):
    cmd = [str(Path(sys.executable).parent / "sb3-flocking"), "evaluate", str(path), "--seed",
           "1000000", "--episodes", "100", "--json"]
    ev = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
    t = np.array([e["time_to_flock"] for e in ev["episodes"]["policy"]], float)
    return {"flocked": int((t >= 0).sum()),
            "time_to_flock": float(t[t >= 0].mean()) if (t >= 0).any() else None}


res = {"weight": w, "noise": repr(model.action_noise), "held_out": evaluate(run / "best_model.zip"),
       "cpu_s": round(time.process_time() - t0, 1)}
(OUT / f"term_w{sys.argv[1]}{SUFFIX}.json").write_text(json.dumps(res, indent=1) + "\n")
(OUT / f"term_w{sys.argv[1]}{SUFFIX}_selection.csv").write_text((run / "selection.csv").read_text())
print(res)
