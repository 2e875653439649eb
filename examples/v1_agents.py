"""The committed DDPG agents on v1 (docs/v1_agents.md): train one with the recipe, judge it.

    .venv/bin/python examples/v1_agents.py --robots 25 --mode collective --seed 0
    .venv/bin/python examples/v1_agents.py --table     # results/agents/README.md

Each run is exactly what a user gets from the command line, with the reward's recipe
(``sb3-flocking train --env ID --seed S``, nothing else), so that the committed agents are the
package's defaults and not a tuned variant:

1. ``sb3-flocking train --env ID --seed S --out runs/agents/<name>``: 60,000 env steps, the
   policy judged every 5,000 on 50 validation swarms (seeds 3,000,000-3,000,049) and the best
   kept as ``best_model.zip`` (:mod:`sb3_flocking.selection`);
2. ``sb3-flocking evaluate runs/agents/<name>/best_model.zip --seed 1000000 --episodes 100
   --json``: 100 held-out swarms that neither training nor the selection saw, the same as
   ``examples/v1_baselines.py``'s;
3. ``results/agents/<name>/``: ``model.zip`` (the selected policy, without replay buffer or
   optimiser state), ``config.json``, ``episodes.csv``, ``selection.csv``, ``evaluation.json``
   and ``train.json`` (the command and its CPU time).

``<name>`` is ``n25_collective_s0`` and so on; a comparison row with other train options is
named by its ``--tag`` (``--tag order --observation order``: ``n25_collective_order_s0``;
``--tag noimitation --no-imitation``: the recipe without its imitation, and in the
individual mode without its fold repair).
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

from sb3_flocking.settings import EVAL

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
IDS = {(25, "collective"): "AESFlock-v1", (25, "individual"): "AESFlockIndividual-v1",
       (100, "collective"): "AESFlock100-v1", (100, "individual"): "AESFlock100Individual-v1"}
HELD_OUT_SEED, HELD_OUT_EPISODES = EVAL.seed, 100  # sb3-flocking evaluate's held-out swarms
KEPT = ("config.json", "episodes.csv", "selection.csv")


def child_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def evaluate_command(model_path: Path, episodes: int = HELD_OUT_EPISODES) -> list[str]:
    """``sb3-flocking evaluate MODEL --seed 1000000 --episodes N --json``, as its words.

    :param model_path: the model file.
    :param episodes: held-out swarms (100 as the DDPG agents').
    """
    return [str(BIN / "sb3-flocking"), "evaluate", str(model_path), "--seed",
            str(HELD_OUT_SEED), "--episodes", str(episodes), "--json"]


def evaluate(model_path: Path, episodes: int = HELD_OUT_EPISODES) -> str:
    """The JSON text of :func:`evaluate_command`'s evaluation."""
    return subprocess.run(evaluate_command(model_path, episodes), check=True,
                          capture_output=True, text=True).stdout


def run_agent(n: int, mode: str, seed: int, extra: list[str], tag: str = "") -> Path:
    name = f"n{n}_{mode}{'_' + tag if tag else ''}_s{seed}"
    env_id = IDS[(n, mode)]
    run_dir = ROOT / "runs" / "agents" / name
    out = ROOT / "results" / "agents" / name
    train = [str(BIN / "sb3-flocking"), "train", "--env", env_id, "--seed", str(seed),
             "--out", str(run_dir), "--no-progress", *extra]
    if run_dir.exists() and (run_dir / "model.zip").is_file():
        print(f"{run_dir} has a finished run: judging it", file=sys.stderr)
        cpu = None
    else:
        # A run cut short continues from its newest checkpoint, with its own settings.
        command = ([train[0], "train", "--resume", str(run_dir), "--no-progress"]
                   if run_dir.exists() else train)
        c0, t0 = child_cpu(), time.time()
        subprocess.run(command, check=True)
        cpu, wall = child_cpu() - c0, time.time() - t0
    ev = evaluate(run_dir / "best_model.zip")
    out.mkdir(parents=True, exist_ok=True)
    (out / "evaluation.json").write_text(ev)
    for f in KEPT:
        shutil.copy2(run_dir / f, out / f)
    shutil.copy2(run_dir / "best_model.zip", out / "model.zip")
    if cpu is not None:
        # The commands as a user types them from the repository root.
        rel = lambda cmd: " ".join(  # noqa: E731
            a.replace(str(BIN) + "/", "").replace(str(run_dir), f"runs/agents/{name}") for a in cmd)
        (out / "train.json").write_text(json.dumps(
            {"train": rel(train), "evaluate": rel(evaluate_command(run_dir / "best_model.zip"))
             + f" > results/agents/{name}/evaluation.json",
             "cpu_s": round(cpu, 1), "wall_s": round(wall, 1)}, indent=1) + "\n")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, choices=(25, 100), default=25)
    ap.add_argument("--mode", choices=("collective", "individual"), default="collective")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tag", default="", help="a comparison row: its name's extra part "
                    "(n25_collective_<tag>_s0), with the train options that follow")
    ap.add_argument("--table", action="store_true", help="write results/agents/README.md")
    args, extra = ap.parse_known_args(argv)
    if args.table:
        from v1_agents_table import write_table  # examples/ is on sys.path

        write_table(ROOT)
        return 0
    if extra and not args.tag:
        ap.error(f"train options {extra} change the recipe: give the run a --tag")
    try:
        print(run_agent(args.robots, args.mode, args.seed, extra, args.tag))
    except subprocess.CalledProcessError as e:  # train said why; evaluate's stderr is kept
        if e.stderr:
            print(e.stderr.rstrip(), file=sys.stderr)
        print(f"v1_agents.py: {Path(e.cmd[0]).name} {e.cmd[1]} failed (exit {e.returncode}): "
              "nothing was copied into results/agents", file=sys.stderr)
        return e.returncode if e.returncode > 0 else 128 - e.returncode  # -N: signal N
    return 0


if __name__ == "__main__":
    sys.exit(main())
