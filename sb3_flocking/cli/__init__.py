"""The ``sb3-flocking`` command line: simulate, train, evaluate, demo, sweep.

Errors print one line on stderr (``sb3-flocking <command>: error: ...``) without a traceback
(set ``SB3_FLOCKING_DEBUG=1`` to see one), and exit with 2 for a bad command line (an
option's value, or a path it names that cannot be used) and 1 for a failure while running
(:data:`EXIT_USAGE`, :data:`EXIT_FAILURE`). The parser is built here from
the settings' fields (:mod:`sb3_flocking.cli.options`) and loads no torch; the subcommands
(:mod:`sb3_flocking.cli.commands`) import torch and SB3 only when they run.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
from typing import Any, NoReturn

from ..envs.actions import ACTION_HIGH, ACTION_MODES, MID_GAINS
from ..envs.config import REWARDS, FlockConfig
from ..envs.registry import ENV_IDS
from ..settings import EVAL, SWEEP, TRAIN
from ..stops import exit_status, raise_terminated
from ..sweep_settings import (FLOCKING_W_ACTION_RANGE, PRUNERS, SEARCHED_FIELDS,
                              W_ACTION_RANGE, W_ALIGN_RANGE, W_FORCE_RANGE,
                              SweepSettings, default_trial, range_text)
from ..train_config import TrainConfig
from ..validation import SQUARE_SWARM_RULE
from . import commands
from . import options as opts
from .._deprecation import retire
from .commands import CLIError, CLIFailure

_ENV = FlockConfig()
#: Help of ``--env`` for every command that takes it: ``recipe`` is :data:`_RECIPE_HELP`
#: where the command trains, else empty.
ENV_HELP = ("a registered task, its env and episode length: AESFlock-v0 and its siblings "
            "(the paper's set-up, the default) or AESFlock-v1 and its siblings (real flocks; "
            "their reward is flocking{recipe}); "
            "the other options change it; one of " + ", ".join(ENV_IDS))
#: What a flocking reward brings, where a command trains.
_RECIPE_HELP = ", so the defaults marked 'with --reward flocking' apply"


class _Parser(argparse.ArgumentParser):
    """argparse that reports a bad command line in one line (no usage block)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def _add_sweep_parser(sub: Any) -> None:
    w = sub.add_parser(
        "sweep", help="Optuna study of the reward weights, shared by workers on many machines",
        description=f"Search w_F in {range_text(W_FORCE_RANGE)}, w_psi in "
        f"{range_text(W_ALIGN_RANGE)} and w_a in {range_text(W_ACTION_RANGE)} (and optionally "
        "the noise sigma and learning rate): each trial trains DDPG and is scored on held-out "
        "seeds (flocked fraction, then time to flock, then return). Run the same "
        "command on several machines with one --storage URL and --study-name to share a study.",
    )
    w.add_argument("--storage", type=opts.URL, default=None,
                   help="Optuna RDB URL or SQLite file, e.g. postgresql://user:password@host/db "
                   f"for workers on several machines (default: ${SWEEP.storage_env}, else "
                   f"{SWEEP.storage})")
    w.add_argument("--study-name", default=SWEEP.study_name,
                   help=f"study to create or join (default {SWEEP.study_name})")
    w.add_argument("--n-trials", type=opts.NONNEG, default=SWEEP.n_trials,
                   help="finished trials of the study, all workers together (default "
                   f"{SWEEP.n_trials}; 0 prints the table of an existing study, whatever its "
                   "settings)")
    w.add_argument("--timeout", type=opts.finite_float, default=None,
                   help="seconds after which this worker starts no new trial")
    w.add_argument("--env", choices=ENV_IDS, metavar="ID", default=None,
                   help=ENV_HELP.format(recipe=_RECIPE_HELP))
    # Every trial's run: the fields of TrainConfig that the search does not set.
    opts.add_train_options(w, default_trial(), exclude=SEARCHED_FIELDS, help={
        "total_steps": "training env steps per trial",
        "reward": "paper: search w_F, w_psi, w_a of eq. 6; flocking: search w_a in "
                  f"{range_text(FLOCKING_W_ACTION_RANGE)} on the flocking reward and recipe",
        "noise_sigma": "noise scale when not tuned",
        "learning_rate": "learning rate when not tuned",
        "seed": "training seed of every trial",
        "select_every": "kept in each trial's settings and in the train command printed for "
                        "it, which then selects on validation swarms; a trial itself is "
                        "scored on its last policy",
    }, own=("total_steps",))
    own = opts.dataclass_options(SweepSettings, exclude={"train"})
    defaults = SweepSettings()
    opts.add_options(w, own, {o.field: str(getattr(defaults, o.field)) for o in own
                              if o.kind != "bool" and o.field != "eval_episode_steps"})
    w.add_argument("--pruner", choices=PRUNERS, default=SWEEP.pruner,
                   help="median: stop trials below the median of earlier ones at the same "
                   f"step (default {SWEEP.pruner})")
    w.add_argument("--sampler-seed", type=opts.NONNEG, default=None,
                   help="TPE sampler seed (one worker: a reproducible sweep)")
    w.add_argument("--heartbeat", type=opts.POS, default=SWEEP.heartbeat,
                   help="seconds between a trial's heartbeats; a trial silent for twice that "
                   f"is failed and run again (default {SWEEP.heartbeat})")
    w.add_argument("--out", type=opts.FOLDER,
                   help="save each completed trial's model in OUT/trial-NNNN/ (a pruned "
                   "one's is not kept)")
    w.set_defaults(func=commands._sweep)


def build_parser() -> argparse.ArgumentParser:
    from ..version import __version__

    p = _Parser(
        prog="sb3-flocking",
        description="Swarm flocking by the Active Elastic Sheet model, with the DDPG agent of "
        "Bezcioglu et al. (2021): simulate constant gains, train, evaluate, a demo, and "
        "reward-weight sweeps. 'sb3-flocking COMMAND --help' describes each command.",
    )
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser,
                           metavar="{simulate,train,evaluate,demo,sweep}")

    s = sub.add_parser(
        "simulate", help="run one episode with constant gains and print metrics",
        description="Run one episode with constant gains and print its metrics every --every "
        "steps and at its end, then a JSON line: the return (the env's rewards summed, without "
        "eq. 6's action term, which the training wrapper adds with w_a) and the time to "
        "flock.")
    s.add_argument("--env", choices=ENV_IDS, metavar="ID", default=None,
                   help=ENV_HELP.format(recipe=""))
    s.add_argument("--robots", type=opts.robots, default=None,
                   help=f"swarm size N, {SQUARE_SWARM_RULE} (default: the env's; "
                   f"{_ENV.n_robots} without --env)")
    s.add_argument("--episode-steps", type=opts.POS, default=None,
                   help=f"episode length in env steps (default: the env's; "
                   f"{TRAIN.episode_steps} without --env)")
    s.add_argument("--steps", type=opts.POS, dest="episode_steps", action=opts.Deprecated,
                   help=argparse.SUPPRESS)  # the former name of --episode-steps
    s.add_argument("--seed", type=opts.NONNEG, default=commands.SIMULATE_SEED,
                   help=f"env seed (default {commands.SIMULATE_SEED})")
    s.add_argument("--every", type=opts.POS, default=commands.SIMULATE_EVERY,
                   help=f"print every this many steps (default {commands.SIMULATE_EVERY})")
    s.add_argument("--gains", type=opts.finite_float, nargs=3, metavar=("K", "BETA", "ALPHA"),
                   help="the gains, inside the action box "
                   f"{' x '.join(range_text((0.0, h)) for h in ACTION_HIGH)} "
                   f"(default: its middle, {' '.join(f'{g:g}' for g in MID_GAINS)})")
    s.add_argument("--reward", choices=REWARDS, default=None,
                   help="paper: eq. 6 (the default without --env); flocking: a dense score of "
                   "the flocked criterion (the v1 ids' reward)")
    s.set_defaults(func=commands._simulate)

    t = sub.add_parser(
        "train", help="train the paper's DDPG agent",
        description="Train DDPG with the paper's network: with the paper's hyper-parameters, "
        "or, with --reward flocking (every -v1 id's), the flocking recipe. Writes DIR/"
        "model.zip, DIR/config.json, DIR/episodes.csv, TensorBoard logs in DIR/tensorboard "
        "and checkpoints in DIR/checkpoints, and with model selection (--select-every, the "
        "recipe's) DIR/best_model.zip and DIR/selection.csv. Ctrl-C or SIGTERM writes a "
        "checkpoint first.",
    )
    t.add_argument("--out", metavar="DIR", type=opts.FOLDER,
                   help="run folder (required for a new run)")
    t.add_argument("--resume", metavar="DIR", type=opts.FOLDER,
                   help="continue the run in DIR to --steps in total")
    t.add_argument("--env", choices=ENV_IDS, metavar="ID", default=None,
                   help=ENV_HELP.format(recipe=_RECIPE_HELP))
    opts.add_train_options(t, TrainConfig())
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.set_defaults(func=commands._train)

    e = sub.add_parser(
        "evaluate", help="evaluate a saved model beside the constant-gain baseline",
        description="Evaluate MODEL.zip (its env is read from the file) with deterministic "
        "actions on seeds never used in training, beside the middle-of-the-box gains.",
    )
    e.add_argument("model", metavar="MODEL.zip", type=opts.FILE,
                   help="a model file (sb3-flocking train's, "
                   "rl-zoo3's, or any SB3 DDPG, TD3 or SAC model of a flocking env)")
    e.add_argument("--episodes", type=opts.POS, default=EVAL.episodes,
                   help=f"episodes, one per seed (default {EVAL.episodes})")
    e.add_argument("--seed", type=opts.NONNEG, default=None,
                   help=f"first seed (default {EVAL.seed})")
    e.add_argument("--episode-steps", type=opts.POS, default=None,
                   help="episode length (default: the model's training episodes)")
    e.add_argument("--robots", type=opts.robots,
                   help=f"check that the model is for this N, {SQUARE_SWARM_RULE}")
    e.add_argument("--mode", choices=ACTION_MODES, help="check the action mode")
    e.add_argument("--json", action="store_true", help="print JSON instead of a table")
    e.add_argument("--gif", metavar="OUT.gif", type=opts.FILE,
                   help="render the policy's first episode")
    e.add_argument("--frame-every", type=opts.POS, default=None,
                   help=f"GIF: one frame every this many steps (default {EVAL.frame_every}; "
                   "needs --gif)")
    e.add_argument("--strip", metavar="OUT.png", type=opts.FILE,
                   help="a frame strip of the policy's first episode: the swarm at a few "
                   f"times, in rows of {EVAL.strip_columns}")
    e.add_argument("--strip-times", metavar="T", type=opts.finite_float, nargs="+",
                   help=f"the strip's times in time units (default: {EVAL.strip_frames} "
                   "from the start to the end of the episode)")
    e.add_argument("--no-baseline", action="store_true",
                   help="leave out the constant mid-gain baseline")
    e.add_argument("--device", default=TRAIN.device,
                   help=f"torch device (default {TRAIN.device})")
    e.set_defaults(func=commands._evaluate)

    d = sub.add_parser(
        "demo", help="train briefly, evaluate, and write model, metrics, plot and GIF",
        description=f"Train on {commands.DEMO_ENV} (the v1 task, N=25 collective) for "
        f"{commands.DEMO_STEPS} steps in {commands.DEMO_EPISODE_STEPS}-step episodes with the "
        f"flocking recipe on the {commands.DEMO_OBSERVATION} observation, keep the policy that "
        f"did best on validation swarms, evaluate it on "
        f"{commands.DEMO_EVAL_EPISODES} unseen seeds of {commands.DEMO_EVAL_EPISODE_STEPS} steps "
        "beside the middle of the box, plot and render.",
    )
    d.add_argument("--out", metavar="DIR", type=opts.FOLDER,
                   help="folder (default runs/demo-<date>-<time>)")
    d.add_argument("--steps", type=opts.POS, default=commands.DEMO_STEPS,
                   help=f"training env steps (default {commands.DEMO_STEPS})")
    d.add_argument("--episode-steps", type=opts.POS, default=commands.DEMO_EPISODE_STEPS,
                   help=f"training episode length (default {commands.DEMO_EPISODE_STEPS})")
    d.add_argument("--eval-episodes", type=opts.POS, default=commands.DEMO_EVAL_EPISODES,
                   help=f"evaluation episodes, of {commands.DEMO_EVAL_EPISODE_STEPS} steps each "
                   f"(default {commands.DEMO_EVAL_EPISODES})")
    d.add_argument("--seed", type=opts.NONNEG, default=TRAIN.seed,
                   help=f"training seed (default {TRAIN.seed})")
    d.add_argument("--no-progress", action="store_true", help="no progress bar")
    d.set_defaults(func=commands._demo)
    _add_sweep_parser(sub)
    return p


def _raise_terminated(signum: int, frame: Any) -> None:
    """SIGTERM as :class:`~sb3_flocking.stops.Terminated`, where the command was: a file being
    written is left as it was, a sweep's trial is queued again, and the command ends with
    143. ``train`` writes a checkpoint first while it runs, by its own handler."""
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # a second one would cut the clean-up short
    raise_terminated(signum, frame)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    prog = f"sb3-flocking {args.command}"
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _raise_terminated) if main_thread else None
    try:
        return args.func(args)
    except KeyboardInterrupt as e:  # Ctrl-C, or SIGTERM (Terminated, a run's second stop)
        status = exit_status(e)
        if not getattr(e, "said", False):  # training.InterruptedSaid: already said
            what = ("terminated (SIGTERM)" if status == 128 + signal.SIGTERM
                    else "interrupted")
            print(f"{prog}: {what}", file=sys.stderr)
        return status
    except BrokenPipeError:  # the reader went away (``... | head``): stop quietly, as cat does
        try:  # and let Python's flush at exit write nowhere instead of failing again
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError):
            pass
        return EXIT_BROKEN_PIPE
    except Exception as e:  # noqa: BLE001 - one line, no traceback, for every failure
        if os.environ.get("SB3_FLOCKING_DEBUG"):
            raise
        known = _known_error_types()
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        if isinstance(e, OSError) and e.filename is not None:
            msg = f"{e.filename}: {e.strerror or msg}"
        if not isinstance(e, (CLIError, CLIFailure)):  # the library names fields; say options
            msg = opts.option_names(msg, _COMMAND_FIELDS.get(args.command, {}))
        if not isinstance(e, known):
            msg = f"{type(e).__name__}: {msg} (SB3_FLOCKING_DEBUG=1 shows the traceback)"
        print(f"{prog}: error: {msg}", file=sys.stderr)
        return EXIT_USAGE if isinstance(e, _usage_error_types()) else EXIT_FAILURE
    finally:
        if main_thread:  # main() called from Python leaves the caller's handler as it was
            signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)


#: Exit status of a bad command line: an option's value, or a path it names that cannot be used
#: (a missing model file or --resume folder, an --out that cannot be written or holds a run).
EXIT_USAGE = 2
#: Exit status when the reader of the output went away: a shell's for SIGPIPE (128 + 13).
EXIT_BROKEN_PIPE = 141
#: Exit status of a failure while running (networks that diverge, a checkpoint that cannot
#: be read, an install that lacks an extra, an unexpected error).
EXIT_FAILURE = 1


def _usage_error_types() -> tuple[type[BaseException], ...]:
    """The errors that mean the command line is wrong: :data:`EXIT_USAGE`."""
    types: list[type[BaseException]] = [CLIError, ValueError, TypeError]
    if "sb3_flocking.training" in sys.modules:
        types.append(sys.modules["sb3_flocking.training"].RunSetupError)
    return tuple(types)


#: Each command's own arguments of the library -> its options (without ``--``), beside the
#: settings' fields (:func:`sb3_flocking.cli.options.field_flags`).
_COMMAND_FIELDS: dict[str, dict[str, str]] = {
    "train": commands.TRAIN_ARGS,
    "simulate": {"n_robots": "robots"},
    "evaluate": {"episodes": "episodes", "frame_every": "frame_every"},
    "demo": commands.DEMO_ARGS,
    "sweep": commands.SWEEP_ARGS,
}


def _option_names(msg: str, fields: dict[str, str] | None = None) -> str:
    """:func:`sb3_flocking.cli.options.option_names` (its former name)."""
    return opts.option_names(msg, fields)


def _known_error_types() -> tuple[type[BaseException], ...]:
    types: list[type[BaseException]] = [CLIError, CLIFailure, ValueError, TypeError, OSError]
    if "sb3_flocking.training" in sys.modules:
        types.append(sys.modules["sb3_flocking.training"].RunError)
    return tuple(types)


# Named here before cli/commands.py held them.
retire(__name__, {name: f"sb3_flocking.cli.commands:{name}" for name in (
    "DEMO_EPISODE_STEPS", "DEMO_EVAL_EPISODE_STEPS", "DEMO_EVAL_EPISODES", "DEMO_REWARD",
    "DEMO_STEPS", "CLIError", "CLIFailure")})
