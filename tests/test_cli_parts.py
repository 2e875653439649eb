"""The command line's parts that need no run: the parser and its help, the texts of option
defaults, and how ``main`` says an error it did not make (the library's, the system's)."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from sb3_flocking.cli import build_parser
from sb3_flocking.cli import options as opts
from test_cli import assert_one_line_error, run_cli, subcommands

ROOT = Path(__file__).resolve().parents[1]


def test_a_command_is_required(capsys) -> None:
    rc, out, err = run_cli([], capsys)
    assert rc == 2 and out == ""
    assert_one_line_error(rc, err, "sb3-flocking: error: the following arguments are required: "
                          "{simulate,train,evaluate,demo,sweep}")


def test_an_options_help_says_its_default_once_and_a_switch_none() -> None:
    """A default is said once, where it is known: a switch (on when given) has none to say,
    and an option whose default follows another option says so instead of a number."""
    twice, switches = [], []
    commands = subcommands()
    for name, command in commands.items():
        for action in command._actions:
            text = action.help or ""
            if text.count("(default") > 1:
                twice.append(f"{name} {action.option_strings}: {text}")
            if action.nargs == 0 and not isinstance(action, argparse._HelpAction) \
                    and ("(default False)" in text or "(default True)" in text):
                switches.append(f"{name} {action.option_strings}: {text}")
    assert not twice and not switches, (twice, switches)
    helps = {a.option_strings[0]: a.help for a in commands["sweep"]._actions if a.option_strings}
    assert helps["--eval-episode-steps"].endswith("(default: the trial's --episode-steps)")
    assert "(default" not in helps["--tune-lr"] and "(default" not in helps["--tune-noise"]


def test_simulates_help_gives_the_action_box() -> None:
    from sb3_flocking.envs.actions import ACTION_HIGH

    gains = next(a for a in subcommands()["simulate"]._actions if "--gains" in a.option_strings)
    box = " x ".join(f"[0, {h:g}]" for h in ACTION_HIGH)
    assert box == "[0, 2] x [0, 3] x [0, 0.07]"
    assert f"inside the action box {box} (default: its middle, 1 1.5 0.035)" in gains.help


@pytest.mark.parametrize("value, text", [(0.001, "0.001"), (1e-4, "1e-4"), (5e-4, "5e-4"),
                                         (0.0, "0"), (0.2, "0.2"), (10.0, "10"),
                                         (1e-10, "1e-10")])
def test_a_number_in_help_is_short(value: float, text: str) -> None:
    """Below 1e-3 in powers of ten (``1e-4``, not ``0.0001``); 1e-3 itself as ``0.001``."""
    assert opts.num(value) == text


def test_the_imitation_laws_default_is_the_packages_or_the_runs() -> None:
    from sb3_flocking.train_config import TrainConfig

    option = next(o for o in opts.train_options() if o.field == "imitation_law")
    assert opts.default_text(TrainConfig(), option) == (
        "the package's: V1_LOCAL_LAW, or V1_CONSTANT_LAW for shared gains")
    law = str(ROOT / "results" / "v1" / "local_law.json")
    config = TrainConfig.for_env("AESFlockIndividual-v1", imitation_law=law)
    assert opts.default_text(config, option) == law


def _stand_in_training(monkeypatch, error: BaseException | None = None, signum: int = 2,
                       steps: int = 0) -> list:
    """``run_training`` replaced by a run that raises ``error``, else one stopped by the
    signal ``signum`` at step ``steps`` with its checkpoint there; the settings it was given
    are put in the list returned."""
    from sb3_flocking import training

    given: list = []

    def run(config, run_dir, **kwargs):
        given.append(config)
        if error is not None:
            raise error
        return training.RunResult(run_dir=Path(run_dir), num_timesteps=steps, signal=signum,
                                  checkpoint=Path(run_dir) / "checkpoints" / f"step_{steps}.zip")

    monkeypatch.setattr(training, "run_training", run)
    return given


def test_a_library_error_is_said_in_the_options_words(tmp_path: Path, capsys,
                                                      monkeypatch) -> None:
    """The library names its fields; main says them as the command's options (a message of
    the command line's own, a CLIError, is in its words already)."""
    from sb3_flocking.training import RunError

    _stand_in_training(monkeypatch, RunError("n_envs=4 does not divide total_steps=10"))
    rc, _, err = run_cli(["train", "--out", str(tmp_path / "r"), "--steps", "10"], capsys)
    assert rc == 1
    assert_one_line_error(rc, err, "sb3-flocking train: error: --n-envs 4 does not divide "
                          "--steps 10")


@pytest.mark.parametrize("error, line", [
    (FileNotFoundError(2, "No such file or directory", "/x/model.zip"),
     "sb3-flocking train: error: /x/model.zip: No such file or directory"),
    (OSError("the disk is full"), "sb3-flocking train: error: the disk is full"),
])
def test_a_system_error_names_its_file_where_it_has_one(error: OSError, line: str,
                                                       tmp_path: Path, capsys,
                                                       monkeypatch) -> None:
    """An OSError of a file is said as ``FILE: what went wrong``, not as Python's
    ``[Errno 2] ...: 'FILE'``; one of no file by its message. Both are failures while
    running (1), and known ones: no traceback hint."""
    _stand_in_training(monkeypatch, error)
    rc, _, err = run_cli(["train", "--out", str(tmp_path / "r"), "--steps", "10"], capsys)
    assert rc == 1
    assert_one_line_error(rc, err, line)
    assert err.strip() == line


def test_a_sigterm_handler_not_set_from_python_is_left_as_the_default(capsys,
                                                                     monkeypatch) -> None:
    """``signal.signal`` gives None for a handler that C code set: main() cannot put that one
    back, and leaves SIGTERM's default (None is no handler to give)."""
    import signal

    import sb3_flocking.cli as cli

    real = signal.signal
    calls: list = []

    def handler_set_in_c(signum, handler):
        calls.append((signum, handler))
        previous = real(signum, handler)
        return None if len(calls) == 1 else previous

    monkeypatch.setattr(cli.signal, "signal", handler_set_in_c)
    before = signal.getsignal(signal.SIGTERM)
    try:
        rc, _, _ = run_cli(["simulate", "--episode-steps", "1"], capsys)
    finally:
        real(signal.SIGTERM, before)
    assert rc == 0
    assert calls == [(signal.SIGTERM, cli._raise_terminated), (signal.SIGTERM, signal.SIG_DFL)]


@pytest.mark.parametrize("given, weights", [
    ([], None), (["--w-force", "2"], (2.0, None)), (["--w-align", "0.5"], (None, 0.5)),
    (["--w-force", "2", "--w-align", "0.5"], (2.0, 0.5))])
def test_the_reward_weights_are_two_options(given: list[str], weights, tmp_path: Path) -> None:
    """--w-force and --w-align are w_F and w_psi of eq. 6: each sets its own, the other is
    the env's."""
    from sb3_flocking.cli.commands import _train_config
    from sb3_flocking.train_config import TrainConfig

    args = build_parser().parse_args(["train", "--out", str(tmp_path / "r"), *given])
    config, _, resume = _train_config(args)
    own = TrainConfig().env.reward_weights
    want = tuple(o if w is None else w for o, w in zip(own, weights or (None, None)))
    assert config.env.reward_weights == want and not resume


def test_simulates_default_seed_is_seed_0(capsys) -> None:
    """``simulate`` without --seed runs the swarm of --seed 0, as its help says."""
    from sb3_flocking.cli.commands import SIMULATE_SEED

    runs = {}
    for seed in ([], ["--seed", "0"], ["--seed", "1"]):
        rc, out, _ = run_cli(["simulate", "--episode-steps", "5", "--every", "1", *seed], capsys)
        assert rc == 0
        runs[tuple(seed)] = out
    assert SIMULATE_SEED == 0 and runs[()] == runs[("--seed", "0")] != runs[("--seed", "1")]


def test_an_int_option_with_a_lower_bound_is_refused_by_the_parser(capsys) -> None:
    """An int below its field's lowest is refused as the option's, before any settings are
    made; an int field's option reads ints only."""
    for given, needle in ((["--n-envs", "0"], "argument --n-envs: must be an int >= 1, got 0"),
                          (["--n-envs", "1.5"], "argument --n-envs: must be an int"),
                          (["--seed", "-1"], "argument --seed: must be an int >= 0, got -1")):
        with pytest.raises(SystemExit) as e:
            build_parser().parse_args(["train", "--out", "r", *given])
        assert e.value.code == 2
        assert needle in capsys.readouterr().err


@pytest.mark.parametrize("given, lr, tune", [
    (["--lr", "1e-4"], 1e-4, False), (["--tune-lr"], None, True), ([], None, False)])
def test_a_sweeps_learning_rate_is_given_or_searched(given: list[str], lr, tune: bool) -> None:
    from sb3_flocking.cli.commands import sweep_settings
    from sb3_flocking.sweep_settings import default_trial

    settings = sweep_settings(build_parser().parse_args(["sweep", *given]))
    assert settings.tune_lr is tune
    assert settings.train.learning_rate == (default_trial().learning_rate if lr is None else lr)


@pytest.mark.parametrize("signum", [2, 15])
def test_a_demo_stopped_while_training_ends_as_its_signal_and_says_how_to_go_on(
        signum: int, tmp_path: Path, capsys, monkeypatch) -> None:
    """Its checkpoint is said, and the demo command that continues it (with the options given
    that are not the defaults)."""
    import signal

    out = tmp_path / "demo"
    _stand_in_training(monkeypatch, signum=signum, steps=40)
    rc, out_text, err = run_cli(["demo", "--out", str(out), "--steps", "100", "--seed", "3",
                                 "--no-progress"], capsys)
    assert rc == 128 + signum
    name = signal.Signals(signum).name
    assert (f"demo: interrupted ({name}) at step 40 of 100; checkpoint written to "
            f"{out}/checkpoints/step_40.zip; continue the demo with: ") in err
    assert err.rstrip().endswith(f"demo --out {out} --steps 100 --seed 3")
    assert out_text == ""


@pytest.mark.parametrize("steps, episode_steps, starts, every", [
    (100, 20, 20, 25), (30, 20, 15, 7), (3, 20, 1, 1)])
def test_a_demo_learns_after_an_episode_or_halfway(steps: int, episode_steps: int, starts: int,
                                                   every: int, tmp_path: Path, capsys,
                                                   monkeypatch) -> None:
    """A demo learns after its first training episode, or halfway through a demo shorter than
    two, and is judged on validation swarms four times (at least every step)."""
    seen = _stand_in_training(monkeypatch)
    run_cli(["demo", "--out", str(tmp_path / "d"), "--steps", str(steps), "--episode-steps",
             str(episode_steps), "--no-progress"], capsys)
    (config,) = seen
    assert (config.total_steps, config.episode_steps) == (steps, episode_steps)
    assert (config.learning_starts, config.select_every, config.checkpoint_every) == (
        starts, every, 0)


def test_a_train_stopped_before_its_handlers_names_the_newest_checkpoint(
        tmp_path: Path, capsys, monkeypatch) -> None:
    """A Ctrl-C that reaches ``train`` before the run's own handler (or a second one) ends it
    with 130, naming the newest of the run's checkpoints and the command that continues."""
    run = tmp_path / "r"
    for step in (10, 20, 30):
        (run / "checkpoints" / f"step-{step:012d}").mkdir(parents=True)
        (run / "checkpoints" / f"step-{step:012d}" / "model.zip").write_bytes(b"")
    _stand_in_training(monkeypatch, KeyboardInterrupt())
    rc, _, err = run_cli(["train", "--out", str(run), "--steps", "40"], capsys)
    assert rc == 130
    assert (f"sb3-flocking train: interrupted at once; the newest checkpoint is "
            f"{run / 'checkpoints' / 'step-000000000030'}; continue with: ") in err
    assert err.rstrip().endswith(f"train --resume {run}")


def test_by_rewards_texts_add_only_their_own_part() -> None:
    """The noise sigma's default names the other noises' scale; no other default does."""
    from sb3_flocking.recipes import BY_REWARD
    from sb3_flocking.settings import TRAIN

    assert opts.by_reward("noise_sigma").endswith(
        f", {opts.num(TRAIN.noise_sigma)} with another --noise")
    for name in sorted(set(BY_REWARD) - {"noise_sigma"}):
        assert "another --noise" not in opts.by_reward(name), name


def test_the_train_command_of_a_run_names_the_runs_own_id(tmp_path: Path) -> None:
    """A run of AESFlock100-v1 is repeated by ``--env AESFlock100-v1``, not by another id
    that options turn into the same task (``--env AESFlock-v1 --robots 100``)."""
    import shlex

    from sb3_flocking.envs.registry import V1_IDS
    from sb3_flocking.train_config import TrainConfig

    for env_id in V1_IDS:
        words = shlex.split(opts.train_command(TrainConfig.for_env(env_id), "sb3-flocking",
                                               str(tmp_path)))
        assert words[:4] == ["sb3-flocking", "train", "--env", env_id], words[:4]
