"""Shared gains that decide every 2 time units: more room for a controller, none for a reactive one.

    .venv/bin/python examples/v1_fast_decisions.py            # about 25 CPU-minutes, 2 cores
    .venv/bin/python examples/v1_fast_decisions.py --robots 100 --parts lookahead  # ~15
    .venv/bin/python examples/v1_fast_decisions.py --quick    # seconds, a smoke run in runs/

v1 decides every 10 time units. Does a shared-gains controller that decides five times as
often have room beyond the best constant gains, and can a reactive policy take it? Every
part runs the v1 physics (``AESFlock-v1``) with ``decision_interval=2`` on the 100 held-out
swarms (seeds 1,000,000-) for 1000 time units (500 decisions), flocked by v1's criterion,
beside the best constant gains on the same swarms at the same interval (a constant's
episode is the very one of the registered env; only its time to flock is read every 2
time units instead of 10). The parts (``--parts``):

- ``lookahead``: :class:`~sb3_flocking.envs.lookahead.Lookahead` choosing every decision
  (hold 1), each candidate scored over 5 and over 10 decisions (10 and 20 time units) on 2
  noise draws, the best constant gains after it in the branches.
- ``laws``: the feedback law of the swarm's order
  (:class:`~sb3_flocking.feedback.FeedbackLaw`) searched by CMA-ES at this interval (40
  generations of 12 on 30 training swarms, seeds 7,100,000-, from the best constant gains),
  and the same law with the rates of change of the polarisation and the strain over the
  last decision as two more inputs.
- ``distill``: the lookahead's choices in the first 60 decisions of 600 swarms (seeds
  5,000,000-; the last 60 swarms' states for validation) and every candidate's score; the
  paper's CNN regresses each candidate's advantage over the best constant gains, on the
  recipe's relative grid and on the grid turned into the mean heading's frame (the whole
  state up to the model's symmetries), and plays the candidate of the highest predicted
  advantage in those decisions. The validation states are scored again, exactly as they
  were, on other noise draws: how far the labels are the state's and not their draws'; and
  again on those draws with every robot moved by 1e-4, 1e-3 and 1e-2: how smooth a function
  of the state they are.
- ``ddpg``: the recipe's DDPG (``TrainConfig`` of the env, no imitation) at this interval,
  with a discount of 0.8 a decision (the lookahead's horizon, 10 time units), 30,000 steps
  of 150-decision episodes, the best of 6 judgements kept; judged by ``evaluate_model``.

Writes results/v1/fast_decisions_n<N>.json and docs/data/v1_fast_decisions_n<N>.md: the
rows of the parts run and, as they were, those of earlier runs of other parts, beside the
best constant gains and the middle of the box (run again each time). The actions are
float32, as an env receives them.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np

from sb3_flocking import FlockConfig
from sb3_flocking.atomic import atomic_write_text
from sb3_flocking.envs.actions import ACTION_HIGH, COLLECTIVE, MID_GAINS, sigmoid_gains
from sb3_flocking.envs.batch_rollout import RolloutResult, run_closed_loop, seeded_batch
from sb3_flocking.envs.core import SwarmBatch
from sb3_flocking.envs.episodes import wilson_interval
from sb3_flocking.envs.lookahead import Lookahead
from sb3_flocking.envs.registry import ENV_KWARGS
from sb3_flocking.feedback import FEATURES, FeedbackLaw, cma_search
from sb3_flocking.physics import order_features, relative_observation
from sb3_flocking.settings import EVAL
from sb3_flocking.cli.options import int_at_least
from v1_agents import HELD_OUT_EPISODES, IDS  # examples/ is on sys.path
from v1_baselines import best_constant
from v1_learnability_probe import FIT_THREADS

ROOT = Path(__file__).resolve().parents[1]
INTERVAL, EPISODE_TIME = 2.0, 1000.0
#: The lookahead's horizons (decisions: 10 and 20 time units) and noise draws; the
#: distillation's demonstrations are the first horizon's.
HORIZONS, SAMPLES = (5, 10), 2
HORIZON = HORIZONS[0]
LAW_SEEDS, LAW_SWARMS, GENERATIONS, POPSIZE = 7_100_000, 30, 40, 12
DEMO_SEED, DEMO_SWARMS, DEMO_DECISIONS, EPOCHS = 5_000_000, 600, 60, 40
#: The branch seeds of the validation states scored again on other noise draws; the moves
#: of every robot (in the units of the positions; the spacing is 0.2) and their seed.
RESCORE_SEED, MOVES, MOVE_SEED = 9_000_000, (1e-4, 1e-3, 1e-2), 0
DDPG_GAMMA, DDPG_STEPS, DDPG_EPISODE = 0.8, 30_000, 150
PARTS = ("lookahead", "laws", "distill", "ddpg")


def env_config(n: int) -> FlockConfig:
    return replace(FlockConfig(**ENV_KWARGS[IDS[n, "collective"]]),
                   action_mode=COLLECTIVE.name, decision_interval=INTERVAL)


def constant_policy(gains: np.ndarray):
    return lambda t, phi, *_: np.repeat(np.asarray(gains, np.float32)[None], len(phi), 0)


def logit_start(gains: np.ndarray, features: int) -> np.ndarray:
    """W of a law that starts at ``gains`` (its bias alone; the box's top as 0.99 of it)."""
    p = np.clip(gains / np.asarray(ACTION_HIGH), 0.01, 0.99)
    w = np.zeros((3, features))
    w[:, 0] = np.log(p / (1 - p))
    return w


class RateLaw:
    """The order law with two more inputs: the change of the polarisation (times 10) and of
    the capped strain over the last decision. ``rollout`` as :class:`FeedbackLaw`'s."""

    FEATURES = (*FEATURES, "polarisation rate", "strain rate")

    def __init__(self, weights: np.ndarray, env: dict | None = None) -> None:
        self.weights = np.reshape(weights, (3, len(self.FEATURES)))
        self.env = env

    def rollout(self, config: FlockConfig, seeds: list[int], steps: int) -> RolloutResult:
        prev: list[np.ndarray] = []

        def policy(t: int, phi: np.ndarray, strain: np.ndarray, psi: np.ndarray):
            f = order_features(phi, strain, psi)
            if t == 0:
                prev[:] = [f]
            rates = np.stack([10 * (f[:, 1] - prev[0][:, 1]), f[:, 2] - prev[0][:, 2]], 1)
            prev[:] = [f]
            return sigmoid_gains(np.hstack([f, rates]), self.weights).astype(np.float32)

        return run_closed_loop(config, policy, seeds, steps)

    def to_dict(self) -> dict:
        return {"features": list(self.FEATURES), "weights": self.weights.tolist()}


def row(name: str, t: np.ndarray, constant: np.ndarray, **extra) -> dict:
    t, constant = np.asarray(t, float), np.asarray(constant, float)
    ok = (t >= 0) & (constant >= 0)
    k = int((t >= 0).sum())
    return {"name": name, "flocked": k, "swarms": len(t),
            "interval": [float(x) for x in wilson_interval(k, len(t))],
            "time_to_flock": float(t[t >= 0].mean()) if k else None,
            "x_best_constant": float(t[ok].mean() / constant[ok].mean()) if ok.any() else None,
            "both": int(ok.sum()), **extra}


def lookahead_part(config, base, seeds, steps, constant, quick) -> list[dict]:
    rows = []
    for horizon in HORIZONS:
        controller = Lookahead(base=tuple(base), hold=1, horizon=horizon, samples=SAMPLES)
        t0 = time.process_time()
        run = controller.rollout(config, seeds, steps)
        rows.append(row(f"lookahead (25 candidates, chosen every decision, scored {horizon} "
                        f"decisions ahead on {SAMPLES} noise draws)", run.time_to_flock,
                        constant, cpu_s=time.process_time() - t0))
    return rows


def laws_part(config, base, seeds, steps, constant, quick) -> list[dict]:
    gens, swarms = (2, 3) if quick else (GENERATIONS, LAW_SWARMS)
    train = list(range(LAW_SEEDS, LAW_SEEDS + swarms))
    rows = []
    for name, make, width in (
            ("order law", lambda w, env=None: FeedbackLaw(w, env=env), len(FEATURES)),
            ("order law with the rates of order and strain", RateLaw, len(RateLaw.FEATURES))):
        t0 = time.process_time()
        res = cma_search(make, logit_start(base, width), config, train, gens, POPSIZE, 0,
                         steps, lambda line: print(line, file=sys.stderr, flush=True))
        law = res.law
        rows.append(row(f"{name} (CMA-ES, {gens} generations of {POPSIZE} on {swarms} "
                        "training swarms)", law.rollout(config, seeds, steps).time_to_flock,
                        constant, cpu_s=time.process_time() - t0,
                        law=law.to_dict()["weights"]))
    return rows


def heading_frame(batch: SwarmBatch) -> np.ndarray:
    """The recipe's relative grid (:func:`~sb3_flocking.physics.relative_observation`) of the
    swarms turned so that their mean heading points along x: (B, 3, rows, cols), the whole
    state up to the model's symmetries (the recipe's grid turns only the headings, so it
    does not show where they point in the frame of the positions)."""
    c = batch.config
    h = batch.headings.reshape(batch.n_swarms, -1)
    turn = np.exp(-1j * np.angle(np.exp(1j * h).sum(axis=1, keepdims=True)))
    turned = (batch.z.reshape(batch.n_swarms, -1) * turn).ravel()
    return relative_observation(turned, batch.headings, batch.n_swarms, c.rows, c.cols,
                                c.spacing, bound=np.sqrt(c.n_robots)).astype(np.float32)


#: The observations the CNN is fitted on: name -> the (B, 3, rows, cols) grid of a batch.
OBSERVATIONS = {"the recipe's relative grid": SwarmBatch.observation,
                "the grid in the mean heading's frame": heading_frame}


def _demos(args: tuple[int, list[int], int]) -> dict[str, np.ndarray]:
    """One worker's demonstrations: the lookahead's choices in the first decisions, each
    state as both observations and exactly (positions and headings)."""
    n, seeds, decisions = args
    controller = demo_controller(best_constant(n))[0]
    got: dict[str, list] = {"scores": [], "seed": [], "z": [], "h": [],
                            **{name: [] for name in OBSERVATIONS}}

    def record(t, batch, swarms, scores) -> None:
        for name, observe in OBSERVATIONS.items():
            got[name].append(observe(batch)[swarms])
        got["z"].append(batch.z.reshape(batch.n_swarms, -1)[swarms])
        got["h"].append(batch.headings.reshape(batch.n_swarms, -1)[swarms])
        got["scores"].append(scores)
        got["seed"].append(np.asarray(seeds)[swarms])

    controller.rollout(env_config(n), seeds, decisions, (0, decisions), record=record)
    return {k: np.concatenate(v) for k, v in got.items()}


def demo_controller(base: np.ndarray) -> tuple[Lookahead, np.ndarray, int]:
    """The lookahead whose choices are the demonstrations (scoring ``HORIZON`` decisions
    ahead), its candidates and the index among them of the best constant gains ``base``."""
    controller = Lookahead(base=tuple(base), hold=1, horizon=HORIZON, samples=SAMPLES)
    cands = np.asarray(controller.candidates)
    return controller, cands, int(np.flatnonzero((cands == base).all(axis=1))[0])


def advantage_net(space, candidates: int):
    """The paper's CNN and a head with one output per candidate."""
    from torch import nn

    from sb3_flocking.policies import FlockCNN

    return nn.Sequential(FlockCNN(space), nn.Linear(200, 256), nn.ReLU(), nn.Linear(256, 256),
                         nn.ReLU(), nn.Linear(256, candidates))


def predictor(net, scale: float):
    """obs -> (B, candidates) advantages of a fitted :func:`advantage_net` whose targets
    were divided by ``scale``; the network and the scale are its attributes."""
    import torch as th

    net.eval()

    def predict(o: np.ndarray) -> np.ndarray:
        with th.no_grad():
            return net(th.tensor(o, dtype=th.float32)).numpy() * scale

    predict.net, predict.scale = net, scale  # to save and reload the fit
    return predict


def regret(scores: np.ndarray, pick: np.ndarray | int) -> float:
    """The mean over states of the best candidate's score less that of the candidate
    ``pick`` (one per state, or the same for all)."""
    picked = np.broadcast_to(pick, (len(scores),))
    return float((scores.max(1) - scores[np.arange(len(scores)), picked]).mean())


def judged(pred: np.ndarray, adv: np.ndarray, scores: np.ndarray, ib: int) -> dict:
    """A fit's predictions ``pred`` on validation states of advantages ``adv`` and candidate
    scores ``scores``: the explained variance, the regret of its best candidate and that of
    the best constant gains (candidate ``ib``)."""
    return {"explained_variance_val": 1.0 - float(((pred - adv) ** 2).mean() / adv.var()),
            "regret_val": regret(scores, pred.argmax(1)), "regret_base_val": regret(scores, ib)}


def fit_advantages(obs: np.ndarray, adv: np.ndarray, train: np.ndarray, space, epochs: int,
                   augment=None):
    """The paper's CNN and a head regressing each candidate's advantage (in units of the
    training advantages' spread); a function obs -> (B, candidates) predictions, with the
    network and the spread as its attributes ``net`` and ``scale``.
    ``augment(batch, rng)``, if given, transforms each minibatch of observations (a symmetry
    of the labels) before the step."""
    import torch as th

    th.manual_seed(0)
    net = advantage_net(space, adv.shape[1])
    opt = th.optim.Adam(net.parameters(), 1e-3)
    scale = float(adv[train].std()) or 1.0
    x = th.tensor(obs, dtype=th.float32)
    q = th.tensor(adv / scale, dtype=th.float32)
    rng = np.random.default_rng(0)
    for epoch in range(epochs):
        perm = np.random.default_rng(epoch).permutation(train)
        for i in range(0, len(perm), 128):
            b = perm[i:i + 128]
            xb = x[b] if augment is None else th.as_tensor(augment(obs[b], rng))
            loss = ((net(xb) - q[b]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    return predictor(net, scale)


def play(config: FlockConfig, seeds: list[int], steps: int, base: np.ndarray,
         cands: np.ndarray, predict, decisions: int) -> np.ndarray:
    """Each swarm's time to flock (-1: never) when the candidate of the highest
    ``predict(batch)`` (B, candidates) is played in the first ``decisions`` decisions and in
    no flocked swarm, the best constant gains ``base`` otherwise."""
    B = len(seeds)
    batch, rngs = seeded_batch(config, seeds, track_shape=True)
    for t in range(steps):
        settled = np.array([c.time is not None for c in batch.clocks])
        gains = np.tile(base, (B, 1))
        if t < decisions:
            gains = cands[predict(batch).argmax(1)].copy()
        gains[settled] = base
        batch.step(batch.robot_gains(batch.check_action(gains, gains.shape)), rngs)
    return np.array([batch.time_to_flock(b) for b in range(B)], dtype=float)


def distill_part(config, base, seeds, steps, constant, quick, n: int, jobs: int) -> list[dict]:
    import gymnasium as gym

    import sb3_flocking  # noqa: F401  (registers the ids)

    swarms, decisions, epochs = (8, 4, 2) if quick else (DEMO_SWARMS, DEMO_DECISIONS, EPOCHS)
    t0 = time.time()
    demo_seeds = list(range(DEMO_SEED, DEMO_SEED + swarms))
    parts = [demo_seeds[i:i + 25] for i in range(0, swarms, 25)]
    with ProcessPoolExecutor(jobs) as pool:
        done = list(pool.map(_demos, [(n, p, decisions) for p in parts]))
    d = {k: np.concatenate([x[k] for x in done]) for k in done[0]}
    collect_s = time.time() - t0
    controller, cands, ib = demo_controller(base)
    val = d["seed"] >= DEMO_SEED + swarms - max(1, swarms // 10)
    # Validation states where the choice matters: a flocked swarm's candidates all score the
    # same (the reward is the criterion's, met whatever the gains for 10 time units).
    open_ = np.ptp(d["scores"], axis=1) > 0
    train, va = np.flatnonzero(~val), np.flatnonzero(val & open_)
    adv = d["scores"] - d["scores"][:, [ib]]
    # The labels' own noise: the validation states, exactly as they were, scored again on
    # other noise draws.
    states = SwarmBatch(config, n_swarms=len(va), track_shape=True)
    states.load_states(d["z"][va].ravel(), d["h"][va].ravel())
    s2 = controller.scores(states, np.arange(len(va)), 0,
                           list(range(RESCORE_SEED, RESCORE_SEED + len(va))))
    a1, a2 = adv[va], s2 - s2[:, [ib]]
    labels = {"rescored_states": len(va),
              "advantage_reliability": float(np.corrcoef(a1.ravel(), a2.ravel())[0, 1]),
              "choice_advantage_own_draws": float(a1.max(1).mean()),
              "choice_advantage_other_draws": float(a2[np.arange(len(va)),
                                                       a1.argmax(1)].mean()),
              "moved": {}}
    # How far the labels are a smooth function of the state: each robot moved (Gaussian per
    # coordinate), scored on the same draws as the second scoring.
    rng = np.random.default_rng(MOVE_SEED)
    for move in MOVES:
        z = d["z"][va]
        z = z + move * (rng.standard_normal(z.shape) + 1j * rng.standard_normal(z.shape))
        states.load_states(z.ravel(), d["h"][va].ravel())
        s3 = controller.scores(states, np.arange(len(va)), 0,
                               list(range(RESCORE_SEED, RESCORE_SEED + len(va))))
        a3 = s3 - s3[:, [ib]]
        labels["moved"][f"{move:g}"] = {
            "advantage_correlation": float(np.corrcoef(a2.ravel(), a3.ravel())[0, 1]),
            "choice_advantage": float(a3[np.arange(len(va)), a1.argmax(1)].mean()),
            "best_advantage": float(a3.max(1).mean())}
    space = gym.make(IDS[n, "collective"]).observation_space
    rows = []
    for name, observe in OBSERVATIONS.items():
        predict = fit_advantages(d[name], adv, train, space, epochs)
        fit = judged(predict(d[name][va]), a1, d["scores"][va], ib)
        times = play(config, seeds, steps, base, cands,
                     lambda batch: predict(observe(batch)), decisions)
        rows.append(row(f"the paper's CNN on {name}, regressing the candidates' advantages "
                        f"on {len(train):,} of the lookahead's states, its best played in "
                        f"decisions 0-{decisions - 1}", times, constant,
                        **fit, states=len(d["scores"]),
                        collect_wall_s=collect_s, **labels))
    return rows


def ddpg_part(config, base, seeds, steps, constant, quick, out: Path) -> list[dict]:
    from sb3_flocking.evaluation import evaluate_model
    from sb3_flocking.modelspec import load_flock_model
    from sb3_flocking.train_config import TrainConfig
    from sb3_flocking.training import load_run_config, run_training

    total = 600 if quick else DDPG_STEPS
    cfg = TrainConfig(env=config, total_steps=total, gamma=DDPG_GAMMA,
                      episode_steps=30 if quick else DDPG_EPISODE, imitation=False,
                      select_every=total // 6, checkpoint_every=0,
                      learning_starts=100 if quick else 1000)
    cpu = None
    if (out / "best_model.zip").is_file():
        if load_run_config(out) != cfg:
            raise SystemExit(f"{out} holds a run of other settings than this part's: move it "
                             "away to train this part's run")
        print(f"{out} has a finished run of this part's settings: judging it", file=sys.stderr)
    else:
        t0 = time.process_time()
        run_training(cfg, out, progress_bar=False)
        cpu = time.process_time() - t0
    model = load_flock_model(out / "best_model.zip")
    ev = evaluate_model(model, episodes=len(seeds), seed=seeds[0], episode_steps=steps,
                        baseline=False)
    times = np.array([e.time_to_flock for e in ev.policy], dtype=float)
    return [row(f"DDPG, the recipe without imitation, discount {DDPG_GAMMA} a decision, "
                f"{total:,} steps (the best of 6 judgements)", times, constant,
                train_cpu_s=cpu)]


def table(n: int, rows: list[dict], steps: int) -> str:
    lines = [f"{IDS[n, 'collective']}'s physics deciding every {INTERVAL:g} time units "
             f"({steps} decisions, {steps * INTERVAL:g} time units), {rows[0]['swarms']} held-out "
             "swarms (seeds 1,000,000-); flocked with its 95 % interval; times in time units; "
             "x: mean time over the best constant gains' on the swarms both flocked (their "
             "number).", "",
             "| policy | flocked | mean time to flock | x best constant |", "|---|---|---|---|"]
    for r in rows:
        lo, hi = r["interval"]
        t = "-" if r["time_to_flock"] is None else f"{r['time_to_flock']:.0f}"
        x = "-" if r["x_best_constant"] is None else f"{r['x_best_constant']:.2f} ({r['both']})"
        lines.append(f"| {r['name']} | {r['flocked']} of {r['swarms']} "
                     f"({lo:.0%}-{hi:.0%}) | {t} | {x} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, choices=(25, 100), default=25)
    ap.add_argument("--parts", nargs="*", choices=PARTS, default=list(PARTS),
                    help="the parts to run (default all; none: the table from the results)")
    ap.add_argument("--jobs", type=int_at_least(1), default=2,
                    help="processes collecting demonstrations")
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    import torch as th

    th.set_num_threads(FIT_THREADS)  # the committed fits' threads, on any machine
    n = args.robots
    config, base = env_config(n), best_constant(n)
    steps = round(EPISODE_TIME / INTERVAL)
    swarms, out_dir, data = HELD_OUT_EPISODES, ROOT / "results" / "v1", ROOT / "docs" / "data"
    if args.quick:
        swarms, steps = 3, 40
        out_dir = data = ROOT / "runs" / "v1_quick"
    out_dir.mkdir(parents=True, exist_ok=True)
    seeds = list(range(EVAL.seed, EVAL.seed + swarms))
    path = out_dir / f"fast_decisions_n{n}.json"
    old = json.loads(path.read_text()) if path.is_file() else {}
    constant = run_closed_loop(config, constant_policy(base), seeds, steps).time_to_flock
    result = {"env": IDS[n, "collective"], "decision_interval": INTERVAL, "seeds": seeds,
              "best_constant": base.tolist(),
              "best_constant_time_to_flock": constant.tolist(),
              "parts": old.get("parts", {})}
    for part in args.parts:
        common = (config, base, seeds, steps, constant, args.quick)
        if part == "lookahead":
            rows = lookahead_part(*common)
        elif part == "laws":
            rows = laws_part(*common)
        elif part == "distill":
            rows = distill_part(*common, n=n, jobs=args.jobs)
        else:
            rows = ddpg_part(*common, out=(out_dir if args.quick else ROOT / "runs")
                             / f"fast_decisions_ddpg_n{n}")
        result["parts"][part] = rows
        atomic_write_text(path, json.dumps(result, indent=1) + "\n")
        print(table(n, rows, steps), flush=True)
    middle = run_closed_loop(config, constant_policy(np.array(MID_GAINS)), seeds,
                             steps).time_to_flock
    # The same constant episodes in the registered env (a decision every 10 time units),
    # whose time to flock is read every 10 time units: the cost of the coarser reading.
    registered = replace(config, decision_interval=FlockConfig(
        **ENV_KWARGS[IDS[n, "collective"]]).decision_interval)
    coarse = run_closed_loop(registered, constant_policy(base), seeds,
                             round(steps * INTERVAL / registered.decision_interval))
    result["best_constant_time_to_flock_registered"] = coarse.time_to_flock.tolist()
    rows = [row(f"best constant gains {tuple(round(float(v), 3) for v in base)}", constant,
                constant), row(f"middle of the box {MID_GAINS}", middle, constant)]
    result["baseline_rows"] = rows
    atomic_write_text(path, json.dumps(result, indent=1) + "\n")
    rows += [r for p in PARTS for r in result["parts"].get(p, [])]
    text = table(n, rows, steps)
    atomic_write_text(data / f"v1_fast_decisions_n{n}.md", text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
