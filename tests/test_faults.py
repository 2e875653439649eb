"""Injected faults: a kill in the middle of a checkpoint, a full disk, a read-only folder."""

import contextlib
import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from sb3_flocking.runfiles import list_checkpoints

TRAIN = ["train", "--robots", "9", "--steps", "600", "--learning-starts", "100",
         "--episode-steps", "100", "--checkpoint-every", "200", "--buffer-size", "2000",
         "--no-progress"]

# Runs the CLI in-process with the checkpoint's save_replay_buffer patched: on its second call
# (the checkpoint at step 400) it does what FAULT says. "kill": it writes half a file and
# then the process is SIGKILLed, as an out-of-memory kill or a power cut would leave it;
# "full": the disk is full.
AT_SECOND_CHECKPOINT = r"""
import errno, os, signal, sys
from sb3_flocking import runfiles  # where write_checkpoint finds it
calls = []
original = runfiles.save_replay_buffer
def faulty_save(buffer, path):
    calls.append(path)
    if len(calls) == 2 and os.environ["FAULT"] == "kill":
        with open(path, "wb") as f:
            f.write(b"half a replay buffer")
            f.flush()
        os.kill(os.getpid(), signal.SIGKILL)
    if len(calls) == 2 and os.environ["FAULT"] == "full":
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
    return original(buffer, path)
runfiles.save_replay_buffer = faulty_save
from sb3_flocking.cli import main
sys.exit(main(sys.argv[1:]))
"""


def cli(*args, script=None, fault=None):
    cmd = [sys.executable, "-c", script, *args] if script else [
        sys.executable, "-m", "sb3_flocking.cli", *args]
    env = {**os.environ, **({"FAULT": fault} if fault else {})}
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)


def test_sigkill_during_a_checkpoint_write_leaves_the_last_complete_one(tmp_path):
    run = tmp_path / "run"
    out = cli(*TRAIN, "--out", str(run), script=AT_SECOND_CHECKPOINT, fault="kill")
    assert out.returncode == -signal.SIGKILL
    ckpts = list_checkpoints(run)
    assert [p.name for p in ckpts] == ["step-000000000200"]  # the half-written one is not listed
    leftovers = [p for p in (run / "checkpoints").iterdir() if p.name.startswith(".tmp-")]
    assert leftovers  # the interrupted write stayed in its temporary folder

    from stable_baselines3 import DDPG

    from sb3_flocking.runfiles import load_replay_buffer

    model = DDPG.load(ckpts[-1] / "model.zip")
    assert model.num_timesteps == 200
    load_replay_buffer(model, ckpts[-1] / "replay_buffer.npz")
    assert model.replay_buffer.size() == 200

    resumed = cli("train", "--resume", str(run), "--steps", "600", "--no-progress")
    assert resumed.returncode == 0, resumed.stderr
    assert "resuming from" in resumed.stderr and "step 200" in resumed.stderr
    assert DDPG.load(run / "model.zip").num_timesteps == 600
    assert not list((run / "checkpoints").glob(".tmp-*"))  # the half-written one is gone


def test_sigkill_at_any_time_then_resume(tmp_path):
    run = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "sb3_flocking.cli", *TRAIN, "--out", str(run)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        while not list_checkpoints(run):  # wait for the first complete checkpoint
            if proc.poll() is not None:
                pytest.fail(f"training ended early: {proc.stderr.read()}")
            subprocess.run(["sleep", "0.2"])
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    steps = int(list_checkpoints(run)[-1].name.split("-")[1])
    resumed = cli("train", "--resume", str(run), "--steps", "600", "--no-progress")
    assert resumed.returncode == 0, resumed.stderr
    assert f"step {steps}" in resumed.stderr

    from stable_baselines3 import DDPG

    assert DDPG.load(run / "model.zip").num_timesteps == 600


@contextlib.contextmanager
def tmpfs(size: str, *options: str):
    """A small tmpfs mounted for the test (needs root; skipped otherwise)."""
    where = Path(tempfile.mkdtemp())
    opts = ",".join((f"size={size}",) + options)
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(where)],
                                           capture_output=True).returncode != 0:
        where.rmdir()  # not left behind in /tmp by every skipped test
        pytest.skip("mounting a tmpfs needs root")
    try:
        yield where
    finally:
        subprocess.run(["umount", str(where)])
        where.rmdir()


def assert_one_line(out, *needles):
    assert out.returncode != 0
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in out.stderr, out.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]


def test_full_disk_is_refused_before_training(tmp_path):
    with tmpfs("1m") as disk:
        (disk / "filler").write_bytes(b"\0" * (1024 * 1024 - 4096 * 8))
        with contextlib.suppress(OSError):  # fill whatever is left
            with open(disk / "filler2", "wb") as f:
                f.write(b"\0" * 1024 * 1024)
        out = cli(*TRAIN, "--out", str(disk / "run"))
        assert_one_line(out, "--out", "cannot write there")
        assert not (disk / "run" / "model.zip").exists()


def test_too_little_space_for_checkpoints_is_refused_before_training(tmp_path):
    with tmpfs("2m") as disk:  # writable, but a 100,000-transition buffer will not fit
        out = cli("train", "--robots", "9", "--steps", "600", "--buffer-size", "100000",
                  "--learning-starts", "100", "--no-progress", "--out", str(disk / "run"))
        assert_one_line(out, "--out", "MiB free", "--buffer-size")
        assert not (disk / "run" / "config.json").exists()


def test_read_only_folder_is_refused_before_training():
    with tmpfs("1m", "ro") as disk:
        out = cli(*TRAIN, "--out", str(disk / "run"))
        assert_one_line(out, "--out", "cannot write there")


def test_diverged_networks_are_reported_not_crashed(tmp_path):
    """Weights that became NaN (SGD blow-up) stop the run with one line naming the checkpoint."""
    import torch
    from stable_baselines3 import DDPG

    run = tmp_path / "run"
    assert cli(*TRAIN[:4], "200", *TRAIN[5:], "--out", str(run)).returncode == 0
    ckpt = list_checkpoints(run)[-1]
    model = DDPG.load(ckpt / "model.zip")
    with torch.no_grad():
        for p in model.actor.parameters():
            p.fill_(float("nan"))
    model.save(ckpt / "model.zip")  # a checkpoint of a run whose weights blew up
    out = cli("train", "--resume", str(run), "--steps", "400", "--no-progress")
    assert out.returncode != 0 and "Traceback" not in out.stderr
    last = out.stderr.strip().splitlines()[-1]
    assert "training diverged at step 200" in last and str(ckpt) in last


def test_an_atomic_write_that_fails_leaves_the_file_as_it_was(tmp_path):
    """A crash while a user's file is written (a law, a table, a GIF) leaves the old file
    whole and no temporary beside it."""
    from sb3_flocking.atomic import atomic_file, atomic_write_text

    path = tmp_path / "law.json"
    atomic_write_text(path, "the old law\n")
    with pytest.raises(KeyboardInterrupt):
        with atomic_file(path) as f:
            f.write(b"half of the new")
            raise KeyboardInterrupt
    assert path.read_text() == "the old law\n"
    assert [p.name for p in tmp_path.iterdir()] == ["law.json"]
    atomic_write_text(path, "the new law\n")
    umask = os.umask(0)
    os.umask(umask)
    assert path.read_text() == "the new law\n"
    fresh = tmp_path / "fresh.json"
    atomic_write_text(fresh, "{}")
    assert fresh.stat().st_mode & 0o777 == 0o666 & ~umask  # as open() makes one, not 0600
    fresh.unlink()
    path.chmod(0o600)  # a file kept private stays so; a link's file is the one replaced
    link = tmp_path / "link.json"
    link.symlink_to(path)
    atomic_write_text(link, "through the link\n")
    assert link.is_symlink() and path.read_text() == "through the link\n"
    assert path.stat().st_mode & 0o777 == 0o600


def test_a_writable_probe_leaves_nothing_and_an_unwritable_folder_raises(tmp_path):
    from sb3_flocking.atomic import probe_writable

    probe_writable(tmp_path)
    probe_writable(tmp_path, size=1)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(OSError):
        probe_writable(tmp_path / "no such folder")


def _open_then_interrupted(real_open):
    """``os.open`` that makes its file and then meets Ctrl-C before its caller's next line:
    the window where CI once found a GIF's temporary file left behind."""
    def opened(path, flags, mode=0o777):
        fd = real_open(path, flags, mode)
        if flags & os.O_CREAT:
            os.close(fd)
            raise KeyboardInterrupt
        return fd
    return opened


@pytest.mark.parametrize("write", ["atomic", "probe"])
def test_ctrl_c_as_the_temporary_file_is_opened_leaves_none_behind(tmp_path, monkeypatch,
                                                                   write):
    from sb3_flocking import atomic

    path = tmp_path / "d.gif"
    path.write_bytes(b"OLD")
    monkeypatch.setattr(atomic.os, "open", _open_then_interrupted(os.open))
    with pytest.raises(KeyboardInterrupt):
        if write == "atomic":
            atomic.atomic_write_text(path, "new")
        else:
            atomic.probe_writable(tmp_path)
    assert path.read_bytes() == b"OLD" and [p.name for p in tmp_path.iterdir()] == ["d.gif"]


@pytest.mark.parametrize("write", ["atomic", "probe"])
def test_a_temporary_name_taken_by_another_writer_is_left_to_it(tmp_path, monkeypatch, write):
    """O_EXCL refuses a name already there: that file is another writer's, and stays."""
    from sb3_flocking import atomic

    monkeypatch.setattr(atomic.secrets, "token_hex", lambda n: "0" * 2 * n)
    taken = tmp_path / (".d.gif.000000000000.tmp" if write == "atomic"
                        else ".write-test-000000000000")
    taken.write_bytes(b"theirs")
    with pytest.raises(FileExistsError):
        if write == "atomic":
            atomic.atomic_write_text(tmp_path / "d.gif", "new")
        else:
            atomic.probe_writable(tmp_path)
    assert taken.read_bytes() == b"theirs" and not (tmp_path / "d.gif").exists()


# ---------------------------------------------------------------------------- stops, resumed

V1_TRAIN = ["train", "--env", "AESFlock-v1", "--steps", "600", "--learning-starts", "100",
            "--checkpoint-every", "200", "--select-every", "300", "--select-episodes", "2",
            "--clone-swarms", "2", "--clone-epochs", "1", "--buffer-size", "2000",
            "--no-progress"]

# The CLI in-process, sent SIGINT as the env step STOP_AT ends (0: as training starts, while
# the cloned actor's first judgement is made), and again during that stop's checkpoint write
# if AGAIN is set: a user's Ctrl-C, at moments a test can name.
STOP = r"""
import os, signal, sys
from sb3_flocking import runfiles
from sb3_flocking.callbacks import FlockMetricsCallback
stop_at, again = int(os.environ["STOP_AT"]), bool(os.environ.get("AGAIN"))
how = getattr(signal, os.environ.get("SIGNAL", "SIGINT"))
sent = []
def send():
    if not sent:
        sent.append(1)
        os.kill(os.getpid(), how)
start, step = FlockMetricsCallback._on_training_start, FlockMetricsCallback._on_step
def on_start(self):
    start(self)
    if stop_at == 0:
        send()
def on_step(self):
    if self.num_timesteps == stop_at:
        send()
        if os.environ.get("AT_ONCE"):  # a second Ctrl-C while stepping
            os.kill(os.getpid(), signal.SIGINT)
    return step(self)
FlockMetricsCallback._on_training_start, FlockMetricsCallback._on_step = on_start, on_step
save = runfiles.save_replay_buffer
def save_twice_stopped(buffer, path):
    if again and sent:
        os.kill(os.getpid(), signal.SIGINT)  # the second Ctrl-C, in the middle of the write
    return save(buffer, path)
runfiles.save_replay_buffer = save_twice_stopped
from sb3_flocking.cli import main
sys.exit(main(sys.argv[1:]))
"""


def stopped(run, stop_at, *args, again=False, at_once=False, how="SIGINT"):
    env = {**os.environ, "STOP_AT": str(stop_at), "SIGNAL": how,
           **({"AGAIN": "1"} if again else {}), **({"AT_ONCE": "1"} if at_once else {})}
    cmd = [sys.executable, "-c", STOP, *V1_TRAIN, *args, "--out", str(run)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)


def run_files(run):
    """What a run made, to compare two runs: the weights, episodes.csv, selection.csv and
    progress.csv without its clock columns."""
    import csv

    import torch as th
    from stable_baselines3 import DDPG

    def rows(name):
        with open(run / name, newline="") as f:
            return [{k: v for k, v in r.items() if not k.startswith("time/fps")
                     and k != "time/time_elapsed"} for r in csv.DictReader(f)]

    return {
        "weights": {k: v.tolist() for k, v in DDPG.load(run / "model.zip").policy.state_dict().items()
                    if isinstance(v, th.Tensor)},
        "best": {k: v.tolist() for k, v in DDPG.load(run / "best_model.zip").actor.state_dict().items()},
        "episodes": rows("episodes.csv"), "selection": rows("selection.csv"),
        "progress": rows("tensorboard/progress.csv"),
    }


# The tests that compare with one straight run share a worker, so that it is made once.
SHARES_STRAIGHT = pytest.mark.xdist_group("faults_straight")


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    run = tmp_path_factory.mktemp("straight") / "run"
    out = cli(*V1_TRAIN, "--out", str(run))
    assert out.returncode == 0, out.stderr
    return run_files(run)


@SHARES_STRAIGHT
@pytest.mark.parametrize("stop_at", [0, 340])
def test_a_run_stopped_and_resumed_is_the_run_that_went_straight_through(
        tmp_path, straight, stop_at):
    """At step 0 (a Ctrl-C during the first judgement, before any step: the resumed env was
    reset a second time), and at 340, after the judgement at 300 and before SB3's next row
    of progress.csv at 400 (the judgement's select/ values, held for that row, were lost
    with the stopped process)."""
    run = tmp_path / "run"
    out = stopped(run, stop_at)
    assert out.returncode == 130, out.stderr
    assert f"checkpoint written to {run / 'checkpoints'}" in out.stderr
    assert cli("train", "--resume", str(run), "--no-progress").returncode == 0
    got = run_files(run)
    for part in ("weights", "best", "episodes", "selection", "progress"):
        assert got[part] == straight[part], part
    assert [r["timesteps"] for r in got["selection"]] == ["0", "300", "600"]
    first = got["progress"][0]  # SB3's first row holds the judgement at 300
    assert (first["time/total_timesteps"], first["select/cost"]) == (
        "400", got["selection"][1]["cost"])


@SHARES_STRAIGHT
def test_a_second_ctrl_c_during_the_stops_checkpoint_waits_for_it(tmp_path, straight):
    run = tmp_path / "run"
    out = stopped(run, 340, again=True)
    assert out.returncode == 130, out.stderr
    assert [p.name for p in list_checkpoints(run)][-1] == "step-000000000340"
    assert cli("train", "--resume", str(run), "--no-progress").returncode == 0
    assert run_files(run)["weights"] == straight["weights"]


@SHARES_STRAIGHT
def test_a_second_ctrl_c_while_stepping_says_which_checkpoint_is_left(tmp_path, straight):
    run = tmp_path / "run"
    out = stopped(run, 340, at_once=True)
    assert out.returncode == 130, out.stderr
    last = out.stderr.strip().splitlines()[-1]
    assert last.startswith(f"sb3-flocking train: interrupted at once; the newest checkpoint "
                           f"is {run / 'checkpoints' / 'step-000000000200'}; continue with: ")
    assert last.endswith(f"sb3-flocking train --resume {run}")
    assert cli("train", "--resume", str(run), "--no-progress").returncode == 0
    assert run_files(run)["weights"] == straight["weights"]


@SHARES_STRAIGHT
def test_a_signal_in_the_last_step_finishes_the_run(tmp_path, straight):
    run = tmp_path / "run"
    out = stopped(run, 600)
    assert out.returncode == 0, out.stderr
    assert "the signal came in the run's last steps: it is complete" in out.stderr
    assert run_files(run)["weights"] == straight["weights"]


@SHARES_STRAIGHT
@pytest.mark.parametrize("kill_at", [200, 340])
def test_a_run_started_again_from_step_0_judges_as_the_straight_run(
        tmp_path, straight, kill_at):
    """Killed with no checkpoint (--checkpoint-every 0), the run starts again from step 0.
    Killed at 200, its judgement at 0 stands (best_model.zip is that judgement's policy);
    killed at 340, after a better judgement at 300 that is dropped, best_model.zip is kept
    aside and step 0 judged again, not written twice (selection.csv had the row at 0 twice)."""
    import csv

    run = tmp_path / "run"
    out = stopped(run, kill_at, "--checkpoint-every", "0", how="SIGKILL")
    assert out.returncode == -signal.SIGKILL and not list_checkpoints(run)
    with open(run / "selection.csv", newline="") as f:
        costs = [float(r["cost"]) for r in csv.DictReader(f)]
    assert len(costs) == (1 if kill_at == 200 else 2)
    assert kill_at == 200 or costs[1] < costs[0]  # the case this test is for
    resumed = cli("train", "--resume", str(run), "--no-progress")
    assert resumed.returncode == 0, resumed.stderr
    assert ("best_model.before-resume.zip" in resumed.stderr) == (kill_at == 340)
    got = run_files(run)
    assert got["selection"] == straight["selection"] and got["best"] == straight["best"]


def test_a_folder_being_trained_into_is_refused_and_a_resume_that_adds_nothing_changes_nothing(
        tmp_path):
    run = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "sb3_flocking.cli", *TRAIN, "--steps",
                             "100000", "--out", str(run)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        while not (run / "config.json").exists():  # training has begun
            assert proc.poll() is None, proc.stderr.read()
            subprocess.run(["sleep", "0.2"])
        for args in ([*TRAIN, "--out", str(run)], ["train", "--resume", str(run)]):
            out = cli(*args)
            assert out.returncode == 2
            assert "is being trained into by another process" in out.stderr, out.stderr
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=120)
    assert proc.returncode == 130
    assert cli("train", "--resume", str(run), "--steps", "600", "--no-progress").returncode == 0
    before = (run / "config.json").read_text()
    out = cli("train", "--resume", str(run), "--steps", "300", "--no-progress")
    assert out.returncode == 0 and "nothing to do" in out.stderr
    assert (run / "config.json").read_text() == before  # still the run's 600 steps


def test_a_full_disk_while_training_says_what_is_left_and_how_to_go_on(tmp_path):
    run = tmp_path / "run"
    out = cli(*TRAIN, "--out", str(run), script=AT_SECOND_CHECKPOINT, fault="full")
    assert out.returncode == 1
    *notes, line = out.stderr.strip().splitlines()  # the run's notes, then its one error
    assert all(n.startswith("note: ") for n in notes) and "Traceback" not in out.stderr
    assert "training stopped at step 400: No space left on device" in line, line
    assert f"the last complete checkpoint is {run / 'checkpoints' / 'step-000000000200'}" in line
    assert f"sb3-flocking train --resume {run}" in line
    assert not list((run / "checkpoints").glob(".tmp-*"))  # the failed write cleaned up
    resumed = cli("train", "--resume", str(run), "--no-progress")
    assert resumed.returncode == 0, resumed.stderr
