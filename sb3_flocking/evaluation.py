"""Evaluate a saved flocking policy beside the constant-gain baseline, on unseen seeds.

The model file alone is enough: :func:`load_flock_model` reads the algorithm from it and
:class:`~sb3_flocking.modelspec.FlockModelSpec` the env it was trained on. Episodes run in one
:class:`~sb3_flocking.AESFlockVecEnv` (sub-env i seeded ``seed + i``), the policy's actions
deterministic (no exploration noise). The baseline holds the middle of the action box,
``(k, beta, alpha) = (1.0, 1.5, 0.035)`` for every robot, on the same seeds.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm

from .envs import MID_GAINS
from ._deprecation import retire
from .atomic import atomic_file
from .envs.episodes import (
    METRICS,
    EpisodeResult,
    as_time,
    flocked_interval,
    json_safe,
    run_batch,
    summarise,
    wilson_interval,
)
from .envs.vec_env import AESFlockVecEnv
from .modelspec import FlockModelSpec, warn_if_guessed
from .settings import EVAL, TRAIN
from .validation import WrongTypeError, boolean, finite, integer, seed_list
from .vec_wrappers import VecActionMeanReward

#: Evaluation seeds start here by default: far from the small seeds training uses.
EVAL_SEED_BASE = EVAL.seed


@dataclass(frozen=True)
class Evaluation:
    """The results of :func:`evaluate_model`.

    :param seeds: the env seeds, one per episode.
    :param episode_steps: the episode length.
    :param spec: the env the model was trained on.
    :param policy: the policy's episodes.
    :param baseline: the constant-gain baseline's episodes (empty if not run).
    """

    seeds: tuple[int, ...]
    episode_steps: int
    spec: FlockModelSpec
    policy: tuple[EpisodeResult, ...]
    baseline: tuple[EpisodeResult, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the summaries (mean, std; NaN as None), then every episode.

        The flocked fraction's summary also holds ``ci95``, its 95 % Wilson interval
        (:func:`~sb3_flocking.envs.episodes.wilson_interval`): what another build's rounding
        may move it within (docs/evaluation.md, "What reproduces, and how closely"). "Never"
        is ``None`` throughout: an episode's ``time_to_flock`` when it did not flock, and the
        summary's when no episode flocked.
        """
        out: dict[str, Any] = {
            "seeds": list(self.seeds),
            "episode_steps": self.episode_steps,
            "env": self.spec.config.to_dict(),
            "action_weight": self.spec.action_weight,
            "policy": _summary(self.policy),
        }
        episodes = {"policy": [e.to_dict() for e in self.policy]}
        if self.baseline:
            out["baseline"] = _summary(self.baseline)
            out["baseline_gains"] = list(MID_GAINS)
            episodes["baseline"] = [e.to_dict() for e in self.baseline]
        out["episodes"] = episodes
        return json_safe(out)


def _summary(episodes: Sequence[EpisodeResult]) -> dict[str, dict[str, Any]]:
    """:func:`summarise`, with the flocked fraction's 95 % interval as ``ci95``."""
    s = summarise(episodes)
    if episodes:
        s["flocked"]["ci95"] = list(flocked_interval(episodes))
        shape = [e for e in episodes if e.flocked_shape is not None]
        if shape and "flocked_shape" in s:
            s["flocked_shape"]["ci95"] = list(wilson_interval(
                sum(e.flocked_shape for e in shape), len(shape)))
    return s


# ---------------------------------------------------------------------------- episodes


def run_episodes(
    act: Callable[[np.ndarray], np.ndarray],
    spec: FlockModelSpec,
    seeds: Sequence[int],
    episode_steps: int,
    frames: list[np.ndarray] | None = None,
    frame_every: int = EVAL.frame_every,
    render_size: int = EVAL.frame_size,
    frame_steps: Collection[int] | None = None,
) -> tuple[EpisodeResult, ...]:
    """Run one episode per seed, all at once in an :class:`AESFlockVecEnv`.

    :param act: maps a batch of observations ``(B, 3, rows, cols)`` to actions ``(B, A)``.
    :param spec: the env (config and action weight, which the return includes).
    :param seeds: one seed per episode, ints >= 0; sub-env i starts as ``AESFlockEnv``
        reset with it.
    :param episode_steps: episode length.
    :param frames: if given, frames of the first episode are appended to it.
    :param frame_every: keep one frame every this many steps.
    :param render_size: frame side in pixels.
    :param frame_steps: if given, keep instead the frames after these many steps (0: the
        reset's, ``episode_steps``: the end's), in order, those the episode reaches (a frame
        strip needs a few, not all). A swarm that diverges is reset at once: its last frame
        is the step before.
    """
    seeds = seed_list(seeds)
    n = len(seeds)
    episode_steps = integer("episode_steps", episode_steps, 1)
    frame_every = integer("frame_every", frame_every, 1)
    if frames is not None and not callable(getattr(frames, "append", None)):
        raise WrongTypeError(f"frames must be a list (or anything the frames are appended "
                             f"to) or None, got {frames!r}")
    if frame_steps is not None:
        if isinstance(frame_steps, (str, bytes)) or not isinstance(frame_steps, Collection):
            raise WrongTypeError(
                f"frame_steps must be a collection of ints >= 0, got {frame_steps!r}")
        frame_steps = {integer(f"frame_steps[{i}]", t, 0) for i, t in enumerate(frame_steps)}
    keep = ((lambda t: t % frame_every == 0) if frame_steps is None
            else frame_steps.__contains__)
    render = {} if frames is None else {"render_mode": "rgb_array", "render_size": render_size}
    # run_batch ends every episode after episode_steps; the vec env does not truncate, so it
    # does not reset a swarm at its end, and the end's state can be drawn (t = 1000 on v1).
    venv = VecActionMeanReward(
        AESFlockVecEnv(n, max_episode_steps=None, track_shape=True, config=spec.config,
                       **render),
        spec.action_weight
    )
    # Each sub-env reset with its own seed, as AESFlockEnv.reset(seed=s) would be.
    obs = np.stack([
        venv.env_method("reset", seed=int(s), indices=[i])[0][0] for i, s in enumerate(seeds)
    ])
    if frames is not None and keep(0):
        frames.append(venv.env_method("render", indices=[0])[0])

    def step(t: int, running: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        nonlocal obs
        obs, rewards, dones, infos = venv.step(act(obs))
        if frames is not None and running[0] and not dones[0] and keep(t + 1):
            frames.append(venv.env_method("render", indices=[0])[0])
        # Object arrays: the infos' values as they are (None stays None).
        return rewards, dones, {key: np.array([info[key] for info in infos], dtype=object)
                                for key in _FINAL_KEYS}

    done = run_batch(step, n, episode_steps)
    venv.close()
    last = done.last
    return tuple(
        EpisodeResult(
            seed=int(seeds[i]),
            episode_return=float(done.returns[i]),
            length=int(done.length[i]),
            final_global_force=float(last["global_force"][i]),
            final_alignment=float(last["alignment"][i]),
            final_polarisation=float(last["polarisation"][i]),
            time_to_flock=as_time(last["time_to_flock"][i]),
            time_to_flock_shape=(None if last["time_to_flock_shape"][i] is None
                                 else as_time(last["time_to_flock_shape"][i])),
        )
        for i in range(n)
    )


#: The step infos an episode's record keeps from its last step.
_FINAL_KEYS = ("global_force", "alignment", "polarisation", "time_to_flock",
               "time_to_flock_shape")


def constant_gains(
    spec: FlockModelSpec, gains: Sequence[float] | np.ndarray = MID_GAINS
) -> np.ndarray:
    """The action that holds ``gains`` for every robot, float32 (by default the baseline's:
    the middle of the action box).

    :param spec: the env (its action mode and swarm size shape the action).
    :param gains: the ``(k, beta, alpha)`` every robot holds.
    """
    c = spec.config
    return c.actions.action(np.asarray(gains, dtype=np.float32), c.n_robots)


def baseline_episodes(
    spec: FlockModelSpec, seeds: Sequence[int], episode_steps: int,
    gains: Sequence[float] | np.ndarray = MID_GAINS,
) -> tuple[EpisodeResult, ...]:
    """The constant-gain baseline: :func:`constant_gains` held for whole episodes, run as a
    policy is (:func:`run_episodes`: float32 actions, the action term of ``spec``), so that it
    is compared with the policy on the same terms. ``evaluate``'s baseline, the sweep's
    (:func:`~sb3_flocking.sweep.scoring.baseline_score`) and the examples' are this one.
    (:func:`sb3_flocking.baselines.evaluate_gains` scores many triples in the float64 batched
    core instead: a search's scorer, equal to this to float32 rounding.)

    :param spec: the env.
    :param seeds: one seed per episode.
    :param episode_steps: episode length.
    :param gains: the ``(k, beta, alpha)`` held (default: the middle of the action box).
    """
    action = constant_gains(spec, gains)
    return run_episodes(lambda obs: np.tile(action, (len(obs), 1)), spec, seeds, episode_steps)


#: The swarms that a run of this package trains on besides its envs' (a model file does not
#: list them): the validation swarms that model selection chooses on, and those of the law's
#: episodes that the actor is cloned from, with the settings' numbers of them.
SELECTION_SWARMS = range(TRAIN.select_seed, TRAIN.select_seed + TRAIN.select_episodes)
CLONING_SWARMS = range(TRAIN.clone_seed, TRAIN.clone_seed + TRAIN.clone_swarms)


def evaluation_seeds(spec: FlockModelSpec, episodes: int, seed: int | None = None) -> tuple[int, ...]:
    """``episodes`` seeds from ``seed`` (default :data:`EVAL_SEED_BASE`), none used in training.

    :raises ValueError: if an explicit ``seed`` range overlaps the training seeds.
    """
    episodes = integer("episodes", episodes, 1)
    base = EVAL_SEED_BASE if seed is None else integer("seed", seed, 0)
    seeds = tuple(range(base, base + episodes))
    used = set(spec.train_seeds) & set(seeds)
    if used:
        raise ValueError(
            f"seed={base}: evaluation seeds {base}..{base + episodes - 1} include training "
            f"seed(s) {sorted(used)}; choose another"
        )
    return seeds


def check_held_out(spec: FlockModelSpec, seeds: Sequence[int]) -> None:
    """Refuse ``seeds`` as held-out swarms of a model of this package (not ``inferred``) where
    they overlap the swarms it was selected or cloned on (:data:`SELECTION_SWARMS`,
    :data:`CLONING_SWARMS`; the model file does not list them): its numbers there are not
    held out. (Model selection itself judges on those swarms, through
    :func:`evaluate_model`, which does not refuse them.)

    :raises ValueError: naming the overlap and where held-out swarms start.
    """
    if spec.inferred or not seeds:
        return
    first, last = min(seeds), max(seeds)
    for swarms, what in ((SELECTION_SWARMS, "model selection's validation swarms, which "
                                            "best_model.zip was chosen on"),
                         (CLONING_SWARMS, "the swarms whose episodes the actor is cloned "
                                          "from")):
        if first < swarms.stop and swarms.start <= last:
            raise ValueError(
                f"seed={first}: evaluation seeds {first}..{last} overlap "
                f"{swarms.start}..{swarms.stop - 1}, {what}; choose another (held-out "
                f"swarms start at {EVAL_SEED_BASE})")


def evaluate_model(
    model: BaseAlgorithm,
    episodes: int = EVAL.episodes,
    seed: int | None = None,
    episode_steps: int | None = None,
    baseline: bool = True,
    frames: list[np.ndarray] | None = None,
    frame_every: int = EVAL.frame_every,
    frame_steps: Collection[int] | None = None,
) -> Evaluation:
    """Evaluate ``model`` (deterministic actions) and the constant-gain baseline on unseen seeds.

    :param model: a flocking model (its env comes from :class:`FlockModelSpec`; for a model
        made with plain SB3, v0's default env of its N and mode, with a
        :class:`~sb3_flocking.modelspec.GuessedEnvWarning`).
    :param episodes: number of episodes (one per seed).
    :param seed: first seed (default :data:`EVAL_SEED_BASE`); must not overlap training's.
    :param episode_steps: episode length (default: the one the model trained with).
    :param baseline: also run the baseline on the same seeds.
    :param frames: if given, frames of the policy's first episode are appended to it.
    :param frame_every: keep one frame every this many steps.
    :param frame_steps: keep instead the frames after these many steps (:func:`run_episodes`).
    """
    spec = FlockModelSpec.from_model(model)
    warn_if_guessed(spec)
    steps = spec.max_episode_steps if episode_steps is None else episode_steps
    steps = integer("episode_steps", steps, 1)
    seeds = evaluation_seeds(spec, episodes, seed)
    baseline = boolean("baseline", baseline)  # refused now, not after the policy's episodes

    def act(obs: np.ndarray) -> np.ndarray:
        return model.predict(obs, deterministic=True)[0]

    policy = run_episodes(act, spec, seeds, steps, frames=frames, frame_every=frame_every,
                          frame_steps=frame_steps)
    base: tuple[EpisodeResult, ...] = ()
    if baseline:
        base = baseline_episodes(spec, seeds, steps)
    return Evaluation(seeds=seeds, episode_steps=steps, spec=spec, policy=policy, baseline=base)


# ---------------------------------------------------------------------------- output


def format_table(ev: Evaluation) -> str:
    """A markdown table: mean +- std of each metric (a fraction with its 95 % interval),
    policy beside baseline; times in time units. Under the shape criterion (v1) the flocked
    rows are its verdict, and its own rows are not repeated."""
    pol = summarise(ev.policy)
    base = summarise(ev.baseline) if ev.baseline else None
    c = ev.spec.config
    length = (f"{ev.episode_steps} steps" if c.time_per_step == 1 else
              f"{ev.episode_steps} decisions of {c.time_per_step:g} time units "
              f"({ev.episode_steps * c.time_per_step:g} time units)")
    head = (
        f"N={c.n_robots}, {c.action_mode}, {len(ev.seeds)} "
        f"episode{'s' if len(ev.seeds) != 1 else ''} of {length}, "
        + (f"seed {ev.seeds[0]}" if len(ev.seeds) == 1 else
           f"seeds {ev.seeds[0]}..{ev.seeds[-1]}")
    )
    cols = ["metric", "policy"] + (["baseline (mid gains)"] if base else [])
    rows = [cols, ["---"] * len(cols)]
    shape = c.criterion == "shape"  # then "flocked" is the shape criterion's verdict
    for key, label in METRICS:
        if key not in pol:  # the shape criterion, where it was not tracked
            continue
        if shape and key in ("time_to_flock_shape", "flocked_shape"):
            continue  # the rows above already are the shape criterion's
        if key in ("flocked", "flocked_shape"):  # a fraction: with its 95 % interval
            label = (f"{label} ({'shape criterion; ' if shape else ''}95% interval)"
                     if key == "flocked" else label.replace(")", "; 95% interval)"))
            row = [label, _fmt_fraction(ev.policy, key)]
            if base:
                row.append(_fmt_fraction(ev.baseline, key))
        else:
            row = [label, _fmt(pol[key])]
            if base:
                row.append(_fmt(base[key]))
        rows.append(row)
    ended = [sum(e.length < ev.episode_steps for e in eps) for eps in (ev.policy, ev.baseline)]
    if any(ended):  # a swarm that blew up ends its episode; its final metrics are stand-ins
        rows.append(["diverged (ended early; their final metrics are the env's stand-ins)",
                     f"{ended[0]} of {len(ev.policy)}"]
                    + ([f"{ended[1]} of {len(ev.baseline)}"] if base else []))
    widths = [max(len(r[i]) for r in rows) for i in range(len(cols))]
    lines = [
        "| " + " | ".join(cell.ljust(w) if cell != "---" else "-" * w
                          for cell, w in zip(r, widths)) + " |"
        for r in rows
    ]
    return head + "\n\n" + "\n".join(lines)


def _flocked_times(ev: Evaluation) -> tuple[list[float], list[float]]:
    """The times to flock of the policy's and of the baseline's flocked episodes."""
    if not ev.baseline:
        raise ValueError("the evaluation has no baseline episodes (baseline=False)")
    return ([e.time_to_flock for e in ev.policy if e.flocked],
            [e.time_to_flock for e in ev.baseline if e.flocked])


def beats_baseline(ev: Evaluation) -> bool:
    """Whether the policy beats the baseline: it flocked in more episodes, or in as many (at
    least one) and sooner on average.

    :raises ValueError: if ``ev`` has no baseline episodes.
    """
    pol, base = _flocked_times(ev)
    if len(pol) != len(base):
        return len(pol) > len(base)
    return bool(pol) and sum(pol) / len(pol) < sum(base) / len(base)


def versus_baseline(ev: Evaluation, who: str = "the policy") -> str:
    """One line: whether the policy (``who``) beats the baseline (:func:`beats_baseline`),
    on the flocked fraction, then (when equal) the mean time to flock of the flocked
    episodes, lower being better.

    :raises ValueError: if ``ev`` has no baseline episodes.
    """
    pol, base = _flocked_times(ev)
    beats = beats_baseline(ev)
    n = len(ev.policy)
    of_n = "the one episode" if n == 1 else f"{{}} of {n} episodes"
    if len(pol) != len(base):
        if n == 1:
            why = ("it flocked in the one episode, the baseline did not" if beats else
                   "it did not flock in the one episode, the baseline did")
        else:
            why = f"it flocked in {of_n.format(len(pol))}, the baseline in {len(base)}"
    elif not pol:
        why = f"a tie: neither flocked in {'the one episode' if n == 1 else f'any of the {n} episodes'}"
    else:
        tp, tb = sum(pol) / len(pol), sum(base) / len(base)
        mean = "" if len(pol) == 1 else " on average"
        why = (f"both flocked in {of_n.format(len(pol))}, {who} after {tp:.0f} time units"
               f"{mean}, the baseline after {tb:.0f}")
        if tp == tb:
            why = f"a tie: both flocked in {of_n.format(len(pol))}, after {tp:.0f} time units{mean}"
    verdict = "beats" if beats else "does not beat"
    return f"verdict: {who} {verdict} the mid-gain baseline ({why})"


def _fmt_fraction(episodes: Sequence[EpisodeResult], key: str = "flocked") -> str:
    """``0.65 [0.43, 0.82]``: the flocked fraction (``key``: ``"flocked"``, or the shape
    criterion's ``"flocked_shape"``) and its 95 % Wilson interval."""
    if not episodes:
        return "n/a"
    k = sum(bool(getattr(e, key)) for e in episodes)
    lo, hi = wilson_interval(k, len(episodes))
    return f"{k / len(episodes):.2f} [{lo:.2f}, {hi:.2f}]"


def _fmt(s: dict[str, float]) -> str:
    if not math.isfinite(s["mean"]):
        return "n/a"
    return f"{s['mean']:.4g} ± {s['std']:.2g}"


def strip_frames(last_step: int, time_per_step: float,
                 times: Sequence[float] | None = None,
                 count: int = EVAL.strip_frames) -> list[int]:
    """The steps (0: the reset) whose frames a strip of an episode shows, ``last_step`` its
    last frame's: those at ``times`` (simulated time units, each rounded to the nearest step,
    a half up, and held to the episode), or ``count`` evenly spaced from the first frame to
    the last.

    :raises ValueError: for a negative ``last_step``, or a negative or non-finite time.
    """
    last = integer("last_step", last_step, 0)
    if times is None:
        return [round(i * last / max(1, count - 1)) for i in range(count)]
    picks = []
    for t in times:
        if not (math.isfinite(t) and t >= 0):
            raise ValueError(f"times must be finite times >= 0, got {t!r}")
        # The nearest step, a half up (25 -> 30 on v1), and 0.35 / 0.1 (3.4999...) a half too.
        picks.append(min(last, math.floor(t / time_per_step + 0.5 + 1e-9)))
    return picks


def save_strip(frames: Sequence[np.ndarray], path: str | os.PathLike[str],
               columns: int = EVAL.strip_columns, gap: int = 6) -> Path:
    """Write ``frames`` as one PNG, in rows of ``columns`` frames (white ``gap``
    pixels between; a short last row padded white): a frame strip of an episode, each frame
    captioned by the env with its time and order.

    :raises ValueError: for no frames, or a ``path`` that does not end in ``.png``.
    """
    from PIL import Image

    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ValueError(f"a strip's file name must end in .png, got {str(path)!r}")
    if not frames:
        raise ValueError("frames must hold at least one frame, got none")
    columns = integer("columns", columns, 1)
    tiles = [np.asarray(f, dtype=np.uint8) for f in frames]
    blank = np.full_like(tiles[0], 255)
    tiles += [blank] * (-len(tiles) % columns if len(tiles) > columns else 0)

    def joined(parts: list[np.ndarray], axis: int) -> np.ndarray:
        shape = list(parts[0].shape)
        shape[axis] = gap
        spacer = np.full(shape, 255, np.uint8)
        return np.concatenate([x for part in parts for x in (part, spacer)][:-1], axis=axis)

    rows = [joined(tiles[i:i + columns], 1) for i in range(0, len(tiles), columns)]
    with atomic_file(path) as f:
        Image.fromarray(joined(rows, 0)).save(f, format="PNG")
    return path


def plot_learning_curve(csv_path: str | os.PathLike[str], png_path: str | os.PathLike[str]) -> Path:
    """Figure 3 (a)-(c) of a run: return, mean global force and Q-value per episode."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .callbacks import read_episodes_csv

    rows = read_episodes_csv(csv_path)
    if not rows:
        raise ValueError(f"{csv_path} has no episodes to plot")
    ep = [int(r["episode"]) for r in rows]
    panels = (("return", "(a) return"), ("mean_global_force", "(b) mean global force"),
              ("q_value", "(c) Q-value estimate"))
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.4))
    for ax, (key, title) in zip(axes, panels):
        ax.plot(ep, [float(r[key]) for r in rows], marker="o" if len(rows) < 30 else None)
        ax.set_title(title)
        ax.set_xlabel("episode")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    png_path = Path(png_path)
    try:  # the format of the file's name (.png, .pdf, .svg, ...), written whole
        with atomic_file(png_path) as f:
            fig.savefig(f, dpi=100, format=png_path.suffix[1:].lower() or "png")
    finally:
        plt.close(fig)
    return png_path


# Names that lived here before envs.episodes and modelspec were split out.
retire(__name__, {
    **{name: f"sb3_flocking.envs.episodes:{name}" for name in (
        "METRICS", "EpisodeResult", "flocked_interval", "json_safe", "summarise",
        "wilson_interval")},
    **{name: f"sb3_flocking.modelspec:{name}" for name in (
        "ModelFileError", "FlockModelSpec", "check_device", "check_model_matches",
        "load_flock_model")},
    "save_gif": "sb3_flocking.envs.rendering:save_gif",
})
