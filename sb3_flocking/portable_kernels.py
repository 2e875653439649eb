"""oneDNN held to its AVX2 kernels, so that a run gives the same bits on CPUs with and without
AVX-512.

torch runs its conv layers on a batch of observations on the CPU with oneDNN
(:class:`~sb3_flocking.policies.FlockCNN`, the grid and relative observations; one
observation it convolves without oneDNN), and oneDNN generates them for the widest vector
instructions the CPU has. Its AVX-512 kernels sum a float32 convolution in another order than
its AVX2 ones, so their outputs differ in the last bit, and the swarm's chaotic dynamics grow
one such difference of an action into another trajectory. The physics (numpy, numba) and the
linear layers gave the same bits on both kinds of CPU. The committed agents were trained and
evaluated on CPUs without AVX-512; on one with it, held to AVX2, they evaluate and retrain to
the bit (``examples/verify_evaluations.py``; docs/evaluation.md, "What reproduces, and how
closely").

oneDNN reads the limit from the environment once, before its first kernel is generated, so
``import sb3_flocking`` sets it (only an environment variable: torch is not imported), and
every process it starts inherits it. Where you set ``ONEDNN_MAX_CPU_ISA`` (or its old name
``DNNL_MAX_CPU_ISA``) yourself, yours is kept: ``ALL`` lifts the limit. A process that ran a
torch conv layer before importing the package keeps the kernels it had.
"""

from __future__ import annotations

import os

#: The environment variable oneDNN reads its limit from, and its old name.
ISA_VARIABLES = ("ONEDNN_MAX_CPU_ISA", "DNNL_MAX_CPU_ISA")
#: The limit the package sets: the widest instruction set of the CPUs that made the committed
#: runs. x86-64 only; oneDNN ignores a name it does not know, as on other architectures.
PORTABLE_ISA = "AVX2"


def hold_onednn_to_avx2() -> None:
    """Set ``ONEDNN_MAX_CPU_ISA=AVX2`` unless either of :data:`ISA_VARIABLES` is set."""
    if not any(name in os.environ for name in ISA_VARIABLES):
        os.environ[ISA_VARIABLES[0]] = PORTABLE_ISA


def onednn_isa_limit() -> str:
    """The limit in this process's environment, as ``NAME=value`` (or ``"none"``): what oneDNN
    reads at its first kernel. Set after that kernel, it is not the one in force;
    ``ONEDNN_VERBOSE=1`` makes oneDNN say its own (``isa:``)."""
    return next((f"{n}={os.environ[n]}" for n in ISA_VARIABLES if n in os.environ), "none")
