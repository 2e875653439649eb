"""tools/mutants.py: which mutants it makes, and that it tells a killed mutant from a survivor
in a copy, never touching the checkout."""

from __future__ import annotations

import importlib.util
import random
import signal
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def tool():
    spec = importlib.util.spec_from_file_location("mutants", ROOT / "tools" / "mutants.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["mutants"] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop("mutants", None)


def track(repo: Path) -> None:
    """Make ``repo`` a git repository with its files tracked: the tool copies those alone."""
    subprocess.run(["git", "init", "-q", str(repo)], check=True)
    subprocess.run(["git", "-C", str(repo), "add", "."], check=True)


SOURCE = '''\
def f(x: int = 3, y: float | None = None) -> bool:
    """A docstring is a string: left alone."""
    if x < 2 and not y:
        x += 1
    return -x * 2.0 >= 0
'''


def test_the_mutants_of_a_function(tool):
    found = [(m.kind, m.line, m.what) for m in tool.mutants(SOURCE)]
    assert ("cmp", 3, "Lt -> LtE") in found and ("bool", 3, "and <-> or") in found
    assert ("unary", 3, "drop Not") in found and ("unary", 5, "drop USub") in found
    assert ("aug", 4, "Add= -> Sub=") in found and ("bin", 5, "Mult -> Div") in found
    assert ("const", 1, "3 -> 4") in found and ("const", 5, "2.0 -> 3.0") in found
    assert ("cmp", 5, "GtE -> Gt") in found and ("const", 5, "0 -> 1") in found
    # the annotations (int, float | None, bool) are never mutated
    assert not any(kind == "bin" and line == 1 for kind, line, _ in found)


def test_each_mutant_changes_only_its_place(tool):
    plain = compile(SOURCE, "f", "exec")
    space: dict = {}
    exec(plain, space)
    assert space["f"](1) is False  # -(2) * 2 >= 0 is False
    results = set()
    for m in tool.mutants(SOURCE):
        code = tool.apply(SOURCE, m)
        assert code != SOURCE and "A docstring is a string" in code
        env: dict = {}
        exec(compile(code, "f", "exec"), env)
        results.add((m.what, env["f"](1)))
    assert ("drop USub", True) in results  # 2 * 2 >= 0
    assert ("GtE -> Gt", False) in results


def test_a_run_kills_what_a_test_sees_and_leaves_the_checkout_alone(tool, tmp_path):
    repo = tmp_path / "repo"
    repo.mkdir()
    (repo / "mod.py").write_text("def double(x):\n    return x * 2\n\n\nLIMIT = 10\n")
    (repo / "test_mod.py").write_text("from mod import double\n\n\n"
                                      "def test_double():\n    assert double(3) == 6\n")
    track(repo)
    every = tool.mutants((repo / "mod.py").read_text())
    assert [m.what for m in every] == ["10 -> 11", "Mult -> Div", "2 -> 3"]  # breadth first
    records = list(tool.run("mod.py", ["test_mod.py"], every, timeout=120, root=repo))
    assert [r["status"] for r in records] == ["survived", "killed", "killed"]  # LIMIT: no test
    assert (repo / "mod.py").read_text().endswith("LIMIT = 10\n")


def test_a_mutant_that_only_a_process_started_by_a_test_reaches_is_killed(
        tool, tmp_path, monkeypatch):
    """A test that runs the code in a process of its own, from another folder, runs the
    mutant too, not the checkout that an editable install (here PYTHONPATH) points to."""
    repo = tmp_path / "repo"
    repo.mkdir()
    (repo / "mod.py").write_text("def double(x):\n    return x * 2\n\n\nLIMIT = 10\n")
    (repo / "test_mod.py").write_text(
        "import subprocess, sys\n\n\ndef test_double_in_a_process():\n"
        "    code = 'from mod import double; assert double(3) == 6'\n"
        "    subprocess.run([sys.executable, '-c', code], cwd='/', check=True)\n")
    track(repo)
    monkeypatch.setenv("PYTHONPATH", str(repo))
    every = tool.mutants((repo / "mod.py").read_text())
    records = list(tool.run("mod.py", ["test_mod.py"], every, timeout=120, root=repo))
    assert [r["status"] for r in records] == ["survived", "killed", "killed"]


def test_a_rerun_finds_its_survivors_where_lines_moved(tool):
    before = tool.mutants(SOURCE)
    survivor = next(m for m in before if m.what == "Lt -> LtE")
    record = {"module": "m.py", "status": "survived", "node": survivor.node,
              "line": survivor.line, "what": survivor.what, "text": survivor.text}
    assert survivor.text == "if x < 2 and not y:"
    others = [dict(record, status="killed"), dict(record, module="other.py")]
    assert tool.survivors([record, *others], "m.py", before) == ([survivor], [])
    moved = "import os\n" + SOURCE  # a line above: the same code on another line
    again, lost = tool.survivors([record], "m.py", tool.mutants(moved))
    assert [m.what for m in again] == ["Lt -> LtE"] and again[0].line == 4 and not lost
    gone = SOURCE.replace("x < 2", "x == 2")
    assert tool.survivors([record], "m.py", tool.mutants(gone)) == ([], [record])
    # The line's code changed, a change of the kind still on it: another place, not this one.
    other = SOURCE.replace("if x < 2 and not y:", "if y < 3 and not x:")
    assert tool.survivors([record], "m.py", tool.mutants(other)) == ([], [record])
    # Two changes of one kind on one line: the record's node is the one picked.
    twice = SOURCE.replace("if x < 2 and not y:", "if x < 2 and y < 2:")
    both = [m for m in tool.mutants(twice) if m.what == "Lt -> LtE" and m.line == survivor.line]
    assert len(both) == 2
    rec = dict(record, node=both[1].node, text=both[1].text)
    assert tool.survivors([rec], "m.py", tool.mutants(twice)) == ([both[1]], [])


def test_a_resumed_run_runs_only_what_its_records_lack(tool, tmp_path, monkeypatch, capsys):
    """--resume: the mutants that --out records (of this module, whatever their status) are
    not run again; those of another module or another place still are."""
    module = "tools/mutants.py"  # any file of the checkout: run() is stood in for
    every = tool.mutants((ROOT / module).read_text())
    drawn = sorted(random.Random(3).sample(every, 6), key=lambda m: m.node)
    given: list = []

    def fake_run(mod, tests, picked, timeout):
        given.append(list(picked))
        for m in picked:
            yield {"module": mod, **tool.asdict(m), "status": "killed", "seconds": 0.0,
                   "pytest": ""}

    monkeypatch.setattr(tool, "run", fake_run)
    out = tmp_path / "records.jsonl"
    first = {"module": module, **tool.asdict(drawn[0]), "status": "timeout"}
    second = {"module": module, **tool.asdict(drawn[1]), "status": "survived"}
    elsewhere = dict(first, module="other.py")  # another module's: not this run's
    moved = dict(second, text="x = 1")  # the line's code changed: not this mutant any more
    out.write_text("".join(tool.json.dumps(r) + "\n" for r in (first, second, elsewhere,
                                                                  moved)))
    argv = [module, "--sample", "6", "--seed", "3", "--out", str(out), "--resume", "--", "t"]
    # main() sets a SIGTERM handler of its own: not in pytest's process
    monkeypatch.setattr(tool.signal, "signal", lambda *a: signal.SIG_DFL)
    assert tool.main(argv) == 0
    assert given == [drawn[2:]]
    assert f"running 4 (2 of 6 already in {out})" in capsys.readouterr().out
    assert len(out.read_text().splitlines()) == 4 + 4  # appended: nothing recorded is lost
    assert tool.main(argv) == 0  # all recorded: nothing runs
    assert given == [drawn[2:]]
    assert f"running 0 (6 of 6 already in {out})" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        tool.main([module, "--resume", "--", "t"])
    assert "--resume needs --out FILE" in capsys.readouterr().err


def test_a_run_stopped_by_sigterm_deletes_its_copy(tmp_path):
    import os
    import shutil
    import time

    repo = tmp_path / "repo"
    (repo / "tools").mkdir(parents=True)
    shutil.copy2(ROOT / "tools" / "mutants.py", repo / "tools" / "mutants.py")
    (repo / "mod.py").write_text("X = 1\n")
    (repo / "test_mod.py").write_text("import time\n\n\ndef test_slow():\n"
                                      "    time.sleep(120)\n")
    track(repo)
    temp = tmp_path / "temp"
    temp.mkdir()
    proc = subprocess.Popen([sys.executable, str(repo / "tools" / "mutants.py"), "mod.py",
                             "--", "test_mod.py"], env={**os.environ, "TMPDIR": str(temp)},
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().startswith("mod.py: 1 mutants, running 1")
        while not any(temp.glob("mutants-*/test_mod.py")):  # the copy is made
            time.sleep(0.1)
        time.sleep(1.0)  # its tests are running
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=60) == 128 + signal.SIGTERM
    finally:
        proc.kill()
    assert list(temp.iterdir()) == []
    assert (repo / "mod.py").read_text() == "X = 1\n"


@pytest.mark.parametrize("table, modules", [("mutants_glue.md", 13), ("mutants_third.md", 7),
                                             ("mutants_fourth.md", 4), ("mutants_fifth.md", 3)])
def test_a_later_passs_table_is_its_records(table: str, modules: int):
    """docs/data/mutants_glue.md, mutants_third.md, mutants_fourth.md and mutants_fifth.md
    count what results/mutants/ holds: a module's first pass (MODULE.jsonl) and the survivors
    of its last rerun (MODULE_rerun*.jsonl, in order; none where the first pass left none)."""
    import json
    import re

    records = ROOT / "results" / "mutants"
    rows = {}
    for line in (ROOT / "docs" / "data" / table).read_text().splitlines():
        m = re.match(r"\| `(sb3_flocking/[\w/]+\.py)` \| (\d+)[^|]*\|[^|]*\| (\d+) \| (\d+) \| "
                     r"(\d+) \|$", line)
        if m:
            rows[m[1]] = tuple(int(x) for x in m.groups()[1:])
    assert len(rows) == modules
    total = [0, 0, 0, 0]
    for module, counts in rows.items():
        # a package's __init__.py is recorded under the package's name (cli.jsonl)
        stem = Path(module).parent.name if module.endswith("/__init__.py") else Path(module).stem
        read = [[json.loads(x) for x in p.read_text().splitlines()]
                for p in [records / f"{stem}.jsonl",
                          *sorted(records.glob(f"{stem}_rerun*.jsonl"))]]
        assert all(r["module"] == module for run in read for r in run)
        first = read[0]
        survived = [r for r in first if r["status"] == "survived"]
        now = [r for r in read[-1] if r["status"] == "survived"]
        assert counts == (len(first), len(first) - len(survived), len(survived), len(now)), module
        total = [a + b for a, b in zip(total, counts)]
    text = (ROOT / "docs" / "data" / table).read_text()
    assert f"| all | {total[0]} | | {total[1]} | {total[2]} | {total[3]} |" in text
