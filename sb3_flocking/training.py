"""The resumable training run behind ``sb3-flocking train``.

:func:`run_training` is a whole run in a folder: TensorBoard logs, per-episode metrics,
periodic atomic checkpoints (model and replay buffer), a checkpoint on SIGINT/SIGTERM,
``resume`` to the same total step count, the full config beside the model and the final
model at ``DIR/model.zip``. The model file carries its env configuration
(:class:`~sb3_flocking.modelspec.FlockModelSpec`), so it alone is enough to evaluate it.

The agent comes from :mod:`sb3_flocking.ddpg` (:func:`~sb3_flocking.ddpg.build_model`), the
files from :mod:`sb3_flocking.runfiles`, the model-file contract from
:mod:`sb3_flocking.modelspec`; their names that lived here before warn when read from here.
"""

from __future__ import annotations

import copy
import json
import os
import random
import shutil
import signal
import sys
import threading
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import DDPG
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, ProgressBarCallback
from stable_baselines3.common.logger import Logger, make_output_format
from stable_baselines3.common.noise import ActionNoise

from .atomic import atomic_write_text, probe_writable
from .ddpg import _PAPER_CONSTANTS, build_model, flock_policy_kwargs, load_imitation_law
from .modelspec import FlockModelSpec, check_device, error_reason, quiet_nstep_reload
from .runfiles import (
    CHECKPOINT_DIR,
    CONFIG_FILE,
    EPISODES_FILE,
    KEEP_CHECKPOINTS,
    MODEL_FILE,
    OLD_REPLAY_BUFFER_FILE,
    PROGRESS_FILE,
    REPLAY_BUFFER_FILE,
    RESUME_STATE_FILE,
    RUN_FILES,
    TENSORBOARD_DIR,
    _vec_env_from_state,
    RunLockedError,
    atomic_save_model,
    clear_partial_checkpoints,
    list_checkpoints,
    load_replay_buffer,
    restore_pending_log,
    resume_state,
    run_lock,
    write_checkpoint,
)
from .envs.registry import V1_IDS, default_episode_steps, registered_id
from .settings import TRAIN
from .stops import Terminated, exit_status, raise_terminated
from .train_config import RESUMABLE, TrainConfig
from ._deprecation import REMOVAL, retire
from .version import __version__

class RunError(RuntimeError):
    """A training run cannot start or continue (a clear, one-line reason naming the field or
    argument at fault: ``out``, ``resume``, ``buffer_size``, ...)."""


class RunSetupError(RunError):
    """The run's folder cannot be used (``out`` unwritable, full or holding another run,
    ``resume`` without a run), found before anything is trained: a bad argument, where a
    plain :class:`RunError` is a failure while running (the networks diverged, a checkpoint
    that cannot be read)."""


class RunExistsError(RunSetupError):
    """``out`` already holds a run: resume it (``resume=True``) or choose another folder.

    :param run_dir: the folder.
    :param found: the file of a run found there.
    """

    def __init__(self, run_dir: Path, found: str) -> None:
        self.run_dir, self.found = run_dir, found
        #: Whether the folder holds a run of this package (its config.json), to resume.
        self.is_run = (run_dir / CONFIG_FILE).is_file()
        if self.is_run:
            super().__init__(f"out {run_dir} already holds a run ({found}); resume it "
                             "(resume=True) or choose another out")
        else:  # files of something else, which a run would overwrite: nothing to resume
            super().__init__(f"out {run_dir} holds {found}, which a run would overwrite; "
                             "choose another out")


def policy_kwargs(config: TrainConfig) -> dict[str, Any]:
    """:class:`~sb3_flocking.FlockPolicy` arguments of a run that differ from the paper's."""
    return flock_policy_kwargs(config.optimizer, config.max_grad_norm,
                               config.actor_learning_rate, config.actor_saturation_penalty,
                               config.robot_head)


# Both callbacks act in ``on_rollout_start``: SB3 calls ``on_step`` after the env has stepped
# but before it stores that step's transition, while at the start of a rollout the previous
# step is stored and trained on, so a checkpoint taken there is an exact point to resume from.


class _RunProgressBar(ProgressBarCallback):
    """SB3's progress bar over the whole run: a resumed run starts it at the steps it has
    (SB3's counts only the steps still to go, from 0)."""

    def _on_training_start(self) -> None:
        from stable_baselines3.common.callbacks import tqdm  # SB3's (rich), or None

        self.pbar = tqdm(total=self.locals["total_timesteps"], initial=self.model.num_timesteps)


class _CheckpointEvery(BaseCallback):
    def __init__(self, every: int, save: Callable[[], Path]) -> None:
        super().__init__()
        self.every, self.save, self._next = every, save, 0

    def _on_training_start(self) -> None:
        self._next = (self.model.num_timesteps // self.every + 1) * self.every

    def _on_rollout_start(self) -> None:
        if self.model.num_timesteps >= self._next:
            self.save()
            self._next = (self.model.num_timesteps // self.every + 1) * self.every

    def _on_step(self) -> bool:
        return True


class _StopOnSignal(BaseCallback):
    """Once SIGINT or SIGTERM has arrived: a checkpoint at the next rollout start, then stop.

    A second signal stops at once, but not in the middle of a checkpoint's write, which it
    would throw away: there it waits for the checkpoint to be in place (:meth:`guarded`).
    """

    def __init__(self, save: Callable[[], Path]) -> None:
        super().__init__()
        self.save = save
        self.signum: int | None = None
        self.stopped_at: int | None = None  # the step of the checkpoint that the stop wrote
        self._writing = False
        self._forced = False  # a second signal came during a write

    def handler(self, signum: int, frame: FrameType | None) -> None:
        if self.signum is None:
            self.signum = signum
        elif self._writing:
            self._forced = True
        else:  # a second signal: stop now
            raise _StopNow(signum)

    def guarded(self, save: Callable[[], Path]) -> Callable[[], Path]:
        """``save``, during which a second signal waits for the checkpoint to be written."""
        def write() -> Path:
            self._writing = True
            try:
                path = save()
            finally:
                self._writing = False
            if self._forced and self.stopped_at is None:
                raise _StopNow(self.signum or signal.SIGINT)  # now, the checkpoint in place
            return path
        return write

    def _on_rollout_start(self) -> None:
        if self.signum is not None and self.stopped_at is None:
            self.stopped_at = int(self.model.num_timesteps)  # the run stops after this write
            self.guarded(self.save)()

    def _on_step(self) -> bool:
        return self.stopped_at is None


class _StopNow(KeyboardInterrupt):
    """A second signal: the run stops at once (a KeyboardInterrupt, as Ctrl-C's own), and
    says which, so that SIGTERM's ends with 143."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


class InterruptedSaid(KeyboardInterrupt):
    """A Ctrl-C whose outcome the run has already said (what is left, what to run again):
    the command line then adds no line of its own (``said`` is true)."""

    said = True


# ---------------------------------------------------------------------------- the run


@dataclass
class RunResult:
    """Outcome of :func:`run_training`.

    :param run_dir: the run folder.
    :param num_timesteps: env steps done so far.
    :param model_path: ``run_dir/model.zip`` if the run finished, else None.
    :param checkpoint: the last checkpoint written.
    :param signal: the signal number that stopped the run, if any.
    """

    run_dir: Path
    num_timesteps: int
    model_path: Path | None = None
    checkpoint: Path | None = None
    signal: int | None = None

    @property
    def messages(self) -> list[str]:
        """Deprecated: never filled (a run's notes go to :func:`run_training`'s ``log``)."""
        warnings.warn(f"RunResult.messages is deprecated and will be removed in {REMOVAL}: it "
                      "was never filled; a run's notes go to run_training's log",
                      DeprecationWarning, stacklevel=2)
        return []


def prepare_run_dir(out: str | os.PathLike[str], option: str = "out") -> Path:
    """Create ``out`` and check that it is writable, before anything is trained.

    :param option: what the folder was given as, for the message (``"resume"`` for a run
        resumed).
    :raises RunSetupError: if it is empty or blank (which a path reads as the current
        folder), or cannot be created or written.
    """
    if not os.fspath(out).strip():
        raise RunSetupError(f"{option} must name a folder, got {os.fspath(out)!r}")
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe_writable(out)
    except OSError as e:
        raise RunSetupError(f"{option} {out}: cannot write there ({e.strerror or e})") from None
    return out


def check_free_space(
    run_dir: Path, model: BaseAlgorithm, keep: int = KEEP_CHECKPOINTS,
    steps: int | None = None, option: str = "out",
) -> None:
    """Refuse to start when ``run_dir`` cannot hold the run's checkpoints.

    A checkpoint holds the filled part of the replay buffer, at most ``steps`` transitions;
    ``keep`` checkpoints are kept and one more is written before the oldest goes, so
    ``keep + 1`` buffers must fit, with the model files.

    :param option: what the folder was given as, for the message (``"resume"``).
    :raises RunSetupError: naming the folder, the free space and the need.
    """
    buffer = getattr(model, "replay_buffer", None)
    arrays = [v for v in vars(buffer).values() if isinstance(v, np.ndarray)] if buffer else []
    size = int(getattr(buffer, "buffer_size", 0) or 0)
    filled = size if steps is None else min(size, int(steps))
    data = sum(a.nbytes for a in arrays) * filled // max(size, 1)
    params = sum(p.numel() * p.element_size() for p in model.policy.parameters())
    need = (keep + 1) * (data + 4 * params)  # model.zip: weights, targets and optimiser state
    free = shutil.disk_usage(run_dir).free
    if free < need:
        raise RunSetupError(
            f"{option} {run_dir}: {free / 2**20:.1f} MiB free, but this run's checkpoints need "
            f"about {need / 2**20:.0f} MiB ({keep + 1} copies of a replay buffer of "
            f"{filled:,} transitions); free space or lower buffer_size"
        )


def check_no_run(run_dir: Path, also: tuple[str, ...] = ()) -> None:
    """Refuse a folder that holds a run (any of :data:`~sb3_flocking.runfiles.RUN_FILES`:
    its config, model, checkpoints, logs or selection), whose files a new run would overwrite.

    :param also: other names that the caller writes there (the demo's report, say).
    :raises RunExistsError: naming the folder and the file found.
    """
    for name in (*RUN_FILES, *also):
        if (run_dir / name).exists():
            raise RunExistsError(run_dir, name)


def check_resumable(run_dir: Path, config: TrainConfig) -> None:
    """Refuse to resume the run in ``run_dir`` with other settings than its ``config.json``
    holds, but for :data:`~sb3_flocking.train_config.RESUMABLE`'s (a folder without one has
    no run to compare with).

    :param run_dir: the run's folder.
    :param config: the settings given for the resumed run.
    :raises RunSetupError: naming each field that differs, its value and the run's.
    """
    if not (run_dir / CONFIG_FILE).is_file():
        return
    saved, given = _flat(load_run_config(run_dir).to_dict()), _flat(config.to_dict())
    changed = [k for k in given if k not in RESUMABLE and given[k] != saved.get(k)]
    if changed:
        raise RunSetupError(
            f"resume {run_dir}: " + "; ".join(f"{k}={given[k]!r} does not match the run's "
                                             f"{saved.get(k)!r}" for k in changed)
            + f" ({CONFIG_FILE}); only {', '.join(sorted(RESUMABLE))} may change on resume")


def _flat(d: dict[str, Any]) -> dict[str, Any]:
    """A TrainConfig's dict with the env's fields as ``env.<name>``."""
    out = {k: v for k, v in d.items() if k != "env"}
    out.update({f"env.{k}": v for k, v in d.get("env", {}).items()})
    return out


def check_restartable(run_dir: Path, config: TrainConfig) -> None:
    """Refuse to start again from step 0 a run that got further than its first checkpoint,
    whose checkpoints are gone: the restart would overwrite what it made. A run killed
    before its first checkpoint may restart, and makes the same files again (same seed).

    :raises RunSetupError: naming the file that shows the run got further.
    """
    from .callbacks import last_csv_timesteps

    if (run_dir / MODEL_FILE).exists():
        found = f"{MODEL_FILE}, a finished run"
    else:
        last = last_csv_timesteps(run_dir / EPISODES_FILE)
        # The run's own setting (resume may change it): where its first checkpoint fell.
        saved = run_dir / CONFIG_FILE
        first = (load_run_config(run_dir) if saved.is_file() else config).checkpoint_every
        if not (first > 0 and last > first):
            return
        found = f"{EPISODES_FILE} up to step {last}, past the first checkpoint at {first}"
    raise RunSetupError(
        f"resume {run_dir}: no checkpoint there to continue from, but the run went further "
        f"({found}); starting it again from step 0 would overwrite it: train into another "
        "folder, or move the run's files away first")


def load_run_config(run_dir: Path) -> TrainConfig:
    path = run_dir / CONFIG_FILE
    if not path.is_file():
        raise RunSetupError(f"resume {run_dir}: no {CONFIG_FILE} there, so no run to resume")
    try:
        data = json.loads(path.read_text())
        return TrainConfig.from_dict(data["train"])
    except (ValueError, KeyError, TypeError) as e:
        raise RunSetupError(
            f"resume {run_dir}: {CONFIG_FILE} is not a valid run config ({e})") from None


def _notes(config: TrainConfig, log: Callable[[str], None]) -> None:
    """What a user should know of the training that is about to run."""
    env_id = registered_id(config.env)
    registered = default_episode_steps(config.env)
    if config.episode_steps != registered:
        log(
            f"note: episodes are truncated at {config.episode_steps} steps ("
            + (f"{env_id} uses {registered})" if env_id and env_id in V1_IDS else
               f"the paper and the registered envs use {registered})" if env_id else
               f"the paper's 1000 time units are {registered} steps of this env)")
        )
    if config.total_steps % config.n_envs:
        end = -(-config.total_steps // config.n_envs) * config.n_envs
        log(f"note: the {config.n_envs} swarms step together, so the run ends at {end} steps, "
            f"the first multiple of n_envs={config.n_envs} from total_steps={config.total_steps}")
    if config.buffer_size < config.batch_size:  # SB3 samples a minibatch with replacement
        log(f"note: buffer_size={config.buffer_size} is less than batch_size="
            f"{config.batch_size}, so every minibatch draws its {config.batch_size} "
            f"transitions from the newest {config.buffer_size} at most")
    if config.total_steps <= config.learning_starts:
        log(
            f"warning: total_steps={config.total_steps} is not more than learning_starts="
            f"{config.learning_starts}, so this run takes only random actions and never "
            "trains the networks"
        )


def run_training(
    config: TrainConfig,
    out: str | os.PathLike[str],
    *,
    resume: bool = False,
    progress_bar: bool = True,
    log: Callable[[str], None] = lambda msg: print(msg, file=sys.stderr),
    handle_signals: bool = True,
    notes: Sequence[str] = (),
) -> RunResult:
    """Train (or continue) a run in ``out``; see the module docstring for what it writes.

    :param config: the run's settings (on ``resume``, those of the run, with ``total_steps``
        possibly raised to continue further).
    :param out: the run folder.
    :param resume: continue from the newest checkpoint in ``out`` to ``config.total_steps`` in total.
    :param progress_bar: show SB3's progress bar.
    :param log: where one-line notes go.
    :param handle_signals: stop cleanly, with a checkpoint, on SIGINT and SIGTERM (only
        possible in the main thread; elsewhere signals keep their handlers).
    :param notes: the caller's notes on the run (the command line's on its options), logged
        first once the folder's refusals have passed: a refused run says only why.
    :raises RunSetupError: on an unusable folder, or one that another process is training
        into (:func:`~sb3_flocking.runfiles.run_lock`), before anything is trained.
    :raises RunError: on a checkpoint that cannot be loaded, or networks that diverge.
    """
    check_device(config.device)
    # Signal handlers can only be set in the main thread; elsewhere signals keep theirs.
    handle_signals = handle_signals and threading.current_thread() is threading.main_thread()
    option = "resume" if resume else "out"  # what the folder was given as, for messages
    run_dir = prepare_run_dir(out, option)
    try:
        with run_lock(run_dir):
            return _run_locked(config, run_dir, resume, option, progress_bar, log,
                               handle_signals, notes)
    except RunLockedError as e:  # only run_lock raises it
        raise RunSetupError(f"{option} {e}") from None


def _run_locked(config: TrainConfig, run_dir: Path, resume: bool, option: str,
                progress_bar: bool, log: Callable[[str], None], handle_signals: bool,
                notes: Sequence[str]) -> RunResult:
    """:func:`run_training`'s work, with the run folder's lock held."""
    from .callbacks import ContinuedCSVOutputFormat, FlockMetricsCallback, truncate_csv_after

    clear_partial_checkpoints(run_dir)
    th.set_num_threads(config.threads)
    result = RunResult(run_dir=run_dir, num_timesteps=0)
    model: DDPG | None = None
    episodes_in_progress = pending_log = None
    keep_noise: BaseCallback | None = None
    # Refusals first, then notes about the training that will run, and only if some will.
    if resume:
        ckpts = list_checkpoints(run_dir)
        if not ckpts and not (run_dir / CONFIG_FILE).is_file():
            check_no_run(run_dir)  # no run here: a new one, which must overwrite nothing
        check_resumable(run_dir, config)
        if ckpts:
            model, state, keep_noise = _load_checkpoint(config, ckpts[-1])
            episodes_in_progress = state.get("episodes_in_progress")
            pending_log = state.get("pending_log")
        else:
            check_restartable(run_dir, config)
    else:
        check_no_run(run_dir)
    for note in notes:
        log(note)
    done = model is not None and model.num_timesteps >= config.total_steps
    if model is None:
        clone_note = None
        if config.imitation and config.clone_epochs > 0:
            from .local_feedback import PACKAGE_LAWS

            if config.imitation_law is not None:  # refused before the note if unreadable
                load_imitation_law(config.env, config.imitation_law)
            law = config.imitation_law or PACKAGE_LAWS[config.env.action_mode == "individual"][0]
            clone_note = (f"cloning the actor from {law} on {config.clone_swarms} swarms' "
                          "episodes before the first step (the recipe's imitation; "
                          "--no-imitation leaves it out)")
        # SIGTERM there says what Ctrl-C says (its default would end the process silently),
        # then ends the process as SIGTERM does: there is no checkpoint to write yet.
        previous = signal.signal(signal.SIGTERM, raise_terminated) if handle_signals else None
        try:
            if clone_note:  # said inside: a stop right after it is one before the first step
                log(clone_note)
            model = build_model(config)
        except KeyboardInterrupt as e:  # Ctrl-C, or SIGTERM (Terminated)
            log(f"interrupted before the first step: {run_dir} holds no checkpoint yet; "
                "run the same command again")
            if isinstance(e, Terminated):
                raise SystemExit(exit_status(e)) from None
            raise InterruptedSaid from None
        finally:
            if handle_signals:
                signal.signal(signal.SIGTERM, previous)
    check_free_space(run_dir, model, steps=config.total_steps, option=option)
    if not done:
        if resume:
            log(f"resuming from {ckpts[-1]} at step {model.num_timesteps} of "
                f"{config.total_steps}" if ckpts else
                f"no checkpoint in {run_dir}: starting the run from step 0")
        _notes(config, log)
    result.num_timesteps = model.num_timesteps
    if done:  # the model is the final checkpoint's; written unless it is there
        path = run_dir / MODEL_FILE
        result.model_path = path if path.is_file() else atomic_save_model(model, path)
        log(f"the run in {run_dir} already has {model.num_timesteps} steps and "
            f"total_steps={config.total_steps} asks for no more; nothing to do")
        return result  # config.json stays the run's: no step was added
    env_config = FlockModelSpec.from_model(model).config.to_dict()
    atomic_write_text(
        run_dir / CONFIG_FILE,
        json.dumps({"train": config.to_dict(), "env": env_config, "version": __version__,
                    "paper_defaults": _paper_defaults()}, indent=2) + "\n",
    )

    logs = run_dir / TENSORBOARD_DIR  # SB3's configure(logs, ["tensorboard", "csv"]), but a
    logs.mkdir(exist_ok=True)  # resumed run's progress.csv keeps its rows to the checkpoint
    model.set_logger(Logger(str(logs), [
        make_output_format("tensorboard", str(logs)),
        ContinuedCSVOutputFormat(str(logs / PROGRESS_FILE), model.num_timesteps)]))
    csv_path = run_dir / EPISODES_FILE
    if model.num_timesteps == 0 and csv_path.exists():
        csv_path.unlink()  # a run restarted from step 0
    # Rows of episodes after the checkpoint (a run killed without one) are dropped.
    start_episode = truncate_csv_after(csv_path, model.num_timesteps)
    metrics = FlockMetricsCallback(csv_path=csv_path, start_episode=start_episode)
    if episodes_in_progress is not None:
        metrics._running = episodes_in_progress
    if pending_log is not None:  # SB3's values for its next row (a judgement's select/)
        restore_pending_log(model.logger, pending_log)

    def save() -> Path:
        state = resume_state(model, copy.deepcopy(metrics._running))
        result.checkpoint = write_checkpoint(model, run_dir, state=state)
        return result.checkpoint

    stop = _StopOnSignal(save)

    callbacks: list[BaseCallback] = [metrics, stop]
    if keep_noise is not None:
        callbacks.insert(0, keep_noise)
    if config.checkpoint_every > 0:
        callbacks.append(_CheckpointEvery(config.checkpoint_every, stop.guarded(save)))
    if config.select_every > 0:
        from .selection import SelectBest

        callbacks.append(SelectBest(config.select_every, config.select_episodes, run_dir,
                                    judge_start=config.imitation, log=log))
    if progress_bar:
        callbacks.append(_RunProgressBar())
    previous = {}
    if handle_signals:
        for s in (signal.SIGINT, signal.SIGTERM):
            previous[s] = signal.signal(s, stop.handler)
    try:
        with _stopped_saying(run_dir, model):  # an OSError (a full disk) anywhere below
            try:
                model.learn(
                    total_timesteps=config.total_steps - model.num_timesteps,
                    callback=callbacks,
                    # From a checkpoint, even one at step 0 (a stop during the first
                    # judgement), the env goes on from its state there and is not reset again.
                    reset_num_timesteps=not resume,
                    # SB3 writes a row of progress.csv at every log_interval-th episode's
                    # end: one per step at which the n_envs swarms' episodes end together,
                    # not n_envs alike (log_interval=1), and each row holds the train/ values.
                    log_interval=config.n_envs,
                )
            except ValueError as e:
                # The env refuses non-finite actions; say why they happened if the networks did.
                last = _newest_checkpoint(run_dir)
                if all(th.isfinite(p).all() for p in model.policy.parameters()):
                    # A failure while running, not a bad argument (the command line's exit 1).
                    raise RunError(f"training stopped at step {model.num_timesteps} (the last "
                                   f"complete checkpoint is {last}): {e}") from e
                raise RunError(
                    f"training diverged at step {model.num_timesteps}: the networks' weights are "
                    f"no longer finite; the last complete checkpoint is {last} (try a lower "
                    "learning_rate)"
                ) from None
            with _signals_ignored(handle_signals):
                if stop.stopped_at is not None:  # stopped by a signal, with its checkpoint
                    result.num_timesteps = stop.stopped_at
                else:
                    save()
                    result.num_timesteps = model.num_timesteps
                if result.num_timesteps >= config.total_steps:  # done, even if a signal came
                    result.model_path = atomic_save_model(model, run_dir / MODEL_FILE)
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        model.logger.close()
    result.signal = stop.signum if result.model_path is None else None
    if stop.signum is not None and result.model_path is not None:
        log(f"the signal came in the run's last steps: it is complete ({result.model_path})")
    return result


def _newest_checkpoint(run_dir: Path) -> Path | str:
    """The newest complete checkpoint of ``run_dir``, or "none", for a message."""
    last = list_checkpoints(run_dir)
    return last[-1] if last else "none"


@contextmanager
def _stopped_saying(run_dir: Path, model: BaseAlgorithm) -> Iterator[None]:
    """An OSError while training (a full disk, say) as one line: the step, the file, the
    checkpoint left and how to go on."""
    try:
        yield
    except OSError as e:
        where = f" ({e.filename})" if e.filename else ""
        raise RunError(
            f"training stopped at step {model.num_timesteps}: {e.strerror or e}{where}; the "
            f"last complete checkpoint is {_newest_checkpoint(run_dir)}: mend the cause and "
            f"continue with `sb3-flocking train --resume {run_dir}`") from e


@contextmanager
def _signals_ignored(enabled: bool) -> Iterator[None]:
    if not enabled:
        yield
        return
    old = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _load_checkpoint(
    config: TrainConfig, ckpt: Path
) -> tuple[DDPG, dict[str, Any], BaseCallback | None]:
    """The model of a checkpoint, ready to continue, its saved state (:func:`resume_state`;
    empty for an older checkpoint) and the callback that keeps the action noise through
    ``learn``'s start (:class:`_KeepNoise`; None without a saved state or noise).

    With ``resume_state.pkl`` the run continues exactly: the same env, generators and buffer
    as at the checkpoint. An older checkpoint (without it) resets the env with seeds
    ``seed + t + i`` (t: the checkpoint's step, i: the sub-env), added to the model's
    ``train_seeds``.
    """
    import cloudpickle

    # The env, wrappers and noise of this run (the checkpoint has the actor: no cloning).
    fresh = build_model(replace(config, clone_epochs=0))
    reading = state_file = ckpt / RESUME_STATE_FILE  # the file being read, for the message
    try:
        state = cloudpickle.loads(state_file.read_bytes()) if state_file.is_file() else None
        env = _vec_env_from_state(state["env"]) if state is not None else fresh.get_env()
        reading = ckpt / MODEL_FILE
        with quiet_nstep_reload():
            model = DDPG.load(ckpt / MODEL_FILE, env=env, device=config.device,
                              force_reset=state is None)
        if (ckpt / REPLAY_BUFFER_FILE).is_file():
            reading = ckpt / REPLAY_BUFFER_FILE
            load_replay_buffer(model, reading)
        elif (ckpt / OLD_REPLAY_BUFFER_FILE).is_file():
            reading = ckpt / OLD_REPLAY_BUFFER_FILE
            model.load_replay_buffer(reading)
    except Exception as e:  # a checkpoint is written atomically: damaged since, or foreign
        older = [c for c in list_checkpoints(ckpt.parent.parent) if c.name < ckpt.name]
        what = ("cannot be read" if isinstance(e, (OSError, MemoryError))  # the file may be whole
                else "is damaged or was not written by this package")
        raise RunError(
            f"cannot load checkpoint {ckpt}: its {reading.name} {what} ({error_reason(e)})"
            + (f"; the checkpoint before it, {older[-1].name}, may be whole: move {ckpt.name} "
               f"out of {ckpt.parent} to resume from that one" if older else "")) from None
    seeds = tuple(int(s) for s in getattr(model, "train_seeds", ()) or ())
    if state is None:
        # Continue the env and noise streams deterministically from where the run stopped.
        seed = config.seed + model.num_timesteps
        model.set_random_seed(seed)
        seeds += tuple(range(seed, seed + model.get_env().num_envs))
    spec = FlockModelSpec.from_model(fresh)
    replace(spec, train_seeds=tuple(dict.fromkeys(spec.train_seeds + seeds))).attach(model)
    if state is not None:
        base = model.get_env().unwrapped  # the VecEnv under the wrappers
        base._reset_seeds()  # DDPG.load seeded it for a reset that will not happen
        np.random.set_state(state["numpy"])
        th.set_rng_state(state["torch"])
        random.setstate(state["random"])
        model.action_space.np_random.bit_generator.state = state["action_space"]
    keep = (_KeepNoise(model.action_noise)
            if state is not None and model.action_noise is not None else None)
    return model, state or {}, keep


class _KeepNoise(BaseCallback):
    """Puts back the action noise as it was at the checkpoint when training starts: ``learn``
    resets the noise first (SB3's ``_setup_learn``), which would cut an OU process in the
    middle of an episode on resume.

    :param noise: the checkpoint's noise (a copy is kept: the model's own is the one reset).
    """

    def __init__(self, noise: ActionNoise) -> None:
        super().__init__()
        self.noise = copy.deepcopy(noise)

    def _on_training_start(self) -> None:
        self.model.action_noise = self.noise

    def _on_step(self) -> bool:
        return True


def _paper_defaults() -> dict[str, Any]:
    return {
        "optimizer": "SGD", "momentum": TRAIN.momentum, "ou_theta": TRAIN.ou_theta,
        "ou_dt": TRAIN.ou_dt, "tau": TRAIN.tau,
    }


# Names that lived here before ddpg, runfiles, modelspec and train_config were split out.
retire(__name__, {
    **_PAPER_CONSTANTS,
    **{name: f"sb3_flocking.ddpg:{name}" for name in (
        "build_model", "env_kwargs_for", "flock_policy_kwargs",
        "make_flock_env", "paper_ddpg", "paper_ddpg_kwargs")},
    **{name: f"sb3_flocking.noise:{name}" for name in ("NoiseType", "make_action_noise")},
    **{name: f"sb3_flocking.modelspec:{name}" for name in (
        "DEFAULT_ACTION_WEIGHT", "FlockModelSpec", "check_device", "spec_from_env")},
    **{name: f"sb3_flocking.runfiles:{name}" for name in (
        "CHECKPOINT_DIR", "CONFIG_FILE", "EPISODES_FILE", "MODEL_FILE",
        "OLD_REPLAY_BUFFER_FILE", "REPLAY_BUFFER_FILE", "RESUME_STATE_FILE",
        "SMALL_MODEL_EXCLUDES", "TENSORBOARD_DIR", "atomic_save_model",
        "list_checkpoints", "load_replay_buffer", "resume_state", "save_replay_buffer",
        "save_small_model", "write_checkpoint")},
    **{name: f"sb3_flocking.train_config:{name}" for name in (
        "NOISE_TYPES", "OPTIMIZERS", "RESUMABLE", "TrainConfig")},
    "atomic_write_text": "sb3_flocking.atomic:atomic_write_text",
})
