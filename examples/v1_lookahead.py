"""Is there room for a closed-loop policy beyond the best constant gains? A lookahead controller.

    .venv/bin/python examples/v1_lookahead.py --robots 25     # about 3 CPU-minutes
    .venv/bin/python examples/v1_lookahead.py --robots 100    # about 15 CPU-minutes
    .venv/bin/python examples/v1_lookahead.py --robots 25 --decisions 0 6    # the start only
    .venv/bin/python examples/v1_lookahead.py --robots 25 --anatomy  # seconds, from the run's file
    .venv/bin/python examples/v1_lookahead.py --quick         # seconds, a smoke run in runs/

The oracles of ``examples/v1_speed_limit.py`` know each swarm's future noise; no policy does.
This controller (:class:`sb3_flocking.envs.lookahead.Lookahead`) does not: it is a policy
that sees the whole state (every robot's position and heading) and owns the model, but not
the noise to come. Every ``HOLD`` decisions it tries each candidate triple of
``CANDIDATES`` (and the best constant gains) on copies of the swarm
(:meth:`SwarmBatch.load_states`): the candidate for ``HOLD`` decisions, then the best
constant gains up to ``HORIZON`` decisions, on ``SAMPLES`` fresh noise draws that every
candidate shares (common random numbers). It plays the candidate with the highest mean
flocking reward over the horizon (the reward of v1, whose return ranks constant gains as
their time to flock does: Spearman 0.95). This is one step of policy improvement over the
best constant gains (a rollout algorithm, Bertsekas 1997): were its estimates exact it
would flock at least as well as they do.

It runs on the held-out swarms that the agents and the baselines are judged on (seeds
1,000,000-...), in v1's registered episodes, beside the best constant gains of
``examples/v1_baselines.py`` on the same swarms. Writes
results/v1/lookahead_n<N>[_d<LO>-<HI>].json, docs/data/v1_lookahead_n<N>[_d<LO>-<HI>].md
and docs/data/v1_alpha_landscape_n<N>.md; ``--anatomy`` docs/data/v1_lookahead_anatomy_n<N>.md
and docs/figures/v1_lookahead_n<N>.png.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from sb3_flocking import FlockConfig
from sb3_flocking.criterion import CRITERION, Order
from sb3_flocking.envs.actions import COLLECTIVE
from sb3_flocking.envs.batch_rollout import run_constant_gains, seeded_batch
from sb3_flocking.envs.episodes import spearman
from sb3_flocking.envs.lookahead import DEFAULT_CANDIDATES, Lookahead
from sb3_flocking.envs.rendering import FrameRenderer
from sb3_flocking.envs.registry import ENV_KWARGS, EPISODE_STEPS
from sb3_flocking.settings import EVAL
from sb3_flocking.cli.options import int_at_least
from v1_agents import IDS  # examples/ is on sys.path
from v1_baselines import best_constant

ROOT = Path(__file__).resolve().parents[1]
ENV_OF = {n: IDS[n, "collective"] for n in (25, 100)}
CANDIDATES = np.array(DEFAULT_CANDIDATES)
HOLD = 2  # decisions a choice is held (and the controller's decision interval)
HORIZON = 20  # decisions looked ahead: 200 time units
SAMPLES = 4  # noise draws per candidate
SWARMS = 100
#: The alpha grid (first, last, points) and the swarms of the landscape table.
LANDSCAPE_ALPHA = (0.02, 0.05, 16)
LANDSCAPE_SWARMS = 6
#: The criterion's conditions, in CRITERION.terms' order.
CONDITIONS = ("polarisation", "strain", "sheet area", "cell area", "nearest neighbour", "speed")
#: The figure of ``--anatomy``: STRIP_FRAMES frames of one swarm, every STRIP_EVERY decisions.
STRIP_FRAMES, STRIP_EVERY, FRAME_SIZE = 6, 3, 200


def alpha_landscape(config: FlockConfig, base: np.ndarray, seeds: list[int], steps: int) -> str:
    """A table of the time to flock of each swarm at constant (k, beta) of ``base`` and alpha
    on a fine grid around it (-: not flocked in the episode)."""
    alphas = np.round(np.linspace(*LANDSCAPE_ALPHA), 4)
    gains = np.array([[base[0], base[1], a] for a in alphas])
    t = run_constant_gains(config, gains, seeds, steps).time_to_flock
    lines = ["| swarm | " + " | ".join(f"{a:g}" for a in alphas) + " |",
             "|---" * (len(alphas) + 1) + "|"]
    for s, row in zip(seeds, t.T):
        lines.append(f"| {s:,} | " + " | ".join("-" if v < 0 else f"{v:.0f}" for v in row) + " |")
    return "\n".join(lines) + "\n"


def replay(config: FlockConfig, seeds: list[int], trace: np.ndarray,
           frames: tuple[int, int] | None = None) -> tuple[np.ndarray, list, list]:
    """Each condition's fraction of its threshold after every decision of the episodes that
    play ``trace`` (B, steps, 3) open loop, (steps, conditions, B), the times to flock, and
    with ``frames`` = (swarm, every) a frame of that swarm every ``every`` decisions."""
    B, steps = trace.shape[:2]
    renderer = FrameRenderer(FRAME_SIZE, config) if frames else None
    pictures = []
    batch, rngs = seeded_batch(config, seeds, track_shape=True)
    terms = []
    for t in range(steps):
        if renderer is not None and t % frames[1] == 0 and len(pictures) < STRIP_FRAMES:
            b, n = frames[0], config.n_robots
            pictures.append(renderer.draw(batch.positions[b * n:(b + 1) * n],
                                          batch.headings[b * n:(b + 1) * n],
                                          batch.swarm_links(b)[0], batch.caption(b)))
        g = trace[:, t]
        m = batch.step(batch.robot_gains(batch.check_action(g, g.shape)), rngs)
        order = Order(m.polarisation, m.mean_strain, m.sheet_area, m.min_cell_area,
                      m.nearest_neighbour, m.speed)
        with np.errstate(divide="ignore", invalid="ignore"):
            terms.append(np.array(CRITERION.terms(order, shape=True)))
    return np.array(terms), [batch.time_to_flock(b) for b in range(B)], pictures


def anatomy(config: FlockConfig, result: dict, base: np.ndarray, figure: Path) -> str:
    """The table of ``--anatomy`` for a saved run (see the module docstring), and the figure:
    frames under both controllers of the swarm whose time the lookahead cuts by the median
    amount, and the polarisation."""
    seeds, look = result["seeds"], np.array(result["gains"])
    t_look = np.array(result["time_to_flock"], dtype=float)
    t_base = np.array(result["best_constant_time_to_flock"], dtype=float)
    both = np.flatnonzero((t_look >= 0) & (t_base >= 0))
    cut = t_base[both] - t_look[both]
    shown = int(both[np.argsort(cut, kind="stable")[len(both) // 2]]) if len(both) else 0
    steps = look.shape[1]
    lines = ["| policy | " + " | ".join(f"{c}: first met (decision)" for c in CONDITIONS)
             + " |", "|---" * (len(CONDITIONS) + 1) + "|"]
    strips, curves = {}, {}
    for name, trace, times in (
            ("best constant gains", np.broadcast_to(base, look.shape),
             result["best_constant_time_to_flock"]),
            ("lookahead", look, result["time_to_flock"])):
        terms, replayed, strips[name] = replay(config, seeds, trace, (shown, STRIP_EVERY))
        curves[name] = terms[:, 0] * CRITERION.polarisation  # from its fraction of 0.95
        if [float(t) for t in replayed] != [float(t) for t in times]:
            raise RuntimeError(f"the replay of {name} does not give the run's times")
        met = terms >= 1.0
        first = np.where(met.any(axis=0), met.argmax(axis=0), steps) + 1  # decisions from 1
        lines.append(f"| {name} | " + " | ".join(f"{v:.1f}" for v in first.mean(axis=1)) + " |")
    # The first choice against summaries of the start state (what a smooth policy could read).
    batch, _ = seeded_batch(config, seeds, track_shape=True)
    z = batch.z.reshape(len(seeds), -1)
    n = np.exp(1j * batch.headings.reshape(len(seeds), -1))
    summaries = {"polarisation": np.abs(n.mean(axis=1)),
                 "angular momentum": np.imag(np.conj(z - z.mean(axis=1, keepdims=True)) * n)
                 .mean(axis=1),
                 "mean heading mod 60 degrees": np.mod(np.degrees(np.angle(n.mean(axis=1))), 60)}
    lines += ["", "| the start state's | " + " | ".join(
        f"rank correlation with the {g} of decision 1" for g in ("k", "beta", "alpha"))
        + " |", "|---|---|---|---|"]
    for name, x in summaries.items():
        rho = [spearman(x, look[:, 0, g]) for g in range(3)]
        lines.append(f"| {name} | " + " | ".join(f"{r:+.2f}" for r in rho) + " |")
    _figure(config, seeds, shown, strips, curves, figure)
    return "\n".join(lines) + "\n"


def _figure(config: FlockConfig, seeds: list[int], shown: int, strips: dict, curves: dict,
            path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = max(len(v) for v in strips.values())
    fig = plt.figure(figsize=(1.6 * cols, 1.6 * len(strips) + 2.4))
    grid = fig.add_gridspec(len(strips) + 1, cols, height_ratios=[1.0] * len(strips) + [1.2])
    for r, (name, frames) in enumerate(strips.items()):
        for c, frame in enumerate(frames):
            ax = fig.add_subplot(grid[r, c])
            ax.imshow(frame)
            ax.set_xticks([])
            ax.set_yticks([])
            if c == 0:
                ax.set_ylabel(f"{name}\nswarm {seeds[shown]:,}", fontsize=8)
    ax = fig.add_subplot(grid[len(strips), :])
    t = np.arange(1, len(next(iter(curves.values()))) + 1) * config.time_per_step
    for name, phi in curves.items():
        ax.plot(t, phi.mean(axis=1), label=f"{name}, mean of {phi.shape[1]} swarms")
        ax.plot(t, phi[:, shown], ls=":", color=ax.lines[-1].get_color(),
                label=f"{name}, swarm {seeds[shown]:,}")
    ax.axhline(CRITERION.polarisation, color="grey", lw=0.8)
    ax.set_xlim(0, 300)
    ax.set_xlabel("simulated time")
    ax.set_ylabel("polarisation")
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, choices=sorted(ENV_OF), default=25)
    ap.add_argument("--swarms", type=int_at_least(1), default=SWARMS)
    ap.add_argument("--decisions", type=int, nargs=2, metavar=("LO", "HI"), default=None,
                    help="choose only in decisions [LO, HI) (default: all)")
    ap.add_argument("--anatomy", action="store_true",
                    help="replay the saved run of --robots (see the module docstring)")
    ap.add_argument("--quick", action="store_true",
                    help="a smoke run into runs/v1_quick: 2 swarms of 20 decisions (in place of "
                         "--swarms), few candidates")
    args = ap.parse_args(argv)
    env_id = ENV_OF[args.robots]
    config = replace(FlockConfig(**ENV_KWARGS[env_id]), action_mode=COLLECTIVE.name)
    steps = EPISODE_STEPS[env_id]
    swarms, horizon, samples, candidates = args.swarms, HORIZON, SAMPLES, CANDIDATES
    out_dir, data = ROOT / "results" / "v1", ROOT / "docs" / "data"
    if args.quick:
        swarms, horizon, samples, candidates, steps = 2, 3, 2, CANDIDATES[::6], 20
        out_dir = data = ROOT / "runs" / "v1_quick"
    out_dir.mkdir(parents=True, exist_ok=True)
    seeds = list(range(EVAL.seed, EVAL.seed + swarms))
    base = best_constant(args.robots)
    if args.anatomy:
        source = out_dir / f"lookahead_n{args.robots}.json"
        figures = ROOT / "docs" / "figures" if not args.quick else out_dir
        table = anatomy(config, json.loads(source.read_text()), base,
                        figures / f"v1_lookahead_n{args.robots}.png")
        (data / f"v1_lookahead_anatomy_n{args.robots}.md").write_text(table)
        print(table)
        return 0
    window = (0, steps) if args.decisions is None else tuple(args.decisions)
    if not 0 <= window[0] < window[1] <= steps or window[0] % HOLD:  # before any episode
        ap.error(f"--decisions LO HI needs 0 <= LO < HI <= {steps} (the episode's decisions) "
                 f"with LO a multiple of {HOLD}, got {window}")
    t0 = time.process_time()
    constant = run_constant_gains(config, base[None], seeds, steps).time_to_flock[0]
    controller = Lookahead(base=tuple(base), candidates=tuple(map(tuple, candidates)),
                           hold=HOLD, horizon=horizon, samples=samples)
    run = controller.rollout(config, seeds, steps, window, progress=lambda t, k: print(
        f"decision {t}: {k} of {swarms} flocked", file=sys.stderr, flush=True))
    result = {"time_to_flock": run.time_to_flock.tolist(), "gains": run.gains.tolist()}
    candidates = np.asarray(controller.candidates)
    cpu = time.process_time() - t0
    look = np.array(result["time_to_flock"])

    def row(name: str, t: np.ndarray) -> dict:
        ok = (t >= 0) & (constant >= 0)
        return {"name": name, "flocked": int((t >= 0).sum()), "swarms": swarms,
                "time_to_flock": float(t[t >= 0].mean()) if (t >= 0).any() else None,
                "x_best_constant": float(t[ok].mean() / constant[ok].mean()) if ok.any()
                else None, "both": int(ok.sum())}

    bc = tuple(round(float(v), 3) for v in base)
    where = ("" if args.decisions is None else
             f", choosing in decisions {window[0]}-{window[1] - 1} only")
    rows = [row(f"best constant gains {bc}", constant),
            row(f"lookahead ({len(candidates)} candidates held {HOLD} decisions, then "
                f"{bc}; {horizon} decisions ahead, {samples} noise draws{where})", look)]
    result.update({"env": env_id, "seeds": seeds, "candidates": candidates.tolist(),
                   "hold": HOLD, "window": list(window), "horizon": horizon, "samples": samples, "rows": rows,
                   "cpu_s": cpu, "best_constant_time_to_flock": constant.tolist()})
    name = f"lookahead_n{args.robots}" + ("" if args.decisions is None
                                          else f"_d{window[0]}-{window[1]}")
    (out_dir / f"{name}.json").write_text(json.dumps(result) + "\n")
    lines = [f"{env_id}, {swarms} held-out swarms (seeds {seeds[0]:,}-), {steps} decisions "
             "of 10 time units; x: mean time over the best constant gains' on the swarms "
             "both flocked (their number).", "",
             "| policy | flocked | mean time to flock | x best constant |", "|---|---|---|---|"]
    for r in rows:
        t = "-" if r["time_to_flock"] is None else f"{r['time_to_flock']:.0f}"
        x = "-" if r["x_best_constant"] is None else f"{r['x_best_constant']:.2f} ({r['both']})"
        lines.append(f"| {r['name']} | {r['flocked']} of {r['swarms']} | {t} | {x} |")
    (data / f"v1_{name}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    landscape = alpha_landscape(config, base, seeds[:LANDSCAPE_SWARMS], steps)
    (data / f"v1_alpha_landscape_n{args.robots}.md").write_text(landscape)
    print(landscape)
    print(f"{cpu:.0f} CPU-s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
