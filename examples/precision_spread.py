"""How far held-out numbers move with the float rounding of the policy: float32 against float64.

    .venv/bin/python examples/precision_spread.py                 # the committed models, 100 seeds
    .venv/bin/python examples/precision_spread.py --quick         # one model, 2 short episodes

A committed evaluation reproduces to the bit on the machine and build that wrote it (and the
committed v1 agents' on the x86-64 CPU with AVX-512 checked, as ``import sb3_flocking`` holds
oneDNN to AVX2), but not on another architecture or build, or with oneDNN's limit lifted: torch's kernels round
differently there (another instruction set, another summation order), and the swarm's
dynamics amplify a last-bit change of one action into another trajectory. This measures the size of that effect without a second machine:
each model is evaluated as ``sb3-flocking evaluate`` does (float32, deterministic actions,
seeds from 1,000,000) and again with its networks in float64 (``policy.double()``, the
observation cast to float64, the action rounded back to float32 for the env). The two differ
by rounding only, as two such builds do. Both are reported with the flocked fraction's 95 % Wilson
interval, beside how many episodes changed their outcome.

Writes ``--out``/precision.json and precision.md (default ``results/reproducibility``; with
``--quick`` a temporary folder, removed afterwards).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch as th

from sb3_flocking.cli.options import int_at_least
from sb3_flocking.envs.episodes import flocked_interval, json_safe, summarise
from sb3_flocking.evaluation import evaluation_seeds, run_episodes
from sb3_flocking.modelspec import FlockModelSpec, load_flock_model

from _quick import run_quick  # examples/ is on sys.path

ROOT = Path(__file__).resolve().parents[1]
MODELS = (
    "results/flocking/n25_collective_s0/model.zip",
    "results/flocking/n25_collective_order_adam_g999_s3/model.zip",
    "results/flocking/n25_collective_validated_s1/best_model.zip",
)


def float32_act(model):
    """The policy as ``evaluate`` runs it: ``model.predict``, deterministic, float32."""
    return lambda obs: model.predict(obs, deterministic=True)[0]


def float64_act(model):
    """The same policy with float64 networks; the action rounded to float32 for the env."""
    policy = model.policy
    actor = policy.actor
    actor.double()

    def act(obs: np.ndarray) -> np.ndarray:
        with th.no_grad():
            x = th.as_tensor(np.asarray(obs, dtype=np.float64), device=policy.device)
            # TD3Policy.forward without preprocess_obs, whose Box branch casts to float32.
            a = actor.mu(actor.features_extractor(x)).cpu().numpy()
        return policy.unscale_action(a).astype(np.float32)

    return act


def side(episodes) -> dict:
    s = json_safe(summarise(episodes))
    lo, hi = flocked_interval(episodes)
    return {
        "flocked": s["flocked"]["mean"],
        "flocked_ci95": [lo, hi],
        "return": s["return"]["mean"],
        "time_to_flock": s["time_to_flock"]["mean"],
        "n": len(episodes),
        # Per episode, compactly: the step it flocked at (None: never) and its return.
        "episode_time_to_flock": [e.time_to_flock if e.flocked else None for e in episodes],
        "episode_return": [round(e.episode_return, 2) for e in episodes],
    }


def measure(path: Path, episodes: int, episode_steps: int | None) -> dict:
    model = load_flock_model(path)
    spec = FlockModelSpec.from_model(model)
    steps = spec.max_episode_steps if episode_steps is None else episode_steps
    seeds = evaluation_seeds(spec, episodes)
    t0 = time.perf_counter()
    f32 = run_episodes(float32_act(model), spec, seeds, steps)
    again = run_episodes(float32_act(model), spec, seeds, steps)
    f64 = run_episodes(float64_act(model), spec, seeds, steps)
    changed = sum(a.flocked != b.flocked for a, b in zip(f32, f64))
    d_return = np.abs([a.episode_return - b.episode_return for a, b in zip(f32, f64)])
    return {
        "model": str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path),
        "seeds": [seeds[0], seeds[-1]],
        "episode_steps": steps,
        "float32": side(f32),
        "float64": side(f64),
        "float32_again_identical": again == f32,
        "flocked_outcome_changed": changed,
        "return_abs_diff_median": float(np.median(d_return)),
        "return_abs_diff_max": float(d_return.max()),
        "seconds": round(time.perf_counter() - t0, 1),
    }


def cpu_name() -> str:
    """The CPU's model name (Linux), else the platform's."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def interval(s: dict) -> str:
    lo, hi = s["flocked_ci95"]
    return f"{s['flocked']:.2f} [{lo:.2f}, {hi:.2f}]"


def markdown(rows: list[dict], about: dict) -> str:
    lines = [
        f"Flocked fraction on held-out seeds with its 95 % Wilson interval, the policy in float32 "
        f"(as `sb3-flocking evaluate` runs it) and in float64; written by "
        f"`{about['command']}` on {about['machine']} (torch {about['torch']}).",
        "",
        "| model | episodes | float32 | float64 | outcomes changed | mean return f32 / f64 | "
        "median abs. return change |",
        "|---|---|---|---|---|---|---|",
    ]
    same = all(r["float32_again_identical"] for r in rows)
    for r in rows:
        lines.append(
            f"| `{r['model']}` | {r['float32']['n']} of {r['episode_steps']} steps "
            f"| {interval(r['float32'])} | {interval(r['float64'])} "
            f"| {r['flocked_outcome_changed']} | {r['float32']['return']:.1f} / "
            f"{r['float64']['return']:.1f} | {r['return_abs_diff_median']:.3g} |"
        )
    lines += ["", "A second float32 run on the same machine gave "
              + ("the very same episodes for every model." if same else
                 "different episodes: this machine does not even repeat itself.")]
    return "\n".join(lines) + "\n"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("models", nargs="*", type=Path,
                   help="model files (default: three committed N=25 models)")
    p.add_argument("--episodes", type=int_at_least(1), default=100,
                   help="held-out seeds (default 100)")
    p.add_argument("--episode-steps", type=int_at_least(1), default=None,
                   help="episode length (default: the model's training episodes)")
    p.add_argument("--out", type=Path, default=None,
                   help="folder of precision.json and precision.md (default "
                        "results/reproducibility; with --quick a temporary folder, removed)")
    p.add_argument("--quick", action="store_true",
                   help="a smoke run: the first model, 2 episodes of 50 steps (in place of "
                        "--episodes and --episode-steps)")
    args = p.parse_args()
    missing = [str(m) for m in args.models if not m.is_file()]
    if missing:
        p.error(f"no such model file: {', '.join(missing)}")
    if args.quick:  # a smoke run leaves nothing, and never overwrites the committed files
        def quick(folder: Path) -> None:
            args.out = folder
            run(args)

        return run_quick(p, args.out, "--out", "precision-quick-", quick)
    if args.out is None:
        args.out = ROOT / "results" / "reproducibility"
    return run(args)


def run(args: argparse.Namespace) -> None:
    models = args.models or [ROOT / m for m in MODELS]
    if args.quick:
        models, args.episodes, args.episode_steps = models[:1], 2, 50
    th.set_num_threads(1)
    rows = []
    for path in models:
        rows.append(measure(path, args.episodes, args.episode_steps))
        r = rows[-1]
        print(f"{r['model']}: float32 {interval(r['float32'])}, float64 "
              f"{interval(r['float64'])}, {r['flocked_outcome_changed']} outcomes changed "
              f"({r['seconds']:.0f} s)", flush=True)
    about = {
        "command": " ".join([".venv/bin/python", "examples/precision_spread.py", *sys.argv[1:]]),
        "machine": cpu_name(),
        "torch": th.__version__, "threads": th.get_num_threads(),
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "precision.json").write_text(json.dumps(
        json_safe({"about": about, "models": rows}), indent=1) + "\n")
    (args.out / "precision.md").write_text(markdown(rows, about))
    print(f"wrote {args.out / 'precision.json'} and {args.out / 'precision.md'}")


if __name__ == "__main__":
    main()
