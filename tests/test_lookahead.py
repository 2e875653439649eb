"""The lookahead controller (sb3_flocking.envs.lookahead): it plays the candidate whose
branches score best, on the noise draws that every candidate shares, and nothing else."""

import numpy as np
import pytest

from sb3_flocking import FlockConfig
from sb3_flocking.envs.batch_rollout import seeded_batch
from sb3_flocking.envs.core import SwarmBatch
from sb3_flocking.envs.lookahead import BRANCH_STREAM, Lookahead
from sb3_flocking.envs.registry import ENV_KWARGS

CONFIG = FlockConfig(**{**ENV_KWARGS["AESFlock-v1"], "n_robots": 16})
BASE = (2.0, 3.0, 0.028)


def _swarms(seeds):
    return seeded_batch(CONFIG, seeds, track_shape=True)[0]


def test_it_plays_the_candidate_with_the_best_branches() -> None:
    seeds = [3, 4]
    real = _swarms(seeds)
    controller = Lookahead(base=BASE, candidates=((2.0, 3.0, 0.0), (2.0, 3.0, 0.07),
                                                  (0.0, 0.0, 0.0)), horizon=5, samples=2)
    assert len(controller.candidates) == 4  # the base gains are always one
    chosen = controller.choose(real, np.arange(2), 0, seeds)
    # The same branches by hand, one candidate at a time.
    for i, s in enumerate(seeds):
        scores = []
        for c in controller.candidates:
            branch = SwarmBatch(CONFIG, n_swarms=2, track_shape=True)
            z, h = real.z.reshape(2, -1)[i], real.headings.reshape(2, -1)[i]
            branch.load_states(np.tile(z, 2), np.tile(h, 2))
            rngs = [np.random.default_rng((s, 0, m, BRANCH_STREAM)) for m in range(2)]
            total = np.zeros(2)
            for d in range(5):
                g = np.tile(c if d < 2 else BASE, (2, 1))
                total += branch.step(branch.robot_gains(g), rngs).reward
            scores.append(total.mean())
        assert chosen[i].tolist() == list(controller.candidates[int(np.argmax(scores))])
    # Springs and turning off never order a random sheet: never the choice.
    assert not (chosen == 0.0).all(axis=1).any()


def test_a_run_is_reproducible_and_holds_its_choices() -> None:
    controller = Lookahead(base=BASE, candidates=((2.0, 3.0, 0.014), (2.0, 3.0, 0.056)),
                           horizon=3, samples=2)
    runs = [controller.rollout(CONFIG, [5, 6], 6, window=(0, 4)) for _ in range(2)]
    assert np.array_equal(runs[0].gains, runs[1].gains)
    assert np.array_equal(runs[0].time_to_flock, runs[1].time_to_flock)
    gains = runs[0].gains
    assert np.array_equal(gains[:, 0], gains[:, 1]) and np.array_equal(gains[:, 2], gains[:, 3])
    assert (gains[:, 4:] == BASE).all()  # outside the window: the base gains


def test_record_sees_each_choice_before_it_is_played() -> None:
    controller = Lookahead(base=BASE, candidates=((2.0, 3.0, 0.014), (2.0, 3.0, 0.056)),
                           horizon=3, samples=2)
    seen = []

    def record(t, batch, swarms, scores):
        assert batch.n_swarms == 2 and scores.shape == (len(swarms), 3)
        # The batch as it stands at decision t: its scores are those the controller plays.
        assert np.array_equal(scores, controller.scores(batch, swarms, t, [5, 6]))
        seen.append((t, swarms.copy(), controller.candidates, scores.argmax(axis=1)))

    run = controller.rollout(CONFIG, [5, 6], 6, window=(0, 4), record=record)
    assert [t for t, *_ in seen] == [0, 2]  # the window's choices, none outside it
    for t, swarms, cands, best in seen:
        assert run.gains[swarms, t].tolist() == [list(cands[i]) for i in best]
    # Recording changes nothing.
    plain = controller.rollout(CONFIG, [5, 6], 6, window=(0, 4))
    assert np.array_equal(plain.gains, run.gains)


def test_with_the_base_alone_it_is_the_constant_gains() -> None:
    from sb3_flocking.envs.batch_rollout import run_constant_gains

    run = Lookahead(base=BASE, candidates=(BASE,), horizon=2, samples=1).rollout(
        CONFIG, [7, 8], 40)
    const = run_constant_gains(CONFIG, np.array([BASE]), [7, 8], 40)
    assert run.time_to_flock.tolist() == const.time_to_flock[0].tolist()


@pytest.mark.parametrize("kwargs, match", [
    (dict(base=(2.0, 3.0, 0.5)), r"base must be \(k, beta, alpha\) triples inside the action box"),
    (dict(candidates=((1.0, 1.0),)), r"candidates must be \(k, beta, alpha\) triples"),
    (dict(hold=0), r"hold must be an int >= 1, got 0"),
    (dict(samples=2.5), r"samples must be an int, got 2.5"),
    (dict(horizon=1), r"horizon must be an int >= hold \(2\), got 1"),
])
def test_bad_settings_name_the_parameter(kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        Lookahead(**{"base": BASE, **kwargs})


def test_a_window_must_start_on_a_choice() -> None:
    with pytest.raises(ValueError, match=r"window must be \(lo, hi\) .* multiple of hold \(2\)"):
        Lookahead(base=BASE).rollout(CONFIG, [0], 10, window=(1, 5))
    # The episode's length is named, not taken for a bad window (0) or a TypeError (2.5).
    for steps, said in ((0, "episode_steps must be an int >= 1, got 0"),
                        (2.5, "episode_steps must be an int, got 2.5")):
        with pytest.raises(ValueError, match=said):
            Lookahead(base=BASE).rollout(CONFIG, [0], steps)


def test_a_rigidly_turned_swarm_scores_as_the_swarm() -> None:
    # The model, the criterion and the reward have no preferred direction: a swarm turned
    # as a whole about its centre (positions and headings alike) is the same swarm, and the
    # lookahead scores it the same, to rounding (docs/v1_agents.md, the sensitivity table's
    # control). Turning the headings alone is another swarm.
    seeds = [7, 8]
    real = _swarms(seeds)
    controller = Lookahead(base=BASE, candidates=((2.0, 3.0, 0.014), (1.0, 1.5, 0.056)),
                           horizon=4, samples=2)
    z, h = real.z.reshape(2, -1), real.headings.reshape(2, -1)
    c = z.mean(axis=1, keepdims=True)

    def scores(z, h):
        b = SwarmBatch(CONFIG, n_swarms=2, track_shape=True)
        b.load_states(z.ravel(), np.angle(np.exp(1j * h)).ravel())
        return controller.scores(b, np.arange(2), 0, seeds)

    original = scores(z, h)
    turned = scores(c + (z - c) * np.exp(0.7j), h + 0.7)
    np.testing.assert_allclose(turned, original, rtol=1e-9)
    headings_only = scores(z, h + 0.7)
    assert not np.allclose(headings_only, original, rtol=1e-3)


def test_a_candidate_is_held_hold_decisions_then_the_base_and_later_ones_discounted() -> None:
    """Each branch plays its candidate ``hold`` decisions, then the base gains; decision d's
    reward is weighted by ``discount ** d`` (1 unless given)."""
    real, seeds = _swarms([8]), [8]
    other = (1.0, 1.5, 0.07)

    def score(base, hold, horizon, of, **kwargs):
        la = Lookahead(base=base, candidates=(other,), hold=hold, horizon=horizon, samples=2)
        return la.scores(real, np.arange(1), 0, seeds, **kwargs)[0, la.candidates.index(of)]

    then_base = score(BASE, 1, 2, other)  # other, then BASE
    held = score(BASE, 2, 2, other)  # other twice
    assert held == score(other, 1, 2, other) and then_base != held
    assert score(BASE, 1, 3, other) == score(BASE, 1, 3, other, discount=1.0)
    # By hand: two noise draws of the branch, rewards weighted 1 and 0.5.
    branch = SwarmBatch(CONFIG, n_swarms=2, track_shape=True)
    branch.load_states(np.tile(real.z, 2), np.tile(real.headings, 2))
    rngs = [np.random.default_rng((8, 0, m, BRANCH_STREAM)) for m in range(2)]
    total = sum(w * branch.step(branch.robot_gains(np.tile(g, (2, 1))), rngs).reward
                for w, g in ((1.0, other), (0.5, BASE)))
    assert score(BASE, 1, 2, other, discount=0.5) == pytest.approx(total.mean(), rel=1e-12)
    # With discount 0 only the first decision counts: the horizon beyond it does not.
    assert score(BASE, 1, 3, other, discount=0.0) == score(BASE, 1, 1, other)
    assert score(BASE, 1, 3, other, discount=0.0) != score(BASE, 1, 3, other)


def test_progress_is_told_every_ten_decisions_and_records_are_frozen() -> None:
    told = []
    run = Lookahead(base=BASE, candidates=(BASE,), horizon=2, samples=1).rollout(
        CONFIG, [1, 2], 25, progress=lambda done, flocked: told.append((done, flocked)))
    assert [done for done, _ in told] == [10, 20]
    assert all(0 <= flocked <= 2 for _, flocked in told)
    with pytest.raises(AttributeError):
        run.gains = None
    with pytest.raises(AttributeError):
        Lookahead(base=BASE).hold = 3
    with pytest.raises(ValueError, match=r"window must be \(lo, hi\) with 0 <= lo < hi"):
        Lookahead(base=BASE).rollout(CONFIG, [0], 10, window=(2, 2))
