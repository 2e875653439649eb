"""The decision interval's physics steps as one compiled loop (numba): the same equations as
:func:`sb3_flocking.integrators.advance`, without numpy's per-call overhead.

A v1 decision is 40 physics steps; in numpy each costs some 40 array operations of a few
microseconds whatever the swarm's size, so the interval would cost several times a v0 step
per simulated time unit. Compiled, a step of a 25-robot sheet is a few hundred floating-point
operations. ``benchmarks/bench_v1.py`` measures both paths.

The kernel follows the numpy path operation by operation but sums each robot's springs in
another order, so the two agree to rounding (1e-12 after 10 time units,
``tests/test_v1.py``), not to the bit; each path alone is deterministic. The dynamics are
chaotic, so over an episode that rounding grows: of 100 held-out swarms under a committed
agent, 3 flock at another time on the other path (docs/v1.md, "Cost"). numba is imported
on first use: ``import sb3_flocking`` stays light, and where numba is missing (or
``SB3_FLOCKING_NUMBA=0``), :func:`available` is False and the numpy path runs.
"""

from __future__ import annotations

import os
from functools import lru_cache
from typing import Any

import numpy as np

#: Integrator codes of the kernel, in the order of ``integrators.INTEGRATORS``.
CODES = {"euler": 0, "semi_implicit": 1, "heun": 2}


@lru_cache(maxsize=1)
def _compiled() -> Any | None:
    """The compiled kernel, or None without numba (or with ``SB3_FLOCKING_NUMBA=0``)."""
    if os.environ.get("SB3_FLOCKING_NUMBA", "1") == "0":
        return None
    try:
        from . import _kernel_loops
    except ImportError:  # no numba
        return None
    return _kernel_loops.advance


def available() -> bool:
    """Whether the compiled path runs (numba importable and not switched off)."""
    return _compiled() is not None


def nearest(zs: np.ndarray) -> np.ndarray | None:
    """The smallest robot distance of each swarm, ``zs`` (B, n) complex; None without the
    compiled path (the caller computes it in numpy)."""
    if _compiled() is None:
        return None
    from . import _kernel_loops

    return _kernel_loops.nearest(np.ascontiguousarray(zs))


def advance(
    z: np.ndarray, theta: np.ndarray, robot_k: np.ndarray, link_k: np.ndarray,
    beta: np.ndarray, alpha: np.ndarray, first: np.ndarray, second: np.ndarray,
    rest: np.ndarray, v0: float, dt: float, d_r: float, d_theta: float, integrator: str,
    noise_angle: np.ndarray, noise_xi: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``len(noise_xi)`` physics steps; every per-robot array (N,), per-link (M,). The force
    on robot i is ``robot_k[i] * sum_l link_k[l] * (spring l's pull on i)``. Returns new
    positions, headings, the forces and link lengths at the new positions."""
    kernel = _compiled()
    if kernel is None:  # integrators.advance(compiled=True) without numba
        raise RuntimeError("numba is not available: use integrators.advance with compiled=None "
                           "or False (numpy)")
    forces = np.empty_like(z)
    lengths = np.empty(len(first))
    z, theta = z.copy(), theta.copy()
    kernel(z, theta, robot_k, link_k, beta, alpha, first, second, 1.0 / rest, v0, dt, d_r, d_theta,
           CODES[integrator], noise_angle, noise_xi, forces, lengths)
    return z, theta, forces, lengths
