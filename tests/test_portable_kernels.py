"""oneDNN held to AVX2 by ``import sb3_flocking``, unless the user chose a limit."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from sb3_flocking import portable_kernels
from sb3_flocking.portable_kernels import ISA_VARIABLES, PORTABLE_ISA, hold_onednn_to_avx2


@pytest.fixture
def no_limit(monkeypatch: pytest.MonkeyPatch) -> pytest.MonkeyPatch:
    for name in ISA_VARIABLES:
        monkeypatch.delenv(name, raising=False)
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
    code = ("import os, sys, json, sb3_flocking; print(json.dumps({'limit': "
            "os.environ.get('ONEDNN_MAX_CPU_ISA'), 'torch': 'torch' in sys.modules}))")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True, timeout=120)
    return json.loads(out.stdout)


def test_import_sets_it_for_the_process_and_its_children_without_torch() -> None:
    env = {k: v for k, v in os.environ.items() if k not in ISA_VARIABLES}
    assert _import_in_a_fresh_process(env) == {"limit": "AVX2", "torch": False}
    assert _import_in_a_fresh_process({**env, "ONEDNN_MAX_CPU_ISA": "ALL"})["limit"] == "ALL"
