"""Mutation testing by hand-made mutants: does a change to the code fail a test?

    .venv/bin/python tools/mutants.py sb3_flocking/criterion.py -- tests/test_v1.py
    .venv/bin/python tools/mutants.py sb3_flocking/physics.py --sample 50 --seed 0 \\
        --out runs/mutants/physics.jsonl -- tests/test_model.py tests/test_v1.py

Each mutant changes one thing in the module: an arithmetic operator (+ and -, * and /, ** to
*), a comparison (< and <=, > and >=, == and !=, is and is not, in and not in), ``and`` and
``or``, a unary minus or ``not`` dropped, an augmented assignment's operator, or a number
(0 to 1, an int n to n + 1, a float x to 1.5 x, True and False). Annotations are left alone.
The tests (the arguments after ``--``, passed to pytest with ``-x``) run once per mutant: a
mutant they fail is killed, one they pass survived: either a gap in the tests or an equivalent
mutant (one that changes nothing that can be observed, such as more padding in a cell list),
which only reading it can tell.

Everything runs in a copy of the checkout's tracked files in a temporary folder (the
checkout itself is never written, even by an interrupted run), with this interpreter, so the
copy's package is the one imported. Prints one line per mutant and a count at the end;
``--out`` also writes each as a JSON line, and ``--rerun FILE`` runs only the survivors of
such a file again (after new tests), matched by their line and change (or, where lines
moved, the line's code and the change). ``--resume`` goes on with a run that was stopped: the
mutants its ``--out`` file already records are not run again (the same command otherwise,
the module unchanged).
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass, replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SWAP_BIN: dict[type, type] = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div,
                              ast.Div: ast.Mult, ast.Pow: ast.Mult, ast.FloorDiv: ast.Div}
SWAP_AUG: dict[type, type] = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div,
                              ast.Div: ast.Mult}
SWAP_CMP: dict[type, type] = {ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt,
                              ast.Eq: ast.NotEq, ast.NotEq: ast.Eq, ast.Is: ast.IsNot,
                              ast.IsNot: ast.Is, ast.In: ast.NotIn, ast.NotIn: ast.In}


@dataclass(frozen=True)
class Mutant:
    """One change: the ``node``-th node of ``ast.walk`` over the module, its ``line``."""

    node: int
    kind: str  # "bin", "aug", "cmp", "bool", "unary" or "const"
    line: int
    what: str
    operand: int = 0  # the comparison's operator, for "cmp"
    text: str = ""  # the line's code, stripped: finds the mutant again where lines moved


def _annotations(tree: ast.AST) -> set[int]:
    """ids of the nodes inside annotations, which no mutant touches."""
    out: set[int] = set()
    for node in ast.walk(tree):
        notes: list[ast.AST | None] = []
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            a = node.args
            notes.append(node.returns)
            notes += [arg.annotation for arg in (*a.posonlyargs, *a.args, *a.kwonlyargs,
                                                 a.vararg, a.kwarg) if arg is not None]
        elif isinstance(node, ast.AnnAssign):
            notes.append(node.annotation)
        for note in notes:
            if note is not None:
                out.update(id(n) for n in ast.walk(note))
    return out


def _number(value: int | float | bool) -> int | float | bool:
    if isinstance(value, bool):
        return not value
    if value == 0:
        return type(value)(1)
    return value + 1 if isinstance(value, int) else value * 1.5


def mutants(source: str) -> list[Mutant]:
    """Every mutant of ``source``, in the order of ``ast.walk``."""
    tree = ast.parse(source)
    skip = _annotations(tree)
    lines = source.splitlines()
    found: list[Mutant] = []
    for i, node in enumerate(ast.walk(tree)):
        if id(node) in skip:
            continue
        line = getattr(node, "lineno", 0)
        if isinstance(node, ast.BinOp) and type(node.op) in SWAP_BIN:
            new = SWAP_BIN[type(node.op)]
            found.append(Mutant(i, "bin", line, f"{type(node.op).__name__} -> {new.__name__}"))
        elif isinstance(node, ast.AugAssign) and type(node.op) in SWAP_AUG:
            new = SWAP_AUG[type(node.op)]
            found.append(Mutant(i, "aug", line, f"{type(node.op).__name__}= -> {new.__name__}="))
        elif isinstance(node, ast.Compare):
            for j, op in enumerate(node.ops):
                if type(op) in SWAP_CMP:
                    new = SWAP_CMP[type(op)]
                    found.append(Mutant(i, "cmp", line, f"{type(op).__name__} -> {new.__name__}",
                                        j))
        elif isinstance(node, ast.BoolOp):
            found.append(Mutant(i, "bool", line, "and <-> or"))
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.Not)):
            found.append(Mutant(i, "unary", line, f"drop {type(node.op).__name__}"))
        elif isinstance(node, ast.Constant) and type(node.value) in (int, float, bool):
            found.append(Mutant(i, "const", line, f"{node.value!r} -> {_number(node.value)!r}"))
    return [replace(m, text=lines[m.line - 1].strip()) if m.line else m for m in found]


def _replace_child(tree: ast.AST, old: ast.AST, new: ast.AST) -> None:
    for parent in ast.walk(tree):
        for name, value in ast.iter_fields(parent):
            if value is old:
                setattr(parent, name, new)
            elif isinstance(value, list):
                value[:] = [new if v is old else v for v in value]


def apply(source: str, mutant: Mutant) -> str:
    """``source`` with ``mutant`` applied, as ``ast.unparse`` writes it (comments go)."""
    tree = ast.parse(source)
    node = next(n for i, n in enumerate(ast.walk(tree)) if i == mutant.node)
    if mutant.kind == "bin":
        node.op = SWAP_BIN[type(node.op)]()
    elif mutant.kind == "aug":
        node.op = SWAP_AUG[type(node.op)]()
    elif mutant.kind == "cmp":
        node.ops[mutant.operand] = SWAP_CMP[type(node.ops[mutant.operand])]()
    elif mutant.kind == "bool":
        node.op = ast.Or() if isinstance(node.op, ast.And) else ast.And()
    elif mutant.kind == "unary":
        _replace_child(tree, node, node.operand)
    elif mutant.kind == "const":
        node.value = _number(node.value)
    else:
        raise ValueError(f"unknown mutant kind {mutant.kind!r}")
    return ast.unparse(tree)


def survivors(records: list[dict], module: str, every: list[Mutant]
              ) -> tuple[list[Mutant], list[dict]]:
    """The mutants of ``every`` that survived in ``records`` (of :func:`run`) of ``module``:
    the same node's change (the module unchanged there), else the same change on the same
    line of the same code, else on a line of the same code (where lines moved); and the
    records that match none (the module changed there). A line whose code changed is not
    the same place, even where another change of the kind sits on it now."""
    picked: list[Mutant] = []
    lost = []
    for r in records:
        if r["module"] != module or r["status"] != "survived":
            continue
        text = r.get("text")  # older records lack it: their line alone places them

        def here(m: Mutant) -> bool:
            return (m.line, m.what) == (r["line"], r["what"]) and text in (None, m.text)

        same = ([m for m in every if here(m) and m.node == r.get("node")]
                or [m for m in every if here(m)]
                or [m for m in every if (m.text, m.what) == (text, r["what"])])
        if not same:
            lost.append(r)
        picked += [m for m in same if m not in picked]
    return picked, lost


def read_records(path: Path) -> list[dict]:
    """The records of a ``--out`` file, one a line."""
    return [json.loads(line) for line in path.read_text().splitlines()]


def not_recorded(records: list[dict], module: str, picked: list[Mutant]) -> list[Mutant]:
    """The mutants of ``picked`` that ``records`` hold no record of for ``module``, whatever
    its status: what a stopped run that wrote ``records`` left to do. A record is its
    mutant's where the node, the change and the line's code are the same."""
    done = {(r["node"], r["what"], r.get("text", "")) for r in records if r["module"] == module}
    return [m for m in picked if (m.node, m.what, m.text) not in done]


def copy_checkout(root: Path, into: Path) -> Path:
    """The tracked files of ``root``'s working tree, copied (never linked: a mutant is written
    over its file) into ``into``."""
    listed = subprocess.run(["git", "-C", str(root), "ls-files", "-z"], check=True,
                            capture_output=True).stdout.decode().split("\0")
    for name in filter(None, listed):
        src = root / name
        if src.is_file():
            (into / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, into / name)
    return into


def run(module: str, tests: list[str], picked: list[Mutant], timeout: float,
        root: Path = ROOT) -> Iterator[dict]:
    """Each mutant of ``picked`` against ``tests`` in a copy of ``root``: a record a mutant."""
    with tempfile.TemporaryDirectory(prefix="mutants-") as tmp:
        copy = copy_checkout(root, Path(tmp))
        path = copy / module
        source = path.read_text()
        # The copy first on the path of every process the tests start too: a command run by
        # a test from another folder would import the checkout's editable install instead,
        # and a mutant that only such a process reaches would survive.
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            filter(None, [str(copy), os.environ.get("PYTHONPATH")])))
        for m in picked:
            path.write_text(apply(source, m))
            t0 = time.monotonic()
            try:
                done = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p",
                                       "no:cacheprovider", *tests], cwd=copy,
                                      env=env, capture_output=True, text=True, timeout=timeout)
                status = {0: "survived", 1: "killed"}.get(done.returncode,
                                                           f"error (rc {done.returncode})")
                last = (done.stdout.strip().splitlines() or [""])[-1]
            except subprocess.TimeoutExpired:
                status, last = "timeout", ""
            yield {"module": module, **asdict(m), "status": status,
                   "seconds": round(time.monotonic() - t0, 1), "pytest": last}


def _exit(signum: int, frame: object) -> None:
    raise SystemExit(128 + signum)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    # A run stopped by kill or a job's end unwinds too, so that its copy is deleted (left to
    # SIGTERM's default, every stopped run left a copy of the checkout in the temp folder).
    signal.signal(signal.SIGTERM, _exit)
    ap = argparse.ArgumentParser(usage="%(prog)s MODULE [options] -- TEST [TEST ...]",
                                 description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("module", help="the module to mutate, a path from the repository root")
    ap.add_argument("--sample", type=int, default=0,
                    help="run this many mutants drawn at random (0: every one)")
    ap.add_argument("--seed", type=int, default=0, help="the draw's seed")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds a mutant's tests")
    ap.add_argument("--out", type=Path, help="append each mutant's record here (JSON lines)")
    ap.add_argument("--rerun", type=Path, help="run only the survivors of this record file")
    ap.add_argument("--resume", action="store_true",
                    help="leave out the mutants that --out already records: a stopped run "
                    "goes on (the same command, the module unchanged)")
    split = argv.index("--") if "--" in argv else len(argv)
    args = ap.parse_args(argv[:split])
    tests = argv[split + 1:]
    if not tests:
        ap.error("name the tests after --, as pytest takes them")
    if args.sample < 0:
        ap.error(f"--sample must be >= 0, got {args.sample}")
    if args.resume and args.out is None:
        ap.error("--resume needs --out FILE: the records of the run it goes on with")
    if not (ROOT / args.module).is_file():
        ap.error(f"MODULE must be a file of the checkout, from its root; got {args.module!r}")
    source = (ROOT / args.module).read_text()
    every = mutants(source)
    lost: list[dict] = []
    if args.rerun:
        picked, lost = survivors(read_records(args.rerun), args.module, every)
    elif args.sample and args.sample < len(every):
        picked = sorted(random.Random(args.seed).sample(every, args.sample),
                        key=lambda m: m.node)
    else:
        picked = every
    done = ""
    if args.resume and args.out.is_file():
        left = not_recorded(read_records(args.out), args.module, picked)
        done = f" ({len(picked) - len(left)} of {len(picked)} already in {args.out})"
        picked = left
    print(f"{args.module}: {len(every)} mutants, running {len(picked)}{done}", flush=True)
    for r in lost:
        print(f"not found: line {r['line']} {r['what']} (the module changed there)")
    if not picked:
        return 0
    counts: dict[str, int] = {}
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
    for record in run(args.module, tests, picked, args.timeout):
        counts[record["status"]] = counts.get(record["status"], 0) + 1
        print(f"{record['status']:9} line {record['line']:4}  {record['what']}", flush=True)
        if args.out:
            with args.out.open("a") as f:
                f.write(json.dumps(record) + "\n")
    print(", ".join(f"{n} {s}" for s, n in sorted(counts.items())))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
