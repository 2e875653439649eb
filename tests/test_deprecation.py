"""Retired names warn and resolve to their new home; the project itself imports every name
from the module that owns it (read with ``ast`` from the package, tests, examples, benchmarks
and the docs' code)."""

from __future__ import annotations

import ast
import importlib
import re
import sys
import types
import warnings
from pathlib import Path

import pytest

from sb3_flocking import _deprecation
from sb3_flocking._deprecation import REMOVAL, RETIRED, lazy_exports, resolve, retire

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "sb3_flocking"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


#: Every module of the package but the ``__main__`` ones (importing those runs them).
MODULES = sorted(_module_name(p) for p in PACKAGE.rglob("*.py") if p.name != "__main__.py")
#: Modules that are themselves retired: importing one warns.
RETIRED_MODULES = {"sb3_flocking.model": "sb3_flocking.physics",
                   "sb3_flocking.sweep.space": "sb3_flocking.sweep_settings"}


def _retired() -> dict[str, dict[str, str]]:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # importing the package warns of nothing
        for name in MODULES:
            if name not in RETIRED_MODULES:
                importlib.import_module(name)
    return RETIRED


def _own_names(module: str) -> tuple[set[str], set[str]]:
    """(names a module defines, names it imports) at its top level, read from its source."""
    path = ROOT.joinpath(*module.split("."))
    path = path / "__init__.py" if path.is_dir() else path.with_suffix(".py")
    defined, imported = set(), set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            defined.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            defined |= {n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name)}
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            imported |= {(a.asname or a.name).split(".")[0] for a in node.names}
    return defined, imported - defined


def _absolute(node: ast.ImportFrom, importer: str, is_package: bool) -> str | None:
    if not node.level:
        return node.module
    base = importer.split(".") if is_package else importer.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join([*base, *([node.module] if node.module else [])])


def _sources() -> list[tuple[str, str, bool, str]]:
    """(label, module name or "", is a package __init__, source) of every place that imports
    the package: its modules, the tests, examples and benchmarks, the docs' code."""
    out = []
    for folder in ("sb3_flocking", "tests", "examples", "benchmarks"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            name = _module_name(path) if folder == "sb3_flocking" else ""
            out.append((str(path.relative_to(ROOT)), name, path.name == "__init__.py",
                        path.read_text(encoding="utf-8")))
    for path in sorted((ROOT / "docs").rglob("*.md")) + [ROOT / "README.md"]:
        text = path.read_text(encoding="utf-8")
        blocks = re.findall(r"```(?:python|py)\n(.*?)```", text, re.S)
        # Inline and console snippets too: any ``from sb3_flocking... import ...`` statement.
        blocks += re.findall(r"^\s*(from sb3_flocking[\w.]* import \([^)]*\)|"
                             r"from sb3_flocking[\w.]* import [^\n`;]*)", text, re.M)
        for i, block in enumerate(blocks):
            out.append((f"{path.relative_to(ROOT)}[{i}]", "", False, block))
    return out


def _bad_imports(source: str, importer: str, is_package: bool,
                 retired: dict[str, dict[str, str]]) -> list[str]:
    try:
        tree = ast.parse(source)
    except SyntaxError:  # a doc snippet with a prompt or an ellipsis: its import lines alone
        lines = [ln.strip() for ln in source.splitlines() if ln.strip().startswith("from ")]
        tree = ast.parse("\n".join(ln for ln in lines if _parses(ln)))
    aliases: dict[str, str] = {}  # local name -> package module, for ``alias.name`` reads
    bad = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            bad += [f"{a.name} (retired)" for a in node.names if a.name in RETIRED_MODULES]
            for a in node.names:
                if a.name.startswith("sb3_flocking") and a.asname:
                    aliases[a.asname] = a.name
        elif isinstance(node, ast.ImportFrom):
            module = _absolute(node, importer, is_package)
            if not module or not module.startswith("sb3_flocking"):
                continue
            if module in RETIRED_MODULES:
                bad.append(f"{module} (retired: {RETIRED_MODULES[module]})")
            for a in node.names:
                if f"{module}.{a.name}" in RETIRED_MODULES:
                    bad.append(f"{module}.{a.name} (retired: {RETIRED_MODULES[f'{module}.{a.name}']})")
                if f"{module}.{a.name}" in MODULES:
                    aliases[a.asname or a.name] = f"{module}.{a.name}"
                elif a.name in retired.get(module, {}):
                    bad.append(f"{module}:{a.name} (retired: {retired[module][a.name]})")
                elif module in MODULES and not _is_package(module) and a.name != "*":
                    defined, imported = _own_names(module)
                    if a.name in imported:
                        bad.append(f"{module}:{a.name} (imported there, not defined)")
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                and node.value.id in aliases
                and node.attr in retired.get(aliases[node.value.id], {})):
            bad.append(f"{aliases[node.value.id]}.{node.attr} (retired)")
    return bad


def _parses(line: str) -> bool:
    try:
        ast.parse(line)
    except SyntaxError:
        return False
    return True


def _is_package(module: str) -> bool:
    return ROOT.joinpath(*module.split("."), "__init__.py").exists()


def test_the_project_imports_each_name_from_its_owner() -> None:
    retired = _retired()
    bad = {label: found for label, module, is_package, source in _sources()
           if (found := _bad_imports(source, module, is_package, retired))}
    assert not bad, f"import these from the module that owns them: {bad}"


def test_the_docs_and_docstrings_name_each_thing_by_its_home() -> None:
    retired = _retired()
    pattern = re.compile(r"sb3_flocking((?:\.\w+)*)\.(\w+)")
    files = [p for folder in ("sb3_flocking", "examples", "docs") for p in (ROOT / folder).rglob("*")
             if p.suffix in (".py", ".md", ".yml")] + [ROOT / "README.md"]
    bad = [f"{p.relative_to(ROOT)}: sb3_flocking{m[1]}.{m[2]}" for p in files
           for m in pattern.finditer(p.read_text(encoding="utf-8"))
           if m[2] in retired.get(f"sb3_flocking{m[1]}", {})]
    assert not bad, bad


def test_the_checker_finds_a_retired_import() -> None:
    retired = _retired()
    src = ("from sb3_flocking.training import TrainConfig, run_training\n"
           "from sb3_flocking import evaluation as ev\nev.summarise\n"
           "from sb3_flocking.envs.config import ACTION_MODES\n")
    assert _bad_imports(src, "", False, retired) == [
        "sb3_flocking.training:TrainConfig (retired: sb3_flocking.train_config:TrainConfig)",
        "sb3_flocking.envs.config:ACTION_MODES (imported there, not defined)",
        "sb3_flocking.evaluation.summarise (retired)",
    ]


def _retired_names() -> list[tuple[str, str]]:
    return sorted((m, n) for m, table in _retired().items() for n in table)


@pytest.mark.parametrize(("module", "name"), _retired_names(), ids="{0[0]}.{0[1]}".format)
def test_a_retired_name_warns_and_is_its_new_home(module: str, name: str) -> None:
    owner = importlib.import_module(module)
    target = RETIRED[module][name]
    with pytest.warns(DeprecationWarning, match=rf"{re.escape(module)}\.{name} is deprecated "
                      rf"and will be removed in {REMOVAL}: use {re.escape(target.replace(':', '.'))}"):
        old = getattr(owner, name)
    assert old is resolve(target)
    assert name not in dir(owner)
    # the new home owns it: it defines the name, and does not hand it out from elsewhere
    home, _, attr = target.partition(":")
    name_there = attr.split(".")[0]  # "TRAIN.learning_rate": a field of TRAIN
    assert name_there not in RETIRED.get(home, {})
    assert name_there in _own_names(home)[0] or _is_package(home), \
        f"{home} does not define {name_there}"


def test_every_re_export_is_retired_and_the_changelog_lists_it() -> None:
    retired = _retired()
    assert sum(map(len, retired.values())) >= 60
    changelog = (ROOT / "docs" / "changelog.md").read_text(encoding="utf-8")
    assert REMOVAL in changelog
    missing = [f"{m}.{n}" for m, table in retired.items() for n in table
               if f"`{n}`" not in changelog]
    assert not missing, f"docs/changelog.md does not list {missing}"
    # no silent re-export is left: a name imported only to be handed out
    silent = [str(p.relative_to(ROOT)) for p in PACKAGE.rglob("*.py")
              if "noqa: F401" in p.read_text(encoding="utf-8") and p.name != "storage.py"]
    assert not silent, silent


def test_retire_and_lazy_exports_check_their_tables(monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(ValueError, match="target must be 'sb3_flocking.module:name'"):
        lazy_exports("x", {"a": "numpy:pi"})
    with pytest.raises(ValueError, match="got 'sb3_flocking.physics:'"):
        retire("x", {"a": "sb3_flocking.physics:"})
    fake = types.ModuleType("sb3_flocking._fake")
    monkeypatch.setitem(sys.modules, fake.__name__, fake)
    fake.__getattr__ = lazy_exports(fake.__name__, {"TRAIN": "sb3_flocking.settings:TRAIN"})
    from sb3_flocking.settings import TRAIN

    assert fake.TRAIN is TRAIN and fake.__dict__["TRAIN"] is TRAIN  # kept after the first read
    with pytest.raises(AttributeError, match="has no attribute 'nothing'"):
        fake.nothing


def test_a_renamed_argument_is_still_taken_with_a_warning() -> None:
    from sb3_flocking.baselines import evaluate_gains
    from sb3_flocking.envs.config import FlockConfig
    from sb3_flocking.modelspec import FlockModelSpec, check_model_matches

    config = FlockConfig(n_robots=9)
    gains = [[1.0, 1.5, 0.035]]
    new, _ = evaluate_gains(config, gains, [0], action_weight=2.0, episode_steps=5)
    with pytest.warns(DeprecationWarning, match=r"evaluate_gains\(w_action=...\) is deprecated "
                      rf"and will be removed in {REMOVAL}: use action_weight="):
        old, _ = evaluate_gains(config, gains, [0], w_action=2.0, episode_steps=5)
    assert old.tolist() == new.tolist()
    spec = FlockModelSpec(config=config)
    with pytest.warns(DeprecationWarning, match=r"check_model_matches\(robots=...\)"):
        with pytest.raises(ValueError, match="but n_robots 25 was asked for"):
            check_model_matches(spec, robots=25)
    with pytest.raises(TypeError, match="got 'action_mode' and its former name 'mode'"):
        check_model_matches(spec, mode="individual", action_mode="individual")


def test_the_changelog_lists_every_renamed_argument() -> None:
    _retired()
    changelog = (ROOT / "docs" / "changelog.md").read_text(encoding="utf-8")
    missing = [f"{where}({old})" for where, table in _deprecation.RENAMED.items()
               for old, new in table.items()
               if f"`{where.rsplit('.', 1)[1]}`" not in changelog or f"`{old}`" not in changelog]
    assert not missing, missing


@pytest.mark.parametrize(("old", "name"), [
    ("sb3_flocking.model", "AESParams, _sorted_links"),
    ("sb3_flocking.sweep.space", "SweepSettings"),
])
def test_a_retired_module_warns_and_is_its_new_home(old: str, name: str) -> None:
    import subprocess

    new = RETIRED_MODULES[old]
    first = name.split(",")[0]
    code = (f"import warnings, {new} as new\n"
            "with warnings.catch_warnings(record=True) as w:\n"
            "    warnings.simplefilter('always')\n"
            f"    from {old} import {name}\n"
            f"    import {old} as old\n"
            f"assert old is new and {first} is new.{first}, old\n"
            "print(w[0].category.__name__, w[0].message)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT).stdout
    assert out.startswith(f"DeprecationWarning {old} is deprecated and will be "
                          f"removed in {REMOVAL}: use {new}")


def test_the_sweeps_former_steps_setting_warns_and_is_its_total_steps() -> None:
    from sb3_flocking.settings import SWEEP
    from sb3_flocking.sweep_settings import default_trial

    with pytest.warns(DeprecationWarning, match=rf"SweepDefaults.steps is deprecated and will be "
                      rf"removed in {REMOVAL}: use SweepDefaults.total_steps"):
        old = SWEEP.steps
    assert old == SWEEP.total_steps == default_trial().total_steps


def test_the_run_results_unused_messages_warn() -> None:
    from sb3_flocking.training import RunResult

    result = RunResult(run_dir=Path("run"), num_timesteps=0)
    with pytest.warns(DeprecationWarning, match=rf"RunResult.messages is deprecated and will "
                      rf"be removed in {REMOVAL}"):
        assert result.messages == []
