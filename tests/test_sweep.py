"""``sb3-flocking sweep``: the score, the settings, pruning, and workers sharing one study.

The multi-process tests run real worker processes (``python -m sb3_flocking.cli sweep``) on
a SQLite file and, when ``SB3_FLOCKING_TEST_PG_URL`` names a PostgreSQL database (``.ci/run``
starts a server on loopback and sets it), on PostgreSQL.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

optuna = pytest.importorskip("optuna", reason="optuna is not installed (pip install -e '.[sweep]')")

from optuna.trial import TrialState  # noqa: E402

from sb3_flocking import cli  # noqa: E402
from sb3_flocking.train_config import MAX_SEED, TrainConfig  # noqa: E402
from sb3_flocking.envs.episodes import EpisodeResult
from sb3_flocking.sweep.storage import SCORE_VERSION, study_exists
from test_sweep_score import ep  # noqa: E402 (an episode of a time to flock and a return)
from sb3_flocking.sweep import (  # noqa: E402
    DEFAULT_HEARTBEAT,
    SETTINGS_ATTR,
    STORAGE_ENV,
    SWEEP_SEED_BASE,
    SweepError,
    SweepSettings,
    budget,
    flock_score,
    open_study,
    run_sweep,
    storage_url,
    trials_table,
)

PG_URL_ENV = "SB3_FLOCKING_TEST_PG_URL"
PG_URL = os.environ.get(PG_URL_ENV)
needs_pg = pytest.mark.skipif(
    not PG_URL, reason=f"{PG_URL_ENV} is not set (.ci/run starts a PostgreSQL server and sets it)"
)
WORKER_TIMEOUT_S = 300

#: A trial of about a second: 60 steps in 20-step episodes, two evaluations of 20 steps.
TINY = SweepSettings(train=TrainConfig(total_steps=60, episode_steps=20, learning_starts=20,
                                       buffer_size=1000, checkpoint_every=0),
                     evals=2, prune_episodes=1, eval_episodes=2, eval_episode_steps=20)


def tiny(**changes: Any) -> SweepSettings:
    """TINY with ``changes``: the sweep's own fields, the trial's TrainConfig fields and its env's."""
    own = {k: changes.pop(k) for k in list(changes) if k in SweepSettings.__dataclass_fields__}
    return dataclasses.replace(TINY, train=TINY.train.replace(**changes), **own)


def tiny_args(settings: SweepSettings = TINY) -> list[str]:
    s, t = settings, settings.train
    return ["--steps", str(t.total_steps), "--episode-steps", str(t.episode_steps),
            "--learning-starts", str(t.learning_starts), "--buffer-size", str(t.buffer_size),
            "--evals", str(s.evals), "--prune-episodes", str(s.prune_episodes),
            "--eval-episodes", str(s.eval_episodes),
            "--eval-episode-steps", str(s.eval_episode_steps)]


# ---------------------------------------------------------------------------- the score


def score(*episodes: EpisodeResult) -> float:
    return flock_score(episodes, 100).value


def test_score_ranks_flocked_fraction_first() -> None:
    # One more flocked episode beats the slowest flock and the worst return.
    assert score(ep(99, -1e9), ep(-1, -1e9), ep(-1, -1e9)) > score(ep(-1, 1e9), ep(-1, 1e9), ep(-1, 1e9))
    assert score(ep(99, -1e9), ep(99, -1e9)) > score(ep(0, 1e9), ep(-1, 1e9))
    assert score(ep(0, 1e9), ep(-1, 1e9)) > score(ep(-1, 1e9), ep(-1, 1e9))


def test_score_then_time_to_flock_then_return() -> None:
    assert score(ep(10, -1e9), ep(-1, -1e9)) > score(ep(11, 1e9), ep(-1, 1e9))
    assert score(ep(10, -5.0), ep(-1)) > score(ep(10, -6.0), ep(-1))
    # Nothing flocked: the reference return decides, in [0, 1 / (E (E + 1) T)).
    low, high = score(ep(-1, -50.0), ep(-1, -50.0)), score(ep(-1, 20.0), ep(-1, 20.0))
    assert 0 <= low < high < 1 / (2 * 3 * 100)


def test_score_reads_time_to_flock_in_time_units() -> None:
    # v1: 100 decisions of 10 time units; every swarm flocked at t = 600 beats one missed.
    slow = flock_score([ep(600)] * 5, 100, time_per_step=10.0)
    fast = flock_score([ep(100)] * 4 + [ep(-1)], 100, time_per_step=10.0)
    assert slow.value > fast.value
    assert slow.value == pytest.approx(1 + (1 - 600 / 1000) / 6, abs=1e-3)
    with pytest.raises(ValueError, match="time_per_step must be a finite number > 0, got 0"):
        flock_score([ep(10)], 100, time_per_step=0)


def test_score_parts() -> None:
    s = flock_score([ep(20, -4.0), ep(40, -6.0), ep(-1, -8.0), ep(-1, -2.0)], 100)
    assert s.flocked == 0.5 and s.time_to_flock == 30.0 and s.reference_return == -5.0
    assert s.episodes == 4
    with pytest.raises(ValueError, match="flock_score needs at least one episode"):
        flock_score([], 100)


# ---------------------------------------------------------------------------- settings


@pytest.mark.parametrize(("n_envs", "total", "evals", "checks"),
                         [(1, 90, 3, [30, 60]), (4, 90, 3, [32, 60]), (1, 100, 3, [33, 66]),
                          (1, 60, 2, [30]), (1, 60, 1, [])])
def test_a_trial_trains_as_one_learn_call(n_envs: int, total: int, evals: int,
                                          checks: list[int], tmp_path: Path) -> None:
    """The trial's judgements for pruning leave its training as it is: the model is the one
    that a single ``learn`` of its TrainConfig makes (what ``sb3-flocking train`` runs), so
    the noise is not reset at each judgement."""
    import torch as th

    from sb3_flocking.ddpg import build_model
    from sb3_flocking.sweep import train_and_score

    settings = tiny(evals=evals, total_steps=total, noise="ou", n_envs=n_envs)
    params = {"w_force": 12.0, "w_align": 2.0, "w_action": 1.5}
    reported: list[int] = []
    saved = tmp_path / "trial"
    train_and_score(settings, params, lambda score, step: reported.append(step), saved)
    assert reported == checks  # at multiples of n_envs: the swarms step together
    alone = build_model(settings.train_config(params))
    alone.learn(settings.train.total_steps, progress_bar=False)
    from stable_baselines3 import DDPG

    trial = DDPG.load(saved / "model.zip")
    a, b = trial.policy.state_dict(), alone.policy.state_dict()
    assert all(th.equal(a[k], b[k]) for k in a)


def test_a_trial_leaves_nothing_in_the_temp_dir(tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    """SB3's default logger makes an empty ``SB3-<date>`` folder in the temp dir at every
    ``learn``; a sweep of hundreds of trials would leave hundreds."""
    import tempfile

    from sb3_flocking.sweep import train_and_score

    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    train_and_score(tiny(evals=1, total_steps=20), {"w_force": 12.0, "w_align": 2.0,
                                                   "w_action": 1.5})
    assert list(tmp_path.iterdir()) == []


def test_evaluation_episodes_default_to_the_trials_own() -> None:
    # A v1 trial trains on 100 decisions and is scored on 100, not on v0's 1000.
    from sb3_flocking.cli import build_parser
    from sb3_flocking.cli.commands import sweep_settings

    for env_id, steps in (("AESFlock-v0", 1000), ("AESFlock-v1", 100)):
        args = build_parser().parse_args(["sweep", "--env", env_id, "--storage", "x.db"])
        settings = sweep_settings(args)
        assert (settings.train.episode_steps, settings.eval_episode_steps) == (steps, steps)
    assert SweepSettings(eval_episode_steps=50).eval_episode_steps == 50
    with pytest.raises(SweepError, match="eval_episode_steps must be an int >= 1, got 0"):
        SweepSettings(eval_episode_steps=0)


def test_settings_are_checked() -> None:
    with pytest.raises(SweepError, match="training seed"):
        tiny(seed=SWEEP_SEED_BASE + 1)
    with pytest.raises(SweepError, match=r"or a sub-env's \(1099998..1100001\)"):
        tiny(seed=SWEEP_SEED_BASE - 2, n_envs=4)  # its sub-envs reach the evaluation seeds
    tiny(seed=SWEEP_SEED_BASE - 4, n_envs=4)
    with pytest.raises(SweepError, match="evals=4 cannot exceed total_steps=3"):
        tiny(total_steps=3, evals=4)
    with pytest.raises(SweepError, match="prune_episodes must be an int >= 1, got 0"):
        tiny(prune_episodes=0)
    with pytest.raises(SweepError, match=r"tune_noise needs a noise \('ou', 'normal', "
                       r"'swarm', 'pink'\), not 'none'"):
        tiny(noise="none", tune_noise=True)
    with pytest.raises(SweepError, match="unknown parameters"):
        TINY.train_config({"w_gamma": 1.0})
    assert SweepSettings.from_dict(TINY.to_dict()) == TINY


def test_a_trial_is_the_studys_run_with_the_drawn_parameters() -> None:
    params = {"w_force": 12.5, "w_align": 2.5, "w_action": 1.5, "noise_sigma": 0.1,
              "learning_rate": 3e-4}
    c = TINY.train_config(params)
    assert (c.env.reward_weights, c.action_weight, c.noise_sigma, c.learning_rate) == (
        (12.5, 2.5), 1.5, 0.1, 3e-4)
    assert c.replace(reward_weights=TINY.train.env.reward_weights, action_weight=1.0,
                     noise_sigma=TINY.train.noise_sigma,
                     learning_rate=TINY.train.learning_rate) == TINY.train


def test_settings_stored_by_earlier_versions_still_load() -> None:
    old = {"robots": 100, "mode": "individual", "steps": 500, "episode_steps": 50,
           "learning_starts": 10, "buffer_size": 300, "noise": "normal", "noise_sigma": 0.3,
           "learning_rate": 2e-4, "tune_noise": True, "tune_lr": False, "seed": 3,
           "reward": "paper", "evals": 2, "prune_episodes": 1, "eval_episodes": 3,
           "eval_episode_steps": 40, "eval_seed": SWEEP_SEED_BASE}
    s = SweepSettings.from_dict(old)
    assert (s.train.env.n_robots, s.train.env.action_mode, s.train.total_steps,
            s.train.noise, s.train.seed, s.train.checkpoint_every, s.tune_noise, s.evals) == (
        100, "individual", 500, "normal", 3, 0, True, 2)


def test_a_study_of_an_earlier_version_is_joined_on_the_settings_it_ran(tmp_path: Path) -> None:
    """Settings stored before a field existed (here ``imitation`` and ``fold_repair``, before
    0.3.0) read as the run they were: a worker that gives those values joins; one with today's
    defaults is refused, and the message names the field."""
    db = str(tmp_path / "s.db")
    v1 = dataclasses.replace(TINY, train=TrainConfig.for_env(
        "AESFlock-v1", **{k: getattr(TINY.train, k) for k in (
            "total_steps", "episode_steps", "learning_starts", "buffer_size",
            "checkpoint_every")}))
    assert v1.train.imitation  # today's collective recipe imitates
    stored = {**v1.to_dict(), "heartbeat": DEFAULT_HEARTBEAT, "score": SCORE_VERSION}
    for name in ("imitation", "fold_repair"):
        del stored["train"][name]
    open_study(db, "v1").set_user_attr(SETTINGS_ATTR, stored)
    with pytest.raises(SweepError, match=r"train.imitation=False there, True here"):
        open_study(db, "v1", v1)
    old = dataclasses.replace(v1, train=v1.train.replace(imitation=False))
    assert open_study(db, "v1", old).study_name == "v1"  # the study's own settings join
    assert optuna.load_study(study_name="v1", storage=storage_url(db)).user_attrs[
        SETTINGS_ATTR] == stored  # and what it stored is left as it was
    # A v1 study scored before the speed term read time units: its scores would not compare.
    open_study(db, "v1-old").set_user_attr(SETTINGS_ATTR, {
        k: v for k, v in stored.items() if k != "score"})
    with pytest.raises(SweepError, match=r"study 'v1-old' ranks its trials by score version 1 "
                       r"there, 2 here \(since 2 the speed term reads time units"):
        open_study(db, "v1-old", old)
    open_study(db, "newer-score").set_user_attr(SETTINGS_ATTR, {
        **{k: v for k, v in stored.items() if k != "score"}, "score": SCORE_VERSION + 1})
    with pytest.raises(SweepError, match=r"score version 3 there, 2 here"):
        open_study(db, "newer-score", old)
    # On v0 (a step is a time unit) the score is the same: its old studies join.
    open_study(db, "v0-old").set_user_attr(SETTINGS_ATTR, {**TINY.to_dict(),
                                                           "heartbeat": DEFAULT_HEARTBEAT})
    assert open_study(db, "v0-old", TINY).study_name == "v0-old"
    # A newer version's field, which this one cannot read: the sweep's own error, named.
    newer = {**stored, "train": {**stored["train"], "new_thing": 1}}
    open_study(db, "newer").set_user_attr(SETTINGS_ATTR, newer)
    with pytest.raises(SweepError, match=r"study 'newer' holds settings that this version "
                       r"cannot read \(.*new_thing"):
        open_study(db, "newer", old)
    # The same at the top level (a sweep setting, not a training one): never dropped unread.
    open_study(db, "newer-sweep").set_user_attr(SETTINGS_ATTR, {**stored, "eval_every": 2})
    with pytest.raises(SweepError, match=r"study 'newer-sweep' holds settings that this "
                       r"version cannot read \(unknown sweep settings \['eval_every'\]"):
        open_study(db, "newer-sweep", old)


def test_a_worker_with_other_settings_is_refused(tmp_path: Path) -> None:
    db = str(tmp_path / "s.db")
    open_study(db, "s", TINY)
    other = tiny(total_steps=80)
    with pytest.raises(SweepError, match=r"other settings \(train.total_steps=60 there, 80 here\)"):
        run_sweep(other, storage=db, study_name="s", n_trials=1)
    stored = optuna.load_study(study_name="s", storage=storage_url(db)).user_attrs[SETTINGS_ATTR]
    assert stored == {**TINY.to_dict(), "heartbeat": DEFAULT_HEARTBEAT, "pruner": "median",
                      "score": SCORE_VERSION}
    with pytest.raises(SweepError, match=r"heartbeat=60 there, 1 here"):
        run_sweep(TINY, storage=db, study_name="s", n_trials=1, heartbeat=1)


def test_a_worker_with_another_pruner_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The pruner is stored beside the settings: trials pruned by the median of others and
    trials never pruned would rank together in one study."""
    db = str(tmp_path / "s.db")
    open_study(db, "s", TINY)  # the median pruner, by default
    stored = optuna.load_study(study_name="s", storage=storage_url(db)).user_attrs[SETTINGS_ATTR]
    assert stored["pruner"] == "median"
    with pytest.raises(SweepError, match=r"pruner='median' there, 'none' here"):
        open_study(db, "s", TINY, pruner="none")
    with pytest.raises(SweepError, match=r"pruner='median' there, "
                       r"'optuna.pruners.ThresholdPruner' here"):
        open_study(db, "s", TINY, pruner=optuna.pruners.ThresholdPruner(lower=1.0))
    assert open_study(db, "s", TINY, pruner="median").study_name == "s"
    # A study stored before the pruner was: any pruner joins it, and its settings stay.
    old = {k: v for k, v in stored.items() if k != "pruner"}
    open_study(db, "old").set_user_attr(SETTINGS_ATTR, old)
    assert open_study(db, "old", TINY, pruner="none").study_name == "old"
    assert optuna.load_study(study_name="old", storage=storage_url(db)).user_attrs[
        SETTINGS_ATTR] == old
    # On the command line the difference names the option (a worker's: a read with
    # --n-trials 0 takes the study as it is).
    rc = cli.main(["sweep", "--storage", db, "--study-name", "s", "--n-trials", "1",
                   "--pruner", "none", *tiny_args()])
    assert rc == 2
    assert "(--pruner 'median' there, 'none' here)" in capsys.readouterr().err


@pytest.mark.parametrize(("tune", "given", "message"), [
    ("--tune-lr", ["--lr", "1e-4"], "--tune-lr searches the learning rate; give it or --lr, "
     "not both (--lr 0.0001 would be replaced by each trial's draw)"),
    ("--tune-noise", ["--noise-sigma", "0.2"], "--tune-noise searches the noise sigma; give it "
     "or --noise-sigma, not both (--noise-sigma 0.2 would be replaced by each trial's draw)"),
])
def test_a_searched_value_given_beside_its_search_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], tune: str, given: list[str],
        message: str) -> None:
    db = tmp_path / "s.db"
    rc = cli.main(["sweep", "--storage", str(db), "--n-trials", "0", tune, *given])
    assert rc == 2
    assert message in capsys.readouterr().err
    assert not db.exists()  # refused before any study was made


def test_the_cli_parser_loads_no_torch() -> None:
    code = ("import sys; from sb3_flocking.cli import build_parser; build_parser(); "
            "bad = [m for m in ('torch', 'optuna', 'stable_baselines3') if m in sys.modules]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_workers_that_open_a_new_storage_at_once_all_get_in(tmp_path: Path) -> None:
    # Each creates Optuna's tables; the losers of that race open the storage again.
    code = ("import sys; from sb3_flocking.sweep import SweepSettings, open_study; "
            "open_study(sys.argv[1], 'r', SweepSettings(evals=1))")
    url = f"sqlite:///{tmp_path / 'new.db'}"
    procs = [subprocess.Popen([sys.executable, "-c", code, url], stderr=subprocess.PIPE,
                              text=True) for _ in range(4)]
    errors = [p.communicate(timeout=WORKER_TIMEOUT_S)[1] for p in procs]
    assert all(p.returncode == 0 for p in procs), errors


# ---------------------------------------------------------------------------- one process


def test_the_budget_counts_a_failed_trial_unless_it_is_run_again() -> None:
    """A study's n_trials counts its finished trials: complete, pruned, and failed for good; a
    failed trial that another runs again (its number in that one's history) is not counted,
    and that one is, once it ends."""
    from sb3_flocking.sweep.storage import INTERRUPT_HISTORY

    study = optuna.create_study()
    study.tell(study.ask(), 1.0)
    study.tell(study.ask(), state=TrialState.PRUNED)
    study.tell(study.ask(), state=TrialState.FAIL)  # failed for good
    again = study.ask()
    study.tell(again, state=TrialState.FAIL)  # its worker died: run again below
    rerun = study.ask()
    study._storage.set_trial_system_attr(rerun._trial_id, INTERRUPT_HISTORY, [again.number])
    study.enqueue_trial({})
    b = budget(study)
    assert (b.done, b.running, b.waiting, b.superseded) == (3, 1, 1, {again.number})
    study.tell(rerun, 2.0)
    assert budget(study).done == 4


def test_trials_report_and_the_pruner_prunes(tmp_path: Path) -> None:
    settings = tiny(evals=3)
    # Every score is below 10: each trial is pruned at its first report.
    said: list[str] = []
    study = run_sweep(settings, storage=str(tmp_path / "p.db"), study_name="p", n_trials=2,
                      pruner=optuna.pruners.ThresholdPruner(lower=10.0), heartbeat=1,
                      log=said.append)
    trials = study.trials
    assert [t.state for t in trials] == [TrialState.PRUNED] * 2
    assert all(list(t.intermediate_values) == [20] for t in trials)
    assert budget(study).done == 2
    # What the worker is in for, then each trial's start, its evaluation and its pruning.
    assert said[0] == ("sweep: study 'p' has 0 of n_trials=2 trials finished; each trial "
                       "trains 60 env steps, then is scored on "
                       f"{settings.eval_episodes} held-out swarms")
    for n in (0, 1):
        score = trials[n].intermediate_values[20]
        assert f"trial {n}: 20 steps, score {score:.6g}" in said
        assert f"trial {n}: pruned at step 20 (score {score:.6g})" in said


def test_a_trial_trains_scores_and_saves(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    settings = tiny(evals=3, tune_lr=True, tune_noise=True)
    rc = cli.main(["sweep", "--storage", str(tmp_path / "c.db"), "--study-name", "c",
                   "--n-trials", "1", "--heartbeat", "1", "--out", str(tmp_path / "models"),
                   "--tune-lr", "--tune-noise", *tiny_args(settings)])
    out, err = capsys.readouterr()
    assert rc == 0, err
    study = optuna.load_study(study_name="c", storage=storage_url(str(tmp_path / "c.db")))
    (t,) = study.trials
    assert t.state == TrialState.COMPLETE
    assert sorted(t.intermediate_values) == [20, 40]
    assert 10 <= t.params["w_force"] <= 20 and 1 <= t.params["w_align"] <= 3
    assert 1 <= t.params["w_action"] <= 3
    assert 0.05 <= t.params["noise_sigma"] <= 0.5 and 1e-5 <= t.params["learning_rate"] <= 1e-3
    assert set(t.user_attrs) >= {"flocked", "time_to_flock", "reference_return", "worker"}
    assert t.user_attrs["eval_episodes"] == 2
    model = tmp_path / "models" / "trial-0000" / "model.zip"
    assert model.is_file()
    from sb3_flocking.modelspec import load_flock_model

    m = load_flock_model(model)
    assert m.action_weight == pytest.approx(t.params["w_action"])
    assert tuple(m.env_config["reward_weights"]) == pytest.approx(
        (t.params["w_force"], t.params["w_align"]))
    assert "| trial | state" in out and "COMPLETE" in out
    assert "best: trial 0" in out and "sb3-flocking train --robots 25" in out
    assert "--noise-sigma" in out and "--lr" in out
    _run_the_printed_command(out, settings, t.params, tmp_path, capsys, trial_model=model)


def _run_the_printed_command(out: str, settings: SweepSettings, params: dict, tmp_path: Path,
                             capsys: pytest.CaptureFixture[str],
                             trial_model: Path | None = None) -> None:
    """Issue 13 item 18: the best trial's command, run as printed, trains with every setting
    of the trial (it used to drop the noise, sigma, lr, episode steps, learning starts,
    buffer size and seed)."""
    import json
    import shlex
    import shutil

    (line,) = [x for x in out.splitlines() if x.startswith("its settings: ")]
    words = shlex.split(line[len("its settings: "):])
    assert Path(words[0]).name == "sb3-flocking"
    assert Path(words[0]).is_file() or shutil.which(words[0])
    words[words.index("--out") + 1] = str(tmp_path / "best")
    assert cli.main([*words[1:], "--no-progress"]) == 0
    capsys.readouterr()
    ran = json.loads((tmp_path / "best" / "config.json").read_text())["train"]
    want = settings.train_config(params).to_dict()
    for key in ("checkpoint_every", "threads"):  # how a run is kept, not what it trains
        ran.pop(key), want.pop(key)
    assert ran == want
    if trial_model is not None:  # and it trains the trial's very agent
        import torch as th
        from stable_baselines3 import DDPG

        a = DDPG.load(trial_model).policy.state_dict()
        b = DDPG.load(tmp_path / "best" / "model.zip").policy.state_dict()
        assert all(th.equal(a[k], b[k]) for k in a)


def test_the_best_trial_of_a_normal_noise_sweep(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    settings = tiny(noise="normal", seed=4, noise_sigma=0.3, learning_rate=3e-4)
    rc = cli.main(["sweep", "--storage", str(tmp_path / "n.db"), "--study-name", "n",
                   "--n-trials", "1", "--heartbeat", "1", "--noise", "normal", "--seed", "4",
                   "--noise-sigma", "0.3", "--lr", "3e-4", *tiny_args(settings)])
    out, err = capsys.readouterr()
    assert rc == 0, err
    for shown in ("--noise normal ", "--noise-sigma 0.3 ", "--lr 0.0003 ", "--seed 4 "):
        assert shown in out, shown
    (t,) = optuna.load_study(study_name="n", storage=storage_url(str(tmp_path / "n.db"))).trials
    _run_the_printed_command(out, settings, t.params, tmp_path, capsys)


def test_n_trials_0_prints_the_table_and_env_storage(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    db = tmp_path / "env.db"
    monkeypatch.setenv(STORAGE_ENV, f"sqlite:///{db}")
    open_study(str(db), "e")  # a study to read
    rc = cli.main(["sweep", "--n-trials", "0", "--study-name", "e", *tiny_args()])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert db.is_file()
    assert "study 'e': 0 trials" in out and "best: no trial has completed yet" in out


def test_n_trials_0_of_a_study_that_is_not_there_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 21 item 9: it created the database, ran the baseline and printed an empty table."""
    db = tmp_path / "new.db"
    rc = cli.main(["sweep", "--storage", str(db), "--n-trials", "0", *tiny_args()])
    _, err = capsys.readouterr()
    assert rc == 2
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("sb3-flocking sweep: error: --n-trials 0"), err
    assert "'sb3-flocking' is not in" in err and "--n-trials must be >= 1" in err
    assert not db.exists()
    open_study(str(db), "other")  # the database is there, the study is not
    rc = cli.main(["sweep", "--storage", str(db), "--n-trials", "0", *tiny_args()])
    assert rc == 2 and "--n-trials 0" in capsys.readouterr().err


def test_a_sqlite_storage_gets_its_folder_and_the_default_is_under_runs(tmp_path: Path) -> None:
    """Issue 21 item 12: the default storage was sb3-flocking-sweep.db in the working directory."""
    from sb3_flocking.settings import SWEEP
    from sb3_flocking.sweep import make_storage, sqlite_file

    assert sqlite_file(SWEEP.storage) == Path("runs/sb3-flocking-sweep.db")
    assert sqlite_file("postgresql://u@h/db") is None and sqlite_file("sqlite:///:memory:") is None
    make_storage(str(tmp_path / "new" / "folder" / "s.db"))
    assert (tmp_path / "new" / "folder" / "s.db").is_file()


def test_sweep_without_optuna_names_the_extra(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Issue 21 item 4: it said ModuleNotFoundError: No module named 'optuna'."""
    monkeypatch.setitem(sys.modules, "optuna", None)  # import optuna now fails, as uninstalled
    rc = cli.main(["sweep", "--n-trials", "1"])
    _, err = capsys.readouterr()
    assert rc == 1
    assert err.strip() == ("sb3-flocking sweep: error: sweeps need Optuna, which this Python "
                           "environment lacks: pip install 'sb3-flocking[sweep]'")
    from sb3_flocking.sweep import require_optuna

    with pytest.raises(ModuleNotFoundError, match=r"sb3-flocking\[sweep\]"):
        require_optuna()


def test_unreachable_storage_is_one_line_without_the_password(
    capsys: pytest.CaptureFixture[str]
) -> None:
    rc = cli.main(["sweep", "--storage", "postgresql://user:s3cret@127.0.0.1:1/db",
                   "--n-trials", "0"])
    _, err = capsys.readouterr()
    assert rc == 2
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("sb3-flocking sweep: error: --storage"), err
    assert "s3cret" not in err and "user:***@127.0.0.1" in err


# ---------------------------------------------------------------------------- workers


def _worker(storage: str, study: str, n_trials: int, log: Path, *extra: str) -> subprocess.Popen:
    # PYTHONFAULTHANDLER: a SIGABRT makes a worker that hangs write where each thread is
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONUNBUFFERED="1", PYTHONFAULTHANDLER="1")
    env.pop(STORAGE_ENV, None)
    with open(log, "w") as f:
        return subprocess.Popen(
            [sys.executable, "-m", "sb3_flocking.cli", "sweep", "--storage", storage,
             "--study-name", study, "--n-trials", str(n_trials), "--heartbeat", "1", *extra],
            stdout=f, stderr=subprocess.STDOUT, env=env,
            # A suite run as a shell's background job inherits SIGINT ignored, and Python
            # then sets no Ctrl-C handler: the worker gets Ctrl-C's default back.
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )


def _wait_for(worker: subprocess.Popen, log: Path, storage: str, name: str,
              ready: Callable[[optuna.Study], Any], never: str) -> optuna.Study:
    """Poll the study until ``ready(study)`` holds, while ``worker`` runs; fail saying
    ``never`` after WORKER_TIMEOUT_S, or with the worker's log if it ends first."""
    deadline = time.monotonic() + WORKER_TIMEOUT_S
    while True:
        assert worker.poll() is None, log.read_text()[-3000:]
        assert time.monotonic() < deadline, never
        time.sleep(0.05)
        try:
            study = optuna.load_study(study_name=name, storage=storage)
        except KeyError:  # not created yet
            continue
        if ready(study):
            return study


def _trials_run_by(log: Path) -> list[int]:
    return [int(n) for n in re.findall(r"^trial (\d+)(?: \(re-run of trial \d+\))? on ",
                                       log.read_text(), flags=re.M)]


@pytest.fixture
def storage(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'shared.db'}"
    else:
        yield storage_url(str(PG_URL))  # with the installed driver, as the sweep uses it


def _study_name() -> str:
    return f"test-{uuid.uuid4().hex[:10]}"


def _cleanup(storage: str, name: str) -> None:
    if storage.startswith("postgres"):
        try:
            optuna.delete_study(study_name=name, storage=storage)
        except KeyError:
            pass


STORAGES = [pytest.param("sqlite", id="sqlite"),
            pytest.param("postgresql", id="postgresql", marks=needs_pg)]


@pytest.mark.slow
@pytest.mark.parametrize("storage", STORAGES, indirect=True)
def test_two_workers_share_one_study(storage: str, tmp_path: Path) -> None:
    """Two worker processes complete a 6-trial study together: every trial is run by exactly
    one worker, none is lost, none is run twice."""
    name, n = _study_name(), 6
    logs = [tmp_path / "w0.log", tmp_path / "w1.log"]
    settings = tiny(total_steps=90, evals=3)
    try:
        procs = [_worker(storage, name, n, log, *tiny_args(settings)) for log in logs]
        for p, log in zip(procs, logs):
            assert p.wait(timeout=WORKER_TIMEOUT_S) == 0, log.read_text()[-3000:]
        study = optuna.load_study(study_name=name, storage=storage)
        trials = study.get_trials()
        numbers = sorted(t.number for t in trials)
        # Two workers asking for the last trial at one moment may both start one.
        assert n <= len(trials) <= n + 1
        assert numbers == list(range(len(trials)))
        assert all(t.state in (TrialState.COMPLETE, TrialState.PRUNED) for t in trials)
        ran = [_trials_run_by(log) for log in logs]
        assert all(ran), f"each worker ran a trial: {ran}"
        assert sorted(ran[0] + ran[1]) == numbers, ran  # disjoint, and together all of them
        by_attr = {t.number: t.user_attrs["worker"].rsplit(":", 1)[1] for t in trials}
        for p, mine in zip(procs, ran):
            assert all(by_attr[k] == str(p.pid) for k in mine)
        for log in logs:  # both print the whole study
            text = log.read_text()
            assert f"study {name!r}: {len(trials)} trials" in text and "best: trial" in text
    finally:
        _cleanup(storage, name)


@pytest.mark.slow
@pytest.mark.parametrize("storage", STORAGES, indirect=True)
def test_a_killed_worker_leaves_its_trial_failed_and_rerun(storage: str, tmp_path: Path) -> None:
    """SIGKILL a worker mid-trial: its trial is failed by the heartbeat check, queued again
    with the same parameters, and another worker finishes the study."""
    name, n = _study_name(), 2
    settings = tiny(total_steps=400, evals=4)
    args = tiny_args(settings)
    try:
        victim = _worker(storage, name, n, tmp_path / "victim.log", *args)
        # A trial with its parameters drawn and its worker noted: it is training.
        study = _wait_for(victim, tmp_path / "victim.log", storage, name, lambda study: [
            t for t in study.get_trials(states=(TrialState.RUNNING,))
            if "worker" in t.user_attrs], "the first worker never started a trial")
        running = [t for t in study.get_trials(states=(TrialState.RUNNING,))
                   if "worker" in t.user_attrs]
        # Killed once it has reported its first judgement, a quarter of the way through its
        # training (evals=4): a moment that does not depend on how fast this machine trains,
        # with three quarters of it still to go.
        _wait_for(victim, tmp_path / "victim.log", storage, name,
                  lambda study: study.trials[running[0].number].intermediate_values,
                  "the first trial never reported a judgement")
        victim.send_signal(signal.SIGKILL)
        victim.wait(timeout=30)
        (killed,) = running
        killed = study.trials[killed.number]
        assert killed.state == TrialState.RUNNING  # nobody said otherwise
        assert set(killed.params) == {"w_force", "w_align", "w_action"}

        rescuer = _worker(storage, name, n, tmp_path / "rescuer.log", *args)
        assert rescuer.wait(timeout=WORKER_TIMEOUT_S) == 0, \
            (tmp_path / "rescuer.log").read_text()[-3000:]
        study = optuna.load_study(study_name=name, storage=storage)
        trials = {t.number: t for t in study.get_trials()}
        assert trials[killed.number].state == TrialState.FAIL
        reruns = [t for t in trials.values() if t.system_attrs.get("failed_trial") == killed.number]
        assert len(reruns) == 1 and reruns[0].state in (TrialState.COMPLETE, TrialState.PRUNED)
        assert reruns[0].params == killed.params
        finished = [t for t in trials.values()
                    if t.state in (TrialState.COMPLETE, TrialState.PRUNED)]
        assert len(finished) == n
        log = (tmp_path / "rescuer.log").read_text()
        assert f"(re-run of trial {killed.number})" in log
        assert "FAIL" in trials_table(study)
    finally:
        _cleanup(storage, name)



@pytest.mark.slow
@pytest.mark.parametrize(("sig", "said"), [(signal.SIGINT, "sweep: interrupted"),
                                           (signal.SIGTERM, "sweep: terminated (SIGTERM)")])
def test_an_interrupted_worker_queues_its_trial_again(tmp_path: Path, sig: int,
                                                      said: str) -> None:
    """Ctrl-C (or SIGTERM, as a job scheduler stops a worker) stops a worker and fails its
    trial, which is queued again with the same parameters (as a dead worker's): it does not
    use up one of n_trials. The log has no traceback of the interrupt; a worker that starts
    again with the same sampler seed runs the queued trial and draws new parameters for the
    next."""
    storage, name = f"sqlite:///{tmp_path / 'int.db'}", "i"
    args = [*tiny_args(tiny(total_steps=400, evals=4)), "--sampler-seed", "0"]
    victim = _worker(storage, name, 2, tmp_path / "victim.log", *args)
    study = _wait_for(victim, tmp_path / "victim.log", storage, name,
                      lambda study: any(t.intermediate_values for t in study.trials),
                      "the first trial never reported a judgement")
    victim.send_signal(sig)
    try:
        code = victim.wait(timeout=60)
    except subprocess.TimeoutExpired:  # say where it hangs (once, a CI run under load)
        victim.send_signal(signal.SIGABRT)
        victim.wait(timeout=30)
        stacks = (tmp_path / "victim.log").read_text()[-8000:]
        pytest.fail(f"the worker did not stop within 60 s of {signal.Signals(sig).name}; its "
                    f"log, with its threads' stacks:\n{stacks}")
    log = (tmp_path / "victim.log").read_text()
    assert code == 128 + sig, (code, [t.state for t in study.trials], log[-3000:])
    assert said in log and "Traceback" not in log, log[-3000:]
    (failed,) = study.get_trials(states=(TrialState.FAIL,))
    (queued,) = study.get_trials(states=(TrialState.WAITING,))
    assert queued.params == failed.params and queued.system_attrs["failed_trial"] == failed.number

    rescuer = _worker(storage, name, 2, tmp_path / "rescuer.log", *args)
    assert rescuer.wait(timeout=WORKER_TIMEOUT_S) == 0, \
        (tmp_path / "rescuer.log").read_text()[-3000:]
    trials = optuna.load_study(study_name=name, storage=storage).get_trials()
    finished = [t for t in trials if t.state in (TrialState.COMPLETE, TrialState.PRUNED)]
    assert len(finished) == 2
    rerun, fresh = sorted(finished, key=lambda t: t.number)
    assert rerun.params == failed.params and fresh.params != failed.params


def test_a_trial_stopped_again_and_again_is_queued_every_time(tmp_path: Path) -> None:
    """Ctrl-C is no failure of the trial: it goes back in the queue however often it was
    stopped (the third stop dropped it, and the study then counted it done), and its stops
    use up none of the MAX_RETRIES that a trial whose worker died gets."""
    from sb3_flocking.sweep.storage import INTERRUPT_HISTORY, MAX_RETRIES, retry_callback
    from sb3_flocking.sweep.worker import _queue_again, budget

    study = optuna.create_study(storage=f"sqlite:///{tmp_path / 'q.db'}", study_name="q")
    dist = optuna.distributions.FloatDistribution(0.0, 1.0)
    study.add_trial(optuna.create_trial(
        state=TrialState.FAIL, params={"x": 0.5}, distributions={"x": dist},
        user_attrs={"worker": "w"}))
    for stop in range(MAX_RETRIES + 2):  # stopped, queued, run again, stopped again, ...
        _queue_again(study, stop)
        (queued,) = study.get_trials(states=(TrialState.WAITING,))
        assert queued.params == {"x": 0.5} and queued.system_attrs["failed_trial"] == 0
        assert queued.system_attrs[INTERRUPT_HISTORY] == list(range(stop + 1))
        study._storage.set_trial_state_values(queued._trial_id, TrialState.RUNNING)
        study._storage.set_trial_state_values(queued._trial_id, TrialState.FAIL)
        b = budget(study)
        assert (b.done, b.waiting) == (1, 0)  # only the last one counts
    # The re-run's worker now dies: the heartbeat's retry queues it, as for any first death.
    last = study.get_trials(states=(TrialState.FAIL,))[-1]
    retry_callback()(study, last)
    (queued,) = study.get_trials(states=(TrialState.WAITING,))
    assert queued.system_attrs["retry_history"] == [last.number]


def test_a_refused_worker_leaves_no_study_behind(tmp_path: Path) -> None:
    """A device the machine lacks, or an out of another study, is refused before the study
    is made: no empty study holds settings that a later worker would then be held to."""
    db = str(tmp_path / "s.db")
    with pytest.raises(ValueError, match="device must be one this machine has"):
        run_sweep(tiny(device="cuda:7"), storage=db, study_name="gpu", n_trials=1)
    out = tmp_path / "models"
    out.mkdir()
    (out / "study.json").write_text(json.dumps({"study": "a", "storage": f"sqlite:///{db}"}))
    with pytest.raises(SweepError, match="holds the trial models of another study"):
        run_sweep(TINY, storage=db, study_name="b", n_trials=1, out=out)
    # A folder of trial models that names no study (an earlier version's) is no new study's.
    legacy = tmp_path / "legacy"
    (legacy / "trial-0000").mkdir(parents=True)
    with pytest.raises(SweepError, match="holds trial models of a study that it does not name"):
        run_sweep(TINY, storage=db, study_name="c", n_trials=1, out=legacy)
    assert not any(study_exists(db, name) for name in ("gpu", "b", "c"))
    assert not (legacy / "study.json").exists()
    # A worker that the study refuses (other settings) does not claim the folder for it: the
    # other study its message suggests can use it.
    run_sweep(TINY, storage=db, study_name="d", n_trials=1)
    fresh = tmp_path / "fresh"
    with pytest.raises(SweepError, match="choose another study_name"):
        run_sweep(tiny(eval_episodes=3), storage=db, study_name="d", n_trials=2, out=fresh)
    assert not (fresh / "study.json").exists()


def test_a_joining_worker_draws_a_seed_no_fresh_worker_has() -> None:
    """A worker seeded s that joins a study of k trials moves its seed on; with s + k, a
    worker seeded 0 joining after one trial drew the trials of a fresh worker seeded 1."""
    from sb3_flocking.sweep.worker import joining_seed

    assert [joining_seed(s, 0) for s in (0, 7, MAX_SEED)] == [0, 7, MAX_SEED]  # a new study
    seeds = {(s, k): joining_seed(s, k) for s in range(20) for k in range(1, 20)}
    assert len(set(seeds.values())) == len(seeds)  # no two joins alike
    assert not set(seeds.values()) & set(range(1000))  # nor like a fresh worker's small seed
    assert all(0 <= v <= MAX_SEED for v in seeds.values())
    assert 0 <= joining_seed(MAX_SEED, 3) <= MAX_SEED  # s + k overflowed Optuna's range
    assert joining_seed(4, 2) == joining_seed(4, 2)  # reproducible


def test_a_study_needs_a_name_and_a_sweep_that_never_learns_says_so(tmp_path: Path) -> None:
    db = str(tmp_path / "s.db")
    for name in ("", "  "):
        with pytest.raises(SweepError, match="study_name must be a name"):
            run_sweep(TINY, storage=db, study_name=name, n_trials=1)
    lines: list[str] = []
    run_sweep(tiny(learning_starts=60), storage=db, study_name="idle", n_trials=1,
              log=lines.append)
    assert ("warning: total_steps=60 is not more than learning_starts=60, so every trial "
            "takes only random actions and never trains the networks") in lines

def test_an_out_of_another_study_is_refused(tmp_path: Path, monkeypatch) -> None:
    """Trial numbers start at 0 in every study: a second study in the same out would
    overwrite the first one's trial-0000/model.zip."""
    from sb3_flocking.sweep.worker import claim_out

    out = tmp_path / "models"
    out.mkdir()
    claim_out(out, "a", str(tmp_path / "s.db"))
    claim_out(out, "a", str(tmp_path / "s.db"))  # the same study: its workers share out
    with pytest.raises(SweepError, match=r"out .*models holds the trial models of another "
                       r"study .*'study': 'a'.*; choose another out for study 'b'"):
        claim_out(out, "b", str(tmp_path / "s.db"))
    # The same storage however it is spelled: a relative path, a driver of its own.
    from sb3_flocking.sweep.storage import storage_identity

    (tmp_path / "rel").mkdir()
    with monkeypatch.context() as m:  # back to the folder the test started in
        m.chdir(tmp_path / "rel")
        claim_out(out, "a", "../s.db")
    assert storage_identity("postgresql+psycopg2://u:pw@h/db") == storage_identity(
        "postgresql://u:pw@h/db") == "postgresql://u:***@h/db"
    unnamed = tmp_path / "old"
    (unnamed / "trial-0000").mkdir(parents=True)
    with pytest.raises(SweepError, match="holds trial models of a study that it does not name"):
        claim_out(unnamed, "a", str(tmp_path / "s.db"))

    class Trial:  # an earlier version's study saved its models there: adopted
        user_attrs = {"model": str(unnamed / "trial-0000" / "model.zip")}

    class Study:
        trials = [Trial()]

    claim_out(unnamed, "a", str(tmp_path / "s.db"), Study())
    assert (unnamed / "study.json").is_file()
    # Another folder of the same trial names: not this study's, though its names match.
    (tmp_path / "other" / "trial-0000").mkdir(parents=True)
    with pytest.raises(SweepError, match=r"holds trial models \(trial-0000\) that study 'a' "
                                         r"did not save there"):
        claim_out(tmp_path / "other", "a", str(tmp_path / "s.db"), Study())
    # A marker that spelled the storage as typed (relative) is the same storage.
    (tmp_path / "typed").mkdir()
    (tmp_path / "typed" / "study.json").write_text(
        json.dumps({"study": "a", "storage": f"sqlite:///{tmp_path / 'rel' / '..' / 's.db'}"}))
    claim_out(tmp_path / "typed", "a", str(tmp_path / "s.db"))


def test_an_out_that_cannot_be_written_is_refused_before_any_trial(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 21 items 6 and 8: said in the command line's words, as a bad command line (2),
    before a trial trains (a trial's failure to save was caught as a failed trial)."""
    (tmp_path / "afile").write_text("a file, not a folder")
    db = tmp_path / "s.db"
    rc = cli.main(["sweep", "--storage", str(db), "--n-trials", "1", "--out",
                   str(tmp_path / "afile" / "models"), *tiny_args()])
    _, err = capsys.readouterr()
    assert rc == 2
    assert err.strip().startswith(
        f"sb3-flocking sweep: error: --out {tmp_path / 'afile' / 'models'}: cannot write there")
    assert len(err.strip().splitlines()) == 1 and not db.exists()


def test_a_trial_is_scored_under_the_reference_weights_whatever_its_own() -> None:
    """The sweep compares trials that trained on different reward weights: score_model plays
    each on the reference weights and no action term, so one policy trained under w_F = 20 or
    under w_F = 2 scores the same, and baseline_score the same way."""
    from sb3_flocking import paper_ddpg
    from sb3_flocking.sweep.scoring import (REFERENCE_REWARD_WEIGHTS, baseline_score,
                                            score_model)
    from sb3_flocking.sweep_settings import SweepSettings

    settings = SweepSettings(eval_episodes=2, eval_episode_steps=20)
    heavy = paper_ddpg("AESFlock-v0", env_kwargs={"reward_weights": (20.0, 1.0)},
                       action_weight=3.0, seed=0, buffer_size=10)
    light = paper_ddpg("AESFlock-v0", env_kwargs={"reward_weights": (2.0, 5.0)}, seed=1,
                       buffer_size=10)
    light.policy.load_state_dict(heavy.policy.state_dict())  # one policy, two weightings
    scores = [score_model(m, 2, settings) for m in (heavy, light)]
    assert scores[0] == scores[1]
    assert REFERENCE_REWARD_WEIGHTS not in ((20.0, 1.0), (2.0, 5.0))  # so the test can fail
    moved = SweepSettings(eval_episodes=2, eval_episode_steps=20,
                          train=settings.train.replace(reward_weights=(20.0, 1.0)))
    assert baseline_score(moved) == baseline_score(settings)


def test_a_worker_whose_trial_another_worker_failed_goes_on(tmp_path: Path,
                                                            monkeypatch) -> None:
    """A worker paused past twice the heartbeat finds its trial failed as dead by another
    (fail_stale_trials): its next report, and Optuna's tell, met a finished trial, and the
    worker died with 'Cannot tell a FAIL trial.' (exit 2, a usage error's); it says so and
    goes on."""
    from optuna.trial import TrialState

    from sb3_flocking.sweep import worker

    def failed_meanwhile(self, trial):
        trial.study._storage.set_trial_state_values(trial._trial_id, TrialState.FAIL)
        trial.report(0.5, 10)  # as the paused worker's next evaluation

    monkeypatch.setattr(worker._Objective, "_run", failed_meanwhile)
    said: list[str] = []
    study = worker.run_sweep(SweepSettings(), storage=str(tmp_path / "s.db"), n_trials=1,
                             heartbeat=1, log=said.append)
    assert [t.state for t in study.trials] == [TrialState.FAIL]
    assert any(m.startswith("sweep: trial 0 was failed as dead while this worker was silent "
                            "for over twice the heartbeat (1 s") for m in said), said

    def broken(self, trial):  # a worker's own bug still ends it
        raise ValueError("not a stale trial")

    monkeypatch.setattr(worker._Objective, "_run", broken)
    study = worker.run_sweep(SweepSettings(), storage=str(tmp_path / "t.db"), n_trials=1,
                             heartbeat=1, log=said.append)
    assert [t.state for t in study.trials] == [TrialState.FAIL]  # caught by Optuna as before


def test_a_second_ctrl_c_cannot_cut_the_clean_up_of_an_interrupted_trial_short(
        tmp_path: Path, monkeypatch) -> None:
    """Two Ctrl-C 5 ms apart left the trial RUNNING and ended the worker on an error of
    Optuna's: after the first, SIGINT is ignored until the trial is recorded and queued
    again, then SIGINT's handler is the one it was."""
    from optuna.trial import TrialState

    from sb3_flocking.sweep import worker

    def interrupted(self, trial):
        raise KeyboardInterrupt

    seen: list[Any] = []
    queue_again = worker._queue_again

    def watched(study, number):
        seen.append(signal.getsignal(signal.SIGINT))
        queue_again(study, number)

    monkeypatch.setattr(worker._Objective, "_run", interrupted)
    monkeypatch.setattr(worker, "_queue_again", watched)
    before = signal.getsignal(signal.SIGINT)
    with pytest.raises(KeyboardInterrupt):
        worker.run_sweep(SweepSettings(), storage=str(tmp_path / "s.db"), n_trials=1,
                         heartbeat=1, log=lambda m: None)
    assert seen == [signal.SIG_IGN]  # while the trial is queued again
    assert signal.getsignal(signal.SIGINT) is before
    study = optuna.load_study(study_name="sb3-flocking", storage=f"sqlite:///{tmp_path}/s.db")
    assert [t.state for t in study.trials] == [TrialState.FAIL, TrialState.WAITING]


@pytest.mark.filterwarnings("ignore:Heartbeat of storage is supposed to be used")
def test_a_trial_whose_worker_died_before_starting_it_is_failed_and_run_again(
        tmp_path: Path, monkeypatch) -> None:
    """A worker killed between Optuna's ask (which makes the trial RUNNING) and the trial's
    first heartbeat left a trial that no heartbeat check fails: a study whose budget it
    held waited on it for ever. Another worker fails it after twice the heartbeat of its
    own watch and runs it again (as a stopped trial: none of its retries used up)."""
    from sb3_flocking.sweep import worker
    from sb3_flocking.sweep.storage import INTERRUPT_HISTORY, open_study

    storage = str(tmp_path / "s.db")
    settings = SweepSettings()
    orphan = open_study(storage, "sb3-flocking", settings, "median", None, 1).ask()
    monkeypatch.setattr(worker._Objective, "_run", lambda self, trial: 0.25)
    said: list[str] = []
    began = time.monotonic()
    study = worker.run_sweep(settings, storage=storage, n_trials=1, heartbeat=1, timeout=60,
                             log=said.append)
    assert time.monotonic() - began < 30  # not the timeout's end
    trials = sorted(study.get_trials(), key=lambda t: t.number)
    assert [t.state for t in trials] == [TrialState.FAIL, TrialState.COMPLETE]
    assert trials[1].system_attrs["failed_trial"] == orphan.number
    assert trials[1].system_attrs[INTERRUPT_HISTORY] == [orphan.number]
    assert trials[1].user_attrs[worker.STARTED_ATTR] == trials[1].number
    assert worker.budget(study).done == 1
    assert any(m.startswith(f"sweep: trial {orphan.number} was RUNNING for over 2 s and never "
                            "started") for m in said), said


def test_a_started_trial_and_one_just_asked_are_left_running(tmp_path: Path) -> None:
    """Only a trial seen unstarted for over the grace is failed: not one just asked (its
    worker is drawing its parameters), nor one a worker started, nor a re-run that inherits
    the started mark of the trial it re-runs until its own worker marks it."""
    from sb3_flocking.sweep import worker
    from sb3_flocking.sweep.storage import queue_interrupted

    study = optuna.create_study(storage=f"sqlite:///{tmp_path / 'u.db'}", study_name="u")
    started = study.ask()
    started.set_user_attr(worker.STARTED_ATTR, started.number)
    fresh = study.ask()
    # A trial stopped after its worker marked it, queued again and asked: it holds the
    # stopped trial's mark, not its own number's.
    stopped = study.ask()
    stopped.set_user_attr(worker.STARTED_ATTR, stopped.number)
    study.tell(stopped, state=TrialState.FAIL)
    queue_interrupted(study, study.trials[stopped.number])
    rerun = study.ask()
    assert rerun.user_attrs[worker.STARTED_ATTR] == stopped.number != rerun.number

    unstarted: dict[int, float] = {}
    said: list[str] = []
    assert worker.fail_unstarted(study, unstarted, 5.0, said.append) == []
    assert sorted(unstarted) == [fresh.number, rerun.number]
    fresh.set_user_attr(worker.STARTED_ATTR, fresh.number)  # its worker got there
    unstarted[rerun.number] -= 6.0  # the re-run has been seen unstarted for 6 s
    assert worker.fail_unstarted(study, unstarted, 5.0, said.append) == [rerun.number]
    assert unstarted == {} and len(said) == 1
    states = {t.number: t.state for t in study.trials}
    assert states[started.number] == states[fresh.number] == TrialState.RUNNING
    assert states[rerun.number] == TrialState.FAIL


def test_n_trials_0_reads_a_study_made_with_other_settings(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A read is no worker: `--n-trials 0` was refused unless every setting of the study was
    repeated ("started with other settings"); it prints the table, and the baseline of the
    study's own settings, not of the options'."""
    from sb3_flocking.sweep import baseline_score
    from sb3_flocking.sweep.storage import SETTINGS_ATTR, stored_settings

    db = str(tmp_path / "r.db")
    settings = tiny(eval_episodes=3)
    study = open_study(db, "r", settings)
    rc = cli.main(["sweep", "--storage", db, "--study-name", "r", "--n-trials", "0"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert "study 'r': 0 trials" in out and "other settings" not in err
    assert stored_settings(study.user_attrs[SETTINGS_ATTR]) == settings
    base = baseline_score(settings)
    assert f"baseline (constant mid gains, the same seeds): score {base.value:.6g}" in out


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore")  # heartbeats outside optimize; an experimental function
def test_a_trial_whose_worker_dies_is_run_again_twice_then_dropped(tmp_path: Path) -> None:
    """docs/sweeps.md: a trial silent for twice the heartbeat is failed and queued again with
    the same parameters, at most twice; a third death queues nothing."""
    from optuna.storages import fail_stale_trials

    study = open_study(str(tmp_path / "d.db"), "d", heartbeat=1)
    storage = study._storage
    deaths = []
    for _ in range(4):
        trial = study.ask({"w_force": optuna.distributions.FloatDistribution(0.0, 1.0)})
        storage.record_heartbeat(trial._trial_id)  # a worker that then dies
        deadline = time.monotonic() + 30
        while study.trials[trial.number].state == TrialState.RUNNING:  # 2 s and more
            assert time.monotonic() < deadline, "the silent trial was never failed"
            time.sleep(0.2)
            fail_stale_trials(study)  # what the next worker's optimize does first
        deaths.append(trial.number)
        if not study.get_trials(states=(TrialState.WAITING,)):
            break
    trials = study.get_trials()
    assert [t.state for t in trials] == [TrialState.FAIL] * 3 and len(deaths) == 3
    assert len({t.params["w_force"] for t in trials}) == 1  # each re-run the first's draw
    assert [t.system_attrs.get("failed_trial") for t in trials] == [None, 0, 0]


@pytest.mark.filterwarnings("ignore:Heartbeat of storage:UserWarning")  # an ask() outside optimize
def test_a_worker_whose_budget_others_hold_says_it_waits_once(tmp_path: Path,
                                                               monkeypatch) -> None:
    """The study's last trial runs on another worker: this one says so once, waits a
    heartbeat at a time, and no longer than to its timeout (not a busy loop), and stops at
    its timeout (it starts no trial of its own)."""
    from sb3_flocking.sweep import worker
    from sb3_flocking.sweep.worker import STARTED_ATTR

    db = str(tmp_path / "w.db")
    study = open_study(db, "w", TINY, heartbeat=1)
    other = study.ask()
    other.set_user_attr(STARTED_ATTR, other.number)  # started, by a worker that is alive
    lines: list[str] = []
    pauses: list[float] = []  # the worker's own (its thread's) sleeps
    sleep, main = time.sleep, threading.main_thread()
    monkeypatch.setattr(worker.time, "sleep", lambda s: (
        pauses.append(s) if threading.current_thread() is main else None, sleep(s)))
    run_sweep(TINY, storage=db, study_name="w", n_trials=1, timeout=1.5, heartbeat=1,
              log=lines.append)
    monkeypatch.undo()
    # up to a heartbeat each, the last to the timeout (0.1 s at least): a few, not 15 of 0.1 s
    assert 1 <= len(pauses) <= 4 and max(pauses) <= 1.0, pauses
    assert sum(pauses) <= 1.5 + 0.1 * len(pauses)
    assert lines[0].startswith("sweep: study 'w' has 0 of n_trials=1 trials finished")
    assert lines[1:] == ["sweep: waiting for 1 trial(s) running on other workers",
                         "sweep: timeout=1.5 s reached; this worker stops"]
    assert [t.state for t in study.get_trials()] == [TrialState.RUNNING]
