"""The compiled loops of :mod:`sb3_flocking.kernels` (imports numba: load it through
``kernels``, which falls back to numpy without it)."""

import math

import numpy as np
from numba import njit

#: fastmath: it lets LLVM assume no NaN or inf, which nothing here tests for (a swarm that
#: blows up is caught by the env, on the way, by its mean spring force: envs/core.py,
#: DIVERGED_FORCE_V1), and reassociate. No loop here sums across robots, so every robot's
#: arithmetic is the same whatever the batch: a swarm of a batch follows a lone swarm to the
#: bit (tests/test_vec_env.py). About 1.6x faster than without.
FAST = True


@njit(cache=True, nogil=True, fastmath=FAST)
def nearest(zs):
    """The smallest distance between two robots of each swarm, zs (B, n) complex."""
    out = np.empty(zs.shape[0])
    for b in range(zs.shape[0]):
        best = np.inf
        for i in range(zs.shape[1]):
            for j in range(i + 1, zs.shape[1]):
                d = zs[b, i] - zs[b, j]
                dd = d.real * d.real + d.imag * d.imag
                if dd < best:
                    best = dd
        out[b] = math.sqrt(best)
    return out


@njit(cache=True, nogil=True, error_model="numpy", fastmath=FAST)
def _springs(z, robot_k, link_k, first, second, inv_rest, out, lengths):
    """Eq. 3 at ``z`` into ``out`` (and the link lengths into ``lengths``); ``inv_rest`` is
    1 / l_ij, computed once per decision."""
    out[:] = 0.0
    # Links come sorted by their first robot: its pulls add up in a local sum, written once,
    # so that consecutive links do not wait on each other's store to out[i].
    current, acc = -1, 0j
    for m in range(len(first)):
        i, j = first[m], second[m]
        if i != current:
            if current >= 0:
                out[current] += acc
            current, acc = i, 0j
        r = z[i] - z[j]
        length = math.sqrt(r.real * r.real + r.imag * r.imag)
        lengths[m] = length
        if length > 0.0:  # -(|r| - l) / (l |r|) = 1 / |r| - 1 / l
            push = (link_k[m] * (1.0 / length - inv_rest[m])) * r
            acc += push
            out[j] -= push
    if current >= 0:
        out[current] += acc
    for i in range(len(out)):
        out[i] *= robot_k[i]


@njit(cache=True, nogil=True, error_model="numpy", fastmath=FAST)
def _wrap(a):
    """To [-pi, pi): a heading moves far less than a turn per step, so a subtraction
    nearly always does (the modulo is the fallback)."""
    if -math.pi <= a < math.pi:
        return a
    y = (a + math.pi) % (2.0 * math.pi)
    if y >= 2.0 * math.pi:  # rounded up from a hair below a multiple of 2 pi: -pi, never pi
        y = 0.0
    return y - math.pi


@njit(cache=True, nogil=True, error_model="numpy", fastmath=FAST)
def _project(f, d_r, angle, nh):
    """g = f + D_r e (the random force) and g conj(n) for the heading vector n (g . n in its
    real part, g . n_perp in its imaginary part), as integrators._rates reads them."""
    g = f
    if d_r != 0.0:
        g += d_r * complex(math.cos(angle), math.sin(angle))
    return g, g * nh.conjugate()


@njit(cache=True, nogil=True, error_model="numpy", fastmath=FAST)
def _turned(nh, delta, heading):
    """exp(i heading) for heading = arg(nh) + delta: nh turned by delta, through the Taylor
    series of exp(i delta) to its 13th power where |delta| < 0.25 (the remainder is below
    1e-19: the same to rounding as cos and sin, at a third of their cost), else cos and sin."""
    if abs(delta) < 0.25:
        d2 = delta * delta
        c = 1.0 - d2 / 2 * (1.0 - d2 / 12 * (1.0 - d2 / 30 * (1.0 - d2 / 56 * (
            1.0 - d2 / 90 * (1.0 - d2 / 132)))))
        s = delta * (1.0 - d2 / 6 * (1.0 - d2 / 20 * (1.0 - d2 / 42 * (1.0 - d2 / 72 * (
            1.0 - d2 / 110 * (1.0 - d2 / 156))))))
        return nh * complex(c, s)
    return complex(math.cos(heading), math.sin(heading))


@njit(cache=True, nogil=True, error_model="numpy", fastmath=FAST)
def advance(z, theta, robot_k, link_k, beta, alpha, first, second, inv_rest, v0, dt, d_r,
            d_theta, code, noise_angle, noise_xi, forces, lengths):
    """``noise_xi.shape[0]`` physics steps in place on ``z`` and ``theta``; the forces and
    link lengths at the end into ``forces`` and ``lengths`` (see kernels.advance)."""
    n = len(z)
    sigma = d_theta * math.sqrt(dt)
    f1 = np.empty_like(z)
    z1 = np.empty_like(z)
    th1 = np.empty(n)
    dz0 = np.empty_like(z)
    dth0 = np.empty(n)
    n0 = np.empty_like(z)  # Heun: the heading vectors at the step's start
    turn = np.empty(n)  # ... and the predictor's turn of each heading
    _springs(z, robot_k, link_k, first, second, inv_rest, forces, lengths)
    for s in range(noise_xi.shape[0]):
        for i in range(n):
            angle = noise_angle[s, i] if d_r != 0.0 else 0.0
            nh = complex(math.cos(theta[i]), math.sin(theta[i]))
            g, gn = _project(forces[i], d_r, angle, nh)
            kick = sigma * noise_xi[s, i]
            if code == 0:  # explicit Euler
                z[i] = z[i] + dt * ((v0 + alpha[i] * gn.real) * nh)
                theta[i] = _wrap(theta[i] + dt * (beta[i] * gn.imag) + kick)
            elif code == 1:  # semi-implicit: the heading first, then along the new one
                delta = dt * beta[i] * gn.imag + kick
                t = theta[i] + delta
                nn = _turned(nh, delta, t)
                z[i] = z[i] + dt * (v0 + alpha[i] * (g * nn.conjugate()).real) * nn
                theta[i] = _wrap(t)
            else:  # Heun: the predictor here, the corrector below
                dz0[i] = (v0 + alpha[i] * gn.real) * nh
                dth0[i] = beta[i] * gn.imag
                z1[i] = z[i] + dt * dz0[i]
                turn[i] = dt * dth0[i] + kick
                th1[i] = theta[i] + turn[i]
                n0[i] = nh
        if code == 2:
            _springs(z1, robot_k, link_k, first, second, inv_rest, f1, lengths)
            for i in range(n):
                angle = noise_angle[s, i] if d_r != 0.0 else 0.0
                nh = _turned(n0[i], turn[i], th1[i])
                _, gn = _project(f1[i], d_r, angle, nh)
                z[i] = z[i] + 0.5 * dt * (dz0[i] + (v0 + alpha[i] * gn.real) * nh)
                theta[i] = _wrap(theta[i] + 0.5 * dt * (dth0[i] + beta[i] * gn.imag)
                                 + sigma * noise_xi[s, i])
        _springs(z, robot_k, link_k, first, second, inv_rest, forces, lengths)
