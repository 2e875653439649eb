"""The subcommands of ``sb3-flocking``: simulate, train, evaluate, demo, sweep.

Each imports the layer it runs when it runs, so that the parser (:mod:`sb3_flocking.cli`)
stays free of torch. Errors are :class:`CLIError` (one line, exit status 2) or the
library's, which name fields; :func:`sb3_flocking.cli.main` says those as options.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import signal
import sys
import time
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import atomic_write_text, probe_writable
from ..envs.episodes import as_time, time_units
from ..envs.registry import EPISODE_STEPS
from ..settings import EVAL, SWEEP, TRAIN
from ..stops import exit_status
from ..train_config import RESUMABLE, TrainConfig
from . import options as opts

#: Defaults of ``sb3-flocking simulate``: the env's seed, and how often it prints the metrics.
SIMULATE_SEED = 0
SIMULATE_EVERY = 100
#: The demo's task: the v1 task (real flocks), N = 25, collective gains, its flocking reward.
DEMO_ENV = "AESFlock-v1"
#: Defaults of ``sb3-flocking demo``: under 2 minutes of training on one core (the recipe's
#: four swarms at a time, one decision per 10 time units), judged on validation swarms every
#: quarter, then 100 held-out swarms (``sb3-flocking evaluate --episodes 100``'s), a few seconds.
DEMO_STEPS = 20_000
DEMO_EPISODE_STEPS = EPISODE_STEPS[DEMO_ENV]
DEMO_EVAL_EPISODES = 100
DEMO_EVAL_EPISODE_STEPS = EPISODE_STEPS[DEMO_ENV]
#: The reward of the demo's task (``--reward flocking`` of ``train``).
DEMO_REWARD = "flocking"
#: The demo's observation: the swarm's order (polarisation, strain, alignment) and an MLP,
#: which learns in a short run what the grid's CNN needs the recipe's full 60,000 steps for
#: (at 20,000 steps the grid agent flocked 84 % of the held-out swarms, the middle of the box
#: 92 %; docs/v1_agents.md).
DEMO_OBSERVATION = "order"
#: The committed agent that the demo shows beside its own short run when that one does not
#: beat the middle of the box (results/agents/README.md), relative to the working directory:
#: the recipe's full run on the demo's observation.
COMMITTED_AGENT = Path("results") / "agents" / "n25_collective_order_s0" / "model.zip"
#: What the demo writes beside its run: the report (markdown, JSON), the GIF of a held-out
#: episode and the learning curve (in this order).
DEMO_FILES: tuple[str, ...] = ("evaluation.md", "evaluation.json", "episode.gif",
                               "learning_curve.png")
#: ``train``'s options that are not settings of the run: library argument -> option.
TRAIN_ARGS = {"out": "out", "resume": "resume"}


class CLIError(Exception):
    """A user error: printed as one line, exit status 2."""


class CLIFailure(Exception):
    """A failure while running, said in the command line's words: one line, exit status 1."""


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
    from ..envs import ACTION_HIGH, MID_GAINS, AESFlockEnv

    if args.gains is not None:
        # 15 digits: 2.0000001 is not 2 (which :g would print), as the box's edge is
        outside = [f"{name} {g:.15g} is outside [0, {high:g}]" for name, g, high in
                   zip(("k", "beta", "alpha"), args.gains, ACTION_HIGH) if not 0 <= g <= high]
        if outside:
            raise CLIError(f"--gains {' '.join(f'{g:.15g}' for g in args.gains)}: "
                           f"{'; '.join(outside)} (the action box)")
    from ..envs.registry import EPISODE_STEPS, env_kwargs, registered_id

    env_id = args.env or "AESFlock-v0"
    kwargs = env_kwargs(env_id)
    kwargs["action_mode"] = "collective"  # shared gains: the task of the id's collective twin
    if args.robots is not None:
        if args.env is not None and args.robots != kwargs["n_robots"]:
            _say(f"note: --robots {args.robots} changes {args.env} ({kwargs['n_robots']} "
                 "robots)")
        kwargs["n_robots"] = args.robots
    if args.reward is not None:
        kwargs["reward"] = args.reward
    steps = EPISODE_STEPS[env_id] if args.episode_steps is None else args.episode_steps
    env = AESFlockEnv(**kwargs)
    env.reset(seed=args.seed)
    gains = np.asarray(args.gains if args.gains else MID_GAINS, dtype=np.float32)
    total = 0.0
    # The float32 gains the env gets, to float32's precision (not float64's 0.0350000001...).
    shown = ", ".join(f"{float(g):.7g}" for g in gains)
    c = env.config
    task = registered_id(c) or f"{env_id}'s physics"  # the task that runs, as train says it
    print(f"{task}: N={c.n_robots}, constant gains (k, beta, alpha) = ({shown}), "
          f"reward={c.reward!r}, {time_units(c.time_per_step)} per step")
    print(f"{'step':>6} {'time':>7} {'reward':>9} {'F_g':>8} {'psi':>6} {'phi':>6} "
          f"{'strain':>7} flocked")
    for t in range(1, steps + 1):
        _, r, term, _, info = env.step(gains)
        total += r
        if t % args.every == 0 or term or t == steps:  # and the episode's last step
            print(
                f"{t:6d} {info['time']:7g} {r:9.4f} {info['global_force']:8.4f} "
                f"{info['alignment']:6.3f} {info['polarisation']:6.3f} "
                f"{info['mean_strain']:7.4f} {info['flocked']}"
            )
        if term:
            break
    ttf = info["time_to_flock"]
    print(json.dumps({"return": total, "time_to_flock": None if ttf < 0 else as_time(ttf)}))
    return 0


def _train_config(args: argparse.Namespace,
                  notes: list[str] | None = None) -> tuple[TrainConfig, Path, bool]:
    """The run of ``train``'s options: a new one in ``--out`` or the one in ``--resume``.

    :param notes: where notes on how the options change ``--env``'s task go, in the command
        line's words, for the run to say once its refusals have passed (a refused command
        says only why); None: said at once.
    """
    say = _say if notes is None else (lambda msg: notes.append(opts.option_names(msg)))
    options = opts.train_options()
    given = opts.given(args, options)
    if args.resume is not None:
        from ..training import load_run_config

        run_dir = Path(args.resume)
        if args.out is not None and Path(args.out).resolve() != run_dir.resolve():
            raise CLIError(f"--out {args.out} and --resume {args.resume} name different runs")
        saved = load_run_config(run_dir)
        env = getattr(args, "env", None)
        if env is not None and not opts.is_run_env(env, saved, given):  # the run's: no change
            from ..envs.registry import registered_id

            own = registered_id(saved.env) or (f"{saved.env.n_robots} robots in the "
                                               f"{saved.env.action_mode} mode, of no id")
            raise CLIError(f"--env {env}: a resumed run keeps its env ({own}, in "
                           f"{run_dir}/config.json); leave --env out with --resume")
        for o in options:
            if o.field in given and o.field not in RESUMABLE \
                    and given[o.field] != opts.get(saved, o.field):
                allowed = ", ".join(o2.flag for o2 in options if o2.field in RESUMABLE)
                value = opts.get(saved, o.field)
                theirs = (f"the run has no {o.flag}" if value is None
                          else f"the run's is {' '.join(o.words(value))}")
                raise CLIError(
                    f"{' '.join(o.words(given[o.field]))} does not match the run in {run_dir} "
                    f"({theirs}); only {allowed} may change on --resume"
                )
        config = opts.with_options(saved, {f: v for f, v in given.items() if f in RESUMABLE})
        _check_device(config.device)
        return config, run_dir, True
    if args.out is None:
        raise CLIError("--out DIR is required (or --resume DIR to continue a run)")
    base = opts.base_config(args.env)
    try:
        config = opts.with_options(base, given)
    except ValueError as e:
        raise CLIError(opts.option_names(str(e))) from None
    if args.env is not None:  # the options given change the id's task: say so
        from ..envs.registry import env_kwargs, registered_id

        task = env_kwargs(args.env)
        for field, flag, what in (("n_robots", "--robots", "{} robots"),
                                  ("action_mode", "--mode", "the {} mode")):
            if field in given and given[field] != task[field]:
                now = registered_id(config.env) or "a task of no registered id"
                say(f"note: {flag} {given[field]} changes {args.env} "
                    f"({what.format(task[field])}): the run trains on {now}")
        own = base.env.reward  # a v0 id's is FlockConfig's default
        if "reward" in given and given["reward"] != own:  # the id's task kept, its reward not
            say(f"note: --reward {given['reward']} replaces {args.env}'s {own} reward; the "
                f"recipe's defaults follow {given['reward']}")
    _check_device(config.device)
    return config, Path(args.out), False


def _check_device(device: str) -> None:
    from ..modelspec import check_device

    try:
        check_device(device)
    except ValueError as e:
        raise CLIError(opts.option_names(str(e))) from None


def _say(msg: str) -> None:
    """A note of the library on stderr, in the CLI's words (see :func:`_option_names`)."""
    print(opts.option_names(msg), file=sys.stderr)


def _train(args: argparse.Namespace) -> int:
    notes: list[str] = []
    config, run_dir, resume = _train_config(args, notes)
    from ..training import RunExistsError, run_training

    try:
        result = run_training(config, run_dir, resume=resume,
                              progress_bar=not args.no_progress, log=_say, notes=notes)
    except KeyboardInterrupt as e:  # a second signal, or one before the run's handlers were set
        from ..runfiles import list_checkpoints

        ckpts = list_checkpoints(run_dir)
        if ckpts:  # say what is left to continue from
            print(f"sb3-flocking train: interrupted at once; the newest checkpoint is "
                  f"{ckpts[-1]}; continue with: {_program('sb3-flocking')} train --resume "
                  f"{run_dir}", file=sys.stderr)
            return exit_status(e)
        raise
    except RunExistsError as e:
        if not e.is_run:
            raise CLIError(f"--out {e.run_dir} holds {e.found}, which the run would overwrite; "
                           "choose another --out") from None
        raise CLIError(f"--out {e.run_dir} already holds a run ({e.found}); pass --resume "
                       f"{e.run_dir} to continue it or choose another --out") from None
    return _report_run(result, config)


def _report_run(result: Any, config: TrainConfig) -> int:
    if result.signal is not None:
        name = signal.Signals(result.signal).name
        print(
            f"sb3-flocking train: interrupted ({name}) at step {result.num_timesteps} of "
            f"{config.total_steps}; checkpoint written to {result.checkpoint}; continue with: "
            f"{_program('sb3-flocking')} train --resume {result.run_dir}",
            file=sys.stderr,
        )
        return 128 + int(result.signal)
    print(f"model: {result.model_path} ({result.num_timesteps} steps)", file=sys.stderr)
    from ..runfiles import BEST_MODEL_FILE, SELECTION_FILE

    best = Path(result.run_dir) / BEST_MODEL_FILE
    if best.is_file():  # the policy to evaluate: model.zip is the last one
        print(f"best model: {best} (the best judgement on the validation swarms, "
              f"{SELECTION_FILE})", file=sys.stderr)
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    import torch

    from ..envs.rendering import save_gif
    from ..evaluation import (
        check_held_out,
        evaluate_model,
        format_table,
        save_strip,
        strip_frames,
        versus_baseline,
    )
    from ..modelspec import (
        FlockModelSpec,
        GuessedEnvWarning,
        check_model_matches,
        load_flock_model,
    )

    torch.set_num_threads(1)
    if args.gif is not None:
        if Path(args.gif).suffix.lower() != ".gif":
            raise CLIError(f"--gif {args.gif}: the file must end in .gif (it is written as a GIF)")
        _check_writable_file(args.gif, "--gif")
    if args.strip is not None:
        if Path(args.strip).suffix.lower() != ".png":
            raise CLIError(f"--strip {args.strip}: the file must end in .png (it is written as "
                           "a PNG)")
        _check_writable_file(args.strip, "--strip")
    elif args.strip_times is not None:
        raise CLIError("--strip-times needs --strip OUT.png")
    if args.gif is None and args.frame_every is not None:
        raise CLIError("--frame-every needs --gif OUT.gif")
    if args.strip_times is not None and min(args.strip_times) < 0:
        raise CLIError(f"--strip-times: each time must be >= 0, got {min(args.strip_times):g}")
    model = load_flock_model(args.model, device=args.device)
    spec = FlockModelSpec.from_model(model)
    note = spec.guess_note(str(args.model))
    if note is not None:  # said here once, not again as evaluate_model's warning
        print(f"note: {note}", file=sys.stderr)
    check_model_matches(spec, n_robots=args.robots, action_mode=args.mode,
                        model_name=str(args.model))
    first = EVAL.seed if args.seed is None else args.seed
    check_held_out(spec, range(first, first + args.episodes))  # a held-out evaluation
    render = args.gif is not None or args.strip is not None
    frames: list[np.ndarray] | None = [] if render else None
    # The frames rendered: the GIF's, every --frame-every steps, and the strip's few, from the
    # reset's (step 0) to the end's (step length).
    dt = spec.config.time_per_step
    length = args.episode_steps or spec.max_episode_steps
    every = EVAL.frame_every if args.frame_every is None else args.frame_every
    # every --frame-every steps from the reset's, and the end's too ("from the reset to the end")
    gif_steps = (sorted(set(range(0, length + 1, every)) | {length}) if args.gif is not None
                 else [])
    picks = (strip_frames(length, dt, args.strip_times) if args.strip is not None
             else [])
    wanted = sorted(set(gif_steps) | set(picks))
    with _noted(GuessedEnvWarning):
        ev = evaluate_model(
            model, episodes=args.episodes, seed=args.seed, episode_steps=args.episode_steps,
            baseline=not args.no_baseline, frames=frames, frame_steps=wanted,
        )
    if args.json:
        print(json.dumps({"model": str(args.model), **ev.to_dict()}, indent=2))
    else:
        print(_report(ev, format_table, versus_baseline))
    ran = ev.policy[0].length or length  # the first episode's steps, to its swarm's divergence
    if frames is not None and args.strip is not None and len(frames) < len(wanted):
        # Its swarm diverged (at its last step too): the strip shows the episode from start to
        # its last frame, the step before the divergence: its steps picked again from there,
        # and the evaluation run again for them, as it ran to there (the same seeds, so the
        # same batch: one episode alone is not its swarm in a batch, docs/evaluation.md).
        picks = strip_frames(ran - 1, dt, args.strip_times)
        wanted, frames = sorted(set(gif_steps) | set(picks)), []
        with _noted(GuessedEnvWarning):
            evaluate_model(model, episodes=args.episodes, seed=args.seed, episode_steps=ran,
                           baseline=False, frames=frames, frame_steps=wanted)
    by_step = dict(zip(wanted, frames or []))  # those the episode reached, in order
    if args.strip is not None:
        end = max(by_step)  # the strip's last frame: the end, or the step before a divergence
        picks = [min(p, end) for p in picks]
        past = [t for t in args.strip_times or () if t > end * dt]
        if past:  # held to the last frame: said, not silent
            _say(f"note: --strip-times {', '.join(f'{t:g}' for t in past)} past the first "
                 f"episode's last frame (t = {end * dt:g}): shown at it")
    if args.gif is not None:
        kept = [by_step[t] for t in gif_steps if t in by_step]
        save_gif(kept, args.gif)
        print(f"gif: {args.gif} ({len(kept)} frames)", file=sys.stderr)
    if args.strip is not None:
        save_strip([by_step[t] for t in picks], args.strip)
        print(f"strip: {args.strip} (seed {ev.seeds[0]}, t = "
              f"{', '.join(f'{t * dt:g}' for t in picks)})", file=sys.stderr)
    return 0


@contextmanager
def _noted(category: type[Warning]) -> Iterator[None]:
    """Warnings of ``category`` left out: the command has said it as a note."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category)
        yield


def _report(ev: Any, format_table: Any, versus_baseline: Any) -> str:
    """The table of an evaluation, with the verdict line under it when there is a baseline."""
    table = format_table(ev)
    return f"{table}\n\n{versus_baseline(ev)}" if ev.baseline else table


def _check_writable_file(path: str, option: str) -> None:
    """Refuse, before any work, a file that cannot be written: a folder's name, or a place
    where no file can be made (tried, as the atomic write will: beside it)."""
    if Path(path).is_dir():
        raise CLIError(f"{option} {path}: a folder; give the name of a file in it")
    parent = Path(path).resolve().parent
    if not parent.is_dir():
        raise CLIError(f"{option} {path}: cannot write into {parent} (no such folder)")
    try:
        probe_writable(parent)
    except OSError as e:
        raise CLIError(f"{option} {path}: cannot write into {parent} ({e.strerror or e})") from None


# ---------------------------------------------------------------------------- demo


def _demo(args: argparse.Namespace) -> int:
    from ..evaluation import evaluate_model, format_table, plot_learning_curve
    from ..envs.rendering import save_gif
    from ..evaluation import beats_baseline, versus_baseline
    from ..modelspec import load_flock_model
    from ..runfiles import BEST_MODEL_FILE, EPISODES_FILE, MODEL_FILE
    from ..training import (
        RunExistsError,
        RunSetupError,
        check_no_run,
        check_resumable,
        prepare_run_dir,
        run_training,
    )

    out = Path(args.out) if args.out else Path("runs") / time.strftime("demo-%Y%m%d-%H%M%S")
    config = TrainConfig.for_env(
        DEMO_ENV, total_steps=args.steps, seed=args.seed, episode_steps=args.episode_steps,
        learning_starts=min(args.episode_steps, args.steps // 2), checkpoint_every=0,
        select_every=max(1, args.steps // 4), observation=DEMO_OBSERVATION,
    )
    # The library's notes name its fields; the demo says them as its options.
    say = lambda msg: print(opts.option_names(msg, DEMO_ARGS), file=sys.stderr)  # noqa: E731
    resume = False
    try:  # the refusals first
        check_no_run(prepare_run_dir(out), also=DEMO_FILES)
    except RunExistsError as e:
        try:  # this very demo, interrupted (or done): it goes on from its checkpoint
            if not e.is_run:  # files of something else
                raise CLIError(f"--out {e.run_dir} holds {e.found}, which the demo would "
                               "overwrite; choose another --out") from None
            check_resumable(e.run_dir, config)
            resume = True
        except RunSetupError:
            raise CLIError(f"--out {e.run_dir} already holds a run ({e.found}) of other "
                           "settings than this demo's; choose another --out (to train that "
                           f"run further: {_program('sb3-flocking')} train --resume "
                           f"{e.run_dir})") from None
    c = config.env
    say(
        f"demo: DDPG on {DEMO_ENV}, the v1 task (N={c.n_robots} robots on a triangular sheet, "
        f"collective gains, one decision every {c.time_per_step:g} time units, a swarm "
        f"flocked when it is aligned, relaxed and keeps its shape), with the flocking recipe "
        f"of '{_program('sb3-flocking')} train --env {DEMO_ENV} --observation "
        f"{DEMO_OBSERVATION}' (the swarm's order seen by an MLP), for {config.total_steps} "
        f"env steps (the recipe trains {TrainConfig.for_env(DEMO_ENV).total_steps}); the "
        f"policy is judged every {config.select_every} steps on {config.select_episodes} "
        "validation swarms and the best one kept"
    )
    t0 = time.perf_counter()
    if resume:
        say(f"demo: {out} holds this demo's run; it goes on from there")
    result = run_training(config, out, resume=resume, progress_bar=not args.no_progress,
                          log=say)
    if result.signal is not None:
        name = signal.Signals(result.signal).name
        say(f"demo: interrupted ({name}) at step {result.num_timesteps} of "
            f"{config.total_steps}; checkpoint written to {result.checkpoint}; continue the "
            f"demo with: {_demo_command(args, out)}")
        return 128 + int(result.signal)
    say(f"demo: trained in {time.perf_counter() - t0:.0f} s")
    from ..callbacks import count_csv_rows

    if count_csv_rows(out / EPISODES_FILE):
        plot_learning_curve(out / EPISODES_FILE, out / DEMO_FILES[-1])
    else:
        say(f"demo: no training episode finished in {config.total_steps} steps, so no learning curve")
    kept = out / BEST_MODEL_FILE if (out / BEST_MODEL_FILE).is_file() else out / MODEL_FILE
    say(
        f"demo: evaluating {kept.name} on {args.eval_episodes} held-out swarm"
        f"{'s' if args.eval_episodes != 1 else ''} ({DEMO_EVAL_EPISODE_STEPS} decisions, "
        f"{DEMO_EVAL_EPISODE_STEPS * c.time_per_step:g} time units each), beside the middle of "
        "the box on the same swarms"
    )
    frames: list[np.ndarray] = []
    try:
        ev = evaluate_model(load_flock_model(kept), episodes=args.eval_episodes,
                            episode_steps=DEMO_EVAL_EPISODE_STEPS, frames=frames, frame_every=1)
    except KeyboardInterrupt as e:  # Ctrl-C, or SIGTERM (the command line's Terminated)
        say(f"demo: interrupted while evaluating; the trained policy is kept ({kept}); "
            f"evaluate it with the same command: {_demo_command(args, out)}")
        return exit_status(e)
    table = _report(ev, format_table, versus_baseline)
    report, report_json, gif, _ = DEMO_FILES
    atomic_write_text(out / report, table + "\n")
    atomic_write_text(out / report_json, json.dumps(ev.to_dict(), indent=2) + "\n")
    save_gif(frames, out / gif, fps=5)
    print(table)
    if not beats_baseline(ev):
        _demo_committed(ev, args.eval_episodes, say)
    say(
        f"\ndemo: done in {time.perf_counter() - t0:.0f} s. Everything is in {out}/:\n"
        f"  {'  '.join(sorted(p.name for p in out.iterdir() if not p.name.startswith('.')))}\n"
        f"  evaluate again (the table above): {_program('sb3-flocking')} evaluate "
        f"{kept} --episodes {args.eval_episodes} --episode-steps {DEMO_EVAL_EPISODE_STEPS}\n"
        f"  TensorBoard: {_program('tensorboard')} --logdir {out / 'tensorboard'}"
    )
    print(out)
    return 0


def _demo_command(args: argparse.Namespace, out: Path) -> str:
    """The ``demo`` command of ``args`` in ``out``: it continues that demo."""
    words = [_program("sb3-flocking"), "demo", "--out", str(out)]
    for flag, value, default in (("--steps", args.steps, DEMO_STEPS),
                                 ("--episode-steps", args.episode_steps, DEMO_EPISODE_STEPS),
                                 ("--eval-episodes", args.eval_episodes, DEMO_EVAL_EPISODES),
                                 ("--seed", args.seed, TRAIN.seed)):
        if value != default:
            words += [flag, str(value)]
    return " ".join(map(shlex.quote, words))


def _demo_committed(ev: Any, episodes: int, say: Any) -> None:
    """Say that the short run did not beat the middle of the box, and show the committed
    agent on the same swarms (when the working directory holds it: a clone of the
    repository)."""
    from ..evaluation import evaluate_model, format_table, versus_baseline
    from ..modelspec import load_flock_model

    say(f"\ndemo: this run of {ev.spec.config.n_robots} robots did not beat the middle of the "
        "box in its short training.")
    if not COMMITTED_AGENT.is_file():
        say(f"demo: the committed agent ({COMMITTED_AGENT}, in a clone of the repository) is "
            "not here to show beside it")
        return
    say(f"demo: the committed agent {COMMITTED_AGENT} (the recipe's full run) on the same "
        "swarms:")
    committed = evaluate_model(load_flock_model(COMMITTED_AGENT), episodes=episodes,
                               seed=ev.seeds[0])
    print("\n" + _report(committed, format_table,
                         lambda e: versus_baseline(e, who="the committed agent")))


#: ``demo``'s options that are arguments of the library: library argument -> option.
DEMO_ARGS = {"out": "out", "episodes": "eval_episodes"}


# ---------------------------------------------------------------------------- sweep

#: ``sweep``'s options that are not settings of the study: library argument -> option.
SWEEP_ARGS = {"storage": "storage", "study_name": "study_name", "n_trials": "n_trials",
              "timeout": "timeout", "pruner": "pruner", "sampler_seed": "sampler_seed",
              "heartbeat": "heartbeat", "out": "out"}


def sweep_settings(args: argparse.Namespace) -> Any:
    """The :class:`~sb3_flocking.sweep.SweepSettings` of ``sweep``'s options."""
    from ..sweep_settings import SEARCHED_FIELDS, SweepSettings, default_trial

    base = default_trial()
    if getattr(args, "env", None) is not None:
        base = opts.base_config(args.env, total_steps=base.total_steps,
                                checkpoint_every=base.checkpoint_every)
    given = opts.given(args, opts.train_options(SEARCHED_FIELDS))
    # A trial's length is the sweep's (SWEEP.total_steps), whatever the reward's recipe says.
    given.setdefault("total_steps", base.total_steps)
    train = opts.with_options(base, given)
    own = opts.given(args, opts.dataclass_options(SweepSettings, {"train"}))
    for tune, field, what in (("tune_lr", "learning_rate", "the learning rate"),
                              ("tune_noise", "noise_sigma", "the noise sigma")):
        if own.get(tune) and field in given:  # the search would replace it, unread
            flag = opts.option_names(field)
            raise CLIError(f"{opts.option_names(tune)} searches {what}; give it or {flag}, "
                           f"not both ({flag} {given[field]:g} would be replaced by each "
                           "trial's draw)")
    return SweepSettings(train=train, **own)


def _sweep(args: argparse.Namespace) -> int:
    from ..sweep.storage import require_optuna

    try:
        require_optuna()
    except ModuleNotFoundError as e:
        raise CLIFailure(str(e)) from None
    from ..sweep import baseline_score, best_summary, best_trial, run_sweep, trials_table

    settings = sweep_settings(args)
    storage = args.storage or os.environ.get(SWEEP.storage_env) or SWEEP.storage
    # SIGTERM (the command line's handler) stops a worker as Ctrl-C does: its trial FAIL at
    # once and queued again, not RUNNING until the heartbeat runs out; it ends with 143.
    study = run_sweep(
        settings, storage=storage, study_name=args.study_name, n_trials=args.n_trials,
        timeout=args.timeout, pruner=args.pruner, sampler_seed=args.sampler_seed,
        heartbeat=args.heartbeat, out=args.out,
        log=lambda msg: print(opts.option_names(msg, SWEEP_ARGS), file=sys.stderr, flush=True),
    )
    if args.n_trials == 0:  # a read: the study's settings, not the options', make its baseline
        from ..sweep.storage import SETTINGS_ATTR, stored_settings

        if SETTINGS_ATTR in study.user_attrs:
            settings = stored_settings(study.user_attrs[SETTINGS_ATTR])
    print(f"study {study.study_name!r}: {len(study.trials)} trials")
    print()
    print(trials_table(study))
    print()
    print(best_summary(study))
    found = best_trial(study)
    if found is not None:
        best, config = found
        command = opts.train_command(config, _program("sb3-flocking"),
                                     f"runs/best-trial-{best.number}")
        from ..recipes import recipe

        reward = config.env.reward
        whose = "the paper's" if reward == "paper" else f"the {reward} recipe's"
        print(f"its settings: {command}\n(the same with --steps {recipe(reward).total_steps} "
              f"trains it with {whose} budget)")
    base = baseline_score(settings)
    ttf = "never" if base.time_to_flock is None else f"{base.time_to_flock:.0f}"
    print(f"baseline (constant mid gains, the same seeds): score {base.value:.6g} (flocked "
          f"{base.flocked:.2f}, time to flock {ttf}, reference return {base.reference_return:.4g})")
    return 0
