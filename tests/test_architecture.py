"""The import rules of docs/architecture.md, read from every module's source with ``ast``.

Imports inside functions count as much as those at the top: a lazy import from a lower layer
to a higher one is a circle all the same.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "sb3_flocking"

#: The layer of each module (docs/architecture.md), from the bottom.
LAYERS: dict[str, int] = {
    "settings": 1, "validation": 1, "version": 1, "_deprecation": 1, "atomic": 1,
    "portable_kernels": 1, "stops": 1, "extras": 1,
    "physics": 2, "model": 2, "sheet": 2, "integrators": 2, "criterion": 2, "kernels": 2,
    "_kernel_loops": 2,
    "envs": 3, "envs.config": 3, "envs.core": 3, "envs.flock_env": 3, "envs.rendering": 3,
    "envs.batch_rollout": 3, "envs.lookahead": 3, "envs.vec_env": 3, "recipes": 3,
    "envs.actions": 3, "envs.episodes": 3, "envs.registry": 3, "train_config": 3, "sweep_settings": 3,
    "sweep.space": 3,  # the deprecated alias of sweep_settings
    "wrappers": 4, "vec_wrappers": 4, "policies": 4, "callbacks": 4, "modelspec": 4,
    "fold_repair": 3,
    "runfiles": 4, "noise": 4, "imitation": 4, "hyperparams": 4, "hyperparams.__main__": 4,
    "ddpg": 5, "training": 5, "evaluation": 5, "baselines": 5, "feedback": 5, "sweep": 5,
    "selection": 5, "local_feedback": 5, "zoo": 5,
    "sweep.scoring": 5, "sweep.storage": 5, "sweep.worker": 5, "sweep.tables": 5,
    "cli": 6, "cli.options": 6, "cli.commands": 6, "cli.__main__": 6,
    "": 6,  # "" is the package's __init__
}
#: Within the orchestration layer: what each module may import.
_SWEEP = {"ddpg", "training", "evaluation"}
ORCHESTRATION = {
    "ddpg": {"local_feedback"}, "training": {"ddpg", "selection", "local_feedback"},
    "evaluation": set(), "baselines": set(),
    "selection": {"evaluation"},
    "feedback": set(), "local_feedback": {"feedback"},
    "zoo": {"ddpg", "local_feedback"},  # the recipe's imitation, as ddpg builds it
    "sweep": _SWEEP, "sweep.scoring": _SWEEP, "sweep.storage": set(),
    "sweep.tables": {"sweep.storage"}, "sweep.worker": _SWEEP | {"sweep.scoring", "sweep.storage",
                                                                  "sweep.tables"},
}
HEAVY = ("torch", "stable_baselines3", "optuna")


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _imports(name: str) -> tuple[set[str], set[str], list[str]]:
    """(modules of this package, other top-level modules, names taken from the root package)
    that module ``name`` imports anywhere in its source."""
    path = MODULES[name]
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    package = [p for p in package if p]
    internal, external, from_root = set(), set(), []
    tree = ast.parse(path.read_text(encoding="utf-8"))
    # Imports for type hints only (``if TYPE_CHECKING:``) load nothing.
    typing_only = {id(n) for block in ast.walk(tree) if isinstance(block, ast.If)
                   and isinstance(block.test, ast.Name) and block.test.id == "TYPE_CHECKING"
                   for n in ast.walk(block)}
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name == "sb3_flocking" or alias.name.startswith("sb3_flocking."):
                    internal.add(alias.name.removeprefix("sb3_flocking").lstrip("."))
                else:
                    external.add(alias.name.split(".")[0])
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - (node.level - 1)]
            elif node.module and node.module.split(".")[0] == "sb3_flocking":
                base, node_module = [], node.module.removeprefix("sb3_flocking").lstrip(".")
                node = ast.ImportFrom(module=node_module or None, names=node.names, level=1)
            else:
                external.add((node.module or "").split(".")[0])
                continue
            if node.module:
                internal.add(".".join([*base, *node.module.split(".")]))
                continue
            for alias in node.names:  # from . import x: x must be a submodule
                target = ".".join([*base, alias.name])
                if target in MODULES:
                    internal.add(target)
                else:
                    from_root.append(f"{'.'.join(base) or 'sb3_flocking'}.{alias.name}")
    return internal, external, from_root


@pytest.mark.parametrize("name", sorted(MODULES), ids=lambda n: n or "__init__")
def test_imports_follow_the_layers(name: str) -> None:
    assert name in LAYERS, f"{name}: add it to LAYERS here and to docs/architecture.md"
    internal, external, from_root = _imports(name)
    assert not from_root, f"{name} imports names of a package __init__: {from_root}"
    layer = LAYERS[name]
    up = sorted(m for m in internal if LAYERS[m] > layer)
    assert not up, f"{name} (layer {layer}) imports a higher layer: {up}"
    if name != "" and name.split(".")[0] != "cli":
        assert "cli" not in internal, f"{name} imports cli"
    if name in ORCHESTRATION:
        peers = {m for m in internal if m in ORCHESTRATION} - {name}
        assert peers <= ORCHESTRATION[name], f"{name} imports {sorted(peers - ORCHESTRATION[name])}"
    if layer <= 3 and name != "envs.vec_env":
        heavy = sorted(set(external) & set(HEAVY))
        assert not heavy, f"{name} imports {heavy}"


def test_the_bottom_layers_import_almost_nothing() -> None:
    stdlib = set(sys.stdlib_module_names) | {"__future__"}
    for name in ("settings", "validation", "version", "_deprecation", "atomic",
                 "portable_kernels", "stops"):
        internal, external, _ = _imports(name)
        # _deprecation (standard library only) is how any layer retires a name
        allowed = set() if name == "_deprecation" else {"_deprecation"}
        assert internal <= allowed and external <= stdlib, (name, internal, external - stdlib)
    internal, external, _ = _imports("physics")
    assert not internal and external <= stdlib | {"numpy"}, external - stdlib
    # model.py, the former name of physics.py, is only the alias
    assert _imports("model")[0] == {"physics", "_deprecation"}
    for name in ("sheet", "integrators", "criterion", "kernels"):  # the physics' other modules
        internal, external, _ = _imports(name)
        assert internal <= {"physics", "kernels", "_kernel_loops"}, (name, internal)
        assert external <= stdlib | {"numpy"}, (name, external - stdlib)
    _, external, _ = _imports("_kernel_loops")  # the compiled loops: numba, loaded on use
    assert external <= stdlib | {"numpy", "numba"}, external - stdlib


def test_the_architecture_page_names_every_module() -> None:
    text = (PACKAGE.parent / "docs" / "architecture.md").read_text(encoding="utf-8")
    missing = [n for n in MODULES if n and f"`{n.replace('.', '/')}" not in text
               and f"`{n}" not in text]
    assert not missing, f"docs/architecture.md does not describe {missing}"
