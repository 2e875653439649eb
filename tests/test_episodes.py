"""One episode record and one summary (sb3_flocking/envs/episodes.py), for every runner.

The committed results are the reference: their episodes read back and summarised again must
give the very numbers (and JSON layout) that were written.
"""

import importlib.util
import json
import math
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from sb3_flocking import baselines as bl
from sb3_flocking.envs import MID_GAINS, FlockConfig
from sb3_flocking.envs.batch_rollout import run_constant_gains
from sb3_flocking.envs.episodes import EpisodeResult, json_safe, summarise

ROOT = Path(__file__).resolve().parents[1]
FLOCKING = ROOT / "results" / "flocking"


def load(path: Path):
    if str(path.parent) not in sys.path:  # as a script has it: its siblings import
        sys.path.append(str(path.parent))
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[path.stem] = module
    spec.loader.exec_module(module)
    return module


def ep(ttf: int, ret: float = 1.0, seed: int = 0) -> EpisodeResult:
    return EpisodeResult(seed=seed, episode_return=ret, length=50, final_global_force=0.1,
                         final_alignment=0.5, final_polarisation=0.9, time_to_flock=ttf)


def test_summary_time_to_flock_is_over_the_flocked_episodes():
    s = summarise([ep(100, 1.0), ep(-1, 2.0), ep(300, 6.0)])
    assert s["time_to_flock"] == {"mean": 200.0, "std": 100.0}
    assert s["flocked"]["mean"] == pytest.approx(2 / 3)
    assert s["return"]["mean"] == 3.0
    never = json_safe(summarise([ep(-1), ep(-1)]))
    assert never["time_to_flock"] == {"mean": None, "std": None} and never["flocked"]["mean"] == 0.0


def test_the_episode_dict_round_trips():
    from dataclasses import replace

    shape = [replace(ep(120), time_to_flock_shape=t) for t in (130, 2.5, -1)]
    for e in (ep(120, -3.5, seed=7), ep(-1, 2.0, seed=8), *shape):
        d = e.to_dict()
        assert EpisodeResult.from_dict(json.loads(json.dumps(d))) == e
    assert shape[2].flocked_shape is False and shape[2].to_dict()["flocked_shape"] is False
    assert ep(-1).to_dict()["time_to_flock"] is None and ep(-1).to_dict()["flocked"] is False


def test_a_bad_episode_dict_says_what_is_wrong():
    d = ep(5).to_dict()
    with pytest.raises(ValueError, match=r"this one lacks \['return'\]"):
        EpisodeResult.from_dict({k: v for k, v in d.items() if k != "return"})
    with pytest.raises(ValueError, match="time_to_flock=5 cannot have flocked=False"):
        EpisodeResult.from_dict(dict(d, flocked=False))


@pytest.mark.skipif(not FLOCKING.is_dir(), reason="needs the committed results")
def test_committed_evaluations_read_back_to_the_same_json():
    """``sb3-flocking evaluate --json`` files: episodes and summaries, to the bit and in order
    (older files wrote "never" as -1 per episode; it reads as never and writes as None)."""
    for path in sorted(FLOCKING.glob("*/evaluation.json")):
        data = json.loads(path.read_text())
        for side in ("policy", "baseline"):
            episodes = [EpisodeResult.from_dict(d) for d in data["episodes"][side]]
            written = [dict(d, time_to_flock=None) if d["time_to_flock"] == -1 else d
                       for d in data["episodes"][side]]
            assert json.dumps([e.to_dict() for e in episodes]) == json.dumps(written), path
            assert json.dumps(json_safe(summarise(episodes))) == json.dumps(data[side]), path


def test_rollout_rows_are_records_of_their_seeds():
    seeds = [3, 11, 12]
    gains = np.array([MID_GAINS, [2.0, 0.5, 0.07]])
    r = run_constant_gains(FlockConfig(n_robots=9), gains, seeds, 60)
    episodes = r.episodes()
    assert [e.seed for e in episodes] == seeds * 2
    for (g, s), e in zip(np.ndindex(2, 3), episodes):
        assert e.episode_return == r.episode_return[g, s] and e.length == r.length[g, s]
        assert e.time_to_flock == r.time_to_flock[g, s]
        assert e.final_polarisation == r.final_polarisation[g, s]
    ret, r = bl.evaluate_gains(FlockConfig(n_robots=9), gains, seeds, w_action=2.0, episode_steps=60)
    assert [e.episode_return for e in r.episodes(returns=ret)] == ret.ravel().tolist()
    with pytest.raises(ValueError, match=r"returns must have the results' shape \(2, 3\)"):
        r.episodes(returns=ret[0])


def test_a_rollout_row_is_the_evaluation_runners_episode():
    """Computed two ways: the batched core's constant gains and ``evaluate``'s runner (the
    VecEnv, action term included) give the same records."""
    from sb3_flocking.evaluation import baseline_episodes, constant_gains
    from sb3_flocking.modelspec import FlockModelSpec

    config = FlockConfig(n_robots=9, action_mode="individual")
    spec = FlockModelSpec(config=config, action_weight=1.5)
    gains = constant_gains(spec)
    seeds = [5, 6]
    runner = baseline_episodes(spec, seeds, 50)
    triple = gains[:3].astype(np.float64)[None]  # the same float32 triple for every robot
    ret, r = bl.evaluate_gains(spec.config, triple, seeds, w_action=1.5, episode_steps=50)
    batched = r.episodes(returns=ret)
    for a, b in zip(runner, batched):
        assert a.episode_return == pytest.approx(b.episode_return, rel=1e-6)  # float32 rewards
        assert (a.seed, a.length, a.time_to_flock) == (b.seed, b.length, b.time_to_flock)
        assert a.final_polarisation == pytest.approx(b.final_polarisation, abs=1e-12)


@pytest.mark.skipif(not (ROOT / "results" / "table.json").is_file(), reason="committed results")
def test_reproduce_rows_from_the_committed_caches():
    """examples/reproduce.py's DDPG rows, summarised from the committed per-run caches, are
    the committed table's to the bit; its table says how many seeds it used."""
    reproduce = load(ROOT / "examples" / "reproduce.py")
    results = ROOT / "results"
    table = {(r["robots"], r["policy"]): r for r in json.loads((results / "table.json").read_text())}
    case = reproduce.PAPER_CASES[1]  # N=25 individual: stopped early, some episodes flock
    runs = [json.loads((reproduce.run_dir(results, case, s) / "evaluation.json").read_text())
            for s in reproduce.FULL.seeds]
    row = reproduce.summary([e for d in runs for e in reproduce.cached_episodes(d)])
    want = table[(25, "DDPG, individual (3 runs, stopped at 20,000 steps)")]
    assert row == {k: want[k] for k in row}
    assert row["time_to_flock"] is not None and 0 < row["flocked_fraction"] < 1
    text = reproduce.format_table({(25, "x"): dict(row, env_steps=1)}, n_seeds=2)
    assert "(2 held-out seeds each;" in text


@pytest.mark.skipif(not (FLOCKING / "table.json").is_file(), reason="committed results")
def test_flocking_results_agent_rows_from_the_committed_evaluations():
    flocking = load(ROOT / "examples" / "flocking_results.py")
    table = json.loads((FLOCKING / "table.json").read_text())
    for mode in ("collective", "individual"):
        episodes, names = flocking.agent_rows(FLOCKING, 25, mode)
        row = dict(flocking.summary(episodes), env_steps=100_000, runs=names)
        committed = table["25"][f"DDPG, {mode} ({len(names)} runs)"]
        assert row == {k: committed[k] for k in row}  # the table adds the law's time ratio


def test_bench_vec_evaluates_with_the_shared_runner():
    """benchmarks/bench_vec.py's held-out check against an explicit AESFlockVecEnv loop."""
    from sb3_flocking import paper_ddpg
    from sb3_flocking.envs.vec_env import AESFlockVecEnv

    bench = load(ROOT / "benchmarks" / "bench_vec.py")
    model = paper_ddpg("AESFlock-v0", seed=0, learning_starts=10, buffer_size=100, verbose=0)
    seeds, steps = [10, 11], 30
    flocked, ttf, mean_return = bench.evaluate(model, seeds, steps)
    venv = AESFlockVecEnv(2, max_episode_steps=steps, **model.env_config)
    venv.seed(seeds[0])
    obs, total, last = venv.reset(), np.zeros(2), None
    for _ in range(steps):
        obs, reward, _, last = venv.step(model.predict(obs, deterministic=True)[0])
        total += reward
    assert ttf == [i["time_to_flock"] for i in last] and flocked == all(t >= 0 for t in ttf)
    assert mean_return == float(total.mean()) and math.isfinite(mean_return)


def test_the_wilson_interval_of_the_flocked_fraction():
    from sb3_flocking.envs.episodes import flocked_interval, wilson_interval

    lo, hi = wilson_interval(13, 20)  # the textbook value: 0.65 of 20 -> [0.433, 0.819]
    assert (round(lo, 3), round(hi, 3)) == (0.433, 0.819)
    assert wilson_interval(0, 20)[0] == 0.0 and wilson_interval(20, 20)[1] == 1.0
    assert wilson_interval(0, 20)[1] == pytest.approx(0.1611, abs=1e-4)
    # one success and one failure of 100: the formula's own bounds, not the clamps to 0 and 1
    assert wilson_interval(1, 100) == pytest.approx((0.00177, 0.05449), abs=1e-5)
    assert wilson_interval(99, 100) == pytest.approx((0.94551, 0.99823), abs=1e-5)
    assert flocked_interval([ep(100), ep(-1)]) == wilson_interval(1, 2)
    with pytest.raises(ValueError, match="successes=3, n=2"):
        wilson_interval(3, 2)
    with pytest.raises(ValueError, match="at least one episode"):
        flocked_interval([])


def test_the_batch_loop_freezes_each_episode_at_its_end():
    """run_batch, the loop of both batched runners: an episode that ended keeps its return,
    length and last values while the others run on; the loop stops when all have ended."""
    from sb3_flocking.envs.episodes import run_batch

    seen = []

    def step(t, running):
        seen.append(running.copy())
        rewards = np.array([1.0, 2.0, 3.0]) * (t + 1)
        dones = np.array([t == 1, t == 3, False])
        return rewards, dones, {"t": np.full(3, t)}

    out = run_batch(step, 3, 4)
    assert out.returns.tolist() == [1 + 2, 2 * (1 + 2 + 3 + 4), 3 * (1 + 2 + 3 + 4)]
    assert out.length.tolist() == [2, 4, 4] and out.last["t"].tolist() == [1, 3, 3]
    assert [r.tolist() for r in seen] == [[True] * 3, [True] * 3, [False, True, True],
                                          [False, True, True]]
    early = run_batch(lambda t, r: (np.ones(2), np.ones(2, bool), {}), 2, 10)
    assert early.length.tolist() == [1, 1]


def test_spearman_ranks_ties_by_their_mean_and_says_nan_for_a_constant():
    from sb3_flocking.envs.episodes import spearman

    assert spearman([1, 2, 3, 4], [10, 20, 30, 40]) == pytest.approx(1.0)
    assert spearman([1, 2, 3, 4], [4, 3, 2, 1]) == pytest.approx(-1.0)
    assert spearman([1, 2, 3], [1, 100, 1000]) == pytest.approx(1.0)  # ranks, not values
    # ties: ranks (0, 1.5, 1.5, 3) against (0, 1, 2, 3): Pearson's of those
    assert spearman([1, 2, 2, 3], [1, 2, 3, 4]) == pytest.approx(
        np.corrcoef([0, 1.5, 1.5, 3], [0, 1, 2, 3])[0, 1])
    assert spearman([1, 2], [2, 1]) == pytest.approx(-1.0)  # two values are a ranking
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # said, not left to numpy's division by zero
        assert math.isnan(spearman([5, 5, 5], [1, 2, 3]))
        assert math.isnan(spearman([1, 2, 3], [5, 5, 5]))
    with pytest.raises(ValueError, match="two samples of one length >= 2, got 3 and 2"):
        spearman([1, 2, 3], [1, 2])


def test_a_span_of_time_is_named_in_the_singular_for_one():
    from sb3_flocking.envs.episodes import time_units

    assert time_units(1) == "1 time unit" and time_units(1.0) == "1 time unit"
    assert time_units(10) == "10 time units" and time_units(2.5) == "2.5 time units"
