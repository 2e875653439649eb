"""The Active Elastic Sheet (AES) model: the paper's equations 1 to 7 in plain numpy.

Read this next to section III of Bezcioglu et al. (2021) and ``docs/physics.md``, which maps
the paper's symbols to this code and records what we decided where the paper is ambiguous.
Nothing here knows about Gymnasium or torch.

One array layout serves one swarm and many: a batch of ``B`` independent swarms of ``n``
robots each is a single graph of ``B * n`` robots whose links never cross swarms (robot ``i``
of swarm ``b`` has the flat index ``b * n + i``). The equations are per robot and per link,
so the same functions step one swarm or a thousand; only the metrics reduce per swarm.

Vectors in the plane are complex numbers, x + iy: the heading vector is n_i = exp(i theta_i),
its perpendicular n_i^perp = i n_i, and a dot product a . b is Re(a conj(b)), so that
g conj(n) = (g . n) + i (g . n^perp) gives both projections of eq. 1 and 2 at once.

Symbols (paper -> code):

==============================  =================================
paper                           code
==============================  =================================
x_i, theta_i                    ``z[i]`` (complex), ``theta[i]``
n_i, n_i^perp                   ``np.exp(1j * theta)``, ``1j * n``
l_ij (natural spring length)    ``rest_lengths``
k, beta, alpha                  ``k``, ``beta``, ``alpha`` (per robot)
v_0, D_r, D_theta               ``AESParams.v0, d_r, d_theta``
f_i (eq. 3)                     ``springs(...).forces(k)``
psi (eq. 4, 5)                  ``alignment(...)``
F_g (eq. 7)                     ``global_force(...)``
==============================  =================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

TWO_PI = 2.0 * math.pi
NEIGHBOURS = ("lattice4", "lattice8", "radius", "triangular")
FORCE_METRICS = ("mean_norm", "norm_of_sum")

#: A swarm is flocked when polarisation >= this ...
FLOCK_POLARISATION = 0.95
#: ... and mean strain <= this (docs/physics.md, "Metrics").
FLOCK_STRAIN = 0.05
#: Steps a swarm must stay flocked for the first of them to count as its time to flock.
FLOCK_HOLD = 100
#: Below this norm a force is "zero": psi_i is taken as 1 (no rotation is induced).
ZERO_FORCE = 1e-12
#: Cap of the order features' strain, in units of FLOCK_STRAIN: a stretched sheet saturates it.
STRAIN_CAP = 4.0


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap angles to [-pi, pi): (a + pi) mod 2 pi - pi.

    Headings change little per step, so nearly every a + pi is already in [0, 2 pi), where
    the remainder is a + pi itself: for large arrays only the others take the (slow) float
    remainder. The result is the same to the bit as ``(a + pi) % (2 pi) - pi``, but where
    that remainder rounds up to 2 pi (a + pi a hair below 0, or below a multiple of 2 pi):
    there it is 0, so that the result is -pi and never pi.
    """
    y = np.add(a, math.pi, dtype=np.float64)
    if y.size < 128:  # too few for the mask to pay for its own calls
        return _remainder(y) - math.pi
    inside = (y >= 0.0) & (y < TWO_PI)
    if not inside.all():
        outside = ~inside
        y[outside] = _remainder(y[outside])
    return y - math.pi


def _remainder(y: np.ndarray) -> np.ndarray:
    """``y mod 2 pi`` in [0, 2 pi): 0 where the float remainder rounds up to 2 pi."""
    r = y % TWO_PI
    return np.where(r >= TWO_PI, 0.0, r)


def to_complex(xy: np.ndarray) -> np.ndarray:
    """(N, 2) float positions -> (N,) complex x + iy."""
    xy = np.ascontiguousarray(xy, dtype=np.float64)
    return xy.view(np.complex128).reshape(xy.shape[:-1])


def to_xy(z: np.ndarray) -> np.ndarray:
    """(N,) complex -> (N, 2) float64 view of the same memory."""
    return np.ascontiguousarray(z).view(np.float64).reshape(-1, 2)


# --------------------------------------------------------------------------- topology


def lattice_positions(rows: int, cols: int, spacing: float) -> np.ndarray:
    """Robot i at grid cell (i // cols, i % cols), times ``spacing``: x = column, y = row."""
    r, c = np.divmod(np.arange(rows * cols), cols)
    return np.stack((c * spacing, r * spacing), axis=1).astype(np.float64)


def lattice_links(
    rows: int, cols: int, spacing: float, diagonals: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Links of the rows x cols lattice: right and down neighbours, plus both diagonals.

    Returns ``links`` (M, 2) int64 with i < j, sorted, and ``rest_lengths`` (M,) float64.
    """
    idx = np.arange(rows * cols).reshape(rows, cols)
    pairs = [
        (idx[:, :-1], idx[:, 1:], spacing),  # right
        (idx[:-1, :], idx[1:, :], spacing),  # down
    ]
    if diagonals:
        d = spacing * math.sqrt(2.0)
        pairs += [(idx[:-1, :-1], idx[1:, 1:], d), (idx[:-1, 1:], idx[1:, :-1], d)]
    links = [np.stack((a.ravel(), b.ravel()), axis=1) for a, b, _ in pairs]
    rest = [np.full(a.size, length) for a, _, length in pairs]
    return _sorted_links(np.concatenate(links), np.concatenate(rest))


def radius_links(positions: np.ndarray, sensing_radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Every pair closer than ``sensing_radius``; its rest length is its distance now.

    A cell list (cells of side ``sensing_radius``) finds the pairs in O(N) for a lattice-like
    swarm: each robot is compared with robots in its own cell and four neighbouring cells.
    """
    n = len(positions)
    if n < 2:
        return np.zeros((0, 2), np.int64), np.zeros(0)
    cell = np.floor((positions - positions.min(axis=0)) / sensing_radius).astype(np.int64)
    height = int(cell[:, 1].max()) + 3  # padding so that cy +- 1 never aliases another column
    key = cell[:, 0] * height + cell[:, 1] + 1
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    rank = np.empty(n, np.int64)
    rank[order] = np.arange(n)

    found_i, found_j = [], []
    for dx, dy in ((0, 0), (0, 1), (1, -1), (1, 0), (1, 1)):  # half stencil: each pair once
        target = key + dx * height + dy
        start = np.searchsorted(sorted_key, target, side="left")
        stop = np.searchsorted(sorted_key, target, side="right")
        if dx == 0 and dy == 0:  # same cell: only partners after me in the sorted order
            start = np.maximum(start, rank + 1)
        counts = np.maximum(stop - start, 0)
        total = int(counts.sum())
        if total == 0:
            continue
        i = np.repeat(np.arange(n), counts)
        offset = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
        j = order[np.repeat(start, counts) + offset]
        found_i.append(i)
        found_j.append(j)
    if not found_i:
        return np.zeros((0, 2), np.int64), np.zeros(0)
    i, j = np.concatenate(found_i), np.concatenate(found_j)
    dist = np.linalg.norm(positions[i] - positions[j], axis=1)
    keep = dist < sensing_radius
    links = np.stack((np.minimum(i, j), np.maximum(i, j)), axis=1)[keep]
    return _sorted_links(links, dist[keep])


def _sorted_links(links: np.ndarray, rest: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    order = np.lexsort((links[:, 1], links[:, 0]))
    return links[order].astype(np.int64), rest[order].astype(np.float64)


@dataclass(frozen=True)
class Topology:
    """The links of ``n_swarms`` swarms of ``n_robots`` each, as one graph on flat indices."""

    n_swarms: int
    n_robots: int
    links: np.ndarray  # (M, 2) flat robot indices, i < j, robot i of swarm b is b * n + i
    rest_lengths: np.ndarray  # (M,)
    owner: np.ndarray  # (M,) swarm of each link

    @classmethod
    def stack(cls, per_swarm: list[tuple[np.ndarray, np.ndarray]], n_robots: int) -> Topology:
        """Join each swarm's (links, rest_lengths) into one graph; swarm b is offset by b * n."""
        links = [lk + b * n_robots for b, (lk, _) in enumerate(per_swarm)]
        owner = [np.full(len(lk), b, np.int64) for b, (lk, _) in enumerate(per_swarm)]
        return cls(
            n_swarms=len(per_swarm),
            n_robots=n_robots,
            links=np.concatenate(links).reshape(-1, 2),
            rest_lengths=np.concatenate([r for _, r in per_swarm]),
            owner=np.concatenate(owner),
        )

    def __post_init__(self) -> None:
        # Where each link's two force contributions land, as indices into the forces seen
        # as float pairs (x0, y0, x1, y1, ...): one bincount then sums every spring at once.
        ends = np.concatenate((self.links[:, 0], self.links[:, 1]))
        scatter = (2 * ends[:, None] + np.array([0, 1])).ravel()
        object.__setattr__(self, "_scatter", scatter)
        count = np.bincount(self.owner, minlength=self.n_swarms)
        object.__setattr__(self, "links_per_swarm", count)
        equal = count.size > 0 and count[0] > 0 and bool((count == count[0]).all())
        equal = equal and bool((np.diff(self.owner) >= 0).all())
        object.__setattr__(self, "equal_blocks", equal)  # swarm b owns links b*m .. (b+1)*m-1
        object.__setattr__(self, "first", np.ascontiguousarray(self.links[:, 0]))
        object.__setattr__(self, "second", np.ascontiguousarray(self.links[:, 1]))

    @property
    def n_total(self) -> int:
        return self.n_swarms * self.n_robots


# --------------------------------------------------------------------------- dynamics


@dataclass(frozen=True)
class AESParams:
    """Constants of eq. 1 and 2 that the agent does not set."""

    v0: float  # self-propulsion speed
    dt: float  # Euler step
    d_r: float  # D_r: strength of the random force e_i added to f_i
    d_theta: float  # D_theta: angular (heading) noise strength


@dataclass(frozen=True)
class Springs:
    """Per-link geometry and the force per unit gain at one state (eq. 3 with k_i = 1)."""

    unit_forces: np.ndarray  # (N,) complex: f_i / k_i
    lengths: np.ndarray  # (M,): |r_ij|

    def forces(self, k: np.ndarray) -> np.ndarray:
        """f_i = k_i * (f_i / k_i): k_i scales the springs as robot i feels them (eq. 3)."""
        return k * self.unit_forces


def springs(z: np.ndarray, topology: Topology, link_gains: np.ndarray | None = None) -> Springs:
    """Eq. 3 with k = 1:  f_i / k_i = sum_j -(1/l_ij) (|r_ij| - l_ij) r_ij / |r_ij|.

    Each link (i, j) pushes i by c r_ij and j by -c r_ij with c = -(|r| - l) / (l |r|),
    so for equal gains f_ij = -f_ji exactly. Coincident robots (|r| = 0) have no defined
    direction; their link contributes nothing until they separate.

    :param link_gains: (M,) a gain per link, which scales both of its pushes (the v1
        individual mode: f_ij = -f_ji for any per-robot k); ``unit_forces`` are then the
        forces themselves (robot gain 1).
    """
    rest = topology.rest_lengths
    r = z.take(topology.first) - z.take(topology.second)  # take: 2x fancy indexing
    length = np.abs(r)
    c = np.divide(rest - length, rest * length, out=np.zeros(length.shape), where=length > 0.0)
    push = c * r if link_gains is None else (c * link_gains) * r
    both_ends = np.concatenate((push, -push)).view(np.float64)  # (x, y) pairs, i's then j's
    total = np.bincount(topology._scatter, weights=both_ends, minlength=2 * topology.n_total)
    return Springs(unit_forces=total.view(np.complex128), lengths=length)


def euler_step(
    z: np.ndarray,
    theta: np.ndarray,
    forces: np.ndarray,
    beta: np.ndarray,
    alpha: np.ndarray,
    params: AESParams,
    noise_angle: np.ndarray,
    noise_xi: np.ndarray,
    n: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One explicit Euler step of eq. 1 and 2; every right-hand side uses the state at t.

    ``noise_angle`` is the direction of the unit random vector e_i (uniform on the circle)
    and ``noise_xi`` the standard normal heading noise; both are drawn by the caller so
    that one swarm and a batch can be given the very same draws. ``n`` may pass in
    exp(i theta) when the caller already has it.
    """
    n = np.exp(1j * theta) if n is None else n
    g = forces + params.d_r * np.exp(1j * noise_angle) if params.d_r else forces
    g_n = g * n.conj()  # real part g . n, imaginary part g . n_perp
    new_z = z + params.dt * (params.v0 + alpha * g_n.real) * n  # eq. 1
    new_theta = wrap_angle(  # eq. 2
        theta + params.dt * beta * g_n.imag + params.d_theta * math.sqrt(params.dt) * noise_xi
    )
    return new_z, new_theta


# --------------------------------------------------------------------------- metrics


def per_swarm_mean(values: np.ndarray, n_swarms: int) -> np.ndarray:
    """Mean over the robots of each swarm: (B * n,) -> (B,)."""
    v = values.reshape(n_swarms, -1)
    return np.add.reduce(v, axis=1) / v.shape[1]  # = v.sum(axis=1), without its wrapper


def global_force(
    forces: np.ndarray, n_swarms: int = 1, kind: str = "mean_norm", norm: np.ndarray | None = None
) -> np.ndarray:
    """F_g per swarm. ``"mean_norm"``: (1/N) sum_i |f_i| (the default: docs/physics.md,
    "Eq. 7 read literally measures nothing").

    ``"norm_of_sum"`` is eq. 7 read literally, (1/N) |sum_i f_i|. With a shared k the link
    forces cancel in pairs, so it is zero up to rounding in every state: it cannot measure
    anything in the collective case. ``norm`` may pass in |f_i| when already computed.
    """
    if kind == "mean_norm":
        return per_swarm_mean(np.abs(forces) if norm is None else norm, n_swarms)
    if kind == "norm_of_sum":
        f = forces.reshape(n_swarms, -1)
        return np.abs(f.sum(axis=1)) / f.shape[1]
    raise ValueError(f"force_metric must be one of {FORCE_METRICS}, got {kind!r}")


def alignment(
    forces: np.ndarray, n: np.ndarray, n_swarms: int = 1, norm: np.ndarray | None = None
) -> np.ndarray:
    """psi per swarm (eq. 4, 5): mean_i |f_i . n_i| / |f_i|, psi_i = 1 where |f_i| < 1e-12.

    ``n`` are the heading vectors exp(i theta); ``norm`` may pass in |f_i|.
    """
    norm = np.abs(forces) if norm is None else norm
    dot = np.abs((forces * n.conj()).real)
    psi_i = np.divide(dot, norm, out=np.ones(norm.shape), where=norm >= ZERO_FORCE)
    return per_swarm_mean(np.minimum(psi_i, 1.0), n_swarms)


def polarisation(n: np.ndarray, n_swarms: int = 1) -> np.ndarray:
    """phi per swarm: |mean_i n_i| of the heading vectors n = exp(i theta); 1 when all
    headings agree, 0 for opposite pairs. At most 1: the mean of unit vectors that agree
    can round to 1 + 2e-16, outside the order observation's Box(0, 1)."""
    return np.minimum(np.abs(per_swarm_mean(n, n_swarms)), 1.0)


def mean_strain(lengths: np.ndarray, topology: Topology) -> np.ndarray:
    """Mean over each swarm's links of | |r_ij| - l_ij | / l_ij (0 for a swarm with no link)."""
    strain = np.abs(lengths - topology.rest_lengths) / topology.rest_lengths
    if topology.equal_blocks:  # one swarm, or lattices: each swarm's links summed as one row,
        # so that a batch gives each swarm a lone swarm's value to the bit
        return np.add.reduce(strain.reshape(topology.n_swarms, -1), axis=1) / topology.links_per_swarm[0]
    total = np.bincount(topology.owner, weights=strain, minlength=topology.n_swarms)
    return total / np.maximum(topology.links_per_swarm, 1)


def is_flocked(polarisation_: np.ndarray, mean_strain_: np.ndarray) -> np.ndarray:
    """The flocked criterion (docs/physics.md, "Metrics"): aligned and intact."""
    return (polarisation_ >= FLOCK_POLARISATION) & (mean_strain_ <= FLOCK_STRAIN)


def flock_progress(polarisation_: np.ndarray, mean_strain_: np.ndarray) -> np.ndarray:
    """How far a state is from the flocked criterion, in [0, 1]; exactly 1 when flocked.

    min(1, phi / 0.95, 0.05 / strain): the worse of the two criteria, each as the fraction of
    its threshold reached, so the score rises with alignment and with an intact lattice and
    cannot be bought by one at the cost of the other (docs/environment.md, "Reward").
    """
    with np.errstate(divide="ignore"):
        intact = np.divide(FLOCK_STRAIN, mean_strain_)  # strain 0 gives inf: clipped to 1
    return np.minimum(np.minimum(polarisation_ / FLOCK_POLARISATION, intact), 1.0)


def flocking_reward(
    polarisation_: np.ndarray, mean_strain_: np.ndarray, bonus: float = 1.0
) -> np.ndarray:
    """The ``reward="flocking"`` score of a state: flock_progress + bonus * flocked, in
    [0, 1 + bonus]. The bonus steps the reward up where the criterion is met, so that the
    episode return ranks constant gains by their time to flock (docs/environment.md)."""
    flocked = is_flocked(polarisation_, mean_strain_)
    return flock_progress(polarisation_, mean_strain_) + bonus * flocked


class FlockClock:
    """Time to flock, online: the first step after which a swarm stays flocked ``hold`` steps.

    Feed ``update(flocked)`` once per step (steps count from 1). ``time`` is that first step
    once the run of ``hold`` flocked steps is complete, else ``None`` ("never", so far).
    """

    def __init__(self, hold: int = FLOCK_HOLD) -> None:
        self.hold = hold
        self.reset()

    def reset(self) -> None:
        self.step = 0
        self.run_start: int | None = None
        self.time: int | None = None

    def update(self, flocked: bool) -> int | None:
        self.step += 1
        if not flocked:
            self.run_start = None
        elif self.run_start is None:
            self.run_start = self.step
        if self.time is None and self.run_start is not None:
            if self.step - self.run_start + 1 >= self.hold:
                self.time = self.run_start
        return self.time


def time_to_flock(flocked: np.ndarray, hold: int = FLOCK_HOLD) -> int | None:
    """Offline form of :class:`FlockClock` over a sequence of per-step flocked flags."""
    clock = FlockClock(hold)
    for f in np.asarray(flocked, dtype=bool):
        if clock.update(bool(f)) is not None:
            break
    return clock.time


# --------------------------------------------------------------------------- observation


def grid_observation(
    z: np.ndarray, theta: np.ndarray, n_swarms: int, rows: int, cols: int
) -> np.ndarray:
    """(B, 3, rows, cols): x, y and theta of robot i at its cell, each channel normalised
    over the robots of its swarm to zero mean and unit (population) variance, std >= 1e-8."""
    ch = np.empty((n_swarms, 3, rows * cols))
    ch[:, 0] = z.real.reshape(n_swarms, -1)
    ch[:, 1] = z.imag.reshape(n_swarms, -1)
    ch[:, 2] = theta.reshape(n_swarms, -1)
    ch -= np.add.reduce(ch, axis=2, keepdims=True) / ch.shape[2]
    std = np.sqrt(np.add.reduce(ch * ch, axis=2, keepdims=True) / ch.shape[2])
    ch /= np.maximum(std, 1e-8)
    return ch.reshape(n_swarms, 3, rows, cols)


def relative_observation(
    z: np.ndarray, theta: np.ndarray, n_swarms: int, rows: int, cols: int, spacing: float,
    bound: float,
) -> np.ndarray:
    """(B, 3, rows, cols): the grid of :func:`grid_observation` with the scale kept.

    Channels: x and y relative to the swarm's centroid in units of ``spacing``, and each
    heading relative to the swarm's mean heading arg(mean_i n_i), divided by pi (in [-1, 1)).
    The z-scores of :func:`grid_observation` divide each channel by its spread, so they show
    a swarm aligned to 0.01 rad exactly as one whose headings are uniform, and a lattice
    stretched twice as one at rest: neither polarisation nor strain can be read from them.
    Positions are clipped to [-bound, bound] so that every observation lies in the box.
    """
    zs = z.reshape(n_swarms, -1)
    rel = (zs - np.add.reduce(zs, axis=1, keepdims=True) / zs.shape[1]) / spacing
    mean_heading = np.angle(np.add.reduce(np.exp(1j * theta).reshape(n_swarms, -1), axis=1))
    ch = np.empty((n_swarms, 3, rows * cols))
    ch[:, 0] = np.clip(rel.real, -bound, bound)
    ch[:, 1] = np.clip(rel.imag, -bound, bound)
    ch[:, 2] = wrap_angle(theta.reshape(n_swarms, -1) - mean_heading[:, None]) / math.pi
    return ch.reshape(n_swarms, 3, rows, cols)


def order_features(
    polarisation: np.ndarray, mean_strain: np.ndarray, alignment: np.ndarray
) -> np.ndarray:
    """(B, 4): ``[1, phi, min(strain / FLOCK_STRAIN, STRAIN_CAP), psi]`` of B swarms, the
    swarm's order as the flocked criterion reads it (the inputs of the feedback law,
    :mod:`sb3_flocking.feedback`)."""
    phi = np.asarray(polarisation, dtype=np.float64)
    strain = np.minimum(np.asarray(mean_strain, dtype=np.float64) / FLOCK_STRAIN, STRAIN_CAP)
    return np.stack([np.ones_like(phi), phi, strain, np.asarray(alignment, np.float64)], axis=1)


#: The local feedback law's inputs per robot, in order (:mod:`sb3_flocking.local_feedback`).
LOCAL_FEATURES: tuple[str, ...] = ("bias", "polarisation", "local polarisation",
                                   "alignment with the swarm", "alignment with the neighbours")


def local_features(headings: np.ndarray, links: np.ndarray, n_swarms: int) -> np.ndarray:
    """(B * n, 5): each robot's :data:`LOCAL_FEATURES`, from the (B * n,) headings of
    ``n_swarms`` swarms of n robots each (swarm by swarm) and their (M, 2) links on those
    flat indices. A robot's neighbourhood is itself and the robots it is linked to."""
    headings = np.asarray(headings, dtype=np.float64)
    links = np.asarray(links).reshape(-1, 2)
    if headings.ndim != 1 or n_swarms < 1 or headings.size % n_swarms:
        raise ValueError(f"headings must be (n_swarms * n,) with n_swarms={n_swarms}, got "
                         f"{headings.shape}")
    if links.size and (links.min() < 0 or links.max() >= headings.size):
        raise ValueError(f"links must index the {headings.size} robots, got indices "
                         f"{links.min()} to {links.max()}")
    n = headings.size // n_swarms
    u = np.exp(1j * headings)
    near = u.copy()  # each robot's own heading and its neighbours'
    np.add.at(near, links[:, 0], u[links[:, 1]])
    np.add.at(near, links[:, 1], u[links[:, 0]])
    count = 1.0 + np.bincount(links.ravel(), minlength=headings.size)
    mean = np.repeat(u.reshape(n_swarms, n).mean(axis=1), n)
    return np.stack([np.ones(headings.size), np.abs(mean), np.abs(near) / count,
                     np.cos(headings - np.angle(mean)), np.cos(headings - np.angle(near))],
                    axis=1)


def order_observation(
    polarisation: np.ndarray, mean_strain: np.ndarray, alignment: np.ndarray
) -> np.ndarray:
    """(B, 3) in [0, 1]: ``[phi, min(strain / FLOCK_STRAIN, STRAIN_CAP) / STRAIN_CAP, psi]``,
    the :func:`order_features` without the bias, the strain scaled to [0, 1]. A non-finite
    input stays non-finite (the env observes zeros then)."""
    obs = order_features(polarisation, mean_strain, alignment)[:, 1:]
    obs[:, 1] /= STRAIN_CAP
    return obs
