"""The v1 task: the triangular lattice, the integrators, the decision interval and the shape
criterion (a flock passes it, a collapsed or folded sheet fails it)."""

from __future__ import annotations

import math
import re
from dataclasses import replace
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import sb3_flocking  # noqa: F401  (registers the ids)
from sb3_flocking import AESFlockEnv, AESFlockVecEnv, FlockConfig, integrators, physics, sheet
from sb3_flocking.criterion import CRITERION, Order
from sb3_flocking.envs.actions import ACTION_HIGH, MID_GAINS
from sb3_flocking.envs.batch_rollout import run_constant_gains
from sb3_flocking.envs.core import SwarmBatch
from sb3_flocking.envs.registry import (ENV_KWARGS, EPISODE_STEPS, V1_EPISODE_TIME, V1_IDS,
                                        V1_PHYSICS, env_kwargs)

V1 = dict(V1_PHYSICS, reward="flocking")

ROOT = Path(__file__).resolve().parents[1]


def v1_env(**kw) -> AESFlockEnv:
    return AESFlockEnv(**{**V1, **kw})


def rest_state(env: AESFlockEnv, heading: float = 0.3) -> dict:
    """The lattice at rest, every robot heading the same way."""
    swarm = env.unwrapped._swarm
    return {"positions": swarm._base.copy(), "headings": np.full(env.unwrapped.config.n_robots, heading)}


# ------------------------------------------------------------------ the triangular lattice


def test_triangular_lattice_links_six_nearest_neighbours_at_rest_length():
    rows = cols = 6
    pos = sheet.triangular_positions(rows, cols, 0.2)
    links, rest = sheet.triangular_links(rows, cols, 0.2)
    d = np.linalg.norm(pos[links[:, 0]] - pos[links[:, 1]], axis=1)
    np.testing.assert_allclose(d, 0.2, rtol=1e-12)
    np.testing.assert_array_equal(rest, 0.2)
    degree = np.bincount(links.ravel(), minlength=rows * cols).reshape(rows, cols)
    assert (degree[1:-1, 1:-1] == 6).all()
    # every pair closer than 1.01 spacings is a link, and no other
    i, j = np.triu_indices(rows * cols, 1)
    close = np.linalg.norm(pos[i] - pos[j], axis=1) < 0.202
    assert set(zip(i[close], j[close])) == set(map(tuple, links.tolist()))



def _triangular_topology(rows: int, cols: int) -> physics.Topology:
    return physics.Topology.stack([sheet.triangular_links(rows, cols, 0.2)], rows * cols)


def test_link_gains_keep_newtons_third_law_for_any_per_robot_k() -> None:
    """v1's ``spring_gain="link"``: each link pulls both ends with the mean of their k, so
    the springs' forces sum to zero and exert no torque on the sheet, whatever k each robot
    has (with each robot's own k on its springs, v0's eq. 3, they do not)."""
    rng = np.random.default_rng(5)
    rows = cols = 6
    topology = _triangular_topology(rows, cols)
    for _ in range(10):
        z = physics.to_complex(sheet.triangular_positions(rows, cols, 0.2)
                               + rng.normal(0, 0.05, (rows * cols, 2)))
        k = rng.uniform(0, 2, rows * cols)
        f, _ = integrators.spring_forces(z, topology, k, integrators.link_gains(k, topology))
        torque = (z.conj() * f).imag.sum()  # sum of r_i x f_i
        assert abs(f.sum()) < 1e-12 and abs(torque) < 1e-12
        own, _ = integrators.spring_forces(z, topology, k, None)  # v0's per-robot k
        assert abs(own.sum()) > 1e-3


@pytest.mark.parametrize("neighbours", ["triangular", "radius"])
def test_a_rigidly_moved_sheet_at_rest_feels_no_force(neighbours: str) -> None:
    """Rotated by any angle and translated, a sheet at rest length has no spring force and
    keeps its shape metrics at 1 (the triangular lattice, and the radius links it makes)."""
    rows, cols, spacing = 5, 5, 0.2
    rest = sheet.triangular_positions(rows, cols, spacing)
    links = (sheet.triangular_links(rows, cols, spacing) if neighbours == "triangular"
             else physics.radius_links(rest, 1.01 * spacing))
    topology = physics.Topology.stack([links], rows * cols)
    shape = sheet.SheetShape(physics.to_complex(rest), "triangular", rows, cols, spacing)
    for angle in (0.3, 2.0, -2.7):
        z = physics.to_complex(rest) * np.exp(1j * angle) + (3.0 - 1.5j)
        springs = physics.springs(z, topology)
        assert np.abs(springs.unit_forces).max() < 1e-12
        np.testing.assert_allclose(np.ravel(shape.metrics(z, 1)), 1.0, rtol=1e-9)


def test_a_mirrored_sheet_is_turned_over_and_a_squeezed_one_too_close() -> None:
    """The shape metrics on real geometry: the mirror image of the sheet (every robot at rest
    length) has area -1 and its cells -1; squeezed to 0.45 of its spacing its robots stand
    closer than half a spacing, and at 0.6 the area terms refuse it (0.36 of rest)."""
    rows, cols, spacing = 4, 6, 0.2
    rest = physics.to_complex(sheet.triangular_positions(rows, cols, spacing))
    shape = sheet.SheetShape(rest, "triangular", rows, cols, spacing)
    area, cell, nearest = (float(v[0]) for v in shape.metrics(rest.conj(), 1))
    assert area == pytest.approx(-1.0) and cell == pytest.approx(-1.0)
    assert nearest == pytest.approx(1.0)
    for squeeze, too_close in ((0.45, True), (0.6, False)):
        area, cell, nearest = (float(v[0]) for v in shape.metrics(rest * squeeze, 1))
        assert nearest == pytest.approx(squeeze)
        assert (nearest < CRITERION.nearest) == too_close
        assert area == pytest.approx(squeeze ** 2) and cell == pytest.approx(squeeze ** 2)
        assert area < CRITERION.sheet_area and cell < CRITERION.cell_area

def test_robot_keeps_its_grid_spot_on_the_triangular_lattice():
    pos = sheet.triangular_positions(3, 4, 1.0)
    # robot i is at row i // cols, column i % cols: odd rows shifted half a spacing
    np.testing.assert_allclose(pos[5], [1.5, math.sqrt(3) / 2])
    np.testing.assert_allclose(pos[8], [0.0, math.sqrt(3)])


@pytest.mark.parametrize("rows, cols", [(4, 5), (2, 3), (3, 2), (2, 2)])
@pytest.mark.parametrize("layout", ["square", "triangular"])
def test_cells_are_counter_clockwise_and_tile_the_ring(layout, rows, cols):
    pos = (sheet.triangular_positions(rows, cols, 0.2) if layout == "triangular"
           else physics.lattice_positions(rows, cols, 0.2))
    z = physics.to_complex(pos)
    cells = sheet.triangle_cells(rows, cols, layout)
    areas = sheet.signed_triangle_areas(z, cells)
    assert (areas > 0).all()
    # the unit triangles tile the polygon inside the outer ring
    assert areas.sum() == pytest.approx(float(sheet.ring_area(z, sheet.outer_ring(rows, cols))))


def test_outer_ring_runs_counter_clockwise_round_the_edge():
    assert sheet.outer_ring(2, 3).tolist() == [0, 1, 2, 5, 4, 3]
    assert sheet.outer_ring(3, 3).tolist() == [0, 1, 2, 5, 8, 7, 6, 3]
    assert sheet.outer_ring(1, 4).tolist() == [0, 1, 2, 3]  # a chain is its own ring


@pytest.mark.parametrize("rows, cols", [(1, 1), (1, 2), (1, 5), (5, 1)])
def test_a_single_row_or_column_is_a_chain_with_unit_shape(rows, cols):
    """No unit triangles and no area inside its ring: the shape metrics that need them are 1
    (met), the nearest neighbour is a spacing."""
    links, rest = sheet.triangular_links(rows, cols, 0.2)
    n = rows * cols
    assert links.tolist() == [[i, i + 1] for i in range(n - 1)] and np.all(rest == 0.2)
    assert sheet.triangle_cells(rows, cols, "triangular").shape == (0, 3)
    assert sheet.triangle_cells(rows, cols, "square").shape == (0, 3)
    z = physics.to_complex(physics.lattice_positions(rows, cols, 0.2))
    area, cell, nearest = sheet.SheetShape(z, "square", rows, cols, 0.2).metrics(z, 1)
    assert area[0] == 1.0 and cell[0] == 1.0
    if n > 1:
        assert nearest[0] == pytest.approx(1.0)


# ------------------------------------------------------------------ the criterion


def order_of(env: AESFlockEnv, info: dict) -> Order:
    return Order(*(np.array([info[k]]) for k in (
        "polarisation", "mean_strain", "sheet_area", "min_cell_area", "nearest_neighbour",
        "speed")))


def step_from(env: AESFlockEnv, positions, headings, gains=(0.0, 0.0, 0.0)):
    env.reset(seed=0, options={"positions": positions, "headings": headings})
    return env.step(np.asarray(gains, np.float32))


def test_rigidly_translating_lattice_is_flocked():
    env = v1_env(d_theta=0.0)
    state = rest_state(env)
    # springs at rest: no force, so the gains do nothing and the sheet translates at v0
    for t in range(EPISODE_STEPS["AESFlock-v1"]):
        _, _, _, _, info = step_from(env, **state) if t == 0 else env.step(
            np.asarray(MID_GAINS, np.float32))
        assert info["flocked"] and info["flocked_shape"]
        if info["time_to_flock"] >= 0:
            break
    c = env.config
    assert info["time_to_flock"] == c.time_per_step  # flocked from the first decision
    assert info["time"] == pytest.approx(c.flock_hold)  # known once it held for flock_hold
    assert info["speed"] == pytest.approx(1.0)
    assert info["sheet_area"] == pytest.approx(1.0)
    assert info["nearest_neighbour"] == pytest.approx(1.0)


def test_a_sheet_that_stays_put_has_no_speed():
    """Robots heading evenly round the circle, springs off: each flies straight at v0 and the
    centroid stays where it is (speed 0, the speed condition fails), where the same sheet all
    heading one way moves at v0 (speed 1)."""
    env = v1_env(d_theta=0.0)
    state = rest_state(env)
    n = env.config.n_robots
    _, _, _, _, info = step_from(env, state["positions"], 2 * np.pi * np.arange(n) / n)
    assert info["speed"] == pytest.approx(0.0, abs=1e-9)
    _, _, _, _, info = step_from(env, state["positions"], np.zeros(n))
    assert info["speed"] == pytest.approx(1.0)


def test_collapsed_sheet_is_not_flocked():
    env = v1_env(d_theta=0.0)
    n = env.config.n_robots
    rng = np.random.default_rng(1)
    # every robot within 0.01 spacings of one point, all aligned and moving at v0
    pile = 0.002 * rng.normal(size=(n, 2))
    _, _, _, _, info = step_from(env, pile, np.zeros(n))
    assert info["polarisation"] == pytest.approx(1.0)
    assert not info["flocked"] and not info["flocked_shape"]
    assert info["nearest_neighbour"] < 0.5 and info["sheet_area"] < 0.8
    # the v0 criterion (polarisation and strain) cannot see it when the strain is small
    order = order_of(env, info)
    assert not CRITERION.flocked(order, shape=True)


def test_folded_lattice4_sheet_passes_v0_and_fails_v1():
    """A square sheet sheared flat: every lattice4 spring at rest length, the cells folded."""
    rows = cols = 5
    s = 0.2
    r, c = np.divmod(np.arange(25), cols)
    shear = math.radians(85)  # cells flattened to rhombi of 5 % of their area
    pos = np.stack((c * s + r * s * math.sin(shear), r * s * math.cos(shear)), axis=1)
    v0_env = AESFlockEnv(d_theta=0.0, track_shape=True)  # lattice4 and the order criterion
    _, _, _, _, info0 = step_from(v0_env, pos, np.zeros(25))
    assert info0["mean_strain"] < 1e-3 and info0["polarisation"] == pytest.approx(1.0)
    assert info0["flocked"]  # what v0 counted as a flock
    assert not info0["flocked_shape"]
    swarm = v0_env.unwrapped._swarm
    area, cell, nearest = swarm.shape.metrics(swarm.z, 1)
    assert cell[0] < 0.5 and area[0] < 0.8 and nearest[0] < 0.5  # folded: far rows meet
    assert "FLOCKED" not in swarm.caption(0)
    # a v0 env that does not track the shape still captions by it
    plain = AESFlockEnv(d_theta=0.0)
    assert step_from(plain, pos, np.zeros(25))[4]["flocked"]
    assert "FLOCKED" not in plain.unwrapped._swarm.caption(0)


def test_v0_envs_track_the_shape_criterion_only_when_asked():
    plain = gym.make("AESFlock-v0")
    tracked = gym.make("AESFlock-v0", track_shape=True)
    (_, a), (_, b) = plain.reset(seed=4), tracked.reset(seed=4)
    assert "flocked_shape" not in a and b["flocked_shape"] is False
    gains = np.asarray(MID_GAINS, np.float32)
    for _ in range(5):
        oa, ra, *_, ia = plain.step(gains)
        ob, rb, *_, ib = tracked.step(gains)
        assert ra == rb and np.array_equal(oa, ob)  # the same episode
    assert {k: ib[k] for k in ia} == ia and "time_to_flock_shape" in ib
    assert "sheet_area" not in ib  # the shape metrics are v1's info


def test_disordered_swarm_is_not_flocked():
    env = gym.make("AESFlock-v1")
    env.reset(seed=3)
    for _ in range(3):
        *_, info = env.step(np.zeros(3, np.float32))  # springs off: headings stay random
        assert not info["flocked"] and info["polarisation"] < 0.95


def test_criterion_terms():
    ok = Order(*(np.array([v]) for v in (0.99, 0.01, 1.0, 0.9, 0.9, 1.0)))
    assert CRITERION.flocked(ok, shape=True) and CRITERION.progress(ok, True) == 1.0
    for i, bad in enumerate((0.5, 0.2, 0.5, 0.2, 0.2, 0.5)):
        values = list(ok)
        values[i] = np.array([bad])
        assert not CRITERION.flocked(Order(*values), shape=True), Order._fields[i]
        assert CRITERION.progress(Order(*values), True) < 1.0
    # the order criterion reads polarisation and strain only
    folded = ok._replace(sheet_area=np.array([-0.1]))
    assert CRITERION.flocked(folded, shape=False) and not CRITERION.flocked(folded, True)


#: Order's fields, each with the FlockCriterion threshold it is held to and whether it must be
#: at least (+1) or at most (-1) the threshold.
_THRESHOLDS = (("polarisation", "polarisation", 1), ("mean_strain", "strain", -1),
               ("sheet_area", "sheet_area", 1), ("min_cell_area", "cell_area", 1),
               ("nearest_neighbour", "nearest", 1), ("speed", "speed", 1))


def test_each_condition_holds_at_its_threshold_and_fails_an_ulp_beyond():
    at = {field: np.array([getattr(CRITERION, name)]) for field, name, _ in _THRESHOLDS}
    assert CRITERION.flocked(Order(**at), shape=True)[0]
    assert CRITERION.progress(Order(**at), True)[0] == 1.0
    for field, _, sign in _THRESHOLDS:
        worse = dict(at, **{field: np.nextafter(at[field], -sign * np.inf)})
        assert not CRITERION.flocked(Order(**worse), shape=True)[0], field
        assert CRITERION.progress(Order(**worse), True)[0] < 1.0, field


def test_docs_state_the_criterion_the_code_applies():
    """docs/v1.md's table of the six conditions is the criterion: a threshold edited in one
    place and not the other fails here."""
    text = (ROOT / "docs" / "v1.md").read_text()
    for field, name, sign in _THRESHOLDS:
        row = re.search(rf"^\| `{field}` \|.*\| ([≥≤]) ([0-9.]+) \|$", text, re.MULTILINE)
        assert row, f"docs/v1.md has no row for {field}"
        assert row.group(1) == ("≥" if sign > 0 else "≤"), field
        assert float(row.group(2)) == getattr(CRITERION, name), field


def test_the_criterion_cannot_be_changed_in_place():
    with pytest.raises(AttributeError):
        CRITERION.cell_area = 0.1  # type: ignore[misc]


# ------------------------------------------------------------------ time in time units


@pytest.mark.parametrize("dt", [1.0, 0.5, 0.25])
def test_time_to_flock_is_the_same_in_time_units_whatever_the_physics_step(dt):
    env = v1_env(dt=dt, d_theta=0.0, decision_interval=10.0)
    state = rest_state(env)
    _, _, _, _, info = step_from(env, **state)
    while info["time_to_flock"] < 0:
        *_, info = env.step(np.asarray(MID_GAINS, np.float32))
    assert info["time_to_flock"] == 10 and info["time"] == 100


@pytest.mark.parametrize("interval", [5.0, 10.0, 20.0])
def test_the_hold_is_in_time_units(interval):
    env = v1_env(d_theta=0.0, decision_interval=interval)
    _, _, _, _, info = step_from(env, **rest_state(env))
    steps = 1
    while info["time_to_flock"] < 0:
        *_, info = env.step(np.asarray(MID_GAINS, np.float32))
        steps += 1
    assert steps * interval == pytest.approx(env.config.flock_hold)


def test_decision_interval_must_be_whole_physics_steps():
    with pytest.raises(ValueError, match="decision_interval must be a whole number of physics"):
        FlockConfig(dt=0.25, decision_interval=1.1)
    with pytest.raises(ValueError, match="integrator must be one of"):
        FlockConfig(integrator="rk4")
    with pytest.raises(ValueError, match="criterion must be one of"):
        FlockConfig(criterion="loose")
    assert FlockConfig(dt=0.25, decision_interval=10).substeps == 40
    assert FlockConfig().substeps == 1 and FlockConfig().decision_interval is None
    assert replace(FlockConfig(), dt=2.0).time_per_step == 2.0  # None follows dt


# ------------------------------------------------------------------ integrators


def noise_free_run(integrator: str, dt: float, total: float = 4.0) -> np.ndarray:
    cfg = FlockConfig(neighbours="triangular", integrator=integrator, dt=dt, d_theta=0.0,
                      decision_interval=total, reward="flocking")
    batch = SwarmBatch(cfg, 1)
    rng = np.random.default_rng(5)
    batch.reset_swarm(0, rng)
    batch.step(batch.robot_gains(np.asarray([MID_GAINS])), [rng])
    return batch.z.copy()


@pytest.fixture(params=["compiled", "numpy"])
def physics_path(request, monkeypatch):
    """Run a test on the compiled kernel (where numba is there) and on the numpy path."""
    from sb3_flocking import kernels

    if request.param == "numpy":
        monkeypatch.setenv("SB3_FLOCKING_NUMBA", "0")
    kernels._compiled.cache_clear()
    yield request.param
    monkeypatch.delenv("SB3_FLOCKING_NUMBA", raising=False)
    kernels._compiled.cache_clear()


@pytest.mark.parametrize("integrator, order", [("euler", 1), ("semi_implicit", 1), ("heun", 2)])
def test_integrators_converge_at_their_order(integrator, order, physics_path):
    ref = noise_free_run("heun", 1 / 256)
    errs = [np.abs(noise_free_run(integrator, dt) - ref).max() for dt in (1 / 8, 1 / 16)]
    ratio = errs[0] / errs[1]
    assert 2 ** order * 0.7 < ratio < 2 ** order * 1.4, (errs, ratio)


@pytest.mark.parametrize("integrator, dt", [("euler", 1.0), ("semi_implicit", 0.25),
                                          ("heun", 0.25), ("heun", 0.5)])
def test_heading_noise_diffuses_alike_whatever_the_step(integrator, dt, physics_path):
    """With the gains off, a heading only diffuses: its variance after T time units is
    D_theta^2 T for every scheme and step (the noise is scaled by sqrt(dt))."""
    d_theta, total = 0.1, 10.0
    cfg = FlockConfig(neighbours="triangular", n_robots=100, integrator=integrator, dt=dt,
                      d_theta=d_theta, decision_interval=total, reward="flocking")
    batch = SwarmBatch(cfg, 16)
    rngs = [np.random.default_rng(100 + b) for b in range(16)]
    for b, rng in enumerate(rngs):
        batch.reset_swarm(b, rng)
    before = batch.headings.copy()
    batch.step(batch.robot_gains(np.zeros((16, 3))), rngs)
    turned = np.angle(np.exp(1j * (batch.headings - before)))
    assert np.var(turned) == pytest.approx(d_theta ** 2 * total, rel=0.12)
    assert abs(np.mean(turned)) < 4 * d_theta * np.sqrt(total / turned.size)


def test_fused_euler_is_the_papers_step_repeated():
    """Euler at dt with m physics steps per decision is m of the paper's steps (no noise)."""
    one = FlockConfig(d_theta=0.0, dt=0.5)
    four = replace(one, decision_interval=2.0)
    rng_a, rng_b = np.random.default_rng(2), np.random.default_rng(2)
    a, b = SwarmBatch(one, 1), SwarmBatch(four, 1)
    a.reset_swarm(0, rng_a)
    b.reset_swarm(0, rng_b)
    gains = a.robot_gains(np.asarray([MID_GAINS]))
    for _ in range(4):
        a.step(gains, [rng_a])
    b.step(gains, [rng_b])
    np.testing.assert_allclose(b.z, a.z, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.headings, a.headings, rtol=0, atol=1e-12)


def test_advance_rejects_an_unknown_integrator():
    cfg = FlockConfig()
    batch = SwarmBatch(cfg, 1)
    batch.reset_swarm(0, np.random.default_rng(0))
    with pytest.raises(ValueError, match="integrator must be one of"):
        integrators.advance(batch.z, batch.headings, (1.0, 1.0, 0.01), batch.topology,
                            cfg.params, "leapfrog", None, np.zeros((1, 25)))


# ------------------------------------------------------------------ the registered v1 envs


@pytest.mark.parametrize("env_id", V1_IDS)
def test_v1_ids(env_id):
    env = gym.make(env_id)
    c = env.unwrapped.config
    assert c.neighbours == "triangular" and c.criterion == "shape" and c.reward == "flocking"
    assert env.spec.max_episode_steps * c.time_per_step == V1_EPISODE_TIME[c.n_robots]
    n = c.n_robots
    assert env.action_space.shape == ((3,) if "Individual" not in env_id else (3 * n,))
    assert env.action_space.dtype == np.float32


def test_every_corner_of_the_box_is_stable():
    """No corner of the action box blows a v1 swarm up (collective mode; 200 time units)."""
    high = np.asarray(ACTION_HIGH)
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)]) * high
    cfg = FlockConfig(**V1)
    r = run_constant_gains(cfg, corners, [0, 1, 2], episode_steps=20)
    assert not r.diverged.any()
    # a sheet whose springs cannot steer (beta = alpha = 0) drifts apart, far from a blow-up
    assert np.isfinite(r.final_global_force).all() and (r.final_global_force < 1e3).all()


def test_per_robot_gains_in_the_box_are_stable():
    cfg = FlockConfig(**V1, action_mode="individual")
    B = 4
    batch = SwarmBatch(cfg, B)
    rngs = [np.random.default_rng(b) for b in range(B)]
    for b, rng in enumerate(rngs):
        batch.reset_swarm(b, rng)
    high = np.tile(np.asarray(ACTION_HIGH), 25)
    pick = np.random.default_rng(9)
    for _ in range(20):
        act = pick.integers(0, 2, size=(B, 75)) * high  # per-robot corners, new each decision
        m = batch.step(batch.robot_gains(batch.check_action(act, (B, 75))), rngs)
        assert not m.diverged.any()


# ------------------------------------------------------------------ the command line


def test_simulate_takes_an_env_id(capsys):
    from sb3_flocking.cli import main

    assert main(["simulate", "--env", "AESFlock-v1", "--episode-steps", "3", "--every", "1"]) == 0
    out = capsys.readouterr().out
    assert "AESFlock-v1: N=25" in out and "10 time units per step" in out
    assert "     3      30 " in out  # step 3 is time 30


def test_train_takes_an_env_id_and_a_resume_keeps_its_env(tmp_path, capsys):
    import json

    from sb3_flocking.cli import main

    run = tmp_path / "v1"
    assert main(["train", "--env", "AESFlock-v1", "--out", str(run), "--steps", "24",
                 "--learning-starts", "12", "--n-envs", "2", "--checkpoint-every", "0",
                 "--clone-epochs", "1", "--clone-swarms", "2", "--no-progress"]) == 0
    saved = json.loads((run / "config.json").read_text())["train"]
    assert saved["episode_steps"] == 100 and saved["env"]["neighbours"] == "triangular"
    assert saved["env"]["criterion"] == "shape" and saved["action_weight"] == 0.0
    assert main(["train", "--resume", str(run), "--env", "AESFlock-v0", "--steps", "30"]) == 2
    assert "a resumed run keeps its env" in capsys.readouterr().err
    # Another option that contradicts the run says the run's own, as an option.
    assert main(["train", "--resume", str(run), "--lr", "0.5", "--steps", "30"]) == 2
    assert ("--lr 0.5 does not match the run in " + str(run) + " (the run's is --lr 0.001)"
            ) in capsys.readouterr().err
    # Another id's swarm size or mode is no change of the run's env either: refused.
    for other in ("AESFlock100-v1", "AESFlockIndividual-v1"):
        assert main(["train", "--resume", str(run), "--env", other, "--steps", "30"]) == 2
        assert (f"--env {other}: a resumed run keeps its env (AESFlock-v1, in "
                ) in capsys.readouterr().err
    # The run's own --env (as any option that matches the run) is no change.
    assert main(["train", "--resume", str(run), "--env", "AESFlock-v1", "--steps", "30",
                 "--no-progress"]) == 0
    assert json.loads((run / "config.json").read_text())["train"]["total_steps"] == 30


def test_evaluate_reports_the_shape_criterion_with_its_interval(tmp_path, capsys):
    import json

    from sb3_flocking.cli import main

    run = tmp_path / "v0"
    assert main(["train", "--out", str(run), "--steps", "30", "--learning-starts", "10",
                 "--episode-steps", "10", "--checkpoint-every", "0", "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["evaluate", str(run / "model.zip"), "--episodes", "3", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    shape = data["policy"]["flocked_shape"]
    assert shape["mean"] == 0.0 and len(shape["ci95"]) == 2  # a v0 sheet never keeps its shape
    assert all("flocked_shape" in e for e in data["episodes"]["policy"])


# ------------------------------------------------------------------ the compiled path


def advance_args(cfg: FlockConfig, n_swarms: int, seed: int) -> tuple:
    """integrators.advance's arguments for 40 physics steps of ``n_swarms`` fresh swarms of
    ``cfg``, with random gains in the box and random noise."""
    batch = SwarmBatch(cfg, n_swarms)
    for b in range(n_swarms):
        batch.reset_swarm(b, np.random.default_rng(b))
    rng = np.random.default_rng(seed)
    shape = (n_swarms, cfg.action_size)
    gains = batch.robot_gains(batch.check_action(rng.uniform(0, 1, shape) * batch.action_high,
                                                 shape))
    n = n_swarms * cfg.n_robots
    angle, xi = rng.uniform(-np.pi, np.pi, (40, n)), rng.standard_normal((40, n))
    return (batch.z, batch.headings, gains, batch.topology, cfg.params, cfg.integrator, angle,
            xi)


@pytest.mark.skipif(not __import__("sb3_flocking.kernels").kernels.available(),
                    reason="numba is not installed")
@pytest.mark.parametrize("integrator", ["euler", "semi_implicit", "heun"])
@pytest.mark.parametrize("mode", ["collective", "individual"])
def test_the_compiled_kernel_agrees_with_numpy(integrator, mode):
    """Ten time units (40 physics steps) of three swarms, with noise and random gains."""
    cfg = FlockConfig(**{**V1, "integrator": integrator, "action_mode": mode, "d_r": 0.01})
    args = advance_args(cfg, 3, seed=7)
    fast = integrators.advance(*args, compiled=True)
    slow = integrators.advance(*args, compiled=False)
    np.testing.assert_allclose(fast[0], slow[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.angle(np.exp(1j * (fast[1] - slow[1]))), 0, atol=1e-11)
    np.testing.assert_allclose(fast[2], slow[2], rtol=0, atol=1e-11)
    np.testing.assert_allclose(fast[3], slow[3], rtol=0, atol=1e-12)


@pytest.mark.skipif(not __import__("sb3_flocking.kernels").kernels.available(),
                    reason="numba is not installed")
def test_advance_runs_the_kernel_by_default_and_numpy_when_told():
    """compiled=None is the kernel, compiled=False numpy's advance_numpy, each to the bit (the
    two paths differ in the last bits, so a swapped switch shows)."""
    cfg = FlockConfig(**{**V1, "action_mode": "individual", "d_r": 0.01})
    args = advance_args(cfg, 2, seed=3)
    default = integrators.advance(*args)
    kernel = integrators.advance(*args, compiled=True)
    numpy_ = integrators.advance(*args, compiled=False)
    direct = integrators.advance_numpy(*args)  # symmetric=True by default, as advance's
    assert all(np.array_equal(a, b) for a, b in zip(default, kernel))
    assert all(np.array_equal(a, b) for a, b in zip(numpy_, direct))
    assert not np.array_equal(kernel[0], numpy_[0])


@pytest.mark.skipif(not __import__("sb3_flocking.kernels").kernels.available(),
                    reason="numba is not installed")
def test_the_nearest_pair_is_compiled_where_numba_is_and_is_every_pairs_least():
    from sb3_flocking import kernels

    x, y = np.random.default_rng(4).normal(size=(2, 3, 7))
    zs = x + 1j * y
    d = np.abs(zs[:, :, None] - zs[:, None, :])
    d[:, np.arange(7), np.arange(7)] = np.inf
    got = kernels.nearest(zs)
    assert got is not None  # the compiled path, not the caller's numpy
    np.testing.assert_allclose(got, d.min(axis=(1, 2)), rtol=1e-15, atol=0)


@pytest.mark.skipif(not __import__("sb3_flocking.kernels").kernels.available(),
                    reason="numba is not installed")
@pytest.mark.parametrize("compiled", [True, False])
def test_coincident_robots_feel_no_force_from_their_link(compiled):
    """Two robots on one spot: their link has no direction and pushes neither (eq. 3 divides
    by |r|), on both paths; the other links still pull."""
    config = FlockConfig(**V1)
    batch = SwarmBatch(config, 1)
    batch.reset_swarm(0, np.random.default_rng(0))
    z = batch.z.copy()
    z[1] = z[0]
    topo = batch.topology
    gains = (np.ones(25), np.zeros(25), np.zeros(25))
    *_, forces, lengths = integrators.advance(
        z, np.zeros(25), gains, topo, replace(config, v0=0.0, d_r=0.0).params, "euler", None,
        np.zeros((1, 25)), compiled=compiled)  # v0 = 0, beta = alpha = 0: nothing moves
    assert np.isfinite(forces).all() and np.abs(forces).max() > 0
    lone = physics.Topology.stack([(np.array([[0, 1]]), np.array([config.spacing]))], 25)
    *_, forces, lengths = integrators.advance(
        z, np.zeros(25), gains, lone, replace(config, v0=0.0, d_r=0.0).params, "euler", None,
        np.zeros((1, 25)), compiled=compiled)
    assert lengths.tolist() == [0.0] and np.all(forces == 0)


def test_the_env_without_numba_is_the_same_episode(monkeypatch):
    """SB3_FLOCKING_NUMBA=0 runs the numpy path: the same episode to rounding."""
    from sb3_flocking import kernels

    def episode():
        env = gym.make("AESFlock-v1")
        env.reset(seed=11)
        out = [env.step(np.asarray(MID_GAINS, np.float32))[4] for _ in range(5)]
        return env.unwrapped.positions.copy(), out

    pos_default, infos_default = episode()
    monkeypatch.setenv("SB3_FLOCKING_NUMBA", "0")
    kernels._compiled.cache_clear()
    try:
        assert not kernels.available()
        pos_numpy, infos_numpy = episode()
    finally:
        monkeypatch.delenv("SB3_FLOCKING_NUMBA")
        kernels._compiled.cache_clear()
    np.testing.assert_allclose(pos_default, pos_numpy, rtol=0, atol=1e-10)
    for a, b in zip(infos_default, infos_numpy):
        assert a["polarisation"] == pytest.approx(b["polarisation"], abs=1e-10)


def test_sweep_trials_train_on_the_env_id():
    from sb3_flocking.cli import build_parser, commands

    args = build_parser().parse_args(["sweep", "--env", "AESFlock100-v1", "--steps", "500"])
    settings = commands.sweep_settings(args)
    assert settings.train.env.n_robots == 100 and settings.train.env.criterion == "shape"
    assert settings.train.episode_steps == EPISODE_STEPS["AESFlock100-v1"]
    assert settings.train.total_steps == 500 and settings.train.checkpoint_every == 0


def test_the_rl_zoo3_file_trains_v1_on_its_recipe():
    from sb3_flocking.hyperparams import ddpg_hyperparams

    hp = ddpg_hyperparams()
    assert set(V1_IDS) <= set(hp)
    v1, v0 = hp["AESFlock-v1"], hp["AESFlock-v0"]
    assert v1["env_wrapper"][0]["sb3_flocking.zoo.action_mean_reward"]["weight"] == 0.0
    assert v1["n_envs"] == 4 and "max_grad_norm=10.0" in v1["policy_kwargs"]
    assert "n_envs" not in v0 and "policy_kwargs" not in v0


def test_the_env_takes_a_flock_config_or_its_arguments():
    config = FlockConfig(n_robots=9, **V1)
    env = AESFlockEnv(config)
    assert env.config is config and env.action_space.shape == (3,)
    assert AESFlockEnv(n_robots=9, **V1).config == config  # the same task, from keywords
    # Arguments beside a config must agree with it (gym.make adds an id's to a config=).
    assert AESFlockEnv(config, n_robots=9).config is config
    assert gym.make("AESFlock-v1", config=FlockConfig(**env_kwargs("AESFlock-v1"))
                    ).unwrapped.config == FlockConfig(**env_kwargs("AESFlock-v1"))
    assert AESFlockVecEnv.make("AESFlock-v0", 2, config=FlockConfig()).config == FlockConfig()
    with pytest.raises(ValueError, match=r"config and the FlockConfig arguments \['n_robots'\] "
                       r"disagree on grid_shape \(config: \(3, 3\), with the arguments: "
                       r"\(4, 4\)\), n_robots \(config: 9, with the arguments: 16\); give one"):
        AESFlockEnv(config, n_robots=16)
    with pytest.raises(ValueError, match=r"disagree on grid_shape \(config: \(10, 10\), with "
                       r"the arguments: \(5, 5\)\), n_robots \(config: 100, with the arguments: "
                       r"25\); give one of them \(gym.make passes an id's"):
        AESFlockVecEnv.make("AESFlock-v0", 2, config=FlockConfig(n_robots=100))
    with pytest.raises(ValueError, match=r"config and the FlockConfig arguments \['action_mode', "
                       r"'n_robots'\] make no task together: grid_shape must be"):
        gym.make("AESFlock-v0", config=FlockConfig(n_robots=24, grid_shape=(4, 6)))
    with pytest.raises(TypeError, match=r"make no task together: spacing must be a real number"):
        AESFlockEnv(config, spacing="x")  # the argument's own error, not a disagreement
    with pytest.raises(TypeError, match=r"unknown AESFlockEnv arguments \['foo'\]; allowed: "
                       r"config, render_mode, render_size, track_shape and FlockConfig's "
                       r"fields \['action_mode', "):
        gym.make("AESFlock-v1", foo=1)
    with pytest.raises(TypeError, match="config must be a FlockConfig or a mapping of its "
                       "fields, got 9"):
        AESFlockEnv(9)
    assert AESFlockEnv({"n_robots": 9}).config == FlockConfig(n_robots=9)  # EnvSpec.to_json's
    with pytest.raises(ValueError, match=r"unknown env arguments \['foo'\]; allowed: "):
        AESFlockEnv({"n_robots": 9, "foo": 1})


def test_no_reward_is_below_the_diverged_one_on_v1_physics() -> None:
    """A learner is never paid to blow the swarm up: on v1's step (whose divergence limit is
    DIVERGED_FORCE_V1), the paper's reward of a swarm that has not diverged stays above the
    diverged reward, with a negative w_F too; v0's stays the paper's -w_F * 100, to the bit."""
    from sb3_flocking.envs.core import DIVERGED_FORCE, DIVERGED_FORCE_V1, diverged_reward

    config = FlockConfig(**{**ENV_KWARGS["AESFlock-v1"], "reward": "paper"})
    floor = diverged_reward(config, DIVERGED_FORCE_V1)
    assert floor == -(10.0 * DIVERGED_FORCE_V1 + 1.0)
    env = AESFlockEnv(config)
    env.reset(seed=0)
    rewards = [env.step(np.array([1.0, -1.0, -1.0], np.float32))[1] for _ in range(200)]
    assert min(rewards) < diverged_reward(config)  # below v0's floor: the old bug
    assert min(rewards) > floor
    assert diverged_reward(FlockConfig()) == -10.0 * DIVERGED_FORCE
    negative = FlockConfig(**{**ENV_KWARGS["AESFlock-v1"], "reward": "paper",
                              "reward_weights": (-10.0, 1.0)})
    assert diverged_reward(negative, DIVERGED_FORCE_V1) == floor
    assert diverged_reward(FlockConfig(reward_weights=(-10.0, 1.0))) == 10.0 * DIVERGED_FORCE


@pytest.mark.parametrize("env_id", ["AESFlock-v0", "AESFlock-v1"])
def test_a_diverged_swarm_reports_its_physics_limit_not_less_than_a_live_one(env_id: str) -> None:
    """A swarm stretched 10^7-fold has diverged and reports F_g and the strain at its physics'
    limit (v0: 100; v1: 10^6); on v1 one stretched 2 * 10^4-fold is live and reports more than
    100, so v0's placeholder there would understate a divergence."""
    from sb3_flocking.envs.core import DIVERGED_FORCE, DIVERGED_FORCE_V1

    limit = DIVERGED_FORCE_V1 if env_id.endswith("v1") else DIVERGED_FORCE
    env = gym.make(env_id)
    env.reset(seed=0)
    base = env.unwrapped._swarm.positions.copy()
    for stretch in (2e4, 1e7):
        env.reset(seed=0, options={"positions": base * stretch})
        *_, terminated, _, info = env.step(env.action_space.high)
        if stretch == 1e7 or env_id.endswith("v0"):
            assert info["diverged"] and terminated
            assert info["global_force"] == info["mean_strain"] == limit
        else:
            assert not info["diverged"] and not terminated
            assert DIVERGED_FORCE < info["global_force"] < limit
    env.close()


def test_the_shape_criterion_tells_a_sheet_from_its_mirror_image() -> None:
    """docs/v1.md: the areas are signed, so a sheet mirrored as a whole (y -> -y, theta ->
    -theta: the same distances, and the model's own symmetry) reads -1 and never flocks,
    where the sheet itself flocks within the hold."""
    env = gym.make("AESFlock-v1")
    env.reset(seed=0)
    rest = env.unwrapped._swarm._base.copy()  # the lattice, at rest lengths
    times, areas = [], []
    for sign in (1.0, -1.0):
        env.reset(seed=0, options={"positions": rest * [1.0, sign],
                                   "headings": np.full(len(rest), 0.3 * sign)})
        for _ in range(15):
            *_, info = env.step(np.asarray(MID_GAINS, np.float32))
        times.append(info["time_to_flock"])
        areas.append((info["sheet_area"], info["min_cell_area"]))
    assert times[0] == 10 and times[1] == -1  # flocked from its first decision on, or never
    assert areas[0][0] > 0.99 and areas[0][1] > 0.9
    assert areas[1][0] < -0.99 and areas[1][1] < -0.9
    env.close()
