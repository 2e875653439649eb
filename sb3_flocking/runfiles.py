"""The files of a training run, written so that a crash never leaves half of one.

Atomic model and text writes (a temporary file beside the target, then ``os.replace``), the
small model file for sharing, and checkpoints: the model, the filled part of the replay
buffer and the state an exact resume needs, in a folder that is renamed into place.
"""

from __future__ import annotations

import copy
import errno
import json
import os
import random
import secrets
import shutil
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.noise import ActionNoise, VectorizedActionNoise
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from ._deprecation import retire
from .atomic import atomic_file, fsync_dir

# ---------------------------------------------------------------------------- atomic files


def atomic_save_model(model: BaseAlgorithm, path: str | os.PathLike[str]) -> Path:
    """``model.save`` to a temporary file beside ``path``, then ``os.replace`` it into place.

    The file keeps one process of a vectorised action noise (:func:`file_noise`), so that
    the model trains further with any number of envs; a checkpoint keeps them all."""
    path = Path(path)
    with atomic_file(path) as f:
        _for_file(model).save(f)
    return path


def file_noise(noise: ActionNoise | None) -> ActionNoise | None:
    """The action noise a model file keeps: of a ``VectorizedActionNoise`` its first process,
    reset. SB3's ``learn`` vectorises it again for the envs the model is loaded with; the
    vectorised noise of 4 swarms broke a model loaded with one env (a reshape error in the
    replay buffer). ``learn`` resets the noise anyway, so nothing of the run is lost."""
    if isinstance(noise, VectorizedActionNoise):
        one = copy.deepcopy(noise.noises[0])
        one.reset()
        return one
    return noise


def _for_file(model: BaseAlgorithm) -> BaseAlgorithm:
    """A shallow copy of ``model`` (the same networks) to save, whose noise is
    :func:`file_noise`'s: the caller's model is left as it was."""
    shallow = copy.copy(model)
    if hasattr(model, "action_noise"):
        shallow.action_noise = file_noise(model.action_noise)  # type: ignore[attr-defined]
    return shallow


#: What :func:`save_small_model` leaves out of the model's data: the state of the training
#: loop, which only continuing the training in the same process would use.
SMALL_MODEL_EXCLUDES: tuple[str, ...] = (
    "_last_obs", "_last_original_obs", "_last_episode_starts", "ep_info_buffer",
    "ep_success_buffer",
)


def save_small_model(model: BaseAlgorithm, path: str | os.PathLike[str]) -> Path:
    """Save ``model`` for evaluation and sharing, in a third of the space.

    The file is an ordinary SB3 zip that ``DDPG.load``,
    :func:`~sb3_flocking.modelspec.load_flock_model` and ``sb3-flocking evaluate`` read as
    they read any other, with the same actor and critic and the same :class:`FlockModelSpec`, so it acts exactly as the full
    model. It leaves out what only more training would use:

    * the optimisers' state (SGD's momentum: one more copy of the actor and the critic);
    * the target networks' own weights: the file stores the actor and critic once, and the
      targets load as copies of them (as SB3 initialises them);
    * the training loop's last observation and episode statistics
      (:data:`SMALL_MODEL_EXCLUDES`); of the action noise it keeps one process
      (:func:`file_noise`), so that ``DDPG.load(path, env).learn()`` explores as the run did.

    At N = 100, individual mode, that is 4.7 MB instead of 14 MB. Training such a model
    further starts from zero momentum and from targets equal to the networks, so it does not
    continue the original run; resume runs from their checkpoints. The replay buffer is never
    in a model file. Written atomically, as :func:`atomic_save_model`.
    """
    params = model.get_parameters()
    for name, state in params.items():
        if name.endswith("optimizer"):
            params[name] = {"state": {}, "param_groups": state["param_groups"]}
    policy = params.get("policy", {})
    for key in list(policy):  # e.g. "actor_target.mu.0.weight" -> "actor.mu.0.weight"
        head, _, rest = key.partition(".")
        online = f"{head[: -len('_target')]}.{rest}"
        if head.endswith("_target") and online in policy and policy[online].shape == policy[key].shape:
            policy[key] = policy[online]  # one storage: torch.save writes it once
    path = Path(path)
    # SB3's save writes what get_parameters gives and has no hook for it: a shallow copy of the
    # model (the same networks) gives these, and the caller's model is left as it was.
    small = _for_file(model)
    small.get_parameters = lambda: params  # type: ignore[method-assign]
    with atomic_file(path) as f:
        small.save(f, exclude=[*SMALL_MODEL_EXCLUDES, "get_parameters"])
    return path


# ---------------------------------------------------------------------------- checkpoints

CHECKPOINT_DIR = "checkpoints"
KEEP_CHECKPOINTS = 2  # the newest complete checkpoints a run keeps
#: The suffix of a checkpoint of the same step moved aside while its new one is written.
REPLACED_SUFFIX = "-replaced"
CONFIG_FILE = "config.json"
MODEL_FILE = "model.zip"
#: The policy that did best on validation swarms (:mod:`sb3_flocking.selection`).
BEST_MODEL_FILE = "best_model.zip"
#: One row per judgement on the validation swarms.
SELECTION_FILE = "selection.csv"
EPISODES_FILE = "episodes.csv"
TENSORBOARD_DIR = "tensorboard"
#: SB3's training log inside it (``time/total_timesteps``, ``train/*``, one row per log).
PROGRESS_FILE = "progress.csv"
#: What a run writes at the top of its folder: a folder holding any of them holds a run (or
#: files that a new run would overwrite).
RUN_FILES: tuple[str, ...] = (CONFIG_FILE, MODEL_FILE, CHECKPOINT_DIR, EPISODES_FILE,
                              TENSORBOARD_DIR, BEST_MODEL_FILE, SELECTION_FILE)
#: A checkpoint's replay buffer: only the transitions it holds (:func:`save_replay_buffer`).
REPLAY_BUFFER_FILE = "replay_buffer.npz"
#: What else an exact resume needs: the training env and every random generator.
RESUME_STATE_FILE = "resume_state.pkl"
#: The whole preallocated buffer, as SB3 pickles it (checkpoints of sb3-flocking <= 0.x).
OLD_REPLAY_BUFFER_FILE = "replay_buffer.pkl"


def save_replay_buffer(buffer: Any, path: str | os.PathLike[str]) -> Path:
    """Write the transitions that an SB3 ``ReplayBuffer`` holds, not its capacity.

    SB3's ``save_replay_buffer`` pickles the whole preallocated buffer: 100,000 transitions
    (about 60 MB at N = 25) however few are filled. This writes an uncompressed ``.npz`` of
    the filled rows of each array (all of them once the buffer has wrapped around) and its
    write position; :func:`load_replay_buffer` puts them back, so the buffer's contents are
    the same to the last bit.
    """
    size = int(buffer.buffer_size)
    n = size if buffer.full else int(buffer.pos)
    arrays = {name: a[:n] for name, a in vars(buffer).items()
              if isinstance(a, np.ndarray) and a.ndim >= 1 and a.shape[0] == size}
    meta = {"buffer_size": size, "pos": int(buffer.pos), "full": bool(buffer.full),
            "n_envs": int(buffer.n_envs), "class": type(buffer).__name__}
    path = Path(path)
    with open(path, "wb") as f:
        np.savez(f, __meta__=np.array(json.dumps(meta)), **arrays)
    return path


def load_replay_buffer(model: BaseAlgorithm, path: str | os.PathLike[str]) -> None:
    """Fill ``model.replay_buffer`` from :func:`save_replay_buffer`'s file.

    :raises ValueError: if the file's buffer does not fit the model's (size, shapes, dtypes).
    """
    buffer = model.replay_buffer
    with np.load(path, allow_pickle=False) as data:
        meta = json.loads(str(data["__meta__"]))
        if meta["buffer_size"] != buffer.buffer_size or meta["n_envs"] != buffer.n_envs:
            raise ValueError(
                f"{path}: a replay buffer of {meta['buffer_size']} x {meta['n_envs']} envs, but "
                f"the model's holds {buffer.buffer_size} x {buffer.n_envs}"
            )
        for name in data.files:
            if name == "__meta__":
                continue
            target, saved = getattr(buffer, name, None), data[name]
            if (not isinstance(target, np.ndarray) or target.shape[1:] != saved.shape[1:]
                    or target.dtype != saved.dtype):
                raise ValueError(f"{path}: its {name!r} does not fit the model's replay buffer")
            target[: len(saved)] = saved
    buffer.pos, buffer.full = int(meta["pos"]), bool(meta["full"])


def resume_state(model: BaseAlgorithm, episodes_in_progress: Any = None) -> dict[str, Any]:
    """What a checkpoint needs beside the model and the buffer to continue exactly.

    The training env as it is (swarm states, step counts, monitors, each env's generator) and
    the generators of numpy, torch, Python and the model's action space, which draw the
    minibatches, the exploration noise, the random actions of the first steps and TD3's
    target noise; ``episodes_in_progress`` is :class:`~sb3_flocking.FlockMetricsCallback`'s
    running sums, so that ``episodes.csv`` continues as if uninterrupted; ``pending_log``
    the values SB3's logger holds for its next ``progress.csv`` row.
    """
    logger = getattr(model, "_logger", None)  # SB3's model.logger raises where none is set
    return {
        "env": _vec_env_state(model.get_env()),
        "numpy": np.random.get_state(),
        "torch": th.get_rng_state(),
        "random": random.getstate(),
        "action_space": model.action_space.np_random.bit_generator.state,
        "episodes_in_progress": episodes_in_progress,
        # Values SB3's logger holds for its next row (a judgement's select/ among them),
        # which a resumed run's logger must write in that row as the run's would have.
        "pending_log": None if logger is None else {
            "values": dict(logger.name_to_value), "counts": dict(logger.name_to_count),
            "excluded": dict(logger.name_to_excluded)},
    }


def restore_pending_log(logger: Any, pending: dict[str, Any]) -> None:
    """Put :func:`resume_state`'s ``pending_log`` back into a resumed run's SB3 logger."""
    logger.name_to_value.update(pending["values"])
    logger.name_to_count.update(pending["counts"])
    logger.name_to_excluded.update(pending["excluded"])


def _vec_env_state(venv: VecEnv) -> dict[str, Any]:
    """A VecEnv in picklable parts: SB3's VecEnvWrappers keep their class's members (ABC
    internals, which do not pickle), so each wrapper is stored as its class and its own
    attributes, around the base VecEnv."""
    wrappers, v = [], venv
    while isinstance(v, VecEnvWrapper):
        attrs = {k: x for k, x in vars(v).items() if k not in ("venv", "class_attributes")}
        wrappers.append((type(v), attrs))
        v = v.venv
    return {"base": v, "wrappers": wrappers}


def _vec_env_from_state(state: dict[str, Any]) -> VecEnv:
    import inspect

    v = state["base"]
    for cls, attrs in reversed(state["wrappers"]):
        w = cls.__new__(cls)
        w.__dict__.update(attrs, venv=v, class_attributes=dict(inspect.getmembers(cls)))
        v = w
    return v


#: The prefix of a checkpoint being written (:func:`write_checkpoint`).
PARTIAL_PREFIX = ".tmp-"


class RunLockedError(OSError):
    """Another process holds the run folder's lock."""


@contextmanager
def run_lock(run_dir: Path) -> Iterator[None]:
    """Hold ``run_dir``'s lock (an exclusive ``flock`` on the folder itself, so that no file is
    left in it) while training into it: a second ``train`` into the folder, or a ``--resume``
    of a run still going, is refused instead of mixing two runs' files. The system drops the
    lock when the process ends, however it ends. It keeps out processes of this machine
    (not other hosts on a network file system); where a file system has no ``flock``, and
    off POSIX, the run goes on unlocked (with a warning on POSIX).

    :raises RunLockedError: naming the folder.
    """
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock
        yield
        return
    fd = os.open(run_dir, os.O_RDONLY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            if e.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                # A file system without flock: train unlocked rather than refuse the run.
                warnings.warn(f"{run_dir}: no lock on this file system ({e.strerror}); "
                              "nothing keeps a second process out", stacklevel=3)
                yield
                return
            raise RunLockedError(f"{run_dir} is being trained into by another process; wait "
                                 "for that run to end, or train into another folder") from None
        yield
    finally:
        os.close(fd)  # drops the lock


def clear_partial_checkpoints(run_dir: Path) -> list[Path]:
    """Remove the checkpoints that a kill left half written (``checkpoints/.tmp-*``, as big as
    the replay buffer, and never a checkpoint to resume from): called with the run's lock
    held, when no write of this run can be going on. Returns what was removed."""
    root = Path(run_dir) / CHECKPOINT_DIR
    gone = sorted(root.glob(f"{PARTIAL_PREFIX}*")) if root.is_dir() else []
    for p in gone:
        shutil.rmtree(p, ignore_errors=True)
    return gone


def write_checkpoint(
    model: BaseAlgorithm, run_dir: Path, keep: int = KEEP_CHECKPOINTS,
    state: dict[str, Any] | None = None,
) -> Path:
    """Model, replay buffer (its filled part) and ``state`` in ``run_dir/checkpoints/step-<t>/``.

    The files go to a temporary folder that is renamed into place, so a checkpoint folder is
    complete or absent; older checkpoints beyond the ``keep`` newest are removed. A checkpoint
    of the same step (a resumed run stopped before its first step) is moved aside, as
    ``step-<t>-replaced``, until the new one is in place: at every moment one of them is
    there for :func:`list_checkpoints`.

    :param keep: how many of the newest checkpoints to keep.
    :param state: :func:`resume_state` (written to ``resume_state.pkl``), for an exact resume.
    """
    import cloudpickle

    root = run_dir / CHECKPOINT_DIR
    root.mkdir(parents=True, exist_ok=True)
    final = root / f"step-{model.num_timesteps:012d}"
    aside = root / f"{final.name}{REPLACED_SUFFIX}"
    # The usual mode, 0777 less the umask, as every other folder of the run (tempfile.mkdtemp
    # would make it 0700, unreadable to the other users of a shared machine).
    tmp = root / f"{PARTIAL_PREFIX}{secrets.token_hex(6)}"
    try:
        tmp.mkdir()  # inside the try: a Ctrl-C just after it must not leave the folder
        model.save(tmp / MODEL_FILE)
        if getattr(model, "replay_buffer", None) is not None:
            save_replay_buffer(model.replay_buffer, tmp / REPLAY_BUFFER_FILE)
        if state is not None:
            (tmp / RESUME_STATE_FILE).write_bytes(cloudpickle.dumps(state))
        (tmp / "state.json").write_text(json.dumps({"num_timesteps": int(model.num_timesteps)}))
        for p in tmp.iterdir():
            with open(p, "rb") as f:
                os.fsync(f.fileno())
        if final.exists():
            if aside.exists():  # left by a kill after the swap below: final is complete
                shutil.rmtree(aside)
            os.replace(final, aside)
        os.replace(tmp, final)
        fsync_dir(root)
    except BaseException as e:
        if not (isinstance(e, FileExistsError) and e.filename == str(tmp)):  # else not ours
            shutil.rmtree(tmp, ignore_errors=True)
        if aside.exists() and not final.exists():
            os.replace(aside, final)
        raise
    shutil.rmtree(aside, ignore_errors=True)
    for old in list_checkpoints(run_dir)[:-keep]:
        shutil.rmtree(old, ignore_errors=True)
    return final


def list_checkpoints(run_dir: Path) -> list[Path]:
    """Complete checkpoint folders of a run, oldest first.

    A ``step-<t>-replaced`` folder (see :func:`write_checkpoint`) counts only where a kill
    left it without its ``step-<t>``.
    """
    root = Path(run_dir) / CHECKPOINT_DIR
    if not root.is_dir():
        return []
    found = [p for p in root.glob("step-*") if p.is_dir() and (p / MODEL_FILE).is_file()]
    names = {p.name for p in found}
    return sorted(p for p in found if not (p.name.endswith(REPLACED_SUFFIX)
                                           and p.name.removesuffix(REPLACED_SUFFIX) in names))


# Written here before sb3_flocking.atomic, which every layer can use, held it.
retire(__name__, {"atomic_write_text": "sb3_flocking.atomic:atomic_write_text"})
