"""Time integration of eq. 1 and 2 over one decision interval: several physics steps, fused.

The paper steps the equations by explicit Euler at dt = 1. Around a translating flock,
heading errors and sideways displacements form an undamped oscillation that explicit Euler
amplifies at every step (8 % per step for a shear-stiff lattice at the middle of the action
box), so a sheet that resists shear never settles at dt = 1. The schemes here, chosen between
by the convergence study in docs/physics.md ("Time integration"):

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

from . import model

INTEGRATORS = ("euler", "semi_implicit", "heun")


def _rates(
    forces: np.ndarray, n: np.ndarray, beta: np.ndarray, alpha: np.ndarray,
    params: model.AESParams, noise_angle: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray]:
    """dz/dt and dtheta/dt of eq. 1 and 2 (without the heading noise)."""
    g = forces + params.d_r * np.exp(1j * noise_angle) if params.d_r else forces
    g_n = g * n.conj()  # real part g . n, imaginary part g . n_perp
    return (params.v0 + alpha * g_n.real) * n, beta * g_n.imag


def advance(
    z: np.ndarray,
    theta: np.ndarray,
    gains: tuple[np.ndarray, np.ndarray, np.ndarray],
    topology: model.Topology,
    params: model.AESParams,
    integrator: str,
    noise_angle: np.ndarray | None,
    noise_xi: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, model.Springs]:
    """Advance the swarms ``len(noise_xi)`` physics steps of ``params.dt`` with fixed gains.

    :param gains: per-robot ``(k, beta, alpha)``, each (N,) or broadcastable.
    :param noise_angle: (m, N) directions of e_i, or None when ``params.d_r`` is 0.
    :param noise_xi: (m, N) standard normal heading noise, one row per physics step.
    :return: the positions, headings and springs (at the new positions, k = 1) after the
        m steps.
    """
    k, beta, alpha = gains
    dt = params.dt
    sigma = params.d_theta * math.sqrt(dt)
    springs = model.springs(z, topology)
    for s in range(len(noise_xi)):
        angle = None if noise_angle is None else noise_angle[s]
        kick = sigma * noise_xi[s]
        n = np.exp(1j * theta)
        f = springs.forces(k)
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
            f1 = model.springs(z1, topology).forces(k)
            dz1, dth1 = _rates(f1, np.exp(1j * th1), beta, alpha, params, angle)
            z = z + 0.5 * dt * (dz0 + dz1)
            theta = theta + 0.5 * dt * (dth0 + dth1) + kick
        else:
            raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
        theta = model.wrap_angle(theta)
        springs = model.springs(z, topology)
    return z, theta, springs
