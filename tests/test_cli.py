"""``sb3-flocking train``, ``evaluate`` and ``demo``: outputs, signals, resume and errors."""

from __future__ import annotations

import argparse
import csv
import json
import os
import re
import signal
import subprocess
import sys
import time
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch as th

from sb3_flocking.cli import build_parser, main
from sb3_flocking.runfiles import load_replay_buffer

th.set_num_threads(1)

TINY_TRAIN = ["--episode-steps", "40", "--learning-starts", "40", "--no-progress",
              "--buffer-size", "2000"]


def run_cli(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    try:
        rc = main(args)
    except SystemExit as e:  # argparse
        rc = e.code if isinstance(e.code, int) else 1
    out, err = capsys.readouterr()
    return rc, out, err


def subcommands(parser: argparse.ArgumentParser | None = None
                ) -> dict[str, argparse.ArgumentParser]:
    """The parser of each ``sb3-flocking`` command by its name (``parser``'s, else a new one's)."""
    parser = build_parser() if parser is None else parser
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def assert_one_line_error(rc: int, err: str, *needles: str) -> None:
    assert rc != 0
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert "error:" in lines[0]
    for needle in needles:
        assert needle in lines[0], lines[0]


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished tiny run (N=25 collective, 120 steps, 40-step episodes)."""
    out = tmp_path_factory.mktemp("run") / "run"
    rc = main(["train", "--out", str(out), "--steps", "120", "--checkpoint-every", "50",
               "--seed", "3", "--w-action", "2", *TINY_TRAIN])
    assert rc == 0
    return out


def test_train_writes_the_run_folder(trained: Path) -> None:
    from stable_baselines3 import DDPG

    for name in ("model.zip", "config.json", "episodes.csv"):
        assert (trained / name).is_file(), name
    assert list((trained / "tensorboard").glob("events.out.tfevents.*"))
    ckpts = sorted((trained / "checkpoints").iterdir())
    assert [p.name for p in ckpts] == ["step-000000000100", "step-000000000120"]
    config = json.loads((trained / "config.json").read_text())
    assert config["train"]["total_steps"] == 120 and config["train"]["seed"] == 3
    assert config["train"]["action_weight"] == 2.0 and config["train"]["episode_steps"] == 40
    assert config["env"]["n_robots"] == 25 and config["env"]["action_mode"] == "collective"
    with open(trained / "episodes.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["episode"]) for r in rows] == [1, 2, 3]
    model = DDPG.load(trained / "model.zip")
    assert model.num_timesteps == 120
    assert model.env_config == config["env"] and model.action_weight == 2.0
    assert model.max_episode_steps == 40 and model.train_seeds == [3]


def test_train_note_when_episodes_are_shortened(tmp_path: Path, capsys) -> None:
    rc, _, err = run_cli(["train", "--out", str(tmp_path / "r"), "--steps", "40",
                          "--checkpoint-every", "0", *TINY_TRAIN], capsys)
    assert rc == 0
    assert "note: episodes are truncated at 40 steps" in err
    assert "1000" in err


def test_train_with_parallel_envs(tmp_path: Path, capsys) -> None:
    rc, _, err = run_cli(["train", "--out", str(tmp_path / "r"), "--steps", "80", "--n-envs",
                          "2", "--mode", "individual", "--noise", "normal", *TINY_TRAIN], capsys)
    assert rc == 0, err
    with open(tmp_path / "r" / "episodes.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert sorted(r["env_index"] for r in rows) == ["0", "1"]


def test_evaluate_table_json_and_gif(trained: Path, tmp_path: Path, capsys) -> None:
    model = str(trained / "model.zip")
    rc, out, err = run_cli(["evaluate", model, "--episodes", "2", "--episode-steps", "30"],
                           capsys)
    assert rc == 0, err
    for label in ("return", "final global force", "final alignment", "final polarisation",
                  "time to flock", "flocked fraction (95% interval)", "baseline (mid gains)",
                  "±"):
        assert label in out
    gif = tmp_path / "ep.gif"
    rc, out, err = run_cli(["evaluate", model, "--episodes", "2", "--episode-steps", "30",
                            "--json", "--gif", str(gif), "--frame-every", "3"], capsys)
    assert rc == 0, err
    data = json.loads(out)
    assert data["seeds"] == [1_000_000, 1_000_001] and data["episode_steps"] == 30
    for side in ("policy", "baseline"):
        assert set(data[side]) == {"return", "final_global_force", "final_alignment",
                                   "final_polarisation", "time_to_flock", "flocked",
                                   "time_to_flock_shape", "flocked_shape"}
        assert set(data[side]["return"]) == {"mean", "std"}
        lo, hi = data[side]["flocked"]["ci95"]  # the flocked fraction's 95 % interval
        assert 0 <= lo <= data[side]["flocked"]["mean"] <= hi <= 1 and hi > 0
        assert len(data["episodes"][side]) == 2
    # The summaries first, the episodes last (they were between the policy and the baseline).
    assert list(data)[-1] == "episodes" and list(data).index("baseline") < list(data).index("episodes")
    from PIL import Image

    with Image.open(gif) as im:
        # The reset frame and one every 3 steps up to the end's, step 30.
        assert im.n_frames == 11


def test_evaluate_defaults_to_the_training_episode_length(trained: Path, capsys) -> None:
    rc, out, err = run_cli(["evaluate", str(trained / "model.zip"), "--episodes", "1",
                            "--json", "--no-baseline"], capsys)
    assert rc == 0, err
    data = json.loads(out)
    assert data["episode_steps"] == 40 and "baseline" not in data


@pytest.mark.parametrize(
    "args,needles",
    [
        (["evaluate", "{tmp}/missing.zip"], ["model file not found", "missing.zip"]),
        (["evaluate", "{tmp}/garbage.zip"], ["not a Stable-Baselines3 model file"]),
        (["evaluate", "{tmp}/nodata.zip"], ["not a Stable-Baselines3 model file"]),
        (["evaluate", "{tmp}/pendulum.zip"], ["not a flocking model"]),
        (["evaluate", "{tmp}/ppo.zip"], ["its policy class is ActorCriticPolicy",
                                         "DDPG's, TD3's or SAC's"]),
        (["evaluate", "{tmp}/tampered.zip"], ["N=100", "does not match its networks"]),
        (["evaluate", "{run}/model.zip", "--robots", "100"],
         ["N=25", "--robots 100"]),
        (["evaluate", "{run}/model.zip", "--mode", "individual"],
         ["'collective'", "--mode individual"]),
        (["evaluate", "{run}/model.zip", "--episodes", "0"], ["--episodes", ">= 1"]),
        (["evaluate", "{run}/model.zip", "--seed", "3"], ["training seed", "--seed"]),
        # the swarms a model was selected and cloned on are not held out either
        (["evaluate", "{run}/model.zip", "--seed", "2999999", "--episodes", "2"],
         ["--seed 2999999: evaluation seeds 2999999..3000000 overlap 3000000..3000049, model "
          "selection's validation swarms"]),
        (["evaluate", "{run}/model.zip", "--seed", "8000299"],
         ["overlap 8000000..8000299, the swarms whose episodes the actor is cloned from"]),
        (["evaluate", "{run}/model.zip", "--gif", "{tmp}/no/such/dir/x.gif"], ["--gif"]),
        (["evaluate", "{run}/model.zip", "--gif", "{tmp}/dir.gif"], ["--gif", "a folder"]),
        (["evaluate", "{run}/model.zip", "--strip", "/proc/x.png"],
         ["--strip /proc/x.png: cannot write into /proc"]),
        (["train", "--out", "{tmp}/r", "--robots", "7"], ["--robots", "perfect square"]),
        (["train", "--out", "{tmp}/r", "--mode", "swarm"], ["--mode", "collective"]),
        (["train", "--out", "{tmp}/r", "--n-envs", "0"], ["--n-envs", ">= 1"]),
        (["train", "--out", "{tmp}/r", "--noise", "brown"], ["--noise", "'ou'"]),
        (["train", "--out", "{tmp}/r", "--w-force", "nan"], ["--w-force", "finite"]),
        (["train", "--out", "{tmp}/r", "--steps", "ten"], ["--steps"]),
        (["train", "--steps", "10"], ["--out"]),
        (["train", "--out", "{tmp}/afile/sub", "--steps", "10"], ["--out", "cannot write"]),
        (["train", "--out", "{run}"], ["already holds a run", "--resume"]),
        (["train", "--resume", "{tmp}"], ["--resume", "config.json"]),
        (["train", "--resume", "{run}", "--robots", "100"],
         ["--robots 100", "the run's is --robots 25"]),
        (["demo", "--steps", "0"], ["--steps"]),
    ],
)
def test_errors_are_one_clear_line(args, needles, trained: Path, tmp_path: Path, capsys,
                                   monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)  # a default folder (demo's runs/demo-...) lands here, if any
    (tmp_path / "garbage.zip").write_bytes(b"not a zip at all")
    with zipfile.ZipFile(tmp_path / "nodata.zip", "w") as z:
        z.writestr("other", "x")
    (tmp_path / "afile").write_text("a file, not a folder")
    (tmp_path / "dir.gif").mkdir()
    if "{tmp}/tampered.zip" in args:  # env config says N=100, networks are for N=25
        from stable_baselines3 import DDPG

        m = DDPG.load(trained / "model.zip")
        m.env_config = dict(m.env_config, n_robots=100, grid_shape=[10, 10])
        m.save(tmp_path / "tampered.zip")
    if "{tmp}/pendulum.zip" in args:
        from stable_baselines3 import DDPG

        DDPG("MlpPolicy", "Pendulum-v1", buffer_size=10).save(tmp_path / "pendulum.zip")
    if "{tmp}/ppo.zip" in args:
        from stable_baselines3 import PPO

        PPO("MlpPolicy", "Pendulum-v1", n_steps=8, batch_size=8).save(tmp_path / "ppo.zip")
    args = [a.format(tmp=tmp_path, run=trained) for a in args]
    rc, out, err = run_cli(args, capsys)
    assert_one_line_error(rc, err, *needles)
    assert not (tmp_path / "r").exists()  # nothing created by a bad command line


@pytest.mark.parametrize("args, needle", [
    (["train", "--out", ""], "argument --out: must name a folder, got ''"),
    (["train", "--resume", " "], "argument --resume: must name a folder, got ' '"),
    (["demo", "--out", ""], "argument --out: must name a folder, got ''"),
    (["sweep", "--out", ""], "argument --out: must name a folder, got ''"),
    (["sweep", "--storage", ""], "argument --storage: must name a URL or a file, got ''"),
    (["evaluate", ""], "argument MODEL.zip: must name a file, got ''"),
    (["evaluate", "{run}/model.zip", "--gif", ""], "argument --gif: must name a file, got ''"),
    (["evaluate", "{run}/model.zip", "--strip", " "],
     "argument --strip: must name a file, got ' '"),
])
def test_an_empty_path_is_refused_not_read_as_the_current_folder(
        args, needle, trained: Path, tmp_path: Path, monkeypatch, capsys) -> None:
    """An empty --out trained into the working folder (a path reads '' as '.'), an empty
    --storage fell back to the default study and demo --out '' to runs/demo-...: each is a
    usage error now, before anything is written."""
    monkeypatch.chdir(tmp_path)
    rc, _, err = run_cli([a.format(run=trained) for a in args], capsys)
    assert rc == 2
    assert_one_line_error(rc, err, needle)
    assert not any(tmp_path.iterdir())


def test_the_library_refuses_an_empty_run_folder(tmp_path: Path, monkeypatch) -> None:
    from sb3_flocking.training import RunSetupError, prepare_run_dir

    monkeypatch.chdir(tmp_path)
    for out, option in (("", "out"), ("  ", "resume")):
        with pytest.raises(RunSetupError, match=f"^{option} must name a folder, got '{out}'$"):
            prepare_run_dir(out, option)
    assert not any(tmp_path.iterdir())


def test_errors_in_a_real_process(tmp_path: Path) -> None:
    (tmp_path / "bad.zip").write_bytes(b"\x00" * 100)
    for model in ("missing.zip", "bad.zip"):
        p = subprocess.run([sys.executable, "-m", "sb3_flocking.cli", "evaluate",
                            str(tmp_path / model)], capture_output=True, text=True, timeout=120)
        assert p.returncode != 0 and p.stdout == ""
        assert_one_line_error(p.returncode, p.stderr, model)


_START_ARGS = ["--episode-steps", "25", "--learning-starts", "25", "--checkpoint-every", "0",
               "--buffer-size", "2000", "--steps"]


def _start_training(out: Path, steps: int) -> subprocess.Popen[str]:
    cmd = [sys.executable, "-m", "sb3_flocking.cli", "train", "--out", str(out),
           *_START_ARGS, str(steps)]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env)


def _wait_for_first_episode(proc: subprocess.Popen[str], out: Path) -> None:
    csv_path = out / "episodes.csv"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"training ended early: {proc.communicate()}")
        if csv_path.is_file() and len(csv_path.read_text().splitlines()) >= 2:
            return
        time.sleep(0.05)
    proc.kill()
    pytest.fail("no episode within 120 s")


@pytest.mark.slow
def test_sigint_writes_a_checkpoint_and_resume_reaches_the_total(tmp_path: Path, capsys) -> None:
    from stable_baselines3 import DDPG

    out = tmp_path / "run"
    proc = _start_training(out, steps=400)
    _wait_for_first_episode(proc, out)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert "interrupted (SIGINT)" in err and "--resume" in err
    (ckpt,) = sorted((out / "checkpoints").iterdir())
    model = DDPG.load(ckpt / "model.zip")
    load_replay_buffer(model, ckpt / "replay_buffer.npz")
    assert 25 <= model.num_timesteps < 400
    # The checkpoint is taken where every step so far is stored and trained on.
    assert model.replay_buffer.size() == model.num_timesteps
    assert not (out / "model.zip").exists()

    rc, _, err = run_cli(["train", "--resume", str(out), "--no-progress"], capsys)
    assert rc == 0, err
    assert f"resuming from {ckpt} at step {model.num_timesteps} of 400" in err
    final = DDPG.load(out / "model.zip")
    assert final.num_timesteps == 400
    with open(out / "episodes.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["episode"]) for r in rows] == list(range(1, len(rows) + 1))
    steps = [int(r["timesteps"]) for r in rows]
    assert steps == sorted(steps) and steps[-1] <= 400
    # Interrupted wherever the signal fell and resumed, it is the run that went straight on.
    straight = tmp_path / "straight"
    rc, _, err = run_cli(["train", "--out", str(straight), *_START_ARGS, "400",
                          "--no-progress"], capsys)
    assert rc == 0, err
    a, b = DDPG.load(straight / "model.zip").policy, final.policy
    assert all(th.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values()))
    assert (straight / "episodes.csv").read_text() == (out / "episodes.csv").read_text()
    assert final.train_seeds == [0]
    # Resuming a finished run does nothing.
    rc, _, err = run_cli(["train", "--resume", str(out), "--no-progress"], capsys)
    assert rc == 0 and "nothing to do" in err


@pytest.mark.slow
def test_sigterm_writes_a_checkpoint(tmp_path: Path) -> None:
    from stable_baselines3 import DDPG

    out = tmp_path / "run"
    proc = _start_training(out, steps=100_000)
    _wait_for_first_episode(proc, out)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "Traceback" not in err and "interrupted (SIGTERM)" in err
    (ckpt,) = sorted((out / "checkpoints").iterdir())
    assert DDPG.load(ckpt / "model.zip").num_timesteps >= 25


def test_demo_writes_everything_into_one_folder(tmp_path: Path, capsys) -> None:
    out = tmp_path / "demo"
    out.mkdir()
    (out / ".notes").write_text("the user's own, hidden")  # kept, and not listed
    # 100 steps over the flocking recipe's 4 swarms: 25 each, one 20-step episode apiece
    rc, stdout, err = run_cli(["demo", "--out", str(out), "--steps", "100", "--episode-steps",
                               "20", "--eval-episodes", "1", "--no-progress"], capsys)
    assert rc == 0, err
    assert stdout.strip().splitlines()[-1] == str(out)
    assert "note: episodes are truncated at 20 steps" in err
    for name in ("model.zip", "config.json", "episodes.csv", "learning_curve.png",
                 "evaluation.md", "evaluation.json", "episode.gif"):
        assert (out / name).is_file(), name
    from sb3_flocking.cli.commands import DEMO_EVAL_EPISODE_STEPS

    # The held-out episodes are v1's registered ones (100 decisions), whatever it trained on;
    # the policy kept is the one judged best on validation swarms.
    assert json.loads((out / "evaluation.json").read_text())["episode_steps"] == \
        DEMO_EVAL_EPISODE_STEPS == 100
    assert (out / "best_model.zip").is_file() and (out / "selection.csv").is_file()
    assert "demo: evaluating best_model.zip on 1 held-out swarm" in err
    assert str(out) in err
    assert "goes on from there" not in err  # a new demo: nothing of its own to go on from
    listed = err.split("Everything is in ")[1].splitlines()[1]
    assert listed == "  " + "  ".join(sorted(p.name for p in out.iterdir() if p.name[0] != "."))
    assert (out / ".notes").read_text() == "the user's own, hidden"


# ---------------------------------------------------------------------------- issue 13


def test_train_warns_when_it_would_never_learn(tmp_path: Path, capsys) -> None:
    """Item 5: steps <= learning_starts takes only random actions."""
    rc, _, err = run_cli(["train", "--out", str(tmp_path / "r"), "--steps", "40",
                          "--checkpoint-every", "0", *TINY_TRAIN], capsys)
    assert rc == 0
    assert ("warning: --steps 40 is not more than --learning-starts 40, so this run takes "
            "only random actions and never trains the networks") in err
    rc, _, err = run_cli(["train", "--out", str(tmp_path / "r2"), "--steps", "41",
                          "--checkpoint-every", "0", *TINY_TRAIN], capsys)
    assert rc == 0 and "warning" not in err


@pytest.mark.skipif(th.cuda.is_available(), reason="this machine has CUDA")
def test_train_on_a_missing_device_is_one_error(tmp_path: Path, capsys) -> None:
    """Item 7: no silent CPU run that records "device": "cuda"."""
    rc, _, err = run_cli(["train", "--out", str(tmp_path / "r"), "--device", "cuda",
                          "--steps", "50"], capsys)
    assert_one_line_error(rc, err, "--device", "'cuda'", "no CUDA device")
    assert not (tmp_path / "r").exists()
    rc, _, err = run_cli(["train", "--out", str(tmp_path / "r"), "--device", "gpu"], capsys)
    assert_one_line_error(rc, err, "--device must be a torch device")


@pytest.mark.parametrize(
    "args,needles",
    [
        (["simulate", "--episode-steps", "-3"], ["argument --episode-steps", ">= 1, got -3"]),
        (["evaluate", "m.zip", "--robots", "24"], ["argument --robots", "a perfect square"]),
        (["simulate", "--every", "0"], ["argument --every", ">= 1, got 0"]),
        (["simulate", "--seed", "-1"], ["argument --seed", ">= 0"]),
        (["simulate", "--gains", "5", "5", "5"],
         ["--gains 5 5 5", "k 5 is outside [0, 2]", "beta 5 is outside [0, 3]",
          "alpha 5 is outside [0, 0.07]"]),
        (["simulate", "--gains", "nan", "1", "0.01"], ["argument --gains", "finite"]),
    ],
)
def test_simulate_checks_its_numbers(args, needles, capsys) -> None:
    """Item 6: no UnboundLocalError, ZeroDivisionError or gains silently outside the box."""
    rc, out, err = run_cli(args, capsys)
    assert_one_line_error(rc, err, *needles)
    assert out == ""


@pytest.mark.parametrize("command", ["simulate", "train", "sweep"])
@pytest.mark.parametrize("robots", ["0", "1", "24"])
def test_every_robots_option_says_the_same(command: str, robots: str, tmp_path: Path,
                                           capsys) -> None:
    """Item 8: one rule in one wording, and no hint at a Python argument the CLI lacks."""
    extra = ["--out", str(tmp_path / "r")] if command == "train" else []
    rc, _, err = run_cli([command, "--robots", robots, *extra], capsys)
    assert_one_line_error(
        rc, err, f"argument --robots: must be a perfect square >= 4 (e.g. 25, 100), got {robots}")
    assert "grid_shape" not in err


def test_library_messages_are_translated_into_options() -> None:
    """Item 8: the library names its fields; the CLI says its options."""
    from sb3_flocking.cli import _COMMAND_FIELDS, _option_names

    assert _option_names("n_envs must be an int >= 1, got 0") == "--n-envs must be an int >= 1, got 0"
    assert _option_names("learning_rate must be > 0, got -1") == "--lr must be > 0, got -1"
    assert (_option_names("warning: total_steps=40 is not more than learning_starts=40")
            == "warning: --steps 40 is not more than --learning-starts 40")
    # A field with an underscore is an option anywhere; a plain word only where it is one.
    assert _option_names("try a lower learning_rate") == "try a lower --lr"
    assert _option_names("out /x: cannot write there", {"out": "out"}) == (
        "--out /x: cannot write there")
    assert _option_names("choose another out") == "choose another out"
    # Other fields that end in a field's name are left alone.
    assert _option_names("max_episode_steps=3, episode_steps=4") == (
        "max_episode_steps=3, --episode-steps 4")
    assert _option_names("n_robots=24 is not a perfect square",
                         _COMMAND_FIELDS["simulate"]) == "--robots 24 is not a perfect square"
    # A sweep's settings name a trial's fields by their place in the study's settings.
    assert _option_names("other settings (train.total_steps=300 there, 400 here; "
                         "train.env.n_robots=25 there, 36 here); see train.json") == (
        "other settings (--steps 300 there, 400 here; --robots 25 there, 36 here); see "
        "train.json")
    from sb3_flocking.train_config import TrainConfig

    with pytest.raises(ValueError) as e:
        TrainConfig().replace(n_robots=1)
    assert _option_names(str(e.value)) == (
        "--robots must be a perfect square >= 4 (e.g. 25, 100), got 1")
    with pytest.raises(ValueError) as e:
        TrainConfig().replace(total_steps=0)
    assert _option_names(str(e.value)) == "--steps must be an int >= 1, got 0"


def test_version_and_help(capsys) -> None:
    """Item 9: --version; a top-level help without markup that lists every command; help
    text, and the default where there is one, for every option of every command."""
    from sb3_flocking import __version__
    from sb3_flocking.cli import build_parser

    rc, out, _ = run_cli(["--version"], capsys)
    assert rc == 0 and out.strip() == f"sb3-flocking {__version__}"
    parser = build_parser()
    text = parser.format_help()
    assert "``" not in text and ":class:" not in text
    commands = subcommands(parser)
    assert set(commands) == {"simulate", "train", "evaluate", "demo", "sweep"}
    for name in commands:
        assert f"    {name} " in text, name
    missing = []
    for name, command in commands.items():
        for action in command._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            label = f"{name} {'/'.join(action.option_strings) or action.dest}"
            if not action.help:
                missing.append(f"{label}: no help")
                continue
            d = action.default
            if d is None or d is False:
                continue
            shown = {str(d)}
            if isinstance(d, float):
                shown |= {f"{d:g}", f"{d:.0e}".replace("e-0", "e-")}  # 1e-4
            if not any(f"default {v}" in action.help for v in shown) and not (
                    action.choices and re.search(rf"\b{re.escape(str(d))}\b[^;]*\(default\)",
                                                 action.help)):  # "paper: eq. 6 (default); ..."
                missing.append(f"{label}: default {d} not in its help")
    assert not missing, missing


def test_gifs_are_gifs(trained: Path, tmp_path: Path, capsys) -> None:
    """Item 10: --gif x.png was written as an animated PNG and reported as a GIF."""
    from sb3_flocking.envs.rendering import save_gif

    rc, _, err = run_cli(["evaluate", str(trained / "model.zip"), "--gif",
                          str(tmp_path / "x.png")], capsys)
    assert_one_line_error(rc, err, "--gif", "x.png", "must end in .gif")
    assert not (tmp_path / "x.png").exists()
    frame = np.zeros((16, 16, 3), np.uint8)
    with pytest.raises(ValueError, match="must end in .gif, got '.*x.png'"):
        save_gif([frame], tmp_path / "x.png")
    save_gif([frame, frame + 50], tmp_path / "X.GIF")
    assert (tmp_path / "X.GIF").read_bytes()[:6] == b"GIF89a"


def test_json_says_never_one_way(trained: Path, capsys) -> None:
    """Item 10: "never flocked" was null in the summary and -1 per episode."""
    rc, out, err = run_cli(["evaluate", str(trained / "model.zip"), "--episodes", "2",
                            "--episode-steps", "20", "--json"], capsys)
    assert rc == 0, err
    data = json.loads(out)
    for side in ("policy", "baseline"):
        assert data[side]["time_to_flock"] == {"mean": None, "std": None}
        assert [e["time_to_flock"] for e in data["episodes"][side]] == [None, None]
        assert [e["flocked"] for e in data["episodes"][side]] == [False, False]


def _episode(ttf: int):
    from sb3_flocking.envs.episodes import EpisodeResult

    return EpisodeResult(seed=0, episode_return=0.0, length=10, final_global_force=0.0,
                         final_alignment=0.0, final_polarisation=0.0, time_to_flock=ttf)


@pytest.mark.parametrize(
    "policy,baseline,line",
    [
        ([5, -1, -1], [-1, -1, -1],
         "beats the mid-gain baseline (it flocked in 1 of 3 episodes, the baseline in 0)"),
        ([-1, -1], [100, -1],
         "does not beat the mid-gain baseline (it flocked in 0 of 2 episodes, the baseline in 1)"),
        ([-1, -1], [-1, -1],
         "does not beat the mid-gain baseline (a tie: neither flocked in any of the 2 episodes)"),
        ([300, 500], [600, 400],
         "beats the mid-gain baseline (both flocked in 2 of 2 episodes, the policy after 400 "
         "time units on average, the baseline after 500)"),
        ([700], [600],
         "does not beat the mid-gain baseline (both flocked in the one episode, the policy "
         "after 700 time units, the baseline after 600)"),
        ([600], [600],
         "does not beat the mid-gain baseline (a tie: both flocked in the one episode, after "
         "600 time units)"),
        ([-1], [-1], "does not beat the mid-gain baseline (a tie: neither flocked in the one "
         "episode)"),
        ([5], [-1], "beats the mid-gain baseline (it flocked in the one episode, the baseline "
         "did not)"),
        ([-1], [5], "does not beat the mid-gain baseline (it did not flock in the one episode, "
         "the baseline did)"),
    ],
)
def test_verdict_on_flocked_fraction_then_time_to_flock(policy, baseline, line) -> None:
    from sb3_flocking.envs import FlockConfig
    from sb3_flocking.evaluation import Evaluation, beats_baseline, versus_baseline
    from sb3_flocking.modelspec import FlockModelSpec

    ev = Evaluation(seeds=tuple(range(len(policy))), episode_steps=1000,
                    spec=FlockModelSpec(config=FlockConfig()),
                    policy=tuple(map(_episode, policy)), baseline=tuple(map(_episode, baseline)))
    assert versus_baseline(ev) == f"verdict: the policy {line}"
    assert beats_baseline(ev) is line.startswith("beats")  # the decision the demo reads


def test_demo_prints_commands_that_run_and_reproduce_its_table(tmp_path: Path, capsys) -> None:
    """Items 1 and 2: the printed programs exist where they are said to be, and "evaluate
    again" prints the demo's table, verdict included, to the last digit."""
    import shlex
    import shutil

    out = tmp_path / "demo"
    rc, stdout, err = run_cli(["demo", "--out", str(out), "--steps", "60", "--episode-steps",
                               "20", "--eval-episodes", "2", "--no-progress"], capsys)
    assert rc == 0, err
    # The demo's own table first (then, if it lost, the committed agent's on the same swarms).
    report = (out / "evaluation.md").read_text().strip()
    assert stdout.strip().startswith(report)
    assert report.splitlines()[-1].startswith("verdict: the policy ")
    assert json.loads((out / "config.json").read_text())["train"]["env"]["reward"] == "flocking"
    (again,) = [line for line in err.splitlines() if "evaluate again" in line]
    (board,) = [line for line in err.splitlines() if "TensorBoard:" in line]
    words = shlex.split(again.split(": ", 1)[1])
    for program in (words[0], shlex.split(board.split(": ", 1)[1])[0]):
        assert Path(program).is_file() or shutil.which(program), program
    assert Path(words[0]).name == "sb3-flocking" and words[1] == "evaluate"
    assert words[words.index("--episodes") + 1] == "2"
    rc, again_out, err = run_cli(words[1:], capsys)
    assert rc == 0, err
    assert again_out.strip() == report


def test_reward_flocking_on_the_command_line_brings_its_recipe(tmp_path: Path, capsys) -> None:
    """--reward flocking alone trains with the flocking recipe (w_a 0, relative observation,
    clipping at 10, four swarms), as TrainConfig(env=FlockConfig(reward="flocking")) does; the
    sweep's trials too."""
    from sb3_flocking.cli import build_parser, commands
    from sb3_flocking.recipes import FLOCKING_RECIPE

    out = tmp_path / "r"
    rc, _, err = run_cli(["train", "--reward", "flocking", "--out", str(out), "--steps", "40",
                          "--episode-steps", "20", "--learning-starts", "20",
                          "--buffer-size", "200", "--no-progress"], capsys)
    assert rc == 0, err
    train = json.loads((out / "config.json").read_text())["train"]
    assert (train["action_weight"], train["max_grad_norm"], train["n_envs"],
            train["env"]["observation"]) == (
        FLOCKING_RECIPE.action_weight, FLOCKING_RECIPE.max_grad_norm, FLOCKING_RECIPE.n_envs,
        FLOCKING_RECIPE.observation)
    args = build_parser().parse_args(["sweep", "--reward", "flocking", "--n-envs", "2"])
    trial = commands.sweep_settings(args).train
    assert (trial.n_envs, trial.max_grad_norm, trial.env.observation) == (
        2, FLOCKING_RECIPE.max_grad_norm, FLOCKING_RECIPE.observation)


@pytest.mark.parametrize("command", [[], ["simulate"], ["train"], ["evaluate"], ["demo"], ["sweep"]])
def test_every_help_loads_no_torch(command: list[str]) -> None:
    """Issue 14: `sb3-flocking --help` and every subcommand's --help read the settings only."""
    code = ("import sys\nfrom sb3_flocking.cli import main\ntry:\n    main(sys.argv[1:])\n"
            "except SystemExit:\n    pass\n"
            "print([m for m in ('torch', 'stable_baselines3', 'optuna') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code, *command, "--help"], capture_output=True,
                         text=True, timeout=120, check=True).stdout
    assert "usage: sb3-flocking" in out and out.strip().endswith("[]"), out[-300:]


# ---------------------------------------------------------------------------- issue 21


def test_the_demo_speaks_in_its_own_options(tmp_path: Path, capsys) -> None:
    """Item 6: demo warned of total_steps=20 and learning_starts=20 (neither its option), and
    refused a folder holding a run with "resume it (resume=True)" (demo has no --resume).
    Item 13: it pointed to docs/environment.md, which a wheel does not hold."""
    out = tmp_path / "demo"
    rc, _, err = run_cli(["demo", "--out", str(out), "--steps", "20", "--episode-steps", "20",
                          "--eval-episodes", "1", "--no-progress"], capsys)
    assert rc == 0, err
    for word in ("total_steps", "learning_starts", "warning", "docs/", "resume=True"):
        assert word not in err, (word, err)
    assert json.loads((out / "config.json").read_text())["train"]["learning_starts"] == 10
    # The same demo again (as an interrupted one's message says): it goes on from its run.
    model = (out / "model.zip").read_bytes()
    rc, _, err = run_cli(["demo", "--out", str(out), "--steps", "20", "--episode-steps", "20",
                          "--eval-episodes", "1", "--no-progress"], capsys)
    assert rc == 0, err
    assert f"demo: {out} holds this demo's run; it goes on from there" in err
    assert (out / "model.zip").read_bytes() == model and (out / "evaluation.md").is_file()
    from sb3_flocking.cli.commands import _demo_command
    from sb3_flocking.cli import build_parser

    args = build_parser().parse_args(["demo", "--steps", "20", "--seed", "0"])
    assert _demo_command(args, out).endswith(f"demo --out {out} --steps 20")
    rc, _, err = run_cli(["demo", "--out", str(out), "--steps", "20", "--no-progress"], capsys)
    assert_one_line_error(rc, err, f"--out {out} already holds a run", "choose another --out",
                          "train --resume")
    assert rc == 2 and "resume=True" not in err  # one line: refused before anything is said
    (tmp_path / "afile").write_text("a file, not a folder")
    rc, _, err = run_cli(["demo", "--out", str(tmp_path / "afile" / "d"), "--no-progress"], capsys)
    assert_one_line_error(rc, err, f"--out {tmp_path / 'afile' / 'd'}: cannot write there")
    assert rc == 2


def test_no_help_names_a_docs_file() -> None:
    """Item 13: a wheel holds no docs/, so the command line must not send users there."""
    from sb3_flocking.cli import build_parser

    parser = build_parser()
    for name, p in {"": parser, **subcommands(parser)}.items():
        assert "docs/" not in p.format_help(), name


def test_refusals_come_before_warnings(trained: Path, tmp_path: Path, capsys) -> None:
    """Item 7: `train --out runs/first --steps 10` on a run warned of --learning-starts, then
    refused; `train --resume runs/first --steps 1000` warned, said "resuming ... at step 2000
    of 1000", then "nothing to do"."""
    rc, _, err = run_cli(["train", "--out", str(trained), "--steps", "10"], capsys)
    assert_one_line_error(rc, err, "already holds a run", "--resume")
    rc, _, err = run_cli(["train", "--resume", str(trained), "--steps", "40"], capsys)
    assert rc == 0, err
    assert err.splitlines() == [
        f"the run in {trained} already has 120 steps and --steps 40 asks for no more; nothing "
        "to do",
        f"model: {trained / 'model.zip'} (120 steps)",
    ]


@pytest.mark.parametrize(
    "args,code",
    [
        (["train", "--out", "{tmp}/r", "--n-envs", "0"], 2),  # argparse: a bad value
        (["train", "--out", "{tmp}/r", "--bogus"], 2),  # argparse: no such option
        (["train", "--out", "{tmp}/r", "--robots", "7"], 2),
        (["train", "--out", "{tmp}/afile/sub", "--steps", "10"], 2),  # --out cannot be written
        (["train", "--out", "{run}", "--steps", "10"], 2),  # --out holds a run
        (["train", "--resume", "{tmp}/missing"], 2),  # --resume of a missing folder
        (["train", "--resume", "{run}", "--robots", "100"], 2),
        (["evaluate", "{tmp}/missing.zip"], 2),
        (["demo", "--out", "{tmp}/afile/d"], 2),
    ],
)
def test_exit_status_2_is_a_bad_command_line(args, code, trained: Path, tmp_path: Path,
                                             capsys) -> None:
    """Item 8: a read-only --out and --resume of a missing folder exited 1, a bad option 2.
    The rule (docs/training.md): 2 for a bad command line, an option's value or a path it names
    that cannot be used; 1 for a failure while running."""
    (tmp_path / "afile").write_text("a file, not a folder")
    args = [a.format(tmp=tmp_path, run=trained) for a in args]
    rc, _, err = run_cli(args, capsys)
    assert rc == code, err
    from sb3_flocking.cli import EXIT_USAGE

    assert EXIT_USAGE == 2


def test_exit_status_1_is_a_failure_while_running(tmp_path: Path, capsys, monkeypatch) -> None:
    """Item 8: networks that diverge (a RunError while training) exit 1."""
    from sb3_flocking import training
    from sb3_flocking.cli import EXIT_FAILURE

    def diverge(*args, **kwargs):
        raise training.RunError("training diverged at step 7: the networks' weights are no "
                                "longer finite; the last complete checkpoint is none")

    monkeypatch.setattr(training, "run_training", diverge)
    rc, _, err = run_cli(["train", "--out", str(tmp_path / "r"), "--steps", "10"], capsys)
    assert rc == EXIT_FAILURE == 1
    assert_one_line_error(rc, err, "training diverged at step 7")


def test_simulate_prints_the_gains_without_float32_noise(capsys) -> None:
    """Item 10: it printed alpha 0.03500000014901161."""
    rc, out, err = run_cli(["simulate", "--episode-steps", "1"], capsys)
    assert rc == 0, err
    assert "constant gains (k, beta, alpha) = (1, 1.5, 0.035), reward='paper'" in out
    rc, out, _ = run_cli(["simulate", "--episode-steps", "1", "--gains", "0.3", "2.25", "0.0123"], capsys)
    assert "(k, beta, alpha) = (0.3, 2.25, 0.0123)" in out


def test_simulate_prints_the_episodes_last_step_and_its_return(capsys) -> None:
    """An episode shorter than --every printed no row; the return is the env's rewards."""
    import json

    import gymnasium as gym

    rc, out, err = run_cli(["simulate", "--episode-steps", "3", "--seed", "2"], capsys)
    assert rc == 0, err
    lines = out.splitlines()
    assert lines[-2].split()[:2] == ["3", "3"]  # step 3, time 3: the last step
    env = gym.make("AESFlock-v0")
    env.reset(seed=2)
    rewards = [env.step(np.float32([1.0, 1.5, 0.035]))[1] for _ in range(3)]
    assert json.loads(lines[-1])["return"] == pytest.approx(sum(rewards), rel=1e-12)


def test_a_demo_that_loses_shows_the_committed_agent_on_the_same_swarms(
        tmp_path: Path, capsys, monkeypatch) -> None:
    """Issue 19 item 7: when the short run does not beat the middle of the box, the demo says
    so and shows the committed agent beside it (or says it is not there)."""
    from sb3_flocking import paper_ddpg
    from sb3_flocking.cli import commands
    from sb3_flocking.evaluation import evaluate_model

    model = paper_ddpg("AESFlock-v1", n_envs=1, buffer_size=100, learning_starts=10,
                       imitation=False)
    ev = evaluate_model(model, episodes=1, seed=1_000_004, episode_steps=3)
    said: list[str] = []
    monkeypatch.setattr(commands, "COMMITTED_AGENT", tmp_path / "missing.zip")
    commands._demo_committed(ev, 1, said.append)
    assert "did not beat the middle of the box" in said[0] and "is not here" in said[1]
    model.save(tmp_path / "agent.zip")
    monkeypatch.setattr(commands, "COMMITTED_AGENT", tmp_path / "agent.zip")
    capsys.readouterr()
    commands._demo_committed(ev, 1, said.append)
    shown = capsys.readouterr().out
    assert "1 episode of 100 decisions of 10 time units (1000 time units), seed 1000004" in shown
    assert "verdict: the committed agent " in shown and "verdict: the policy" not in shown


def test_simulate_steps_is_the_former_name_of_episode_steps(capsys) -> None:
    """Issue 20: ``simulate --steps`` was an episode length where ``train --steps`` is a
    training length; it still works, with a warning that names --episode-steps."""
    with pytest.warns(DeprecationWarning, match="--steps is deprecated.*use --episode-steps"):
        rc, out, err = run_cli(["simulate", "--steps", "2", "--every", "1"], capsys)
    assert rc == 0, err
    assert "--steps is deprecated; use --episode-steps" in err
    steps = [line.split()[0] for line in out.splitlines()[2:] if line.split()[0].isdigit()]
    assert steps == ["1", "2"]


def test_evaluate_draws_a_frame_strip(trained: Path, tmp_path: Path, capsys) -> None:
    """--strip: the swarm of the first episode at a few times, side by side; the GIF beside
    it keeps its own --frame-every."""
    from PIL import Image

    from sb3_flocking.evaluation import strip_frames

    model, strip, gif = str(trained / "model.zip"), tmp_path / "s.png", tmp_path / "s.gif"
    rc, _, err = run_cli(["evaluate", model, "--episodes", "1", "--episode-steps", "30",
                          "--no-baseline", "--strip", str(strip), "--strip-times", "0", "12",
                          "500", "--gif", str(gif), "--frame-every", "3"], capsys)
    assert rc == 0, err
    assert "strip: " in err and "t = 0, 12, 30" in err  # held to the episode's end
    assert "note: --strip-times 500 past the first episode's last frame (t = 30): shown at it" \
        in err
    with Image.open(strip) as im:
        width, height = im.size
    with Image.open(gif) as im:
        assert im.n_frames == 11 and im.size[1] == height  # frames 0, 3, ..., 30: the end
        assert width == 3 * im.size[0] + 2 * 6  # one row of three
        frame = im.size[0]
    # The last tile is the end's state, step 30 (not a new episode's reset, not step 29).
    from sb3_flocking.evaluation import evaluate_model
    from sb3_flocking.modelspec import load_flock_model

    full: list[np.ndarray] = []
    evaluate_model(load_flock_model(model), episodes=1, episode_steps=30, baseline=False,
                   frames=full, frame_every=1)
    assert len(full) == 31
    with Image.open(strip) as im:
        tiles = np.asarray(im.convert("RGB"))
    side = full[0].shape[0]
    assert np.array_equal(tiles[:side, 2 * (side + 6):2 * (side + 6) + side], full[30])
    assert not np.array_equal(full[30], full[29]) and not np.array_equal(full[30], full[0])
    six = tmp_path / "six.png"
    rc, _, err = run_cli(["evaluate", model, "--episodes", "1", "--episode-steps", "30",
                          "--no-baseline", "--strip", str(six)], capsys)
    assert rc == 0, err
    with Image.open(six) as im:  # two rows of three
        assert im.size == (3 * frame + 2 * 6, 2 * frame + 6)
    assert strip_frames(29, 1.0) == [0, 6, 12, 17, 23, 29]  # six, start to end
    assert strip_frames(100, 10.0, [0, 95, 2000]) == [0, 10, 100]
    # To the nearest decision, a half up (Python's round gave 20, 20, 40, 40).
    assert strip_frames(100, 10.0, [15, 25, 35, 45]) == [2, 3, 4, 5]
    assert strip_frames(100, 0.1, [0.35, 0.25]) == [4, 3]  # 0.35 / 0.1 is 3.4999999999999996
    for words, said in ((["--strip", str(tmp_path / "s.gif")], "must end in .png"),
                        (["--strip-times", "10"], "--strip-times needs --strip OUT.png"),
                        (["--frame-every", "2"], "--frame-every needs --gif OUT.gif"),
                        (["--strip", str(strip), "--strip-times", "-5"], "must be >= 0")):
        rc, _, err = run_cli(["evaluate", model, *words], capsys)
        assert_one_line_error(rc, err, said)


def test_train_notes_what_its_options_change(tmp_path: Path, capsys) -> None:
    """An option that changes the --env id's task is said, as is a length that n_envs rounds."""
    rc, _, err = run_cli(["train", "--env", "AESFlock100-v1", "--robots", "25", "--steps", "10",
                          "--learning-starts", "5", "--no-imitation", "--out",
                          str(tmp_path / "r"), "--no-progress"], capsys)
    assert rc == 0, err
    assert ("note: --robots 25 changes AESFlock100-v1 (100 robots): the run trains on "
            "AESFlock-v1") in err
    assert ("the 4 swarms step together, so the run ends at 12 steps, the first multiple of "
            "--n-envs 4 from --steps 10") in err
    rc, _, err = run_cli(["train", "--env", "AESFlock-v1", "--reward", "paper", "--steps", "10",
                          "--learning-starts", "5", "--out", str(tmp_path / "p"),
                          "--no-progress"], capsys)
    assert rc == 0, err
    assert ("note: --reward paper replaces AESFlock-v1's flocking reward; the recipe's defaults "
            "follow paper") in err
    rc, _, err = run_cli(["train", "--env", "AESFlock-v0", "--reward", "flocking", "--steps",
                          "10", "--learning-starts", "5", "--episode-steps", "20",
                          "--no-imitation", "--out", str(tmp_path / "f"), "--no-progress"],
                         capsys)
    assert rc == 0, err
    assert ("note: --reward flocking replaces AESFlock-v0's paper reward; the recipe's defaults "
            "follow flocking") in err
    assert "--buffer-size" not in err  # the recipe's buffer holds many minibatches
    rc, _, err = run_cli(["train", "--env", "AESFlock-v1", "--steps", "10", "--learning-starts",
                          "5", "--buffer-size", "8", "--no-imitation", "--out",
                          str(tmp_path / "b"), "--no-progress"], capsys)
    assert rc == 0, err
    assert ("note: --buffer-size 8 is less than --batch-size 32, so every minibatch draws its "
            "32 transitions from the newest 8 at most") in err
    # Refused (the folder holds a run): the error alone, no note on a run that will not happen.
    rc, _, err = run_cli(["train", "--env", "AESFlock100-v1", "--robots", "25", "--steps", "10",
                          "--out", str(tmp_path / "r"), "--no-progress"], capsys)
    assert_one_line_error(rc, err, "already holds a run")


def _diverge_lone_swarm(monkeypatch, at: Callable[[int], bool]) -> dict[str, int]:
    """Make a batch of one swarm (the policy's episode; the baseline runs in its own batch)
    diverge at its n-th step wherever ``at(n)`` holds; its count, which the test may move."""
    from sb3_flocking.envs.core import SwarmBatch

    step, count = SwarmBatch.step, {"n": 0}

    def diverging(self, *a, **k):
        m = step(self, *a, **k)
        if self.n_swarms == 1:
            count["n"] += 1
            if at(count["n"]):
                return m._replace(diverged=np.ones_like(m.diverged))
        return m

    monkeypatch.setattr(SwarmBatch, "step", diverging)
    return count


def test_a_strip_of_an_episode_that_ends_early_spans_it(trained: Path, tmp_path: Path,
                                                         capsys, monkeypatch) -> None:
    """A swarm that diverges at step 12 of 30: the strip's six frames span its 12 steps (not
    the reset six times), the GIF keeps the frames it reaches, and each frame is the one a
    full render of the episode has at that step."""
    from PIL import Image

    from sb3_flocking.evaluation import evaluate_model
    from sb3_flocking.modelspec import load_flock_model

    count = _diverge_lone_swarm(monkeypatch, lambda n: n == 12)
    strip, gif = tmp_path / "s.png", tmp_path / "s.gif"
    rc, _, err = run_cli(["evaluate", str(trained / "model.zip"), "--episodes", "1",
                          "--episode-steps", "30", "--no-baseline", "--strip", str(strip),
                          "--gif", str(gif), "--frame-every", "5"], capsys)
    assert rc == 0, err
    assert "t = 0, 2, 4, 7, 9, 11" in err and "gif: " in err and "(3 frames)" in err
    # The frames the strip shows are those of a full render, at those steps.
    count["n"] = -10**9  # no divergence now
    full: list[np.ndarray] = []
    evaluate_model(load_flock_model(trained / "model.zip"), episodes=1, episode_steps=12,
                   baseline=False, frames=full, frame_every=1)
    with Image.open(strip) as im:
        tiles = np.asarray(im.convert("RGB"))
    side = full[0].shape[0]
    for i, t in enumerate((0, 2, 4)):
        tile = tiles[:side, i * (side + 6): i * (side + 6) + side]
        assert np.array_equal(tile, full[t]), t
    with pytest.raises(ValueError, match="frame_every must be an int >= 1, got 0"):
        evaluate_model(load_flock_model(trained / "model.zip"), episodes=1, episode_steps=2,
                       baseline=False, frames=[], frame_every=0)
    from sb3_flocking.evaluation import baseline_episodes
    from sb3_flocking.modelspec import FlockModelSpec

    spec = FlockModelSpec.from_model(load_flock_model(trained / "model.zip"))
    for bad, said in ((0, "an int >= 1, got 0"), (2.0, "an int, got 2.0")):
        with pytest.raises(ValueError, match=f"episode_steps must be {said}"):
            baseline_episodes(spec, [1000000], bad)  # the runner's check, not the vec env's


@pytest.mark.parametrize(("times", "said", "past"), [
    ([], "t = 0, 6, 12, 17, 23, 29", None),  # six, spread to the step before the divergence
    (["--strip-times", "0", "10", "30"], "t = 0, 10, 29", "30"),
    (["--strip-times", "500"], "t = 29", "500"),
    (["--strip-times", "0", "29"], "t = 0, 29", None),  # the last frame's own time
])
def test_a_strip_of_a_swarm_that_diverges_at_its_last_step_ends_before_it(
        trained: Path, tmp_path: Path, capsys, monkeypatch, times: list[str], said: str,
        past: str | None) -> None:
    """The end's frame (step 30) is never drawn when the swarm diverges there: the strip ends
    at step 29, as for a divergence earlier on, and a time past it is said."""
    # the last step of the first run and of its rerun
    _diverge_lone_swarm(monkeypatch, lambda n: n % 30 == 0)
    rc, _, err = run_cli(["evaluate", str(trained / "model.zip"), "--episodes", "1",
                          "--episode-steps", "30", "--no-baseline", "--strip",
                          str(tmp_path / "s.png"), *times], capsys)
    assert rc == 0, err
    assert f"strip: {tmp_path / 's.png'} (seed 1000000, {said})" in err
    note = f"note: --strip-times {past} past the first episode's last frame (t = 29): shown at it"
    assert (note in err) if past else ("past the first episode's last frame" not in err)


def test_a_strip_time_past_the_end_is_said_in_time_units(tmp_path: Path, capsys) -> None:
    """A v1 agent decides every 10 time units: its 3-decision episode ends at t = 30, so 30 is
    its last frame and 500 lies past it."""
    agent = Path(__file__).resolve().parents[1] / "results/agents/n25_collective_order_s0"
    rc, _, err = run_cli(["evaluate", str(agent / "model.zip"), "--episodes", "1",
                          "--episode-steps", "3", "--no-baseline", "--strip",
                          str(tmp_path / "s.png"), "--strip-times", "0", "30", "500"], capsys)
    assert rc == 0, err
    assert "(seed 1000000, t = 0, 30, 30)" in err
    assert ("note: --strip-times 500 past the first episode's last frame (t = 30): shown at it"
            in err)


@pytest.mark.parametrize("name", ["episodes.csv", "best_model.zip", "tensorboard",
                                  "evaluation.md", "learning_curve.png"])
def test_a_folder_with_files_a_run_writes_is_refused_and_kept(name: str, tmp_path: Path,
                                                               capsys) -> None:
    """``--out`` names a folder of the user's: a file there that a run (or the demo's report)
    would write is refused before anything is trained, and left as it was."""
    from sb3_flocking.runfiles import RUN_FILES

    out = tmp_path / "mine"
    out.mkdir()
    (out / name).write_text("MINE")
    rc, _, err = run_cli(["demo", "--out", str(out), "--steps", "20", "--no-progress"], capsys)
    assert_one_line_error(rc, err, f"--out {out} holds {name}, which the demo would overwrite",
                          "choose another --out")
    if name in RUN_FILES:  # not a run (no config.json): nothing to resume either
        rc, _, err = run_cli(["train", "--out", str(out), "--steps", "20", "--no-progress"],
                             capsys)
        assert_one_line_error(rc, err, f"--out {out} holds {name}, which the run would "
                              "overwrite; choose another --out")
        assert "--resume" not in err
        from sb3_flocking.train_config import TrainConfig
        from sb3_flocking.training import RunExistsError, run_training

        with pytest.raises(RunExistsError, match=f"holds {name}, which a run would overwrite"):
            run_training(TrainConfig(total_steps=20), out, resume=True, progress_bar=False,
                         log=lambda m: None)  # the library's resume=True: refused as well
    else:  # the demo's own report: train writes no such file
        rc, _, err = run_cli(["train", "--out", str(out), "--steps", "20", "--episode-steps",
                              "10", "--learning-starts", "10", "--checkpoint-every", "0",
                              "--no-progress"], capsys)
        assert rc == 0, err
    assert (out / name).read_text() == "MINE"


def test_an_unreadable_imitation_law_is_refused_before_the_cloning_note(tmp_path: Path,
                                                                        capsys) -> None:
    """The law file is read before ``train`` says that it clones the actor from it: one line,
    naming the option."""
    (tmp_path / "law.json").write_text("[1, 2]")
    for law, says in ((tmp_path / "law.json", "is not a local feedback law's file"),
                      (tmp_path, "cannot read"), (tmp_path / "missing.json", "no law file")):
        rc, _, err = run_cli(["train", "--out", str(tmp_path / "run"), "--env", "AESFlock-v1",
                              "--steps", "20", "--imitation-law", str(law), "--no-progress"],
                             capsys)
        assert_one_line_error(rc, err, "--imitation-law", says)
        assert rc == 2


def test_train_names_the_selected_policy_beside_the_last(tmp_path: Path, capsys) -> None:
    """With model selection on, ``train`` says which file holds the policy to evaluate."""
    out = tmp_path / "run"
    rc, _, err = run_cli(["train", "--out", str(out), "--env", "AESFlock-v1", "--no-imitation",
                          "--steps", "40", "--n-envs", "1", "--learning-starts", "20",
                          "--episode-steps", "20", "--buffer-size", "100",
                          "--select-every", "20", "--select-episodes", "2", "--no-progress"],
                         capsys)
    assert rc == 0, err
    lines = err.splitlines()
    assert f"model: {out / 'model.zip'} (40 steps)" in lines
    assert (f"best model: {out / 'best_model.zip'} (the best judgement on the validation "
            "swarms, selection.csv)") in lines
    assert (out / "best_model.zip").is_file()


def test_simulate_names_the_task_it_runs(capsys) -> None:
    """``--robots`` that changes an id's swarm is said, and the header names the task run."""
    rc, out, err = run_cli(["simulate", "--env", "AESFlock100-v1", "--robots", "25",
                            "--episode-steps", "1"], capsys)
    assert rc == 0, err
    assert err.splitlines() == ["note: --robots 25 changes AESFlock100-v1 (100 robots)"]
    assert out.splitlines()[0].startswith("AESFlock-v1: N=25, constant gains")


def test_a_reader_that_goes_away_ends_the_command_quietly(tmp_path: Path) -> None:
    """``sb3-flocking simulate | head -1``: no error line once the reader has gone (141, as a
    shell says SIGPIPE)."""
    p = subprocess.run(
        # 5000 lines, far more than a pipe holds: the writer meets the closed pipe for sure
        f"set -o pipefail; '{sys.executable}' -m sb3_flocking.cli simulate --every 1 "
        "--episode-steps 5000 | head -1",
        shell=True, executable="/bin/bash", capture_output=True, text=True, timeout=120)
    assert p.stdout.startswith("AESFlock-v0: N=25") and len(p.stdout.splitlines()) == 1
    assert p.stderr == "" and p.returncode == 141


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_stop_while_the_actor_is_cloned_says_so_and_ends_as_its_signal(
        tmp_path: Path, signum: int) -> None:
    """Before the first step there is no checkpoint to write: SIGTERM says what Ctrl-C says
    there, in one line (the command line adds no "interrupted" of its own), and the process
    ends as the signal ends it (143, 130), leaving nothing of a run."""
    out, err_path = tmp_path / "run", tmp_path / "err.txt"
    with open(err_path, "w") as err_file:
        proc = subprocess.Popen(
            [sys.executable, "-m", "sb3_flocking.cli", "train", "--out", str(out), "--env",
             "AESFlock-v1", "--steps", "100", "--clone-swarms", "5000", "--no-progress"],
            stdout=subprocess.DEVNULL, stderr=err_file, text=True,
            # as from a terminal: an xdist worker passes SIGINT on ignored
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        deadline = time.monotonic() + 120
        while "cloning the actor" not in err_path.read_text():
            assert proc.poll() is None and time.monotonic() < deadline, err_path.read_text()
            time.sleep(0.05)
        proc.send_signal(signum)
        assert proc.wait(timeout=120) == 128 + signum
    lines = err_path.read_text().splitlines()
    assert lines[-1] == (f"interrupted before the first step: {out} holds no checkpoint yet; "
                         "run the same command again")
    assert not any(out.iterdir())


def test_the_env_help_speaks_of_the_recipe_where_the_command_trains() -> None:
    commands = subcommands()
    recipe = "the defaults marked 'with --reward flocking' apply"
    for name, trains in (("train", True), ("sweep", True), ("simulate", False)):
        env = next(a for a in commands[name]._actions if "--env" in a.option_strings)
        assert (recipe in env.help) is trains, name
        assert "{recipe}" not in env.help


def _importing_from(folder: Path, **extra: str) -> dict[str, str]:
    """The environment of a process that imports the modules written into ``folder`` first."""
    path = os.pathsep.join(filter(None, [str(folder), os.environ.get("PYTHONPATH")]))
    return dict(os.environ, PYTHONPATH=path, **extra)


# ``python -m`` of this module runs evaluate with its GIF's rename held: once the GIF is
# written and synced under its temporary name, ``os.replace`` makes the file PAUSED and
# waits, so a signal sent then lands where the new file is whole but not yet in place.
GIF_RENAME_HELD = """
import os, time, types
from pathlib import Path
from sb3_flocking import atomic

real_replace = os.replace

def held(src, dst, *args, **kwargs):
    if str(dst).endswith(".gif"):
        Path(os.environ["PAUSED"] + ".w").write_text(src)  # renamed: never read half written
        real_replace(os.environ["PAUSED"] + ".w", os.environ["PAUSED"])
        time.sleep(120)
    return real_replace(src, dst, *args, **kwargs)

atomic.os = types.ModuleType("os_with_a_held_replace")
atomic.os.__dict__.update(os.__dict__, replace=held)
import runpy
runpy.run_module("sb3_flocking.cli", run_name="__main__", alter_sys=True)
"""


@pytest.mark.slow
@pytest.mark.parametrize(("signum", "said"), [(signal.SIGTERM, "terminated (SIGTERM)"),
                                              (signal.SIGINT, "interrupted")])
def test_a_stop_while_evaluate_writes_its_gif_leaves_the_old_file(
        tmp_path: Path, signum: int, said: str) -> None:
    """SIGTERM, as Ctrl-C, while the GIF is written: the file there before stays and no
    temporary file is left beside it (SIGTERM left one, and ended the process at -15). The
    signal lands at the last moment it can, the new GIF whole under its temporary name and
    its rename held (a signal sent when the temporary file appeared raced a 0.3 s write)."""
    model = Path(__file__).resolve().parents[1] / "results/agents/n100_collective_s0/model.zip"
    (tmp_path / "gif_rename_held.py").write_text(GIF_RENAME_HELD)
    out = tmp_path / "out"
    out.mkdir()
    gif, paused = out / "d.gif", tmp_path / "paused"
    gif.write_bytes(b"OLD")
    env = _importing_from(tmp_path, PAUSED=str(paused))
    proc = subprocess.Popen(
        [sys.executable, "-m", "gif_rename_held", "evaluate", str(model), "--episodes", "1",
         "--no-baseline", "--frame-every", "1", "--gif", str(gif)],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while not paused.exists():
        assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()
        time.sleep(0.01)
    tmp = Path(paused.read_text())
    assert tmp.parent == out and tmp.read_bytes()[:6] == b"GIF89a"  # written whole, held
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signum, err
    assert err.splitlines()[-1] == f"sb3-flocking evaluate: {said}"
    assert "Traceback" not in err
    assert gif.read_bytes() == b"OLD" and [p.name for p in out.iterdir()] == ["d.gif"]


# A module run with ``python -m``, as the tests run the command: it runs the command's own
# ``__main__`` with evaluate stopped by a Ctrl-C that passes out of an exec() of a string, as
# one that lands while an import makes a namedtuple or a dataclass does.
CTRL_C_IN_EXEC = """
import runpy
from sb3_flocking.cli import commands

def interrupted(args):
    exec("raise KeyboardInterrupt")

commands._evaluate = interrupted
runpy.run_module("sb3_flocking.cli", run_name="__main__", alter_sys=True)
"""


def test_python_m_ends_with_130_after_a_ctrl_c_that_passed_through_an_exec(
        tmp_path: Path) -> None:
    """CPython 3.11 to 3.13 end a ``python -m`` program by SIGINT (-2), whatever it exits with,
    once a Ctrl-C has passed out of an exec() of a string: CI saw -2 where a stop while the
    actor was cloned should end with 130."""
    (tmp_path / "ctrl_c_in_exec.py").write_text(CTRL_C_IN_EXEC)
    env = _importing_from(tmp_path)
    p = subprocess.run([sys.executable, "-m", "ctrl_c_in_exec", "evaluate", "m.zip"],
                       capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)
    assert (p.returncode, p.stderr) == (130, "sb3-flocking evaluate: interrupted\n")


@pytest.mark.parametrize("command", [["evaluate", "m.zip"], ["train", "--out", "r"]])
def test_sigterm_ends_a_command_with_143_and_leaves_the_handler_as_it_was(
        command: list[str], tmp_path: Path, monkeypatch, capsys) -> None:
    """SIGTERM where no run's own handler is set (before train's, or in evaluate) ends the
    command as SIGTERM does, 143 and one line, not as Ctrl-C (130, "interrupted")."""
    monkeypatch.chdir(tmp_path)  # its relative paths are never the repository's
    from sb3_flocking.cli import commands

    def terminated(args):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)  # the handler raises first
        pytest.fail("SIGTERM was not raised")

    monkeypatch.setattr(commands, "_" + command[0], terminated)
    before = signal.getsignal(signal.SIGTERM)
    rc, _, err = run_cli(command, capsys)
    assert (rc, err) == (143, f"sb3-flocking {command[0]}: terminated (SIGTERM)\n")
    assert signal.getsignal(signal.SIGTERM) is before


def test_sigterm_before_trains_handlers_and_while_demo_evaluates_is_sigterms(
        tmp_path: Path, monkeypatch, capsys) -> None:
    """Where the command's own except of KeyboardInterrupt catches SIGTERM (the command
    line's, raised before train's handlers are set, or while demo evaluates), it ends with
    143, not Ctrl-C's 130."""
    from sb3_flocking import evaluation, training
    from sb3_flocking.stops import Terminated

    run = tmp_path / "run"
    rc, _, err = run_cli(["train", "--out", str(run), *_START_ARGS, "50", "--checkpoint-every",
                          "25", "--no-progress"], capsys)
    assert rc == 0, err

    def terminated(*args, **kwargs):
        raise Terminated

    monkeypatch.setattr(training, "run_training", terminated)
    rc, _, err = run_cli(["train", "--resume", str(run), "--steps", "75"], capsys)
    assert rc == 143 and "sb3-flocking train: interrupted at once; the newest checkpoint" in err
    monkeypatch.undo()

    out = tmp_path / "demo"
    judge = evaluation.evaluate_model

    def demo_terminated(*args, **kwargs):  # the demo's evaluation (with its GIF's frames)
        if "frames" in kwargs:
            raise Terminated
        return judge(*args, **kwargs)

    monkeypatch.setattr(evaluation, "evaluate_model", demo_terminated)
    rc, _, err = run_cli(["demo", "--out", str(out), "--steps", "20", "--episode-steps", "20",
                          "--eval-episodes", "1", "--no-progress"], capsys)
    assert rc == 143 and "demo: interrupted while evaluating" in err


def test_the_strip_of_a_diverged_episode_is_that_episode(tmp_path: Path, capsys) -> None:
    """A first episode that ends early (its swarm diverged) was run again alone for the
    strip, and a batch of one is not its swarm in the batch: the strip ended at t = 48 where
    the reported episode lasted 25 steps of dt = 3. It is run again as it ran. The table
    counts the diverged episodes, whose final metrics are stand-ins (they were averaged in
    without a word)."""
    from sb3_flocking import FlockConfig
    from sb3_flocking.modelspec import load_flock_model

    model = load_flock_model(Path(__file__).resolve().parents[1]
                             / "results/agents/n25_collective_s0/model.zip")
    model.env_config = FlockConfig(n_robots=25, reward="flocking", observation="relative",
                                   dt=3.0).to_dict()  # too long a step: the swarms blow up
    model.max_episode_steps = 200
    model.save(tmp_path / "diverges.zip")
    rc, out, err = run_cli(["evaluate", str(tmp_path / "diverges.zip"), "--episodes", "3",
                            "--no-baseline", "--json", "--strip", str(tmp_path / "s.png"),
                            "--gif", str(tmp_path / "s.gif"), "--frame-every", "1"], capsys)
    assert rc == 0, err
    length = json.loads(out)["episodes"]["policy"][0]["length"]
    assert length < 200  # it diverged
    strip = next(line for line in err.splitlines() if line.startswith("strip: "))
    assert strip.endswith(f", {(length - 1) * 3:g})")  # its last frame, the step before
    assert f"({length} frames)" in err  # the GIF: every step it reached, the reset's too
    rc, out, err = run_cli(["evaluate", str(tmp_path / "diverges.zip"), "--episodes", "3"],
                           capsys)
    row = next(line for line in out.splitlines() if line.startswith("| diverged"))
    assert [c.strip() for c in row.split("|")[2:4]] == ["3 of 3", "0 of 3"], row


def test_a_gif_ends_with_the_episodes_end_and_gains_are_said_exactly(tmp_path: Path,
                                                                     capsys) -> None:
    """--frame-every 30 of a 100-decision episode gave t = 0, 300, 600, 900, never its end;
    --gains 2.0000001 was said as 'k 2 is outside [0, 2]'."""
    model = Path(__file__).resolve().parents[1] / "results/agents/n25_collective_s0/model.zip"
    rc, _, err = run_cli(["evaluate", str(model), "--episodes", "1", "--no-baseline",
                          "--gif", str(tmp_path / "e.gif"), "--frame-every", "30"], capsys)
    assert rc == 0 and "(5 frames)" in err, err  # steps 0, 30, 60, 90 and 100
    rc, _, err = run_cli(["simulate", "--gains", "2.0000001", "3", "0.07"], capsys)
    assert_one_line_error(rc, err, "--gains 2.0000001 3 0.07: k 2.0000001 is outside [0, 2]")
