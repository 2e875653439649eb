"""Time integration of eq. 1 and 2 over one decision interval: several physics steps, fused.

The paper steps the equations by Euler integration ("We used the Euler integration method";
it gives no dt), which v0 takes at dt = 1. Around a translating flock,
heading errors and sideways displacements form an undamped oscillation that explicit Euler
amplifies at every step (8 % per step for a shear-stiff lattice at the middle of the action
box), so a sheet that resists shear never settles at dt = 1. The schemes here, chosen between
by the convergence study in docs/v1.md ("Time integration"):

* ``"euler"``: explicit Euler, every right-hand side at time t (the paper's);
* ``"semi_implicit"``: semi-implicit (symplectic) Euler: the heading first, from the forces
  at time t, then the position along the *new* heading; one force evaluation per step, as
  Euler, but the heading/position oscillation no longer grows;
* ``"heun"``: Heun's method (explicit trapezoid, RK2): two force evaluations per step.

The heading noise is Euler-Maruyama in every scheme (D_theta sqrt(dt) xi, added once per
step) and the random force e_i is held over the step. numpy only.
"""

from __future__ import annotations

import math

import numpy as np

from . import kernels, physics

INTEGRATORS = ("euler", "semi_implicit", "heun")


def _rates(
    forces: np.ndarray, n: np.ndarray, beta: np.ndarray, alpha: np.ndarray,
    params: physics.AESParams, noise_angle: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray]:
    """dz/dt and dtheta/dt of eq. 1 and 2 (without the heading noise)."""
    g = forces + params.d_r * np.exp(1j * noise_angle) if params.d_r else forces
    g_n = g * n.conj()  # real part g . n, imaginary part g . n_perp
    return (params.v0 + alpha * g_n.real) * n, beta * g_n.imag


def link_gains(k: np.ndarray, topology: physics.Topology) -> np.ndarray | None:
    """Each link's gain, the mean of its two robots' k, where the robots' k differ (the
    individual mode); None where one k is shared (then k_i f_i is the same force)."""
    k = np.asarray(k)
    if k.size != topology.n_total:
        return None
    return 0.5 * (k.take(topology.first) + k.take(topology.second))


def spring_forces(
    z: np.ndarray, topology: physics.Topology, k: np.ndarray, per_link: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """The spring forces (N,) and link lengths (M,) at ``z``: eq. 3 with robot i's gain
    k_i, or with ``per_link`` gains (:func:`link_gains`) so that f_ij = -f_ji holds for any
    per-robot k (Newton's third law: the sheet cannot push itself)."""
    s = physics.springs(z, topology, per_link)
    return (s.forces(k) if per_link is None else s.unit_forces), s.lengths


def advance(
    z: np.ndarray,
    theta: np.ndarray,
    gains: tuple[np.ndarray, np.ndarray, np.ndarray],
    topology: physics.Topology,
    params: physics.AESParams,
    integrator: str,
    noise_angle: np.ndarray | None,
    noise_xi: np.ndarray,
    symmetric: bool = True,
    compiled: bool | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Advance the swarms ``len(noise_xi)`` physics steps of ``params.dt`` with fixed gains:
    :func:`advance_numpy`'s equations, run by the compiled kernel (:mod:`sb3_flocking.kernels`)
    where numba is there (``compiled=None``), or by numpy (``compiled=False``). The two agree
    to rounding, not to the bit."""
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
    use_kernel = kernels.available() if compiled is None else compiled
    if not use_kernel:
        return advance_numpy(z, theta, gains, topology, params, integrator, noise_angle,
                             noise_xi, symmetric)
    n = topology.n_total
    k, beta, alpha = (np.ascontiguousarray(np.broadcast_to(np.asarray(g, np.float64), n))
                      for g in gains)
    per_link = link_gains(k, topology) if symmetric else None
    ones_links = np.ones(len(topology.first))
    robot_k, link_k = (np.ones(n), per_link) if per_link is not None else (k, ones_links)
    angle = np.zeros((len(noise_xi), 0)) if noise_angle is None else np.ascontiguousarray(
        noise_angle)
    return kernels.advance(z, theta, robot_k, link_k, beta, alpha, topology.first,
                           topology.second, topology.rest_lengths, params.v0, params.dt,
                           params.d_r, params.d_theta, integrator, angle,
                           np.ascontiguousarray(noise_xi))


def advance_numpy(
    z: np.ndarray,
    theta: np.ndarray,
    gains: tuple[np.ndarray, np.ndarray, np.ndarray],
    topology: physics.Topology,
    params: physics.AESParams,
    integrator: str,
    noise_angle: np.ndarray | None,
    noise_xi: np.ndarray,
    symmetric: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Advance the swarms ``len(noise_xi)`` physics steps of ``params.dt`` with fixed gains.

    :param gains: per-robot ``(k, beta, alpha)``, each (N,) or broadcastable.
    :param noise_angle: (m, N) directions of e_i, or None when ``params.d_r`` is 0.
    :param noise_xi: (m, N) standard normal heading noise, one row per physics step.
    :param symmetric: per-robot k act through link gains (:func:`spring_forces`); only for
        per-robot gains (with a shared k, k_i f_i is the same force, and is what a lone
        swarm and a batch both compute, to the bit).
    :return: the positions, headings, spring forces and link lengths after the m steps.
    """
    k, beta, alpha = gains
    per_link = link_gains(k, topology) if symmetric else None
    dt = params.dt
    sigma = params.d_theta * math.sqrt(dt)
    f, lengths = spring_forces(z, topology, k, per_link)
    for s in range(len(noise_xi)):
        angle = None if noise_angle is None else noise_angle[s]
        kick = sigma * noise_xi[s]
        n = np.exp(1j * theta)
        if integrator == "euler":
            dz, dtheta = _rates(f, n, beta, alpha, params, angle)
            z = z + dt * dz
            theta = theta + dt * dtheta + kick
        elif integrator == "semi_implicit":
            g = f + params.d_r * np.exp(1j * angle) if params.d_r else f
            theta = theta + dt * beta * (g * n.conj()).imag + kick
            n = np.exp(1j * theta)
            z = z + dt * (params.v0 + alpha * (g * n.conj()).real) * n
        elif integrator == "heun":
            dz0, dth0 = _rates(f, n, beta, alpha, params, angle)
            z1, th1 = z + dt * dz0, theta + dt * dth0 + kick
            f1, _ = spring_forces(z1, topology, k, per_link)
            dz1, dth1 = _rates(f1, np.exp(1j * th1), beta, alpha, params, angle)
            z = z + 0.5 * dt * (dz0 + dz1)
            theta = theta + 0.5 * dt * (dth0 + dth1) + kick
        else:
            raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
        theta = physics.wrap_angle(theta)
        f, lengths = spring_forces(z, topology, k, per_link)
    return z, theta, f, lengths
