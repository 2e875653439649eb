"""Every default of training and sweeps, and the paper's constants, declared once.

Standard library only (no numpy, no torch), so that the envs, the training run, the sweeps
and the command line's parser all read the same values: change one field here and it shows
in :class:`~sb3_flocking.train_config.TrainConfig`, ``sb3-flocking train --help``,
``config.json`` and :class:`~sb3_flocking.sweep.SweepSettings`. The defaults that follow
from the reward (w_a, the observation, gradient clipping, the number of swarms) are in
:mod:`sb3_flocking.recipes`.

Bezcioglu et al. (2021), section IV-D, gives the learning rate, the minibatch, the training
length and the episode length; the rest are this package's choices where the paper gives
none, each explained beside its field.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

from ._deprecation import REMOVAL


@dataclass(frozen=True)
class TrainDefaults:
    """Defaults of a training run (:class:`~sb3_flocking.train_config.TrainConfig`).

    The env's own defaults (swarm size, action mode, reward) are those of
    :class:`~sb3_flocking.FlockConfig`, which a run holds.

    :param total_steps: training length in env steps (paper: 100 episodes of 1000 steps).
    :param episode_steps: episode length in env steps (the paper's, and the -v0 ids'; the -v1
        ids' episodes are 100 decisions of 10 time units, the same 1000 time units).
    :param seed: seed of everything.
    :param reward_weights: ``(w_F, w_psi)`` of eq. 6 (paper: w_F in [10, 20], w_psi 1), the
        default of :class:`~sb3_flocking.FlockConfig`.
    :param learning_rate: both networks (paper).
    :param batch_size: minibatch (paper).
    :param buffer_size: replay buffer; the paper gives none, this holds all 100,000 steps.
    :param learning_starts: uniformly random steps before learning; the paper gives none,
        one episode of random gains fills the buffer with varied transitions.
    :param noise: exploration noise, ``"ou"``, ``"normal"``, ``"swarm"``, ``"pink"`` or
        ``"none"``.
    :param noise_sigma: noise scale in SB3's normalised action space [-1, 1], i.e. 10 % of
        each gain's range (0.2, 0.3 and 0.007 for k, beta, alpha); the paper gives none, 0.2
        is Lillicrap et al.'s.
    :param noise_robot_sigma: ``noise="swarm"``'s per-robot part in the individual mode, on
        top of the draw that every robot shares (of ``noise_sigma``).
    :param ou_theta: mean reversion of the Ornstein-Uhlenbeck noise (Lillicrap et al., which
        the paper follows).
    :param ou_dt: time step of the OU process (SB3's default): its correlation time is
        1/(theta*dt) ~ 670 steps.
    :param checkpoint_every: env steps between checkpoints.
    :param device: torch device.
    :param threads: torch CPU threads (small networks train fastest on 1).
    :param optimizer: ``"sgd"`` (the paper's, with ``momentum``) or ``"adam"``.
    :param momentum: SGD momentum of both networks (paper IV-D).
    :param tau: soft target update; the paper gives none, SB3's DDPG default.
    :param gamma: discount; the paper gives none, SB3's DDPG default.
    :param n_steps: n-step returns: the critic's target sums this many rewards before it
        bootstraps (SB3's ``n_steps``, its ``NStepReplayBuffer``); 1 is DDPG's one-step target.
    :param policy_delay: critic updates per update of the actor and the targets; 1 is DDPG's
        (TD3, Fujimoto et al. 2018: 2).
    :param target_policy_noise: std of the Gaussian noise on the target actor's actions in
        the critic's target (target policy smoothing), in SB3's normalised action space;
        0 is DDPG's none (TD3: 0.2).
    :param target_noise_clip: that noise is clipped to +-this (TD3: 0.5).
    :param n_critics: critics, the target the lowest of their values (clipped double
        Q-learning); 1 is DDPG's (TD3: 2).
    :param actor_saturation_penalty: weight of a penalty on the actor's pre-tanh outputs
        beyond +-3 (:class:`~sb3_flocking.policies.SaturationPenalty`); 0: none, the paper's.
    :param select_every: env steps between judgements of the policy on validation swarms,
        the best kept as ``best_model.zip`` (:mod:`sb3_flocking.selection`); 0: none, the
        paper's (which keeps the last policy).
    :param select_episodes: validation swarms of each judgement.
    :param select_seed: first validation seed: apart from training's small seeds, from
        ``sb3-flocking evaluate``'s held-out range (:data:`EVAL`) and from the sweep's.
    :param imitation: whether the actor imitates a local feedback law
        (:mod:`sb3_flocking.imitation`); False: the paper's DDPG (the flocking recipe's:
        :mod:`sb3_flocking.recipes`).
    :param imitation_law: the file of the law that an imitating actor imitates
        (:class:`~sb3_flocking.local_feedback.LocalFeedbackLaw`); None: the package's of the
        action mode, :func:`~sb3_flocking.local_feedback.package_law`.
    :param imitation_weight: W of the imitation term, W times the mean squared distance of
        the actor's actions to the law's (in the normalised action space) added to every
        actor loss (TD3+BC's form, Fujimoto & Gu 2021, with a fixed weight); the probes of
        docs/v1_agents.md: W = 10 held the law on 3 seeds of 3, W = 1 drifted.
    :param clone_epochs: epochs of behaviour cloning of the law before training (0: none).
    :param clone_swarms: swarms of the law's episodes that the actor is cloned on.
    :param clone_decisions: decisions of each of those episodes (the start, where the law
        differs most from constant gains).
    :param clone_seed: first seed of those swarms: apart from training's, the validation's,
        the held-out and the law search's seeds.
    :param clone_learning_rate: Adam's rate of the cloning (its own optimiser, not the
        actor's).
    :param clone_batch_size: minibatch of the cloning.
    :param fold_repair: give the corners of a turned-over cell other gains once the swarm is
        aligned (:mod:`sb3_flocking.fold_repair`), in the actions of a DDPG agent of the
        individual mode; False: none, the paper's (the flocking recipe's:
        :mod:`sb3_flocking.recipes`).
    :param fold_repair_gate: the polarisation above which the repair acts.
    :param fold_repair_gains: (k, beta, alpha) of a folded cell's corners: chosen on swarms
        apart from every other set by ``examples/v1_fold_repair.py`` (docs/v1_agents.md).
    """

    total_steps: int = 100_000
    episode_steps: int = 1000
    seed: int = 0
    reward_weights: tuple[float, float] = (10.0, 1.0)
    learning_rate: float = 1e-4
    batch_size: int = 32
    buffer_size: int = 100_000
    learning_starts: int = 1000
    noise: str = "ou"
    noise_sigma: float = 0.2
    noise_robot_sigma: float = 0.0
    ou_theta: float = 0.15
    ou_dt: float = 1e-2
    checkpoint_every: int = 10_000
    device: str = "cpu"
    threads: int = 1
    optimizer: str = "sgd"
    momentum: float = 0.3
    tau: float = 0.005
    gamma: float = 0.99
    n_steps: int = 1
    policy_delay: int = 1
    target_policy_noise: float = 0.0
    target_noise_clip: float = 0.5
    n_critics: int = 1
    actor_saturation_penalty: float = 0.0
    select_every: int = 0
    select_episodes: int = 50
    select_seed: int = 3_000_000
    imitation: bool = False
    imitation_law: str | None = None
    imitation_weight: float = 10.0
    clone_epochs: int = 40
    clone_swarms: int = 300
    clone_decisions: int = 20
    clone_seed: int = 8_000_000
    clone_learning_rate: float = 1e-3
    clone_batch_size: int = 64
    fold_repair: bool = False
    fold_repair_gate: float = 0.9
    fold_repair_gains: tuple[float, float, float] = (0.04, 0.06, 0.07)


@dataclass(frozen=True)
class SweepDefaults:
    """Defaults of a reward-weight sweep (:mod:`sb3_flocking.sweep`, ``sb3-flocking sweep``).

    The training fields of a trial that are not here (episode length, buffer, noise, ...)
    default to :data:`TRAIN`'s.

    :param total_steps: training env steps per trial (as :class:`TrainDefaults` names it;
        formerly ``steps``, still read with a ``DeprecationWarning``).
    :param n_trials: finished trials of a study, all workers together.
    :param evals: evaluations per trial (all but the last feed the pruner).
    :param prune_episodes: episodes of each intermediate evaluation.
    :param eval_episodes: episodes of the final evaluation.
    :param storage: Optuna storage: a SQLite file under ``runs/`` in the working directory
        (which git ignores; the folder is created when the storage is opened).
    :param storage_env: environment variable read when no storage is given (so that a
        database password stays out of command lines and shell histories).
    :param study_name: the study to create or join.
    :param heartbeat: seconds between a running trial's heartbeats; a trial silent for twice
        that is failed.
    :param pruner: ``"median"`` (Optuna's MedianPruner: a trial below the median of earlier
        ones at the same step stops) or ``"none"``.
    :param eval_seed: first seed of the sweep's evaluation episodes: held out from training
        (which uses small seeds) and apart from ``sb3-flocking evaluate``'s range
        (:data:`EVAL`), so that the chosen parameters can then be checked on seeds that the
        sweep never looked at.
    """

    total_steps: int = 20_000
    n_trials: int = 20
    evals: int = 4
    prune_episodes: int = 2
    eval_episodes: int = 5
    storage: str = "sqlite:///runs/sb3-flocking-sweep.db"
    storage_env: str = "SB3_FLOCKING_SWEEP_STORAGE"
    study_name: str = "sb3-flocking"
    heartbeat: int = 60
    pruner: str = "median"
    eval_seed: int = 1_100_000

    @property
    def steps(self) -> int:
        """Deprecated: :attr:`total_steps`, the name that :class:`TrainDefaults` uses."""
        warnings.warn(f"SweepDefaults.steps is deprecated and will be removed in {REMOVAL}: "
                      "use SweepDefaults.total_steps", DeprecationWarning, stacklevel=2)
        return self.total_steps


@dataclass(frozen=True)
class EvalDefaults:
    """Defaults of evaluating a policy (``sb3-flocking evaluate``).

    :param seed: first evaluation seed: far from the small seeds that training uses.
    :param episodes: episodes, one per seed.
    :param frame_every: a GIF's frames: one every this many steps.
    :param strip_frames: a frame strip's frames, evenly spaced from the start to the end.
    :param strip_columns: a frame strip's frames in a row (three keep six frames of
        ``frame_size`` within the docs' column).
    :param frame_size: the side of a GIF's or a strip's frame, in pixels (an env renders
        400 by default; the GIFs in the docs are of this size).
    """

    seed: int = 1_000_000
    episodes: int = 10
    frame_every: int = 5
    strip_frames: int = 6
    strip_columns: int = 3
    frame_size: int = 320


#: The training defaults that every module reads.
TRAIN = TrainDefaults()
#: The sweep defaults that every module reads.
SWEEP = SweepDefaults()
#: The evaluation defaults that every module reads.
EVAL = EvalDefaults()
