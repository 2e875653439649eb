"""Parts of sb3_flocking.training that need no training run: the stop on a signal, the notes
a run starts with, and the free space a run's checkpoints need (tests/test_faults.py checks
the same through real runs, minutes each)."""

from __future__ import annotations

import shutil
import signal
from collections import namedtuple
from pathlib import Path
from types import SimpleNamespace

import pytest

from sb3_flocking import paper_ddpg
from sb3_flocking.train_config import TrainConfig
from sb3_flocking.training import (
    RunSetupError,
    _notes,
    _StopNow,
    _StopOnSignal,
    check_free_space,
)


def _stopper() -> tuple[_StopOnSignal, list[int]]:
    saved: list[int] = []
    stop = _StopOnSignal(lambda: saved.append(stop.model.num_timesteps) or Path("ckpt"))
    stop.model = SimpleNamespace(num_timesteps=40)
    return stop, saved


def test_a_first_signal_asks_for_a_checkpoint_and_a_stop_at_the_next_rollout():
    stop, saved = _stopper()
    assert stop._on_step() is True and stop.signum is None
    stop._on_rollout_start()
    assert saved == []  # no signal: no checkpoint
    stop.handler(signal.SIGTERM, None)
    assert stop.signum == signal.SIGTERM and stop._on_step() is True  # not yet
    stop._on_rollout_start()
    assert (saved, stop.stopped_at, stop._on_step()) == ([40], 40, False)
    stop._on_rollout_start()
    assert saved == [40]  # written once


def test_a_second_signal_stops_at_once_with_its_number():
    stop, _ = _stopper()
    stop.handler(signal.SIGINT, None)
    with pytest.raises(_StopNow) as e:
        stop.handler(signal.SIGTERM, None)
    assert e.value.signum == signal.SIGTERM and isinstance(e.value, KeyboardInterrupt)
    assert stop.signum == signal.SIGINT  # the first one's


def test_a_second_signal_during_a_write_waits_for_the_checkpoint():
    stop, _ = _stopper()
    order: list[str] = []

    def save() -> Path:
        order.append("writing")
        stop.handler(signal.SIGINT, None)  # the second signal, mid-write: no raise here
        order.append("written")
        return Path("ckpt")

    stop.handler(signal.SIGINT, None)
    with pytest.raises(_StopNow) as e:
        stop.guarded(save)()
    assert order == ["writing", "written"] and e.value.signum == signal.SIGINT
    assert stop._writing is False
    # A write that ends the stop's own checkpoint returns: the run is stopping anyway.
    stop.stopped_at = 40
    assert stop.guarded(save)() == Path("ckpt")


def test_a_write_with_no_signal_returns_its_path():
    stop, _ = _stopper()
    assert stop.guarded(lambda: Path("a"))() == Path("a") and not stop._forced


@pytest.mark.parametrize("total, starts, warned", [(40, 40, True), (41, 40, False),
                                                   (10, 40, True)])
def test_a_run_that_never_trains_is_warned_of(total, starts, warned):
    said: list[str] = []
    _notes(TrainConfig(total_steps=total, learning_starts=starts), said.append)
    hit = [m for m in said if m.startswith("warning: total_steps=")]
    assert bool(hit) == warned
    if warned:
        assert hit[0] == (f"warning: total_steps={total} is not more than learning_starts="
                          f"{starts}, so this run takes only random actions and never "
                          "trains the networks")


def test_the_free_space_needed_is_keep_plus_one_checkpoints(tmp_path, monkeypatch):
    model = paper_ddpg("AESFlock-v1", imitation=False, n_envs=1, buffer_size=1000)
    buffer = model.replay_buffer
    data = sum(v.nbytes for v in vars(buffer).values() if hasattr(v, "nbytes")
               and getattr(v, "ndim", 0) >= 1 and v.shape[0] == 1000)
    params = sum(p.numel() * p.element_size() for p in model.policy.parameters())
    need = 3 * (data + 4 * params)  # keep=2: two kept and one written before the oldest goes
    usage = namedtuple("usage", "total used free")

    def free(n):
        monkeypatch.setattr(shutil, "disk_usage", lambda path: usage(0, 0, n))

    free(need)
    check_free_space(tmp_path, model, keep=2)  # just enough
    free(need - 1)
    with pytest.raises(RunSetupError) as e:
        check_free_space(tmp_path, model, keep=2)
    assert str(e.value) == (
        f"out {tmp_path}: {(need - 1) / 2**20:.1f} MiB free, but this run's checkpoints need "
        f"about {need / 2**20:.0f} MiB (3 copies of a replay buffer of 1,000 transitions); "
        "free space or lower buffer_size")
    # A run of fewer steps fills less of its buffer, and needs that much less.
    small = 3 * (data * 100 // 1000 + 4 * params)
    free(small)
    check_free_space(tmp_path, model, keep=2, steps=100)
    free(small - 1)
    with pytest.raises(RunSetupError, match="of 100 transitions"):
        check_free_space(tmp_path, model, keep=2, steps=100)


@pytest.mark.parametrize("total, n_envs, end", [(41, 4, 44), (44, 4, None), (7, 2, 8)])
def test_a_run_of_swarms_that_step_together_ends_at_a_multiple_of_them(total, n_envs, end):
    said: list[str] = []
    _notes(TrainConfig(total_steps=total, n_envs=n_envs, learning_starts=1), said.append)
    hit = [m for m in said if "swarms step together" in m]
    assert hit == ([] if end is None else [
        f"note: the {n_envs} swarms step together, so the run ends at {end} steps, the first "
        f"multiple of n_envs={n_envs} from total_steps={total}"])
