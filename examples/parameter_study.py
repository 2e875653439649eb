"""The parameter study behind the env's defaults of v0, dt, d_r, d_theta and position_noise.

    python examples/parameter_study.py                 # about 6 minutes on one core
    python examples/parameter_study.py --quick         # a small grid, in a temporary folder

It writes ``docs/figures/parameter_study.png`` (end-of-episode polarisation and mean strain
over a (k, beta) grid at three alpha, N=25 and N=100) and ``docs/data/parameter_study.md``
(the sensitivity table: each constant varied alone around the defaults, the swarm at the
middle of the action box). ``docs/physics.md`` shows both and the reasoning.
"""

from __future__ import annotations

import argparse
import itertools
from dataclasses import replace
from pathlib import Path

import numpy as np

from sb3_flocking.envs import MID_GAINS, FlockConfig
from sb3_flocking.envs.batch_rollout import run_constant_gains

from _quick import run_quick  # examples/ is on sys.path

ROOT = Path(__file__).resolve().parents[1]
SWEEPS = {
    "v0": [0.002, 0.004, 0.008, 0.016],
    "dt": [0.25, 0.5, 1.0, 1.5],
    "d_r": [0.0, 0.002, 0.01],
    "d_theta": [0.0, 0.005, 0.02, 0.1],
    "position_noise": [0.0, 0.02, 0.05, 0.1],
}


def sensitivity(seeds: list[int], steps: int) -> list[str]:
    base = FlockConfig()
    rows = [
        "| varied | value | N=25: flocked | N=25: median time to flock | "
        "N=100: flocked | N=100: final polarisation |",
        "|---|---|---|---|---|---|",
    ]
    for name, values in SWEEPS.items():
        for value in values:
            cells = []
            for n in (25, 100):
                cfg = replace(base, n_robots=n, grid_shape=None, **{name: value})
                use = seeds if n == 25 else seeds[:16]
                r = run_constant_gains(cfg, np.array([MID_GAINS]), use, steps)
                ttf = r.time_to_flock[0][r.flocked[0]]
                cells.append(f"{r.flocked.sum()}/{len(use)}")
                cells.append(f"{np.median(ttf):.0f}" if n == 25 and len(ttf) else
                             "never" if n == 25 else f"{r.final_polarisation.mean():.2f}")
            mark = " (default)" if value == getattr(base, name) else ""
            rows.append(f"| {name} | {value}{mark} | " + " | ".join(cells) + " |")
            print(rows[-1], flush=True)
    return rows


def heat_maps(seeds: list[int], steps: int, ks: list[float], betas: list[float],
              alphas: list[float], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grid = np.array(list(itertools.product(ks, betas, alphas)))
    fig, axes = plt.subplots(4, len(alphas), figsize=(3.4 * len(alphas), 12), squeeze=False)
    for row, n in enumerate((25, 100)):
        r = run_constant_gains(FlockConfig(n_robots=n), grid, seeds, steps)
        shape = (len(ks), len(betas), len(alphas))
        pol = r.final_polarisation.mean(axis=1).reshape(shape)
        strain = r.final_mean_strain.mean(axis=1).reshape(shape)
        flocked = r.flocked.sum(axis=1).reshape(shape)
        for col, alpha in enumerate(alphas):
            for k, (data, label, cmap, vmax) in enumerate(
                ((pol, "polarisation", "viridis", 1.0), (strain, "mean strain", "magma_r", 0.2))
            ):
                ax = axes[2 * row + k, col]
                im = ax.imshow(data[:, :, col], origin="lower", cmap=cmap, vmin=0, vmax=vmax,
                               aspect="auto")
                ax.set_xticks(range(len(betas)), [f"{b:g}" for b in betas])
                ax.set_yticks(range(len(ks)), [f"{k_:g}" for k_ in ks])
                ax.set_xlabel("beta")
                ax.set_ylabel("k")
                ax.set_title(f"N={n}, alpha={alpha:g}: {label}", fontsize=9)
                if k == 0:  # flocked seeds (within the episode) in each cell
                    for i, j in itertools.product(range(len(ks)), range(len(betas))):
                        ax.text(j, i, f"{flocked[i, j, col]}", ha="center", va="center",
                                color="w" if pol[i, j, col] < 0.6 else "k", fontsize=7)
                fig.colorbar(im, ax=ax, fraction=0.046)
    fig.suptitle(f"End of a {steps}-step episode, mean over {len(seeds)} seeds "
                 "(numbers: seeds that flocked)", fontsize=10)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    print(f"wrote {out}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny grid and episodes (a smoke test)")
    ap.add_argument("--out", type=Path, default=None,
                    help="folder of data/parameter_study.md and figures/parameter_study.png "
                         "(default docs; with --quick a temporary folder, removed)")
    args = ap.parse_args()
    if args.quick:  # a smoke test leaves nothing, and never overwrites the committed files
        return run_quick(ap, args.out, "--out", "parameter-study-quick-",
                         lambda d: run(args, d))
    return run(args, ROOT / "docs" if args.out is None else args.out)


def run(args: argparse.Namespace, out: Path) -> None:
    """The table and the heat maps, into ``out``."""
    if args.quick:
        seeds, steps = [0, 1], 50
        ks, betas, alphas = [0.5, 2.0], [0.5, 3.0], [0.035]
        global SWEEPS
        SWEEPS = {"dt": [0.5, 1.0]}
    else:
        seeds, steps = list(range(64)), 1000
        ks, betas, alphas = [0.25, 0.5, 1.0, 1.5, 2.0], [0.25, 0.5, 1.0, 1.5, 2.25, 3.0], [0.0, 0.035, 0.07]
    rows = sensitivity(seeds, steps)
    table = out / "data" / "parameter_study.md"
    table.parent.mkdir(parents=True, exist_ok=True)
    table.write_text("\n".join(rows) + "\n")
    print(f"wrote {table}")
    heat_maps(seeds[:8], steps, ks, betas, alphas, out / "figures" / "parameter_study.png")


if __name__ == "__main__":
    main()
