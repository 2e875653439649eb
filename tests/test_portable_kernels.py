"""oneDNN held to AVX2 by ``import sb3_flocking``, unless the user chose a limit."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys

import pytest

from sb3_flocking import portable_kernels
from sb3_flocking.portable_kernels import ISA_VARIABLES, PORTABLE_ISA, hold_onednn_to_avx2


@pytest.fixture
def no_limit(monkeypatch: pytest.MonkeyPatch) -> pytest.MonkeyPatch:
    for name in ISA_VARIABLES:  # set first, so that the variable's state is restored after
        monkeypatch.setenv(name, "x")
        monkeypatch.delenv(name)
    return monkeypatch


def test_the_limit_is_set_where_none_is(no_limit: pytest.MonkeyPatch) -> None:
    assert portable_kernels.onednn_isa_limit() == "none"
    hold_onednn_to_avx2()
    assert os.environ["ONEDNN_MAX_CPU_ISA"] == PORTABLE_ISA == "AVX2"
    assert portable_kernels.onednn_isa_limit() == "ONEDNN_MAX_CPU_ISA=AVX2"


@pytest.mark.parametrize("name", ISA_VARIABLES)
def test_a_limit_the_user_set_is_kept(no_limit: pytest.MonkeyPatch, name: str) -> None:
    no_limit.setenv(name, "ALL")
    hold_onednn_to_avx2()
    assert os.environ[name] == "ALL"
    assert all(other not in os.environ for other in ISA_VARIABLES if other != name)
    assert portable_kernels.onednn_isa_limit() == f"{name}=ALL"


def _import_in_a_fresh_process(env: dict[str, str]) -> dict:
    """A process that imports the package, and a process it starts after that."""
    code = ("import os, sys, json, subprocess, sb3_flocking\n"
            "child = subprocess.run([sys.executable, '-c', \"import os; "
            "print(os.environ.get('ONEDNN_MAX_CPU_ISA'))\"], capture_output=True, text=True)\n"
            "print(json.dumps({'limit': os.environ.get('ONEDNN_MAX_CPU_ISA'), "
            "'torch': 'torch' in sys.modules, 'child': child.stdout.strip()}))")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True, timeout=120)
    return json.loads(out.stdout)


def _env_without_a_limit() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k not in ISA_VARIABLES}


def test_import_sets_it_for_the_process_and_its_children_without_torch() -> None:
    env = _env_without_a_limit()
    assert _import_in_a_fresh_process(env) == {"limit": "AVX2", "torch": False, "child": "AVX2"}
    assert _import_in_a_fresh_process({**env, "ONEDNN_MAX_CPU_ISA": "ALL"})["limit"] == "ALL"


@pytest.mark.skipif(platform.machine().lower() not in ("x86_64", "amd64"),
                    reason="oneDNN's limit names x86-64 instruction sets")
@pytest.mark.parametrize("torch_first", [False, True])
def test_onednn_runs_its_conv_kernels_within_the_limit(torch_first: bool) -> None:
    """oneDNN's own report (ONEDNN_VERBOSE): the ISA it dispatches to is AVX2 or below, with
    torch imported before the package too (the limit is read at the first kernel)."""
    imports = "import torch, sb3_flocking" if torch_first else "import sb3_flocking, torch"
    code = f"{imports}; torch.nn.Conv2d(3, 8, 3)(torch.zeros(2, 3, 8, 8))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**_env_without_a_limit(), "ONEDNN_VERBOSE": "1"}, check=True,
                         timeout=120)
    isa = [line for line in out.stdout.splitlines() if ",isa:" in line]
    assert len(isa) == 1, out.stdout[-2000:]
    assert "AVX-512" not in isa[0] and "AMX" not in isa[0], isa[0]
    convs = [line for line in out.stdout.splitlines() if ",convolution," in line]
    assert convs and not any("avx512" in line for line in convs), convs
