"""A short DDPG probe on a v1 task: train one run, then judge it on 100 held-out swarms.

    .venv/bin/python examples/v1_probe.py --name order_alr1e-4_s0 --env AESFlock-v1 \\
        --steps 30000 --seed 0 --set observation=order optimizer=adam learning_rate=1e-3 \\
        actor_learning_rate=1e-4
    .venv/bin/python examples/v1_probe.py --quick          # under a minute, a smoke run in runs/
    .venv/bin/python examples/v1_probe.py --table          # results/agents/probes/README.md

The run is :meth:`TrainConfig.for_env` of ``--env`` (its reward's recipe) with the ``--set``
changes, trained by :func:`sb3_flocking.training.run_training` in ``runs/probes/<name>``
(one torch thread). The final model is then evaluated with
:func:`sb3_flocking.evaluation.evaluate_model` on seeds 1,000,000-1,000,099 (those of
``sb3-flocking evaluate`` and of ``examples/v1_baselines.py``), beside the middle of the box
on the same swarms, flocked by the env's own criterion (v1's shape criterion). The flocked
fraction comes with its 95 % Wilson interval; the time to flock is in time units, over the
flocked episodes, and as the mean ratio to the middle of the box on the swarms where both
flocked.

Writes ``results/agents/probes/<name>/``: ``config.json``, ``episodes.csv``,
``evaluation.json`` (the evaluation's summaries and episodes, with ``probe``: the numbers
above, the training's CPU seconds and the command) and ``model.zip`` (the small model,
:func:`~sb3_flocking.runfiles.save_small_model`, when under 3 MB).
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import shutil
import sys
import time
from pathlib import Path
from typing import Any

from sb3_flocking.cli.options import int_at_least
from sb3_flocking.evaluation import evaluate_model
from sb3_flocking.modelspec import load_flock_model
from sb3_flocking.runfiles import save_small_model
from sb3_flocking.envs.episodes import wilson_interval
from sb3_flocking.settings import EVAL
from sb3_flocking.train_config import ENV_FIELDS, TrainConfig
from sb3_flocking.training import load_run_config, run_training

ROOT = Path(__file__).resolve().parents[1]
SMALL = 3 * 2**20
#: First seed of the fresh check (``--fresh``): apart from the held-out seeds that chose.
FRESH_SEED = 2_000_000


def parse_set(items: list[str]) -> dict[str, Any]:
    """``field=value`` pairs, each value of its TrainConfig field's type."""
    out: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep:
            raise SystemExit(f"--set {item!r}: expected field=value")
        if name in ENV_FIELDS:
            out[name] = int(text) if name == "n_robots" else text
            continue
        try:
            kind = str(TrainConfig.field(name).type)
        except KeyError:
            raise SystemExit(f"--set {name}: not a TrainConfig field") from None
        if text == "None":
            out[name] = None
        elif kind.startswith("int"):
            out[name] = int(text)
        elif kind.startswith("float"):
            out[name] = float(text)
        else:
            out[name] = text
    return out


def probe_summary(ev: Any, cpu_s: float) -> dict[str, Any]:
    pol, base = ev.policy, ev.baseline
    n = len(pol)
    k, kb = sum(e.flocked for e in pol), sum(e.flocked for e in base)
    tp = [e.time_to_flock for e in pol if e.flocked]
    tb = [e.time_to_flock for e in base if e.flocked]
    both = [(p.time_to_flock, b.time_to_flock) for p, b in zip(pol, base)
            if p.flocked and b.flocked]
    mean = lambda xs: sum(xs) / len(xs) if xs else None  # noqa: E731
    return {
        "episodes": n,
        "flocked": k / n, "interval": list(wilson_interval(k, n)),
        "time_to_flock": mean(tp),
        "middle_flocked": kb / n, "middle_interval": list(wilson_interval(kb, n)),
        "middle_time_to_flock": mean(tb),
        "paired_swarms": len(both),
        "x_middle": mean([p / b for p, b in both]),
        "train_cpu_s": cpu_s,
    }


def pct(x: float) -> str:
    return f"{100 * x:.0f}"


def best_constant(env_id: str, seeds: list[int]) -> tuple[list[float], dict[int, float]] | None:
    """The best constant gains of ``examples/v1_baselines.py`` (its grid search, in
    results/v1/baselines_n25.json) on ``seeds``, run as the probes' evaluation runs the middle
    of the box (:func:`sb3_flocking.evaluation.baseline_episodes`): the gains and seed -> time to
    flock of the swarms that flocked; None before that search has run."""

    from sb3_flocking import FlockConfig
    from sb3_flocking.envs.registry import ENV_KWARGS, EPISODE_STEPS
    from sb3_flocking.evaluation import baseline_episodes
    from sb3_flocking.modelspec import FlockModelSpec

    cache = ROOT / "results" / "v1" / "baselines_n25.json"
    found = json.loads(cache.read_text()).get("searches", {}) if cache.is_file() else {}
    if "grid" not in found:
        return None
    gains = found["grid"]["gains"]
    spec = FlockModelSpec(config=FlockConfig(**ENV_KWARGS[env_id]), action_weight=0.0,
                          max_episode_steps=EPISODE_STEPS[env_id])
    episodes = baseline_episodes(spec, seeds, spec.max_episode_steps, gains)
    return gains, {e.seed: float(e.time_to_flock) for e in episodes if e.flocked}


def table(folder: Path) -> str:
    """The markdown table of every probe in ``folder`` (its ``evaluation.json``)."""
    rows = []
    paths = sorted(folder.glob("*/evaluation.json"))
    seeds = json.loads(paths[0].read_text())["seeds"] if paths else []
    best = best_constant("AESFlock-v1", seeds) if paths else None
    for path in paths:
        data = json.loads(path.read_text())
        p = data["probe"]
        x_best = "n/a"
        if best is not None and data["seeds"] == seeds:
            both = [e["time_to_flock"] / best[1][e["seed"]] for e in data["episodes"]["policy"]
                    if e["flocked"] and e["seed"] in best[1]]
            x_best = f"{sum(both) / len(both):.2f} ({len(both)})" if both else "n/a"
        fresh = "-"
        if (path.parent / "fresh.json").is_file():
            f = json.loads((path.parent / "fresh.json").read_text())["probe"]
            fresh = (f"{pct(f['flocked'])} ({pct(f['interval'][0])}-{pct(f['interval'][1])}), "
                     f"{f['time_to_flock'] or float('nan'):.0f} vs {f['middle_time_to_flock']:.0f}")
        train = json.loads((path.parent / "config.json").read_text())["train"]
        actor = train.get("actor_learning_rate") or train["learning_rate"]
        rows.append(
            f"| {path.parent.name} | {train['env']['action_mode']} | "
            f"{train['env']['observation']} | {train['optimizer']} | "
            f"{train['learning_rate']:g} | {actor:g} | {train['gamma']:g} | "
            f"{train.get('policy_delay', 1)}, {train.get('target_policy_noise', 0.0):g} | "
            f"{train.get('actor_saturation_penalty', 0.0):g} | "
            f"{train['seed']} | "
            f"{train['total_steps']:,} | {pct(p['flocked'])} ({pct(p['interval'][0])}-"
            f"{pct(p['interval'][1])}) | {p['time_to_flock'] or float('nan'):.0f} | "
            f"{pct(p['middle_flocked'])} | {p['middle_time_to_flock']:.0f} | "
            f"{p['x_middle'] or float('nan'):.2f} ({p['paired_swarms']}) | {x_best} | "
            f"{p['train_cpu_s'] / 60:.1f} | {fresh} |")
    commands = [json.loads(p.read_text())["probe"]["command"]
                for p in sorted(folder.glob("*/evaluation.json"))]
    head = [
        "# DDPG probes on AESFlock-v1 and AESFlockIndividual-v1 (N = 25)",
        "",
        "Written by `.venv/bin/python examples/v1_probe.py --table` from the `evaluation.json`",
        "of each folder. Each run is `TrainConfig.for_env(\"AESFlock-v1\")` (`indiv_*`:",
        "`AESFlockIndividual-v1`, 75 gains; the flocking",
        "recipe: w_a 0, gradient clipping at 10, 4 swarms, OU noise 0.2, batch 32, 1000 random",
        "steps first) with the changes in its command; one torch thread. Each model is judged",
        "on the 100 held-out swarms 1,000,000-1,000,099 (deterministic actions), beside the",
        "middle of the box (k, beta, alpha) = (1, 1.5, 0.035) on the same swarms, by v1's shape",
        "criterion. Flocked: % with its 95 % Wilson interval; time: mean time to flock in time",
        "units over the flocked swarms; x middle: the mean ratio of the probe's time to the",
        "middle of the box's on the swarms where both flocked (their number in brackets); x best:",
        "the same against the best constant gains of `examples/v1_baselines.py`'s grid search",
        "(results/v1/baselines_n25.json). CPU: the training's CPU-minutes (the machine's 2",
        "cores were shared with other jobs). Fresh seeds: the model judged again on swarms",
        "2,000,000-2,000,099, which chose nothing (`--fresh NAME ...`), with the middle of the box's",
        "time on them.",
        "",
    ]
    if best is not None:
        times = list(best[1].values())
        lo, hi = wilson_interval(len(times), len(seeds))
        head += [f"Best constant gains {best[0]} on the same swarms: flocked "
                 f"{pct(len(times) / len(seeds))} % ({pct(lo)}-{pct(hi)}), time "
                 f"{sum(times) / len(times):.0f}.", ""]
    head += [
        "| probe | mode | observation | optimiser | critic lr | actor lr | gamma | TD3 delay, noise "
        "| saturation penalty "
        "| seed | env steps "
        "| flocked % (95 % CI) | time | middle % | middle time | x middle (swarms) "
        "| x best (swarms) | CPU min | fresh seeds: flocked %, time vs middle |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    return "\n".join(head + rows + ["", "Commands:", "", "```bash", *commands, "```", ""])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--name", default=None,
                    help="the probe's name: its run in runs/probes/<name>, its results in "
                         "results/agents/probes/<name> (needed but with --quick: quick)")
    ap.add_argument("--env", default="AESFlock-v1")
    ap.add_argument("--steps", type=int_at_least(1), default=30_000)
    ap.add_argument("--seed", type=int_at_least(0), default=0)
    ap.add_argument("--episodes", type=int_at_least(1), default=100)
    ap.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE")
    ap.add_argument("--quick", action="store_true", help="a smoke run into runs/probes_quick: 400 steps, 4 "
                    "episodes (in place of --steps and --episodes)")
    ap.add_argument("--from", dest="from_", metavar="NAME",
                    help="continue probe NAME's run (a copy, in runs/probes/<name>) to --steps; "
                         "its --set must be the same")
    ap.add_argument("--fresh", nargs="*", metavar="NAME", default=None,
                    help="only evaluate these probes again on fresh seeds 2,000,000-2,000,099, "
                         "never used to choose a setting (fresh.json in their folders)")
    ap.add_argument("--table", action="store_true",
                    help="only write the table of the committed probes (README.md there)")
    args = ap.parse_args(argv)
    if args.fresh is not None:
        for name in args.fresh:
            folder = ROOT / "results" / "agents" / "probes" / name
            ev = evaluate_model(load_flock_model(folder / "model.zip"), episodes=args.episodes,
                                seed=FRESH_SEED)
            summary = probe_summary(ev, math.nan)
            del summary["train_cpu_s"]
            (folder / "fresh.json").write_text(json.dumps(
                {"seeds": list(ev.seeds), "probe": summary, **ev.to_dict()}, indent=1) + "\n")
            print(name, json.dumps(summary))
        return 0
    if args.table:
        path = ROOT / "results" / "agents" / "probes" / "README.md"
        path.write_text(table(path.parent))
        print(path)
        return 0
    if args.name is None and not args.quick:  # a full run into results/ needs a name
        ap.error("--name NAME is required (results/agents/probes/NAME), but with --quick")
    args.name = args.name or "quick"
    changes = parse_set(args.set)
    steps, episodes = args.steps, args.episodes
    run_root, out_root = ROOT / "runs" / "probes", ROOT / "results" / "agents" / "probes"
    if args.quick:
        steps, episodes = 400, 4
        changes.setdefault("learning_starts", 100)
        run_root, out_root = ROOT / "runs" / "probes_quick", ROOT / "runs" / "probes_quick_out"
    config = TrainConfig.for_env(args.env, total_steps=steps, seed=args.seed, threads=1,
                                 checkpoint_every=0, **changes)
    run_dir, out = run_root / args.name, out_root / args.name
    if args.quick and run_dir.exists():
        shutil.rmtree(run_dir)
    cpu_before = 0.0
    if args.from_:
        shutil.copytree(run_root / args.from_, run_dir)
        before = json.loads((out_root / args.from_ / "evaluation.json").read_text())
        cpu_before = before["probe"]["train_cpu_s"]
        # The run goes on with its own settings (the recipe may have changed since it ran).
        config = load_run_config(run_dir).replace(total_steps=steps)
    t0 = time.process_time()
    result = run_training(config, run_dir, resume=bool(args.from_), progress_bar=False)
    cpu_s = cpu_before + time.process_time() - t0
    if result.model_path is None:
        print("the run did not finish", file=sys.stderr)
        return 1
    model = load_flock_model(result.model_path)
    ev = evaluate_model(model, episodes=episodes, seed=EVAL.seed)
    data = ev.to_dict()
    data["probe"] = probe_summary(ev, cpu_s)
    data["probe"]["command"] = " ".join(
        [".venv/bin/python", "examples/v1_probe.py"] + [shlex.quote(a) for a in
                                                         (argv if argv is not None else sys.argv[1:])])
    out.mkdir(parents=True, exist_ok=True)
    for name in ("config.json", "episodes.csv"):
        shutil.copy2(run_dir / name, out / name)
    (out / "evaluation.json").write_text(json.dumps(data, indent=1) + "\n")
    small = save_small_model(model, out / "model.zip")
    if small.stat().st_size > SMALL:
        small.unlink()
    p = data["probe"]
    print(json.dumps({k: v for k, v in p.items() if k != "command"}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
