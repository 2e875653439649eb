"""A run's files (sb3_flocking.runfiles) where they can go wrong: a replay buffer that does not
fit, or that would unpickle code; the state of a model without a logger; a checkpoint write
that fails after its new folder is in place, or is stopped as its folder is made; folders that
only look like checkpoints."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from stable_baselines3 import DDPG

import sb3_flocking.runfiles as runfiles
from sb3_flocking import paper_ddpg
from sb3_flocking.runfiles import (
    list_checkpoints,
    load_replay_buffer,
    resume_state,
    save_replay_buffer,
    write_checkpoint,
)

SMALL = dict(episode_steps=5, learning_starts=5, buffer_size=40, batch_size=4, n_envs=1,
             imitation=False)


@pytest.fixture(scope="module")
def trained():
    model = paper_ddpg("AESFlock-v1", **SMALL)
    model.learn(10)
    return model


def _rewrite(path: Path, **changes) -> None:
    """The buffer file at ``path`` with some of its arrays replaced."""
    with np.load(path) as data:
        arrays = {name: data[name] for name in data.files}
    arrays.update(changes)
    with open(path, "wb") as f:
        np.savez(f, **arrays)


def test_a_buffer_that_does_not_fit_is_refused_by_name(trained, tmp_path):
    path = save_replay_buffer(trained.replay_buffer, tmp_path / "buffer.npz")
    fresh = paper_ddpg("AESFlock-v1", **SMALL)
    load_replay_buffer(fresh, path)
    assert np.array_equal(fresh.replay_buffer.actions, trained.replay_buffer.actions)
    rewards = trained.replay_buffer.rewards[:10]
    for name, bad in (("rewards", rewards.astype(np.float64)),  # the dtype alone
                      ("rewards", rewards.reshape(10, 1, 1)),  # the shape alone
                      ("no_such_array", rewards)):  # no array of that name
        copy = tmp_path / f"{name}.npz"
        copy.write_bytes(path.read_bytes())
        _rewrite(copy, **{name: bad})
        with pytest.raises(ValueError, match=f"its '{name}' does not fit the model's"):
            load_replay_buffer(paper_ddpg("AESFlock-v1", **SMALL), copy)
    other = paper_ddpg("AESFlock-v1", **{**SMALL, "buffer_size": 41})
    with pytest.raises(ValueError, match="a replay buffer of 40 x 1 envs, but the model's "
                                         "holds 41 x 1"):
        load_replay_buffer(other, path)


def test_a_buffer_file_cannot_unpickle_objects(trained, tmp_path):
    """Its arrays are read without pickle: a file made to hold an object array (which would
    run code as it loads) is refused."""
    path = save_replay_buffer(trained.replay_buffer, tmp_path / "buffer.npz")
    _rewrite(path, rewards=np.array([{"a": 1}] * 10, dtype=object))
    with pytest.raises(ValueError, match="allow_pickle"):
        load_replay_buffer(paper_ddpg("AESFlock-v1", **SMALL), path)


def test_the_resume_state_holds_the_pending_log_only_where_a_logger_is(trained):
    state = resume_state(trained)
    assert set(state["pending_log"]) == {"values", "counts", "excluded"}
    bare = DDPG("MlpPolicy", "Pendulum-v1", buffer_size=10)  # SB3 sets a logger at learn
    assert resume_state(bare)["pending_log"] is None


def test_a_failure_after_the_new_checkpoint_is_in_place_keeps_the_new_one(
        trained, tmp_path, monkeypatch):
    """Written again at the same step, the old checkpoint goes aside, the new one takes its
    place; a failure after that (the folder's sync) must not put the old one back."""
    first = write_checkpoint(trained, tmp_path)
    (first / "marker").write_text("the first")

    def failing(folder):
        raise OSError("sync failed")

    monkeypatch.setattr(runfiles, "fsync_dir", failing)
    with pytest.raises(OSError, match="sync failed"):
        write_checkpoint(trained, tmp_path)
    monkeypatch.undo()
    (now,) = list_checkpoints(tmp_path)
    assert now == first and not (now / "marker").exists()  # the new folder, whole
    assert json.loads((now / "state.json").read_text()) == {"num_timesteps": 10}


def test_only_whole_checkpoint_folders_are_listed(trained, tmp_path):
    ckpt = write_checkpoint(trained, tmp_path)
    root = tmp_path / "checkpoints"
    (root / "step-000000000020").mkdir()  # a folder without its model
    (root / "step-000000000030").write_text("a file, not a folder")
    (root / "step-000000000040").mkdir()
    (root / "step-000000000040" / "model.zip").mkdir()  # model.zip a folder
    assert list_checkpoints(tmp_path) == [ckpt]


def test_ctrl_c_as_the_checkpoint_folder_is_made_leaves_none(trained, tmp_path, monkeypatch):
    """A Ctrl-C that lands just after the temporary folder is made (before anything is
    written into it) removes it: no ``.tmp-*`` folder is left for a resume to clear."""
    real_mkdir = Path.mkdir

    def made_then_interrupted(self, *args, **kwargs):
        real_mkdir(self, *args, **kwargs)
        if self.name.startswith(runfiles.PARTIAL_PREFIX):
            raise KeyboardInterrupt

    monkeypatch.setattr(Path, "mkdir", made_then_interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_checkpoint(trained, tmp_path)
    assert list((tmp_path / "checkpoints").iterdir()) == []


def test_a_checkpoint_folder_name_already_taken_is_left_to_its_writer(
        trained, tmp_path, monkeypatch):
    monkeypatch.setattr(runfiles.secrets, "token_hex", lambda n: "0" * 2 * n)
    taken = tmp_path / "checkpoints" / f"{runfiles.PARTIAL_PREFIX}000000000000"
    taken.mkdir(parents=True)
    (taken / "theirs").write_text("another writer's")
    with pytest.raises(FileExistsError):
        write_checkpoint(trained, tmp_path)
    assert (taken / "theirs").read_text() == "another writer's"
