"""The ``sb3-flocking`` command line: simulate, train, evaluate, demo, sweep.

Errors print one line on stderr (``sb3-flocking <command>: error: ...``) and exit non-zero,
without a traceback (set ``SB3_FLOCKING_DEBUG=1`` to see one). torch and SB3 load only inside
the subcommands that need them.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import signal
import sys
import time
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from .settings import SWEEP as _SWEEP
from .settings import TRAIN as _TRAIN

#: Defaults of ``sb3-flocking demo``: about 20 s of training on two cores (reward="flocking"
#: trains four swarms at a time), then a few seconds of evaluation and rendering.
DEMO_STEPS = 6000
DEMO_EPISODE_STEPS = 250
DEMO_EVAL_EPISODES = 3
DEMO_EVAL_EPISODE_STEPS = _TRAIN.episode_steps
#: The demo's reward: ``"flocking"`` (docs/environment.md), which a short run can learn from.
DEMO_REWARD = "flocking"


class CLIError(Exception):
    """A user error: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    """argparse that reports a bad command line in one line (no usage block)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def _int_at_least(low: int) -> Any:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an int >= {low}, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be an int >= {low}, got {value}")
        return value

    parse.__name__ = f"int >= {low}"
    return parse


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not np.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


_POS, _NONNEG = _int_at_least(1), _int_at_least(0)


def _num(value: float) -> str:
    """A default as help text shows it: ``10``, ``0.2``, ``1e-4``."""
    text = f"{value:g}"
    if value and abs(value) < 1e-3 and "e" not in text:
        text = f"{value:.0e}"
    return text.replace("e-0", "e-")


def _robots(text: str) -> int:
    """A swarm size on a square lattice, the one rule of every subcommand's ``--robots``."""
    from .validation import SQUARE_SWARM_RULE, is_square_swarm

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be {SQUARE_SWARM_RULE}, got {text!r}") from None
    if not is_square_swarm(value):
        raise argparse.ArgumentTypeError(f"must be {SQUARE_SWARM_RULE}, got {value}")
    return value


_robots.__name__ = "swarm size"


def _option_names(msg: str, fields: dict[str, str] | None = None) -> str:
    """A library message in the CLI's words: each field it names (``"n_envs must be ..."``,
    ``"steps=40"``) becomes the option (``"--n-envs must be ..."``, ``"--steps 40"``).

    :param fields: option -> field of the library (default: ``train``'s).
    """
    for opt, f in (_TRAIN_FIELDS if fields is None else fields).items():
        flag = "--" + opt.replace("_", "-")
        if msg.startswith(f + " "):
            msg = flag + msg[len(f):]
        msg = re.sub(rf"(?<![\w.-]){re.escape(f)}=", flag + " ", msg)
    return msg


def _program(name: str) -> str:
    """How to call ``name``, an executable of this Python environment, as printed advice: the
    path relative to the working directory when it lies under it (``.venv/bin/sb3-flocking``
    after ``make``), the bare name when that is what the shell finds, else the full path."""
    import shutil

    path = Path(sys.executable).parent / name
    if not path.is_file():
        return name
    found = shutil.which(name)
    if found is not None and Path(found).resolve() == path.resolve():
        return name
    try:
        return str(path.relative_to(Path.cwd()))
    except ValueError:
        return str(path)


# ---------------------------------------------------------------------------- simulate


def _simulate(args: argparse.Namespace) -> int:
    from .envs import MID_GAINS, AESFlockEnv

    from .envs import ACTION_HIGH

    if args.gains is not None:
        outside = [f"{name} {g:g} is outside [0, {high:g}]" for name, g, high in
                   zip(("k", "beta", "alpha"), args.gains, ACTION_HIGH) if not 0 <= g <= high]
        if outside:
            raise CLIError(f"--gains {' '.join(f'{g:g}' for g in args.gains)}: "
                           f"{'; '.join(outside)} (the action box)")
    env = AESFlockEnv(n_robots=args.robots, action_mode="collective", reward=args.reward)
    env.reset(seed=args.seed)
    gains = np.asarray(args.gains if args.gains else MID_GAINS, dtype=np.float32)
    total = 0.0
    print(f"N={args.robots}, constant gains (k, beta, alpha) = {tuple(float(g) for g in gains)}, "
          f"reward={args.reward!r}")
    print(f"{'step':>6} {'reward':>9} {'F_g':>8} {'psi':>6} {'phi':>6} {'strain':>7} flocked")
    for t in range(1, args.steps + 1):
        _, r, term, _, info = env.step(gains)
        total += r
        if t % args.every == 0 or term:
            print(
                f"{t:6d} {r:9.4f} {info['global_force']:8.4f} {info['alignment']:6.3f} "
                f"{info['polarisation']:6.3f} {info['mean_strain']:7.4f} {info['flocked']}"
            )
        if term:
            break
    ttf = info["time_to_flock"]
    print(json.dumps({"return": total, "time_to_flock": None if ttf < 0 else ttf}))
    return 0


# ---------------------------------------------------------------------------- train

#: ``train`` option -> TrainConfig field.
_TRAIN_FIELDS = {
    "robots": "robots", "mode": "mode", "steps": "steps", "seed": "seed",
    "w_force": "w_force", "w_align": "w_align", "w_action": "w_action", "noise": "noise",
    "noise_sigma": "noise_sigma", "n_envs": "n_envs", "episode_steps": "episode_steps",
    "learning_starts": "learning_starts", "lr": "learning_rate", "batch_size": "batch_size",
    "buffer_size": "buffer_size", "checkpoint_every": "checkpoint_every", "device": "device",
    "threads": "threads", "reward": "reward", "optimizer": "optimizer",
    "max_grad_norm": "max_grad_norm", "observation": "observation",
}
#: Options that may change when a run is resumed.
_RESUMABLE = {"steps", "checkpoint_every", "device", "threads"}


def _train_config(args: argparse.Namespace) -> tuple[Any, Path, bool]:
    from .training import TrainConfig, load_run_config

    given = {f: getattr(args, opt) for opt, f in _TRAIN_FIELDS.items()
             if getattr(args, opt) is not None}
    if args.resume is not None:
        run_dir = Path(args.resume)
        if args.out is not None and Path(args.out).resolve() != run_dir.resolve():
            raise CLIError(f"--out {args.out} and --resume {args.resume} name different runs")
        saved = load_run_config(run_dir)
        for opt, f in _TRAIN_FIELDS.items():
            if f in given and f not in _RESUMABLE and given[f] != getattr(saved, f):
                raise CLIError(
                    f"--{opt.replace('_', '-')} {given[f]} does not match the run in {run_dir} "
                    f"({f}={getattr(saved, f)}); only --steps, --checkpoint-every, --device "
                    "and --threads may change on --resume"
                )
        changes = {f: v for f, v in given.items() if f in _RESUMABLE}
        config = TrainConfig.from_dict({**saved.to_dict(), **changes})
        _check_device(config.device)
        return config, run_dir, True
    if args.out is None:
        raise CLIError("--out DIR is required (or --resume DIR to continue a run)")
    try:
        config = TrainConfig(**given)
    except ValueError as e:
        raise CLIError(_option_names(str(e))) from None
    _check_device(config.device)
    return config, Path(args.out), False


def _check_device(device: str) -> None:
    from .training import check_device

    try:
        check_device(device)
    except ValueError as e:
        raise CLIError(_option_names(str(e))) from None


def _say(msg: str) -> None:
    """A note of the library on stderr, in the CLI's words (see :func:`_option_names`)."""
    print(_option_names(msg), file=sys.stderr)


def _train(args: argparse.Namespace) -> int:
    config, run_dir, resume = _train_config(args)
    from .training import run_training

    result = run_training(config, run_dir, resume=resume, progress_bar=not args.no_progress,
                          log=_say)
    return _report_run(result, config)


def _report_run(result: Any, config: Any) -> int:
    if result.signal is not None:
        name = signal.Signals(result.signal).name
        print(
            f"sb3-flocking train: interrupted ({name}) at step {result.num_timesteps} of "
            f"{config.steps}; checkpoint written to {result.checkpoint}; continue with: "
            f"{_program('sb3-flocking')} train --resume {result.run_dir}",
            file=sys.stderr,
        )
        return 128 + int(result.signal)
    print(f"model: {result.model_path} ({result.num_timesteps} steps)", file=sys.stderr)
    return 0


# ---------------------------------------------------------------------------- evaluate


def _evaluate(args: argparse.Namespace) -> int:
    import torch

    from .evaluation import (
        check_model_matches,
        evaluate_model,
        format_table,
        load_flock_model,
        save_gif,
        versus_baseline,
    )
    from .training import FlockModelSpec

    torch.set_num_threads(1)
    if args.gif is not None:
        if Path(args.gif).suffix.lower() != ".gif":
            raise CLIError(f"--gif {args.gif}: the file must end in .gif (it is written as a GIF)")
        _check_writable_file(args.gif, "--gif")
    model = load_flock_model(args.model, device=args.device)
    spec = FlockModelSpec.from_model(model)
    if spec.inferred:
        print(
            f"note: {args.model} carries no env configuration; assuming the defaults for "
            f"N={spec.config.n_robots} {spec.config.action_mode} and w_a={spec.action_weight}",
            file=sys.stderr,
        )
    check_model_matches(spec, args.robots, args.mode, model_name=str(args.model))
    frames: list[np.ndarray] | None = [] if args.gif is not None else None
    ev = evaluate_model(
        model, episodes=args.episodes, seed=args.seed, episode_steps=args.episode_steps,
        baseline=not args.no_baseline, frames=frames, frame_every=args.frame_every,
    )
    if args.json:
        print(json.dumps({"model": str(args.model), **ev.to_dict()}, indent=2))
    else:
        print(_report(ev, format_table, versus_baseline))
    if frames is not None:
        save_gif(frames, args.gif)
        print(f"gif: {args.gif} ({len(frames)} frames)", file=sys.stderr)
    return 0


def _report(ev: Any, format_table: Any, versus_baseline: Any) -> str:
    """The table of an evaluation, with the verdict line under it when there is a baseline."""
    table = format_table(ev)
    return f"{table}\n\n{versus_baseline(ev)}" if ev.baseline else table


def _check_writable_file(path: str, option: str) -> None:
    parent = Path(path).resolve().parent
    if not parent.is_dir() or not os.access(parent, os.W_OK):
        raise CLIError(f"{option} {path}: cannot write into {parent}")


# ---------------------------------------------------------------------------- demo


def _demo(args: argparse.Namespace) -> int:
    from .evaluation import evaluate_model, format_table, load_flock_model, plot_learning_curve
    from .evaluation import save_gif, versus_baseline
    from .training import EPISODES_FILE, MODEL_FILE, TrainConfig, run_training

    out = Path(args.out) if args.out else Path("runs") / time.strftime("demo-%Y%m%d-%H%M%S")
    config = TrainConfig(
        robots=25, mode="collective", steps=args.steps, seed=args.seed,
        episode_steps=args.episode_steps, learning_starts=min(args.episode_steps, args.steps),
        checkpoint_every=0, reward=DEMO_REWARD,
    )
    say = lambda msg: print(msg, file=sys.stderr)  # noqa: E731
    say(
        f"demo: DDPG with the paper's network and hyper-parameters on N=25 robots, collective "
        f"gains, {config.steps} env steps (the paper trains 100,000), with the reward that "
        f"scores flocking (reward='{DEMO_REWARD}'; the paper's eq. 6 is best served by "
        "switching the springs off: docs/environment.md)"
    )
    t0 = time.perf_counter()
    result = run_training(config, out, progress_bar=not args.no_progress, log=say)
    if result.signal is not None:
        return _report_run(result, config)
    say(f"demo: trained in {time.perf_counter() - t0:.0f} s")
    from .callbacks import count_csv_rows

    if count_csv_rows(out / EPISODES_FILE):
        plot_learning_curve(out / EPISODES_FILE, out / "learning_curve.png")
    else:
        say(f"demo: no training episode finished in {config.steps} steps, so no learning curve")
    model = load_flock_model(out / MODEL_FILE)
    say(
        f"demo: evaluating on {args.eval_episodes} unseen seed"
        f"{'s' if args.eval_episodes != 1 else ''} with "
        f"{DEMO_EVAL_EPISODE_STEPS}-step episodes, beside the constant mid-gain baseline"
    )
    frames: list[np.ndarray] = []
    ev = evaluate_model(model, episodes=args.eval_episodes,
                        episode_steps=DEMO_EVAL_EPISODE_STEPS, frames=frames, frame_every=10)
    table = _report(ev, format_table, versus_baseline)
    (out / "evaluation.md").write_text(table + "\n")
    (out / "evaluation.json").write_text(json.dumps(ev.to_dict(), indent=2) + "\n")
    save_gif(frames, out / "episode.gif")
    print(table)
    say(
        f"\ndemo: done in {time.perf_counter() - t0:.0f} s. Everything is in {out}/:\n"
        f"  {'  '.join(sorted(p.name for p in out.iterdir() if not p.name.startswith('.')))}\n"
        f"  evaluate again (the table above): {_program('sb3-flocking')} evaluate "
        f"{out / MODEL_FILE} --episodes {args.eval_episodes} "
        f"--episode-steps {DEMO_EVAL_EPISODE_STEPS}\n"
        f"  TensorBoard: {_program('tensorboard')} --logdir {out / 'tensorboard'}"
    )
    print(out)
    return 0


# ---------------------------------------------------------------------------- sweep


def _sweep(args: argparse.Namespace) -> int:
    from .sweep import SweepSettings, baseline_score, best_summary, run_sweep, trials_table

    settings = SweepSettings(
        robots=args.robots, mode=args.mode, steps=args.steps, episode_steps=args.episode_steps,
        learning_starts=args.learning_starts, buffer_size=args.buffer_size, noise=args.noise,
        noise_sigma=args.noise_sigma, learning_rate=args.lr, tune_noise=args.tune_noise,
        tune_lr=args.tune_lr, seed=args.seed, evals=args.evals, reward=args.reward,
        prune_episodes=args.prune_episodes, eval_episodes=args.eval_episodes,
        eval_episode_steps=args.eval_episode_steps,
    )
    storage = args.storage or os.environ.get(_SWEEP_STORAGE_ENV) or _SWEEP_STORAGE
    study = run_sweep(
        settings, storage=storage, study_name=args.study_name, n_trials=args.n_trials,
        timeout=args.timeout, pruner=args.pruner, sampler_seed=args.sampler_seed,
        heartbeat=args.heartbeat, out=args.out,
    )
    print(f"study {study.study_name!r}: {len(study.trials)} trials")
    print()
    print(trials_table(study))
    print()
    print(best_summary(study, program=_program("sb3-flocking")))
    base = baseline_score(settings)
    ttf = "never" if base.time_to_flock is None else f"{base.time_to_flock:.0f}"
    print(f"baseline (constant mid gains, the same seeds): score {base.value:.6g} (flocked "
          f"{base.flocked:.2f}, time to flock {ttf}, reference return {base.reference_return:.4g})")
    return 0


#: The sweep's defaults, read from sb3_flocking.settings so that the parser loads no torch.
_SWEEP_STORAGE = _SWEEP.storage
_SWEEP_STUDY = _SWEEP.study_name
_SWEEP_HEARTBEAT = _SWEEP.heartbeat
_SWEEP_STORAGE_ENV = _SWEEP.storage_env


def _add_sweep_parser(sub: Any) -> None:
    w = sub.add_parser(
        "sweep", help="Optuna study of the reward weights, shared by workers on many machines",
        description="Search w_F in [10, 20], w_psi and w_a in [1, 3] (and optionally the noise "
        "sigma and learning rate): each trial trains DDPG and is scored on held-out seeds "
        "(flocked fraction, then time to flock, then return; docs/sweeps.md). Run the same "
        "command on several machines with one --storage URL and --study-name to share a study.",
    )
    w.add_argument("--storage", default=None,
                   help="Optuna RDB URL or SQLite file, e.g. postgresql://user:password@host/db "
                   f"for workers on several machines (default: ${_SWEEP_STORAGE_ENV}, else "
                   f"{_SWEEP_STORAGE})")
    w.add_argument("--study-name", default=_SWEEP_STUDY,
                   help=f"study to create or join (default {_SWEEP_STUDY})")
    w.add_argument("--n-trials", type=_NONNEG, default=_SWEEP.n_trials,
                   help="finished trials of the study, all workers together (default "
                   f"{_SWEEP.n_trials}; "
                   "0 prints the table)")
    w.add_argument("--timeout", type=_finite_float, default=None,
                   help="seconds after which this worker starts no new trial")
    w.add_argument("--robots", type=_robots, default=_TRAIN.robots,
                   help=f"swarm size N, a perfect square (default {_TRAIN.robots})")
    w.add_argument("--mode", choices=("collective", "individual"), default=_TRAIN.mode,
                   help=f"action mode (default {_TRAIN.mode})")
    w.add_argument("--steps", type=_POS, default=_SWEEP.steps,
                   help=f"training steps per trial (default {_SWEEP.steps})")
    w.add_argument("--episode-steps", type=_POS, default=_TRAIN.episode_steps,
                   help=f"training episode length (default {_TRAIN.episode_steps})")
    w.add_argument("--learning-starts", type=_NONNEG, default=_TRAIN.learning_starts,
                   help=f"random steps first (default {_TRAIN.learning_starts})")
    w.add_argument("--buffer-size", type=_POS, default=_TRAIN.buffer_size,
                   help=f"replay buffer (default {_TRAIN.buffer_size})")
    w.add_argument("--noise", choices=("ou", "normal", "none"), default=_TRAIN.noise,
                   help=f"exploration noise (default {_TRAIN.noise})")
    w.add_argument("--noise-sigma", type=_finite_float, default=_TRAIN.noise_sigma,
                   help=f"noise scale when not tuned (default {_num(_TRAIN.noise_sigma)})")
    w.add_argument("--lr", type=_finite_float, default=_TRAIN.learning_rate,
                   help=f"learning rate when not tuned (default {_num(_TRAIN.learning_rate)})")
    w.add_argument("--tune-noise", action="store_true", help="also search sigma in [0.05, 0.5]")
    w.add_argument("--tune-lr", action="store_true", help="also search lr in [1e-5, 1e-3]")
    w.add_argument("--reward", choices=("paper", "flocking"), default=_TRAIN.reward,
                   help="paper: search w_F, w_psi, w_a of eq. 6 (default); flocking: search "
                   "w_a in [0, 1] on the flocking reward and recipe")
    w.add_argument("--seed", type=_NONNEG, default=_TRAIN.seed,
                   help=f"training seed of every trial (default {_TRAIN.seed})")
    w.add_argument("--evals", type=_POS, default=_SWEEP.evals,
                   help="evaluations per trial; all but the last feed the pruner (default "
                   f"{_SWEEP.evals})")
    w.add_argument("--prune-episodes", type=_POS, default=_SWEEP.prune_episodes,
                   help=f"episodes of each intermediate evaluation (default {_SWEEP.prune_episodes})")
    w.add_argument("--eval-episodes", type=_POS, default=_SWEEP.eval_episodes,
                   help=f"episodes of the final evaluation (default {_SWEEP.eval_episodes})")
    w.add_argument("--eval-episode-steps", type=_POS, default=_TRAIN.episode_steps,
                   help=f"length of evaluation episodes (default {_TRAIN.episode_steps})")
    w.add_argument("--pruner", choices=("median", "none"), default="median",
                   help="median: stop trials below the median of earlier ones at the same "
                   "step (default median)")
    w.add_argument("--sampler-seed", type=_NONNEG, default=None,
                   help="TPE sampler seed (one worker: a reproducible sweep)")
    w.add_argument("--heartbeat", type=_POS, default=_SWEEP_HEARTBEAT,
                   help="seconds between a trial's heartbeats; a trial silent for twice that "
                   f"is failed and run again (default {_SWEEP_HEARTBEAT})")
    w.add_argument("--out", help="save each finished trial's model in OUT/trial-NNNN/")
    w.set_defaults(func=_sweep)


# ---------------------------------------------------------------------------- parser


def _by_reward(field: str) -> str:
    """``"1 with --reward paper, 0 with --reward flocking"``: a default that follows the reward
    (sb3_flocking.recipes, numpy- and torch-free, so the parser stays light)."""
    from .recipes import RECIPES

    def fmt(value: object) -> str:
        return f"{value:g}" if isinstance(value, float) else str(value)

    return ", ".join(f"{fmt(getattr(r, field))} with --reward {name}" for name, r in RECIPES.items())


def build_parser() -> argparse.ArgumentParser:
    from .version import __version__

    p = _Parser(
        prog="sb3-flocking",
        description="Swarm flocking by the Active Elastic Sheet model, with the DDPG agent of "
        "Bezcioglu et al. (2021): simulate constant gains, train, evaluate, a demo, and "
        "reward-weight sweeps. 'sb3-flocking COMMAND --help' describes each command.",
    )
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser,
                           metavar="{simulate,train,evaluate,demo,sweep}")

    s = sub.add_parser("simulate", help="run one episode with constant gains and print metrics")
    s.add_argument("--robots", type=_robots, default=_TRAIN.robots,
                   help=f"swarm size N, a perfect square (default {_TRAIN.robots})")
    s.add_argument("--steps", type=_POS, default=_TRAIN.episode_steps,
                   help=f"episode length (default {_TRAIN.episode_steps})")
    s.add_argument("--seed", type=_NONNEG, default=0, help="env seed (default 0)")
    s.add_argument("--every", type=_POS, default=100,
                   help="print every this many steps (default 100)")
    s.add_argument("--gains", type=_finite_float, nargs=3, metavar=("K", "BETA", "ALPHA"),
                   help="the gains, inside the action box [0, 2] x [0, 3] x [0, 0.07] "
                   "(default: its middle, 1.0 1.5 0.035)")
    s.add_argument("--reward", choices=("paper", "flocking"), default="paper",
                   help="paper: eq. 6 (default); flocking: scores flocking (docs/environment.md)")
    s.set_defaults(func=_simulate)

    t = sub.add_parser(
        "train", help="train the paper's DDPG agent",
        description="Train DDPG with the paper's network and hyper-parameters. Writes DIR/"
        "model.zip, DIR/config.json, DIR/episodes.csv, TensorBoard logs in DIR/tensorboard "
        "and checkpoints in DIR/checkpoints. Ctrl-C or SIGTERM writes a checkpoint first.",
    )
    t.add_argument("--robots", type=_robots,
                   help=f"swarm size N, a perfect square (default {_TRAIN.robots})")
    t.add_argument("--mode", choices=("collective", "individual"),
                   help=f"default {_TRAIN.mode}")
    t.add_argument("--steps", type=_POS,
                   help=f"total env steps (default {_TRAIN.total_steps}, the paper's)")
    t.add_argument("--seed", type=_NONNEG, help=f"default {_TRAIN.seed}")
    t.add_argument("--out", metavar="DIR", help="run folder (required for a new run)")
    t.add_argument("--resume", metavar="DIR", help="continue the run in DIR to --steps in total")
    t.add_argument("--w-force", type=_finite_float,
                   help=f"w_F of eq. 6 (default {_num(_TRAIN.reward_weights[0])})")
    t.add_argument("--w-align", type=_finite_float,
                   help=f"w_psi of eq. 6 (default {_num(_TRAIN.reward_weights[1])})")
    t.add_argument("--reward", choices=("paper", "flocking"),
                   help="paper: eq. 6 (default); flocking: scores flocking (docs/environment.md)")
    t.add_argument("--w-action", type=_finite_float,
                   help="w_a of eq. 6 (default " + _by_reward("action_weight") + ")")
    t.add_argument("--noise", choices=("ou", "normal", "none"), help=f"default {_TRAIN.noise}")
    t.add_argument("--noise-sigma", type=_finite_float,
                   help="noise scale in the normalised action space [-1, 1] (default "
                   f"{_num(_TRAIN.noise_sigma)})")
    t.add_argument("--n-envs", type=_POS, help="parallel swarms (default " + _by_reward("n_envs") + ")")
    t.add_argument("--episode-steps", type=_POS,
                   help=f"episode length (default {_TRAIN.episode_steps})")
    t.add_argument("--learning-starts", type=_NONNEG,
                   help=f"random steps first (default {_TRAIN.learning_starts})")
    t.add_argument("--lr", type=_finite_float,
                   help=f"learning rate (default {_num(_TRAIN.learning_rate)})")
    t.add_argument("--batch-size", type=_POS, help=f"default {_TRAIN.batch_size}")
    t.add_argument("--buffer-size", type=_POS,
                   help=f"replay buffer (default {_TRAIN.buffer_size})")
    t.add_argument("--checkpoint-every", type=_NONNEG,
                   help=f"steps (default {_TRAIN.checkpoint_every}; 0: end only)")
    t.add_argument("--device", help=f"torch device (default {_TRAIN.device})")
    t.add_argument("--threads", type=_POS, help=f"torch CPU threads (default {_TRAIN.threads})")
    t.add_argument("--observation", choices=("paper", "relative"),
                   help="paper: z-scored grid; relative: the grid with its scale kept (default "
                   + _by_reward("observation") + ")")
    t.add_argument("--optimizer", choices=("sgd", "adam"),
                   help="sgd: the paper's, momentum 0.3 (default); adam: torch's Adam")
    t.add_argument("--max-grad-norm", type=_finite_float,
                   help="clip each network's gradient norm, 0: no clipping (default "
                   + _by_reward("max_grad_norm") + ")")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.set_defaults(func=_train)

    e = sub.add_parser(
        "evaluate", help="evaluate a saved model beside the constant-gain baseline",
        description="Evaluate MODEL.zip (its env is read from the file) with deterministic "
        "actions on seeds never used in training, beside the middle-of-the-box gains.",
    )
    e.add_argument("model", metavar="MODEL.zip", help="a model file (sb3-flocking train's, "
                   "rl-zoo3's, or any SB3 DDPG, TD3 or SAC model of a flocking env)")
    e.add_argument("--episodes", type=_POS, default=10,
                   help="episodes, one per seed (default 10)")
    e.add_argument("--seed", type=_NONNEG, default=None, help="first seed (default 1000000)")
    e.add_argument("--episode-steps", type=_POS, default=None,
                   help="episode length (default: the model's training episodes)")
    e.add_argument("--robots", type=_POS, help="check that the model is for this N")
    e.add_argument("--mode", choices=("collective", "individual"), help="check the action mode")
    e.add_argument("--json", action="store_true", help="print JSON instead of a table")
    e.add_argument("--gif", metavar="OUT.gif", help="render the policy's first episode")
    e.add_argument("--frame-every", type=_POS, default=5,
                   help="GIF: one frame every this many steps (default 5)")
    e.add_argument("--no-baseline", action="store_true",
                   help="leave out the constant mid-gain baseline")
    e.add_argument("--device", default="cpu", help="torch device (default cpu)")
    e.set_defaults(func=_evaluate)

    d = sub.add_parser(
        "demo", help="train briefly, evaluate, and write model, metrics, plot and GIF",
        description=f"Train N=25 collective for {DEMO_STEPS} steps in {DEMO_EPISODE_STEPS}-step "
        f"episodes (shorter than the paper's {_TRAIN.episode_steps}, said in the output), evaluate on "
        f"{DEMO_EVAL_EPISODES} unseen seeds of {DEMO_EVAL_EPISODE_STEPS} steps, plot and render.",
    )
    d.add_argument("--out", metavar="DIR", help="folder (default runs/demo-<date>-<time>)")
    d.add_argument("--steps", type=_POS, default=DEMO_STEPS,
                   help=f"training env steps (default {DEMO_STEPS})")
    d.add_argument("--episode-steps", type=_POS, default=DEMO_EPISODE_STEPS,
                   help=f"training episode length (default {DEMO_EPISODE_STEPS})")
    d.add_argument("--eval-episodes", type=_POS, default=DEMO_EVAL_EPISODES,
                   help=f"evaluation episodes, of {DEMO_EVAL_EPISODE_STEPS} steps each "
                   f"(default {DEMO_EVAL_EPISODES})")
    d.add_argument("--seed", type=_NONNEG, default=0, help="training seed (default 0)")
    d.add_argument("--no-progress", action="store_true", help="no progress bar")
    d.set_defaults(func=_demo)
    _add_sweep_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    prog = f"sb3-flocking {args.command}"
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # noqa: BLE001 - one line, no traceback, for every failure
        if os.environ.get("SB3_FLOCKING_DEBUG"):
            raise
        known = _known_error_types()
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        if isinstance(e, OSError) and e.filename is not None:
            msg = f"{e.filename}: {e.strerror or msg}"
        if not isinstance(e, CLIError):  # the library names its fields; say the options
            msg = _option_names(msg, _COMMAND_FIELDS.get(args.command, {}))
        if not isinstance(e, known):
            msg = f"{type(e).__name__}: {msg} (SB3_FLOCKING_DEBUG=1 shows the traceback)"
        print(f"{prog}: error: {msg}", file=sys.stderr)
        return 2 if isinstance(e, (CLIError, ValueError, TypeError)) else 1


#: Each command's option -> the library field that its errors name.
_COMMAND_FIELDS: dict[str, dict[str, str]] = {
    "train": _TRAIN_FIELDS,
    "simulate": {"robots": "n_robots", "steps": "steps", "seed": "seed"},
    "evaluate": {"episodes": "episodes", "seed": "seed", "episode_steps": "episode_steps",
                 "device": "device", "frame_every": "frame_every"},
    "demo": {"steps": "steps", "episode_steps": "episode_steps", "seed": "seed",
             "eval_episodes": "episodes"},
    "sweep": {opt: opt for opt in (
        "robots", "mode", "steps", "episode_steps", "learning_starts", "buffer_size", "noise",
        "noise_sigma", "tune_noise", "tune_lr", "seed", "evals", "prune_episodes",
        "eval_episodes", "eval_episode_steps", "n_trials", "timeout", "pruner")}
    | {"lr": "learning_rate"},
}


def _known_error_types() -> tuple[type[BaseException], ...]:
    types: list[type[BaseException]] = [CLIError, ValueError, TypeError, OSError]
    if "sb3_flocking.training" in sys.modules:
        types.append(sys.modules["sb3_flocking.training"].RunError)
    return tuple(types)


if __name__ == "__main__":
    sys.exit(main())
