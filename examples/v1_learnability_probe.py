"""Can a reactive policy learn what the lookahead does? Chaos, sensitivity and distillation.

    .venv/bin/python examples/v1_learnability_probe.py --robots 25            # about 6 CPU-minutes
    .venv/bin/python examples/v1_learnability_probe.py --robots 100           # about 12
    .venv/bin/python examples/v1_learnability_probe.py --robots 25 --distill  # about 25, 2 cores
    .venv/bin/python examples/v1_learnability_probe.py --robots 25 --figure   # seconds: the
        # figure and docs/data/v1_divergence_n<N>.md
    .venv/bin/python examples/v1_learnability_probe.py --quick                # seconds, in runs/

The lookahead (:class:`~sb3_flocking.envs.lookahead.Lookahead`) flocks v1's swarms in two
thirds of the best constant gains' time, most of it from its first three choices
(docs/v1_agents.md, "How fast can a policy flock a swarm?"). A network (DDPG's actor, or any
policy that maps the observation to gains without simulating) gets that speed only if the
value of those choices is a function of the state that it can learn. Three measurements:

1. **Chaos.** The best constant gains and the same gains with one gain moved by one float64
   ulp (about 3.5e-18 for alpha), on the 100 held-out swarms: how many swarms flock at
   another time, and by how much.
2. **Sensitivity.** States that the best constant gains pass through (decisions 0 and 10 of
   swarms from seeds ``STATE_SEED``-, apart from every other set), each scored by the
   lookahead (:meth:`Lookahead.scores`: every candidate held 2 decisions, then the best
   constant gains, 20 decisions ahead, on 4 noise draws), then perturbed and scored again on
   the same noise draws. "Kept" is the share of the original choice's gain over the best
   constant gains that it still has in the perturbed state (1: the choice is as good there,
   0: no better than the best constant gains). Two controls: the whole swarm turned rigidly
   (the physics has that symmetry: kept 1 exactly), and the same state on other noise draws
   (how far the scores themselves are reproducible).
3. **Distillation** (``--distill``). The lookahead's choices at decisions 0, 2 and 4 on
   ``DEMO_SWARMS`` swarms (seeds ``DEMO_SEED``-), the observation of v1 (the recipe's
   ``relative`` grid) and every candidate's score saved; the paper's CNN
   (:class:`~sb3_flocking.policies.FlockCNN`) with a head of 200 is fitted to them, a tenth
   of the swarms held out, three ways: to classify the choice, to regress the centred
   scores (its choice: the highest), and as DDPG's actor would be warm-started, to regress
   the chosen triple through a tanh. Each net then plays its choices at decisions 0, 2, 4
   (then the best constant gains) on the 100 held-out swarms of the agents, beside the
   lookahead restricted the same way (``results/v1/lookahead_n25_d0-6.json``).

``--figure`` draws what the sensitivity means for one swarm: each of the first
``FIGURE_SWARMS`` held-out swarms and its twin, every robot moved by ``FIGURE_MOVE`` at the
start, under the best constant gains and the very same noise; the pair whose times differ
most, as frame strips with both polarisations.

Writes docs/data/v1_learnability_n<N>.md, with ``--distill`` docs/data/v1_distill_n25.md and
results/v1/distill_n25.json, with ``--figure`` docs/figures/v1_chaos_n<N>.png.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np

from sb3_flocking import FlockConfig
from sb3_flocking.criterion import CRITERION
from sb3_flocking.envs.actions import ACTION_HIGH, COLLECTIVE
from sb3_flocking.envs.batch_rollout import run_constant_gains, seeded_batch
from sb3_flocking.envs.core import SwarmBatch
from sb3_flocking.envs.lookahead import DEFAULT_CANDIDATES, Lookahead
from sb3_flocking.envs.registry import ENV_KWARGS, EPISODE_STEPS
from sb3_flocking.cli.options import int_at_least
from v1_agents import HELD_OUT_EPISODES, HELD_OUT_SEED, IDS  # examples/ is on sys.path
from v1_baselines import best_constant

ROOT = Path(__file__).resolve().parents[1]
ENV_OF = {n: IDS[n, "collective"] for n in (25, 100)}
STATE_SEED, DEMO_SEED = 6_000_000, 5_000_000
STATES = {25: 100, 100: 40}  # states scored per decision (N = 100 costs four times more)
STATE_DECISIONS = (0, 10)
DEMO_SWARMS, DEMO_WINDOW = 2000, (0, 6)
#: (name, what, size): the perturbations of the sensitivity table.
PERTURBATIONS = (
    ("the swarm turned rigidly (control)", "rigid", 0.1),
    ("other noise draws (control)", "noise", 0.0),
    ("each heading, Gaussian", "heading", 0.001),
    ("each heading, Gaussian", "heading", 0.01),
    ("each heading, Gaussian", "heading", 0.1),
    ("every heading turned alike (the relative grid does not see it)", "turn", 0.01),
    ("each position, Gaussian per coordinate", "position", 0.001),
    ("each position, Gaussian per coordinate", "position", 0.01),
)
EPOCHS, BATCH, LR = 60, 64, 1e-3
#: torch's threads for the fits, whose bits depend on them: the default of the 2-core machine
#: that made the committed ones, held on any machine.
FIT_THREADS = 2
#: The figure of ``--figure``: the held-out swarms it picks from, the move of every robot
#: and the frames of each strip.
FIGURE_SWARMS, FIGURE_MOVE, FIGURE_FRAMES, FRAME_SIZE = 20, 0.001, 6, 200


def env_config(n: int) -> FlockConfig:
    return replace(FlockConfig(**ENV_KWARGS[ENV_OF[n]]), action_mode=COLLECTIVE.name)


def chaos(config: FlockConfig, base: np.ndarray, seeds: list[int], steps: int) -> str:
    """Times to flock of the base gains and of each gain moved by one ulp, up and down."""
    gains, names = [base], ["the best constant gains"]
    for i, g in enumerate("k beta alpha".split()):
        for direction, sign in (("up", np.inf), ("down", -np.inf)):
            moved = base.copy()
            moved[i] = np.nextafter(base[i], sign)
            gains.append(moved)
            names.append(f"{g} one ulp {direction} ({moved[i] - base[i]:+.1e})")
    t = run_constant_gains(config, np.array(gains), seeds, steps).time_to_flock.astype(float)
    lines = ["| gains | flocked | mean time to flock | swarms at another time | largest change |",
             "|---|---|---|---|---|"]
    for name, row in zip(names, t):
        moved = np.flatnonzero(row != t[0])
        never = steps * config.time_per_step  # an episode that does not flock: its length
        big = np.abs(np.where(row < 0, never, row) - np.where(t[0] < 0, never, t[0]))
        lines.append(f"| {name} | {(row >= 0).sum()} | {row[row >= 0].mean():.1f} | "
                     f"{len(moved)} | {big.max():.0f} |")
    return "\n".join(lines) + "\n"


def states_at(config: FlockConfig, base: np.ndarray, seeds: list[int], t: int
              ) -> tuple[np.ndarray, np.ndarray]:
    """Every robot's position and heading after t decisions of the base gains, (B, n) each."""
    batch, rngs = seeded_batch(config, seeds, track_shape=True)
    g = np.tile(base, (len(seeds), 1))
    for _ in range(t):
        batch.step(batch.robot_gains(g), rngs)
    return batch.z.reshape(len(seeds), -1).copy(), batch.headings.reshape(len(seeds), -1).copy()


def perturb(z: np.ndarray, h: np.ndarray, what: str, size: float,
            rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """States (B, n) moved as a row of PERTURBATIONS says (``"noise"``: unchanged)."""
    if what == "rigid":
        c = z.mean(axis=1, keepdims=True)
        z, h = c + (z - c) * np.exp(1j * size), h + size
    elif what == "heading":
        h = h + rng.normal(0.0, size, h.shape)
    elif what == "turn":
        h = h + size
    elif what == "position":
        z = z + size * (rng.normal(size=z.shape) + 1j * rng.normal(size=z.shape))
    return z, np.angle(np.exp(1j * h))


def scored(controller: Lookahead, config: FlockConfig, z: np.ndarray, h: np.ndarray,
           seeds: list[int], t: int) -> np.ndarray:
    batch = SwarmBatch(config, n_swarms=len(z), track_shape=True)
    batch.load_states(z.ravel(), h.ravel())
    return controller.scores(batch, np.arange(len(z)), t, seeds)


def sensitivity(controller: Lookahead, config: FlockConfig, base: np.ndarray, n_states: int,
                progress: bool = True) -> str:
    cands = np.asarray(controller.candidates)
    ib = int(np.flatnonzero((cands == base).all(axis=1))[0])
    seeds = list(range(STATE_SEED, STATE_SEED + n_states))
    r = np.arange(n_states)
    lines = ["| decision | perturbation | size | score correlation | same choice | kept |",
             "|---|---|---|---|---|---|"]
    for t in STATE_DECISIONS:
        z, h = states_at(config, base, seeds, t)
        s1 = scored(controller, config, z, h, seeds, t)
        a1 = s1.argmax(axis=1)
        rng = np.random.default_rng(0)
        for name, what, size in PERTURBATIONS:
            pz, ph = perturb(z, h, what, size, rng)
            # The same branch noise as s1, but for the control that changes only the noise.
            s2 = scored(controller, config, pz, ph, seeds, t + 100_000 * (what == "noise"))
            c1, c2 = s1 - s1.mean(1, keepdims=True), s2 - s2.mean(1, keepdims=True)
            room = (s2.max(axis=1) - s2[:, ib]).mean()
            kept = f"{(s2[r, a1] - s2[:, ib]).mean() / room:.2f}" if room > 0 else "-"
            corr = np.corrcoef(c1.ravel(), c2.ravel())[0, 1]
            lines.append(f"| {t} | {name} | {size:g} | {corr:.2f} "
                         f"| {(s2.argmax(axis=1) == a1).mean():.2f} | {kept} |")
            if progress:
                print(lines[-1], file=sys.stderr, flush=True)
    return "\n".join(lines) + "\n"


def twins(config: FlockConfig, base: np.ndarray, seed: int, move: float, steps: int,
          every: int | None = None) -> tuple[list[float], np.ndarray, list[list[np.ndarray]]]:
    """Swarm ``seed`` and its twin, every robot moved by ``move`` (Gaussian per coordinate,
    generator 0) at the start, under the base gains and the very same noise: both times to
    flock, both polarisations after every decision (2, steps), and with ``every`` a frame
    of each every ``every`` decisions."""
    from sb3_flocking.envs.rendering import FrameRenderer

    pair = [seeded_batch(config, [seed], track_shape=True) for _ in range(2)]
    z, h = pair[1][0].z.copy(), pair[1][0].headings.copy()
    z, h = perturb(z[None], h[None], "position", move, np.random.default_rng(0))
    pair[1][0].load_states(z.ravel(), h.ravel())
    renderer = FrameRenderer(FRAME_SIZE, config) if every else None
    frames: list[list[np.ndarray]] = [[], []]
    phi = np.zeros((2, steps))
    g = base[None]
    for t in range(steps):
        for i, (batch, rngs) in enumerate(pair):
            if renderer is not None and t % every == 0 and len(frames[i]) < FIGURE_FRAMES:
                frames[i].append(renderer.draw(batch.positions, batch.headings,
                                               batch.swarm_links(0)[0], batch.caption(0)))
            phi[i, t] = batch.step(batch.robot_gains(g), rngs).polarisation[0]
    return [float(b.time_to_flock(0)) for b, _ in pair], phi, frames


def chaos_figure(config: FlockConfig, base: np.ndarray, steps: int, path: Path) -> str:
    """Frames of the held-out swarm (of the first FIGURE_SWARMS) whose time moves most when
    every robot moves by FIGURE_MOVE, and of its twin, with both polarisations."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    seeds = range(HELD_OUT_SEED, HELD_OUT_SEED + FIGURE_SWARMS)
    never = steps * config.time_per_step
    gap = {s: abs(np.subtract(*[never if t < 0 else t for t in twins(config, base, s,
                                                                     FIGURE_MOVE, steps)[0]]))
           for s in seeds}
    seed = max(gap, key=gap.get)
    times, _, _ = twins(config, base, seed, FIGURE_MOVE, steps)
    last = max(never if t < 0 else t for t in times) / config.time_per_step
    every = max(1, int(math.ceil(last / (FIGURE_FRAMES - 1))))
    times, phi, frames = twins(config, base, seed, FIGURE_MOVE, steps, every)
    names = ["the swarm", f"every robot moved by {FIGURE_MOVE:g}"]
    fig = plt.figure(figsize=(1.6 * FIGURE_FRAMES, 1.6 * 2 + 2.2))
    grid = fig.add_gridspec(3, FIGURE_FRAMES, height_ratios=[1.0, 1.0, 1.1])
    for r, row in enumerate(frames):
        for c, frame in enumerate(row):
            ax = fig.add_subplot(grid[r, c])
            ax.imshow(frame)
            ax.set_xticks([])
            ax.set_yticks([])
            if c == 0:
                ax.set_ylabel(f"{names[r]}\nswarm {seed:,}", fontsize=8)
    ax = fig.add_subplot(grid[2, :])
    t = np.arange(1, steps + 1) * config.time_per_step
    for name, p, tf in zip(names, phi, times):
        ax.plot(t, p, label=f"{name}: " + ("never flocks" if tf < 0 else f"flocks at {tf:.0f}"))
    ax.axhline(CRITERION.polarisation, color="grey", lw=0.8)
    ax.set_xlim(0, min(never, (last + 10) * config.time_per_step))
    ax.set_xlabel("simulated time")
    ax.set_ylabel("polarisation")
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    moved = sum(v > 0 for v in gap.values())
    return (f"Swarm {seed:,} flocks at {times[0]:.0f} and its twin at {times[1]:.0f}; "
            f"{moved} of the first {FIGURE_SWARMS} held-out swarms flock at another time "
            f"when every robot is moved by {FIGURE_MOVE:g}.")


def divergence(config: FlockConfig, base: np.ndarray, seeds: list[int], move: float,
               steps: int) -> tuple[np.ndarray, np.ndarray]:
    """The swarms of ``seeds`` and their twins (every robot moved by ``move`` at the start, as
    :func:`twins`), under the base gains and the very same noise: the RMS difference of the
    twins' headings after every decision, (steps, B), and both times to flock, (2, B)."""
    pair = [seeded_batch(config, seeds, track_shape=True) for _ in range(2)]
    B = len(seeds)
    z, h = pair[1][0].z.reshape(B, -1), pair[1][0].headings.reshape(B, -1)
    z, h = perturb(z, h, "position", move, np.random.default_rng(0))
    pair[1][0].load_states(z.ravel(), h.ravel())
    g = np.tile(base, (B, 1))
    gap = np.zeros((steps, B))
    for t in range(steps):
        for batch, rngs in pair:
            batch.step(batch.robot_gains(g), rngs)
        d = np.angle(np.exp(1j * (pair[0][0].headings - pair[1][0].headings)))
        gap[t] = np.sqrt((d.reshape(B, -1) ** 2).mean(axis=1))
    return gap, np.array([[b.time_to_flock(i) for i in range(B)] for b, _ in pair], float)


def divergence_table(config: FlockConfig, base: np.ndarray, steps: int) -> str:
    """How fast twins part, for moves from 1e-3 to 1e-9 and at half the time step."""
    seeds = list(range(HELD_OUT_SEED, HELD_OUT_SEED + FIGURE_SWARMS))
    at = [t for t in (1, 5, 10, 20, 40) if t <= steps]
    lines = ["| time step | move | " + " | ".join(f"heading gap at t = {t * 10}" for t in at)
             + " | growth per 10 time units, t = 10-50 | swarms flocking at another time |",
             "|---|---|" + "---|" * (len(at) + 2)]
    for dt in (config.dt, config.dt / 2):
        c = replace(config, dt=dt)
        for move in (1e-3, 1e-6, 1e-9):
            gap, times = divergence(c, base, seeds, move, steps)
            geo = np.exp(np.log(np.maximum(gap, 1e-300)).mean(axis=1))  # geometric mean
            rate = (geo[min(4, steps - 1)] / geo[0]) ** (1 / max(1, min(4, steps - 1)))
            lines.append(f"| {dt:g} | {move:g} | " + " | ".join(f"{geo[t - 1]:.1e}" for t in at)
                         + f" | x{rate:.1f} | {(times[0] != times[1]).sum()} of {len(seeds)} |")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- distillation

def _demos(args: tuple[int, list[int], dict]) -> dict[str, np.ndarray]:
    """One worker's demonstrations: the lookahead's choices in DEMO_WINDOW on ``seeds``."""
    n, seeds, controller_args = args
    controller = Lookahead(**controller_args)
    got: dict[str, list] = {"obs": [], "scores": [], "seed": [], "t": []}

    def record(t: int, batch: SwarmBatch, swarms: np.ndarray, scores: np.ndarray) -> None:
        got["obs"].append(batch.observation()[swarms])
        got["scores"].append(scores)
        got["seed"].append(np.asarray(seeds)[swarms])
        got["t"].append(np.full(len(swarms), t))

    controller.rollout(env_config(n), seeds, DEMO_WINDOW[1], DEMO_WINDOW, record=record)
    return {k: np.concatenate(v) for k, v in got.items()}


def collect(n: int, controller: Lookahead, swarms: int, jobs: int) -> dict[str, np.ndarray]:
    kwargs = dict(base=controller.base, candidates=controller.candidates, hold=controller.hold,
                  horizon=controller.horizon, samples=controller.samples)
    seeds = list(range(DEMO_SEED, DEMO_SEED + swarms))
    parts = [seeds[i:i + 50] for i in range(0, swarms, 50)]
    with ProcessPoolExecutor(jobs) as pool:
        done = list(pool.map(_demos, [(n, p, kwargs) for p in parts]))
    return {k: np.concatenate([d[k] for d in done]) for k in done[0]}


def fit(kind: str, obs: np.ndarray, scores: np.ndarray, cands: np.ndarray, train: np.ndarray,
        space, epochs: int):
    """The CNN and head fitted to the demonstrations; a function obs -> (B, 3) gains."""
    import torch as th
    from torch import nn

    from sb3_flocking.policies import FlockCNN

    th.manual_seed(0)
    out = 3 if kind == "actor" else len(cands)
    net = nn.Sequential(FlockCNN(space), nn.Linear(200, 200), nn.ReLU(), nn.Linear(200, out))
    opt = th.optim.Adam(net.parameters(), LR)
    x = th.tensor(obs, dtype=th.float32)
    centred = scores - scores.mean(axis=1, keepdims=True)
    q = th.tensor(centred / centred.std(), dtype=th.float32)
    choice = th.tensor(scores.argmax(axis=1))
    high = th.tensor(ACTION_HIGH, dtype=th.float32)
    target = th.tensor(cands[scores.argmax(axis=1)], dtype=th.float32) / high * 2 - 1
    for epoch in range(epochs):
        perm = np.random.default_rng(epoch).permutation(train)
        for i in range(0, len(perm), BATCH):
            b = perm[i:i + BATCH]
            o = net(x[b])
            if kind == "imitate":
                loss = nn.functional.cross_entropy(o, choice[b])
            elif kind == "q":
                loss = ((o - q[b]) ** 2).mean()
            else:
                loss = ((th.tanh(o) - target[b]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    net.eval()

    def policy(o: np.ndarray) -> np.ndarray:
        with th.no_grad():
            y = net(th.tensor(o, dtype=th.float32))
        if kind == "actor":
            return ((th.tanh(y) + 1) / 2 * high).numpy().astype(np.float64)
        return cands[y.argmax(dim=1).numpy()]

    return policy


def play(config: FlockConfig, policy, base: np.ndarray, seeds: list[int], steps: int
         ) -> np.ndarray:
    """Each swarm's time to flock with ``policy``'s gains at the lookahead's choices in
    DEMO_WINDOW (held 2 decisions) and the base gains elsewhere, as ``Lookahead.rollout``."""
    B = len(seeds)
    batch, rngs = seeded_batch(config, seeds, track_shape=True)
    gains = np.tile(base, (B, 1))
    for t in range(steps):
        settled = np.array([batch.clocks[b].time is not None for b in range(B)])
        if t < DEMO_WINDOW[1] and t % 2 == 0:
            gains = np.clip(policy(batch.observation()), 0.0, ACTION_HIGH)
        if t >= DEMO_WINDOW[1]:
            gains = np.tile(base, (B, 1))
        gains[settled] = base
        batch.step(batch.robot_gains(batch.check_action(gains, gains.shape)), rngs)
    return np.array([batch.time_to_flock(b) for b in range(B)], dtype=float)


def distill(n: int, controller: Lookahead, base: np.ndarray, swarms: int, epochs: int,
            jobs: int, held_out: int, out_json: Path | None) -> str:
    import gymnasium as gym

    import sb3_flocking  # noqa: F401  (registers the ids)

    config, steps = env_config(n), EPISODE_STEPS[ENV_OF[n]]
    t0 = time.time()
    d = collect(n, controller, swarms, jobs)
    collect_s = time.time() - t0
    cands = np.asarray(controller.candidates)
    ib = int(np.flatnonzero((cands == base).all(axis=1))[0])
    val = d["seed"] >= DEMO_SEED + swarms - swarms // 10
    train, va = np.flatnonzero(~val), np.flatnonzero(val)
    space = gym.make(ENV_OF[n]).observation_space
    seeds = list(range(HELD_OUT_SEED, HELD_OUT_SEED + held_out))
    t_base = run_constant_gains(config, base[None], seeds, steps).time_to_flock[0].astype(float)
    reference = ROOT / "results" / "v1" / f"lookahead_n{n}_d0-6.json"
    rows = []

    def regret(choice: np.ndarray, idx: np.ndarray) -> float:
        s = d["scores"][idx]
        return float((s.max(axis=1) - s[np.arange(len(idx)), choice]).mean())

    def held(name: str, t: np.ndarray, tr: float | None, vr: float | None) -> None:
        ok = (t >= 0) & (t_base >= 0)
        rows.append({"name": name, "regret_train": tr, "regret_val": vr,
                     "flocked": int((t >= 0).sum()), "swarms": len(t),
                     "time_to_flock": float(t[t >= 0].mean()),
                     "x_best_constant": float(t[ok].mean() / t_base[ok].mean()),
                     "both": int(ok.sum())})

    every = lambda idx, k: np.full(len(idx), k)  # noqa: E731
    held("the best constant gains", t_base, regret(every(train, ib), train),
         regret(every(va, ib), va))
    if reference.is_file() and held_out == HELD_OUT_EPISODES:
        ref = json.loads(reference.read_text())
        held("the lookahead, choosing in decisions 0-5", np.array(ref["time_to_flock"], float),
             regret(d["scores"][train].argmax(1), train), regret(d["scores"][va].argmax(1), va))
    for kind, name in (("imitate", "the CNN classifying the lookahead's choice"),
                       ("q", "the CNN regressing the candidates' scores, its best played"),
                       ("actor", "the CNN regressing the chosen triple (an actor's warm start)")):
        policy = fit(kind, d["obs"], d["scores"], cands, train, space, epochs)

        def pick(idx: np.ndarray) -> np.ndarray:  # the candidate nearest the policy's gains
            g = policy(d["obs"][idx])
            return np.argmin((((g[:, None] - cands[None]) / ACTION_HIGH) ** 2).sum(-1), axis=1)

        held(name, play(config, policy, base, seeds, steps), regret(pick(train), train),
             regret(pick(va), va))
    rand = float((d["scores"].max(1) - d["scores"].mean(1))[va].mean())
    lines = [f"{ENV_OF[n]}: the lookahead's choices at decisions 0, 2 and 4 of {swarms:,} swarms "
             f"(seeds {DEMO_SEED:,}-; {len(train):,} training states, {len(va):,} validation "
             f"states of the last {swarms // 10} swarms), {epochs} epochs. Regret: the best "
             "candidate's score less the chosen one's (the actor's: the candidate nearest "
             "its gains), by the lookahead's scores (a choice at "
             f"random: {rand:.2f} on the validation states). Then each policy's choices at "
             f"decisions 0, 2, 4 and the best constant gains after, on the {held_out} held-out "
             "swarms (seeds 1,000,000-); x: mean time over the best constant gains' on the "
             "swarms both flocked.", "",
             "| policy | regret, training states | regret, validation states | flocked | "
             "mean time to flock | x best constant |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['name']} | {r['regret_train']:.2f} | {r['regret_val']:.2f} | "
                     f"{r['flocked']} | {r['time_to_flock']:.1f} | {r['x_best_constant']:.2f} "
                     f"({r['both']}) |")
    if out_json is not None:
        out_json.write_text(json.dumps({"rows": rows, "swarms": swarms, "epochs": epochs,
                                        "collect_wall_s": collect_s,
                                        "regret_random_val": rand}, indent=1) + "\n")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, choices=sorted(ENV_OF), default=25)
    ap.add_argument("--distill", action="store_true", help="part 3 (see the docstring)")
    ap.add_argument("--figure", action="store_true",
                    help="docs/figures/v1_chaos_n<N>.png (a swarm and its twin moved by 0.001) "
                         "and its table, docs/data/v1_divergence_n<N>.md")
    ap.add_argument("--jobs", type=int_at_least(1), default=2,
                    help="processes collecting demonstrations")
    ap.add_argument("--quick", action="store_true", help="a smoke run, in runs/")
    args = ap.parse_args(argv)
    import torch as th

    th.set_num_threads(FIT_THREADS)  # the committed fits' threads, on any machine
    n = args.robots
    config, steps, base = env_config(n), EPISODE_STEPS[ENV_OF[n]], best_constant(n)
    controller = Lookahead(base=tuple(base), candidates=DEFAULT_CANDIDATES)
    data, results = ROOT / "docs" / "data", ROOT / "results" / "v1"
    n_states, swarms, epochs, held_out = STATES[n], DEMO_SWARMS, EPOCHS, HELD_OUT_EPISODES
    if args.quick:
        data = results = ROOT / "runs" / "v1_quick"
        data.mkdir(parents=True, exist_ok=True)
        controller = Lookahead(base=tuple(base), candidates=DEFAULT_CANDIDATES[::6], horizon=3,
                               samples=2)
        n_states, swarms, epochs, held_out, steps = 3, 20, 1, 3, 20
    t0 = time.process_time()
    if args.figure:
        figures = ROOT / "docs" / "figures" if not args.quick else data
        print(chaos_figure(config, base, steps, figures / f"v1_chaos_n{n}.png"))
        table = (f"{ENV_OF[n]}: the first {FIGURE_SWARMS} held-out swarms and their twins, "
                 "every robot moved by the given amount at the start (Gaussian per "
                 "coordinate), under the best constant gains and the very same noise; the "
                 "twins' RMS heading difference in radians (geometric mean over the swarms) "
                 "after t time units, at v1's time step and at half of it.\n\n"
                 + divergence_table(config, base, steps))
        (data / f"v1_divergence_n{n}.md").write_text(table)
        print(table)
        return 0
    if args.distill:
        table = distill(n, controller, base, swarms, epochs, args.jobs, held_out,
                        results / f"distill_n{n}.json")
        (data / f"v1_distill_n{n}.md").write_text(table)
    else:
        seeds = list(range(HELD_OUT_SEED, HELD_OUT_SEED + held_out))
        table = (f"{ENV_OF[n]}. Chaos: the {held_out} held-out swarms (seeds "
                 f"{HELD_OUT_SEED:,}-) under constant gains.\n\n"
                 + chaos(config, base, seeds, steps) +
                 f"\nSensitivity: {n_states} states at each decision (seeds {STATE_SEED:,}-, the "
                 "best constant gains until then), scored by the lookahead.\n\n" +
                 sensitivity(controller, config, base, n_states))
        (data / f"v1_learnability_n{n}.md").write_text(table)
    print(table)
    print(f"{time.process_time() - t0:.0f} CPU-seconds in this process", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
