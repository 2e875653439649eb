"""Physics invariants of the AES model core (numpy only)."""

import math

import numpy as np
import pytest

from sb3_flocking import physics as m
from sb3_flocking.envs import AESFlockEnv


def topo_of(links_rest, n):
    return m.Topology.stack([links_rest], n)


def random_state(rng, rows=5, cols=5, spread=0.05):
    pos = m.lattice_positions(rows, cols, 0.2) + rng.normal(0, spread, (rows * cols, 2))
    return pos, rng.uniform(-math.pi, math.pi, rows * cols)


@pytest.mark.parametrize("diagonals", [False, True])
def test_zero_force_on_rest_lattice(diagonals):
    links = m.lattice_links(6, 4, 0.2, diagonals=diagonals)
    sp = m.springs(m.to_complex(m.lattice_positions(6, 4, 0.2)), topo_of(links, 24))
    assert np.abs(sp.unit_forces).max() < 1e-12
    assert np.abs(sp.lengths - links[1]).max() < 1e-12


def test_lattice_link_counts_and_rest_lengths():
    links, rest = m.lattice_links(3, 4, 0.2)
    assert len(links) == 3 * 3 + 2 * 4  # right + down
    assert np.all(links[:, 0] < links[:, 1]) and np.allclose(rest, 0.2)
    links8, rest8 = m.lattice_links(3, 4, 0.2, diagonals=True)
    assert len(links8) == 17 + 2 * 2 * 3
    assert np.isclose(np.sort(rest8)[-1], 0.2 * math.sqrt(2))


def test_radius_links_match_all_pairs():
    rng = np.random.default_rng(3)
    pos = rng.uniform(0, 2, (300, 2))
    links, rest = m.radius_links(pos, 0.17)
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    i, j = np.nonzero(np.triu(d < 0.17, k=1))
    assert np.array_equal(links, np.stack((i, j), axis=1))
    assert np.allclose(rest, d[i, j])


def test_radius_links_of_the_smallest_swarms():
    for n in (0, 1):
        links, rest = m.radius_links(np.zeros((n, 2)), 1.0)
        assert links.shape == (0, 2) and rest.shape == (0,)
    links, rest = m.radius_links(np.array([[0.0, 0.0], [0.3, 0.4]]), 1.0)
    assert links.tolist() == [[0, 1]] and rest.tolist() == [0.5]
    assert m.radius_links(np.array([[0.0, 0.0], [0.3, 0.4]]), 0.5)[0].shape == (0, 2)


def test_alignment_is_the_cosine_between_force_and_heading():
    """psi_i = |f_i . n_i| / |f_i| (eq. 4): |cos| of the angle between them, whatever the
    heading; 1 where the force vanishes."""
    rng = np.random.default_rng(5)
    theta = rng.uniform(-math.pi, math.pi, 200)
    angle = rng.uniform(-math.pi, math.pi, 200)
    n = np.exp(1j * theta)
    forces = rng.uniform(0.1, 3.0, 200) * n * np.exp(1j * angle)
    psi = m.alignment(forces.reshape(-1), n, n_swarms=200)
    assert np.allclose(psi, np.abs(np.cos(angle)), atol=1e-12)
    assert np.allclose(m.alignment(forces, n), np.abs(np.cos(angle)).mean(), atol=1e-12)
    assert m.alignment(np.zeros(3, complex), n[:3])[0] == 1.0


def test_link_forces_are_equal_and_opposite():
    """f_ij = -f_ji: each link alone pushes its ends apart (or together) equally."""
    rng = np.random.default_rng(0)
    pos, _ = random_state(rng)
    links, rest = m.lattice_links(5, 5, 0.2)
    for link, l0 in zip(links[:10], rest[:10]):
        sp = m.springs(m.to_complex(pos), topo_of((link[None], np.array([l0])), 25))
        f = sp.unit_forces
        assert abs(f[link[0]]) > 0 and f[link[0]] == -f[link[1]]
        others = np.delete(np.arange(25), link)
        assert np.all(f[others] == 0)


@pytest.mark.parametrize("neighbours", ["lattice4", "lattice8"])
def test_sum_of_forces_vanishes_with_shared_k(neighbours):
    rng = np.random.default_rng(1)
    links = m.lattice_links(10, 10, 0.2, diagonals=neighbours == "lattice8")
    for _ in range(20):
        pos, _ = random_state(rng, 10, 10, spread=0.1)
        k = np.full(100, rng.uniform(0, 2))
        f = m.springs(m.to_complex(pos), topo_of(links, 100)).forces(k)
        assert abs(f.real.sum()) < 1e-12 and abs(f.imag.sum()) < 1e-12
        assert m.global_force(f, kind="norm_of_sum")[0] < 1e-12


def test_straight_motion_without_gains_or_noise():
    env = AESFlockEnv(n_robots=25, d_r=0.0, d_theta=0.0, v0=0.01, dt=0.5)
    env.reset(seed=4)
    x0, th0 = env.positions.copy(), env.headings.copy()
    for t in range(1, 21):
        env.step(np.array([1.0, 0.0, 0.0], np.float32))  # k on, beta = alpha = 0
    n = np.stack((np.cos(th0), np.sin(th0)), axis=1)
    assert np.allclose(env.headings, th0, atol=1e-12)
    assert np.allclose(env.positions, x0 + 20 * 0.5 * 0.01 * n, atol=1e-12)


def test_one_link_hand_computed():
    """Two robots, one link: eq. 1-3 evaluated by hand."""
    pos = np.array([[0.0, 0.0], [0.3, 0.0]])
    th = np.array([0.3, 2.0])
    l0, k, beta, alpha = 0.2, 1.5, 2.0, 0.05
    p = m.AESParams(v0=0.01, dt=0.1, d_r=0.02, d_theta=0.05)
    topo = topo_of((np.array([[0, 1]]), np.array([l0])), 2)
    f = m.to_xy(m.springs(m.to_complex(pos), topo).forces(np.full(2, k)))
    # r_01 = x0 - x1 = (-0.3, 0): f_0 = -(k/l)(0.3 - 0.2)(-1, 0) = (0.75, 0), f_1 = -f_0
    assert np.allclose(f, [[0.75, 0.0], [-0.75, 0.0]], atol=1e-15)
    ang, xi = np.array([0.7, -1.2]), np.array([0.4, -0.9])
    new_z, new_th = m.euler_step(
        m.to_complex(pos), th, m.to_complex(f), np.full(2, beta), np.full(2, alpha), p, ang, xi
    )
    new_pos = m.to_xy(new_z)
    for i in range(2):
        g = f[i] + p.d_r * np.array([math.cos(ang[i]), math.sin(ang[i])])
        n = np.array([math.cos(th[i]), math.sin(th[i])])
        n_perp = np.array([-math.sin(th[i]), math.cos(th[i])])
        x = pos[i] + p.dt * (p.v0 + alpha * g @ n) * n
        t = th[i] + p.dt * beta * (g @ n_perp) + p.d_theta * math.sqrt(p.dt) * xi[i]
        t = (t + math.pi) % (2 * math.pi) - math.pi
        assert np.allclose(new_pos[i], x, atol=1e-12, rtol=0)
        assert abs(new_th[i] - t) < 1e-12


def test_individual_equal_gains_equals_collective():
    gains = np.array([1.2, 2.0, 0.05], np.float32)
    a, b = AESFlockEnv(action_mode="collective"), AESFlockEnv(action_mode="individual")
    oa, _ = a.reset(seed=7)
    ob, _ = b.reset(seed=7)
    assert np.array_equal(oa, ob)
    for _ in range(50):
        ra = a.step(gains)
        rb = b.step(np.tile(gains, 25))
        assert np.array_equal(ra[0], rb[0]) and ra[1] == rb[1] and ra[4] == rb[4]
    assert np.array_equal(a.positions, b.positions)


def test_metrics_on_constructed_states():
    heading = lambda th: np.exp(1j * np.asarray(th))  # noqa: E731
    assert m.polarisation(heading(np.full(10, 0.7)))[0] == pytest.approx(1.0)
    assert m.polarisation(heading([0.3, 0.3 + math.pi, -1.0, -1.0 + math.pi]))[0] < 1e-12
    f = np.array([1.0, 2.0j, 0.0])
    th = np.array([0.0, 0.0, 1.0])  # parallel, perpendicular, no force
    assert m.alignment(f, heading(th))[0] == pytest.approx((1.0 + 0.0 + 1.0) / 3)
    assert m.global_force(f)[0] == pytest.approx(1.0)
    assert m.global_force(f, kind="norm_of_sum")[0] == pytest.approx(math.sqrt(5) / 3)
    topo = topo_of((np.array([[0, 1], [1, 2]]), np.array([0.2, 0.2])), 3)
    assert m.mean_strain(np.array([0.3, 0.2]), topo)[0] == pytest.approx(0.25)


def test_flocked_and_time_to_flock():
    assert m.is_flocked(np.array([0.95, 0.99, 0.94]), np.array([0.05, 0.06, 0.0])).tolist() == [
        True, False, False,
    ]
    seq = [False] * 10 + [True] * 50 + [False] + [True] * 100
    assert m.time_to_flock(np.array(seq)) == 62  # steps count from 1
    assert m.time_to_flock(np.array([True] * 99)) is None
    assert m.time_to_flock(np.array([True] * 100), hold=100) == 1


def test_batch_equals_single_swarms():
    """B swarms in one graph follow the same trajectories as B lone swarms, to 1e-12."""
    from sb3_flocking.envs import FlockConfig
    from sb3_flocking.envs.core import SwarmBatch

    cfg = FlockConfig(n_robots=16, action_mode="individual", d_r=0.01)
    batch = SwarmBatch(cfg, 3)
    singles = [SwarmBatch(cfg, 1) for _ in range(3)]
    brng = [np.random.default_rng(s) for s in range(3)]
    srng = [np.random.default_rng(s) for s in range(3)]
    for b in range(3):
        batch.reset_swarm(b, brng[b])
        singles[b].reset_swarm(0, srng[b])
    act = np.random.default_rng(9).uniform(0, 1, (3, 48)) * np.tile([2, 3, 0.07], 16)
    for _ in range(30):
        mb = batch.step(batch.robot_gains(batch.check_action(act, (3, 48))), brng)
        for b in range(3):
            s = singles[b]
            ms = s.step(s.robot_gains(s.check_action(act[b], (48,))), [srng[b]])
            assert abs(mb.reward[b] - ms.reward[0]) < 1e-12
            assert np.abs(batch.positions[16 * b : 16 * (b + 1)] - s.positions).max() < 1e-12


@pytest.mark.parametrize("size", [1, 50, 5000])
def test_wrap_angle_is_the_remainder_to_the_bit(size):
    # the fast path (large arrays) must give exactly (a + pi) % 2 pi - pi, signed zeros,
    # out-of-range values, inf and NaN included, so that trajectories never change; but where
    # that remainder rounds up to 2 pi (a hair below -pi, or below -pi + 2 pi j), which gave
    # pi outside [-pi, pi): there it is -pi
    rng = np.random.default_rng(size)
    hair = np.nextafter(-math.pi, -np.inf)
    a = np.concatenate([
        rng.uniform(-math.pi, math.pi, size), rng.uniform(-1e3, 1e3, size),
        [0.0, -0.0, math.pi, -math.pi, np.nextafter(math.pi, 0.0), -math.pi - 1e-15,
         hair, hair - 1e-17, np.nextafter(-3 * math.pi, -np.inf),
         1e300, -5e-324, np.inf, -np.inf, np.nan],
    ])
    with np.errstate(invalid="ignore"):
        remainder = (a + math.pi) % (2 * math.pi)
        assert (remainder == 2 * math.pi).sum() >= 2  # the cases that gave pi
        want = np.where(remainder >= 2 * math.pi, 0.0, remainder) - math.pi
        before = a.copy()
        got = m.wrap_angle(a)
    assert np.array_equal(got.view(np.int64), want.view(np.int64))
    finite = np.isfinite(got)
    assert ((got[finite] >= -math.pi) & (got[finite] < math.pi)).all()
    assert np.array_equal(a, before, equal_nan=True)  # the input is left as it was
    assert m.wrap_angle(float(hair)) == -math.pi  # a scalar too, as the formula takes one
    assert m.wrap_angle(4.0) == (4.0 + math.pi) % (2 * math.pi) - math.pi
    if size <= 50:  # the compiled kernels' own wrap (it keeps a heading in range as it is)
        from sb3_flocking import _kernel_loops

        kernel = np.array([_kernel_loops._wrap(x) for x in a[finite]])
        assert ((kernel >= -math.pi) & (kernel < math.pi)).all()
        np.testing.assert_allclose(np.exp(1j * kernel), np.exp(1j * got[finite]), atol=1e-12)


def test_mean_strain_of_a_batch_equals_each_swarm_alone_to_the_bit():
    rng = np.random.default_rng(3)
    links, rest = m.lattice_links(5, 5, 0.2)
    batch = m.Topology.stack([(links, rest)] * 7, 25)
    alone = m.Topology.stack([(links, rest)], 25)
    lengths = rest[None, :] * rng.uniform(0.5, 1.5, (7, len(rest)))
    got = m.mean_strain(lengths.ravel(), batch)
    want = [m.mean_strain(row, alone)[0] for row in lengths]
    assert batch.equal_blocks and got.tolist() == want
