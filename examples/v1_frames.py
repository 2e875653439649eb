"""Frames of the v1 task beside the v0 one: the README GIF and the docs' frame strips.

    .venv/bin/python examples/v1_frames.py

Writes docs/figures/flock.gif (AESFlock-v1 under the best policy of
results/v1/baselines_n25.json, the most swarms flocked and then the fastest, on held-out seed
9,400,000; the middle of the box before that file exists) and docs/figures/v0_v1_strip.png:
six frames of one v0 episode (the 4-neighbour sheet at dt = 1, which piles up: on this seed
it never aligns, and the v0 swarms that v0's criterion calls flocked lie collapsed as it
does) above six of v1 (a triangular sheet that aligns, keeps its shape and moves). Each
frame's caption gives the simulated time, the polarisation and FLOCKED while the shape
criterion holds.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np

import sb3_flocking  # noqa: F401  (registers the ids)
from sb3_flocking.envs.actions import MID_GAINS
from sb3_flocking.envs.rendering import save_gif

ROOT = Path(__file__).resolve().parents[1]
FIG = ROOT / "docs" / "figures"
SEED = 9_400_000


def best_policy():
    """(name, act(info, t) -> action) of the best row of the v1 baselines, or the middle of
    the box."""
    import json

    from sb3_flocking.feedback import FeedbackLaw

    path = ROOT / "results" / "v1" / "baselines_n25.json"
    middle = ("the middle of the box", lambda info, t: np.asarray(MID_GAINS, np.float32))
    if not path.exists() or "held_out" not in json.loads(path.read_text()):
        return middle
    data = json.loads(path.read_text())
    rows = data["held_out"]["rows"]
    name = max(rows, key=lambda k: (rows[k]["flocked"], -(rows[k]["time_to_flock"] or 1e9)))
    gains = rows[name]["gains"]
    if gains == "closed loop":
        law = FeedbackLaw.from_dict(data["searches"]["feedback law"]["law"])
        return name, lambda info, t: law.act(info)
    g = np.asarray(gains, np.float32)
    if g.ndim == 2:  # an open-loop schedule of equal phases over the episode's 100 steps
        return name, lambda info, t: g[min(len(g) - 1, t * len(g) // 100)]
    return name, lambda info, t: g


def episode(env_id: str, every_time: float, size: int = 320, policy=None, seed: int = SEED,
            model=None):
    """Frames every ``every_time`` time units of one episode, and the infos after them:
    ``policy(info, t)`` sets the gains, or ``model`` (a trained agent, deterministic) does,
    else the middle of the box."""
    env = gym.make(env_id, render_mode="rgb_array", render_size=size)
    obs, info = env.reset(seed=seed)
    frames, infos = [env.render()], []
    act = policy or (lambda info, t: np.asarray(MID_GAINS, np.float32))
    interval = env.unwrapped.config.time_per_step
    every = max(1, round(every_time / interval))
    t, done = 0, False
    while not done:
        action = model.predict(obs, deterministic=True)[0] if model is not None else act(info, t)
        obs, _, term, trunc, info = env.step(action)
        t += 1
        done = term or trunc
        if t % every == 0:
            frames.append(env.render())
            infos.append(info)
    return frames, infos


def main() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    FIG.mkdir(parents=True, exist_ok=True)
    name, policy = best_policy()
    frames, infos = episode("AESFlock-v1", 10.0, policy=policy)
    save_gif(frames, FIG / "flock.gif", fps=12)
    last = infos[-1]
    print(f"v1 GIF of {name}:", len(frames), "frames; last:", {k: last[k] for k in (
        "time", "polarisation", "flocked", "time_to_flock", "sheet_area", "min_cell_area",
        "nearest_neighbour", "speed")})
    picks = (0, 100, 200, 300, 500, 1000)  # simulated times
    rows = []
    for env_id in ("AESFlock-v0", "AESFlock-v1"):
        f, _ = episode(env_id, 10.0)
        rows.append([f[min(len(f) - 1, t // 10)] for t in picks])
    # two rows of three frames per version, so that the figure fits the docs' column
    fig, axes = plt.subplots(4, 3, figsize=(6.6, 9.4))
    for r, (label, row) in enumerate(zip(("v0: lattice4, Euler dt = 1", "v1: triangular, Heun "
                                          "dt = 0.25"), rows)):
        for c, (t, frame) in enumerate(zip(picks, row)):
            ax = axes[2 * r + c // 3, c % 3]
            ax.imshow(frame)
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"{label.split(':')[0]}, t = {t}", fontsize=9)
        axes[2 * r, 0].set_ylabel(label, fontsize=9)
    fig.suptitle(f"middle of the box, N = 25, held-out seed {SEED:,}", fontsize=10)
    fig.tight_layout()
    fig.savefig(FIG / "v0_v1_strip.png", dpi=90)
    print("wrote", FIG / "flock.gif", FIG / "v0_v1_strip.png")


if __name__ == "__main__":
    argparse.ArgumentParser(description=__doc__,  # --help, and no unknown arguments
                            formatter_class=argparse.RawDescriptionHelpFormatter).parse_args()
    main()
