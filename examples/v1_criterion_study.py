"""The study behind the shape criterion: the metrics of swarms that fly as a flock against
those of sheets that v0 calls flocked (docs/v1.md, "A flock, not a collapsed sheet").

    .venv/bin/python examples/v1_criterion_study.py      # about a CPU-minute

Runs 100 held-out swarms (seeds 9,400,000-099) of N = 25 under the middle of the box for
1000 time units in three set-ups, and records each swarm's state at the end:

* v0: the paper's lattice4 at Euler dt = 1 (what the package called flocked until 0.3);
* lattice8 at Euler dt = 1 (a sheet stiff against shear, which that step destroys);
* v1: the triangular sheet at Heun dt = 0.25.

Writes results/v1/criterion_study.json, docs/data/v1_criterion.md (the quantiles of each
metric, split by the v0 criterion's verdict) and docs/figures/v1_criterion.png.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from gymnasium.utils.seeding import np_random

from sb3_flocking import FlockConfig
from sb3_flocking.criterion import CRITERION
from sb3_flocking.envs.actions import MID_GAINS
from sb3_flocking.envs.core import SwarmBatch
from sb3_flocking.envs.registry import ENV_KWARGS

ROOT = Path(__file__).resolve().parents[1]
SEEDS = list(range(9_400_000, 9_400_100))
METRICS = ("polarisation", "mean_strain", "sheet_area", "min_cell_area", "nearest_neighbour",
           "speed")
THRESHOLDS = {"polarisation": (">=", CRITERION.polarisation),
              "mean_strain": ("<=", CRITERION.strain),
              "sheet_area": (">=", CRITERION.sheet_area),
              "min_cell_area": (">=", CRITERION.cell_area),
              "nearest_neighbour": (">=", CRITERION.nearest),
              "speed": (">=", CRITERION.speed)}
SETUPS = {
    "v0 (lattice4, Euler dt = 1)": ENV_KWARGS["AESFlock-v0"],
    "lattice8, Euler dt = 1": dict(ENV_KWARGS["AESFlock-v0"], neighbours="lattice8"),
    "v1 (triangular, Heun dt = 0.25)": ENV_KWARGS["AESFlock-v1"],
}


def final_states(kwargs: dict, total_time: float = 1000.0) -> dict[str, np.ndarray]:
    config = FlockConfig(**kwargs)
    B = len(SEEDS)
    batch = SwarmBatch(config, B, track_shape=True)
    rngs = []
    for b, s in enumerate(SEEDS):
        rng, _ = np_random(s)
        batch.reset_swarm(b, rng)
        rngs.append(rng)
    gains = batch.robot_gains(batch.check_action(np.tile(MID_GAINS, (B, 1)), (B, 3)))
    for _ in range(int(round(total_time / config.time_per_step))):
        m = batch.step(gains, rngs)
    area, cell, nearest = batch.shape.metrics(batch.z, B)  # the state at the end
    out = {"polarisation": m.polarisation, "mean_strain": m.mean_strain, "sheet_area": area,
           "min_cell_area": cell, "nearest_neighbour": nearest, "speed": batch.speed}
    out["v0_flocked"] = np.array([batch.time_to_flock(b) >= 0 for b in range(B)])
    out["v1_flocked"] = np.array([batch.time_to_flock(b, shape=True) >= 0 for b in range(B)])
    out["flocked_now_order"] = m.flocked if config.criterion == "order" else None
    return out


def main() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    results, lines = {}, []
    lines.append("| set-up | swarms | " + " | ".join(
        f"{k} (10 / 50 / 90 %)" for k in METRICS) + " |")
    lines.append("|---|---|" + "---|" * len(METRICS))
    for label, kwargs in SETUPS.items():
        st = final_states(kwargs)
        results[label] = {k: np.asarray(v).tolist() for k, v in st.items() if v is not None}
        groups = [("flocked by v0's criterion", st["v0_flocked"]),
                  ("not flocked by v0's", ~st["v0_flocked"])]
        for name, mask in groups:
            if not mask.any():
                continue
            q = {k: np.quantile(st[k][mask], [0.1, 0.5, 0.9]) for k in METRICS}
            lines.append(f"| {label}: {name} | {int(mask.sum())} | " + " | ".join(
                " / ".join(f"{x:.2f}" for x in q[k]) for k in METRICS) + " |")
        results[label]["summary"] = {"v0_flocked": float(st["v0_flocked"].mean()),
                                     "v1_flocked": float(st["v1_flocked"].mean())}
        print(label, results[label]["summary"], flush=True)
    lines.append("")
    lines.append("| set-up | flocked by v0's criterion | flocked by the shape criterion |")
    lines.append("|---|---|---|")
    for label in SETUPS:
        s = results[label]["summary"]
        lines.append(f"| {label} | {s['v0_flocked']:.0%} | {s['v1_flocked']:.0%} |")
    (ROOT / "docs" / "data" / "v1_criterion.md").write_text("\n".join(lines) + "\n")
    out = ROOT / "results" / "v1"
    out.mkdir(parents=True, exist_ok=True)
    (out / "criterion_study.json").write_text(json.dumps(
        {"seeds": [SEEDS[0], SEEDS[-1]], "gains": list(MID_GAINS), "time": 1000.0,
         "thresholds": THRESHOLDS, "setups": results}, indent=1))

    fig, axes = plt.subplots(2, 2, figsize=(9, 6.4))
    axes = axes.ravel()
    for ax, key in zip(axes, ("sheet_area", "min_cell_area", "nearest_neighbour", "speed")):
        for label in SETUPS:
            v = np.asarray(results[label][key])
            ax.hist(np.clip(v, -1.0, 1.6), bins=40, range=(-1.0, 1.6), alpha=0.55,
                    label=label)
        op, thr = THRESHOLDS[key]
        ax.axvline(thr, color="k", ls="--", lw=1)
        ax.set_title(f"{key} (pass: {op} {thr:g})")
        ax.set_xlabel("relative to rest" if key != "speed" else "centre speed / v0")
    axes[0].set_ylabel("swarms (of 100)")
    axes[0].legend(fontsize=7, loc="upper left")
    fig.suptitle("end of 1000 time units, middle of the box, N = 25, held-out seeds")
    fig.tight_layout()
    fig.savefig(ROOT / "docs" / "figures" / "v1_criterion.png", dpi=90)
    print("\n".join(lines))


if __name__ == "__main__":
    argparse.ArgumentParser(description=__doc__,  # --help, and no unknown arguments
                            formatter_class=argparse.RawDescriptionHelpFormatter).parse_args()
    main()
