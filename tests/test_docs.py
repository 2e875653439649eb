"""Every code block of ``README.md`` and ``docs/**/*.md`` runs here, so an example that stops
working fails CI (issue 6: a documentation site that cannot rot).

Blocks are found with markdown-it, the parser under MyST, so this sees exactly the blocks that
Sphinx renders. Each block is one test case, named ``<file>:<n>`` (the n-th block of the file).

Policy
------

* **Python** (```` ```python ````, ```` ```py ````): the blocks of one file run in order in one
  namespace, as a user would paste them into one session, with a temporary working directory
  that belongs to the file (so ``model.save("x")`` in one block and ``load("x")`` in a later one
  work, and nothing lands in the checkout).
* **Shell** (```` ```bash ````, ```` ```sh ````, ```` ```shell ````, ```` ```console ````): each
  block becomes one bash script (``set -euo pipefail``) that runs every command line for real,
  in the same per-file working directory, with ``PATH`` as a new shell has it and the
  checkout's ``.venv/bin`` taken out of it: the docs write ``.venv/bin/sb3-flocking``, so a
  command runs only as printed (issue 13: bare ``sb3-flocking`` is "command not found" after
  ``make demo``).
  In ``console`` blocks only the lines that start with ``$ `` are commands (the rest is output).
  The working directory has ``.venv``, ``examples``, ``benchmarks`` and ``results`` linked
  from the checkout, so commands written from the repository root (``.venv/bin/python
  examples/...``, a committed ``results/.../model.zip``) run as written. Two documented exceptions, so that the suite stays fast:

  (a) ``make <target>`` is checked with ``make -n <target>`` in the repository root (a dry run:
      ``make test`` is this test run itself, and ``make demo`` is what ``sb3-flocking demo``,
      exercised by ``tests/test_cli.py``, does after building ``.venv``).
  (b) Budgets are capped. The values of ``--steps`` (at most 300; 600 with ``--resume``, so a
      resumed run has something to continue), ``--episodes`` and ``--eval-episodes`` (at most
      2), ``--n-trials`` (at most 2), ``--timeout`` (at most 30) and ``--checkpoint-every`` (at
      most 100) are lowered, and added where a subcommand's default is large
      (``sb3-flocking train``/``demo``/``sweep`` get ``--steps``, ``simulate``
      ``--episode-steps`` (also at most 300), ``evaluate``
      ``--episodes``, ``demo`` and ``sweep`` ``--eval-episodes``, ``sweep`` ``--n-trials``); a
      new ``train`` run and a ``sweep`` get ``--learning-starts`` of at most 100. A script of
      ``examples/`` or ``benchmarks/`` that has a ``--quick`` flag runs with it, with ``--out``
      in the working directory if it takes one (so that a study never rewrites ``docs/``), and
      with ``--steps`` capped (or added) if it takes that.

  So a page can show the paper's budget in prose ("with the paper's budget use --steps 100000")
  and a runnable command with a small one. A block that needs an artefact (a trained model)
  must make it in an earlier block of the same page.
* **Indented code blocks** are shell blocks when every line starts with a command
  (``.venv/bin/``, ``python``, ``sb3-flocking``, ``make``); the others hold equations (as in
  ``docs/physics.md``) and are not code.
* Blocks in any other language (``text``, ``yaml``, ``json``, ...) are not code and do not run;
  MyST directives (```` ```{toctree} ````, ```` ```{eval-rst} ````) are not code blocks. A fence
  with no language at all is an error (``test_every_fence_names_its_language``), so that a
  command cannot slip in unlabelled; don't mark commands as ``text``. Code can't hide in reST
  either: ``{eval-rst}`` blocks may hold no literal or code blocks
  (``test_no_code_in_rst_blocks``), and ``docs/conf.py`` makes a code block that autodoc brings
  in from a docstring a warning, which fails the ``-W`` build.

A shell line that combines commands (``|``, ``&&``, ``;``, redirections) must not contain
``make`` or ``sb3-flocking``: write one command per line, so the rules above can apply.
Also checked: every relative link and image of the README (which Sphinx does not build)
exists, and ``docs/api.md`` documents every name of ``sb3_flocking.__all__``.

Run one case with ``pytest tests/test_docs.py -k "training.md:3"``. Blocks of one file are
kept on one xdist worker (``xdist_group``, ``--dist loadgroup`` in the Makefile); a case run
alone first runs the blocks before it.
"""

from __future__ import annotations

import ast
import os
import re
import shlex
import subprocess
import sys
import textwrap
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from markdown_it import MarkdownIt

ROOT = Path(__file__).resolve().parents[1]
VENV_BIN = ROOT / ".venv" / "bin"
PYTHON_LANGS = {"python", "py", "python3"}
SHELL_LANGS = {"bash", "sh", "shell", "console"}
#: Entries of the checkout linked into each file's working directory.
LINKED = (".venv", "examples", "benchmarks", "results")
#: Commands that make an indented code block a shell block.
COMMAND_PREFIXES = (".venv/bin/", "python", "sb3-flocking", "make ")
#: option -> largest value a docs test runs with.
CAPS = {
    "--steps": 300,
    "--episode-steps": 300,
    "--episodes": 2,
    "--eval-episodes": 2,
    "--n-trials": 2,
    "--timeout": 30,
    "--checkpoint-every": 100,
}
RESUME_STEPS_CAP = 600
LEARNING_STARTS_CAP = 100
#: sb3-flocking subcommand -> options added (at the cap) when the line does not give them.
ADDED_WHEN_ABSENT = {
    "train": ("--steps",),
    "demo": ("--steps", "--eval-episodes"),
    "simulate": ("--episode-steps",),
    "evaluate": ("--episodes",),
    "sweep": ("--steps", "--n-trials", "--eval-episodes"),
}
#: Subcommands that train and get a small ``--learning-starts`` (not on ``--resume``).
TRAINING = ("train", "sweep")
BLOCK_TIMEOUT_S = 300
RST_CODE = re.compile(r"\.\. (code-block|code|sourcecode|literalinclude|doctest)::")


# ---------------------------------------------------------------------------- collecting


@dataclass(frozen=True)
class Block:
    file: str  # relative to the checkout, e.g. "docs/training.md"
    index: int  # 1-based among the file's runnable blocks
    line: int  # 1-based line of the opening fence
    kind: str  # "python" or "shell"
    lang: str
    source: str

    @property
    def id(self) -> str:
        return f"{self.file}:{self.index}"


def doc_files() -> list[Path]:
    files = [ROOT / "README.md"]
    files += sorted(p for p in (ROOT / "docs").rglob("*.md") if "_build" not in p.parts)
    return files


def _tokens(path: Path) -> list[Any]:
    return MarkdownIt("commonmark").parse(path.read_text(encoding="utf-8"))


def _kind(token: Any) -> tuple[str | None, str]:
    if token.type == "code_block":
        lines = [line.strip() for line in token.content.splitlines() if line.strip()]
        if lines and all(line.startswith(COMMAND_PREFIXES) for line in lines):
            return "shell", "indented"
        return None, "indented"
    info = token.info.strip()
    if info.startswith("{"):  # a MyST directive; {code-block} <lang> is a code block
        name, _, rest = info.partition("}")
        if name[1:] not in ("code-block", "code", "sourcecode"):
            return None, info
        info = rest.strip()
    lang = info.split()[0].lower() if info else ""
    if lang in PYTHON_LANGS:
        return "python", lang
    if lang in SHELL_LANGS:
        return "shell", lang
    return None, lang


def collect_blocks() -> list[Block]:
    blocks: list[Block] = []
    for path in doc_files():
        rel = path.relative_to(ROOT).as_posix()
        n = 0
        for token in _tokens(path):
            if token.type not in ("fence", "code_block"):
                continue
            kind, lang = _kind(token)
            if kind is None:
                continue
            n += 1
            source = token.content
            if lang.startswith("{"):
                source = _strip_directive_options(source)
            blocks.append(Block(rel, n, token.map[0] + 1, kind, lang, source))
    return blocks


def _strip_directive_options(source: str) -> str:
    lines = source.splitlines(keepends=True)
    while lines and lines[0].startswith(":"):
        lines.pop(0)
    return "".join(lines)


BLOCKS = collect_blocks()


# ---------------------------------------------------------------------------- shell rewriting


def _logical_lines(source: str, console: bool) -> list[str]:
    raw = source.splitlines()
    if console:
        raw = [line[2:] for line in raw if line.startswith("$ ")]
    out: list[str] = []
    buf = ""
    for line in raw:
        if line.rstrip().endswith("\\"):
            buf += line.rstrip()[:-1] + " "
            continue
        out.append(buf + line)
        buf = ""
    if buf:
        out.append(buf)
    return out


def _words(line: str) -> list[str]:
    lexer = shlex.shlex(line, posix=True, punctuation_chars=True)
    lexer.whitespace_split = True
    lexer.commenters = "#"
    return list(lexer)


def _is_operator(word: str) -> bool:
    return bool(word) and all(c in "|&;<>()" for c in word)


def _set_option(words: list[str], option: str, cap: int, add: bool) -> list[str]:
    """Lower ``option``'s value to ``cap`` (``--opt N`` or ``--opt=N``); append it if absent
    and ``add``."""
    out = list(words)
    for i, w in enumerate(out):
        if w == option and i + 1 < len(out):
            out[i + 1] = str(min(int(float(out[i + 1])), cap))
            return out
        if w.startswith(option + "="):
            out[i] = f"{option}={min(int(float(w.split('=', 1)[1])), cap)}"
            return out
    return out + [option, str(cap)] if add else out


def _cap_budgets(words: list[str], subcommand: str | None) -> list[str]:
    resume = "--resume" in words or any(w.startswith("--resume=") for w in words)
    for option, cap in CAPS.items():
        if option == "--steps" and subcommand == "train" and resume:
            cap = RESUME_STEPS_CAP
        add = option in ADDED_WHEN_ABSENT.get(subcommand or "", ())
        if option == "--steps" and subcommand == "train" and resume:
            add = False  # a resume without --steps goes to the run's own (capped) total
        words = _set_option(words, option, cap, add)
    if subcommand in TRAINING and not resume:
        words = _set_option(words, "--learning-starts", LEARNING_STARTS_CAP, add=True)
    return words


def rewrite_shell_line(line: str, workdir: Path) -> str | None:
    """The command a docs test runs for one shell line (None: nothing to run)."""
    words = _words(line)
    if not words:
        return None
    i = 0
    while i < len(words) and re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*=.*", words[i]):
        i += 1  # leading VAR=value assignments
    env, cmd = words[:i], words[i:]
    if not cmd:
        return line
    names = {Path(w).name for w in cmd}
    if any(_is_operator(w) for w in words):
        if names & {"make", "sb3-flocking"}:
            raise ValueError(
                f"{line!r}: write one command per line when it runs make or sb3-flocking"
            )
        return line
    program = Path(cmd[0]).name
    if program == "make":
        return shlex.join(env + ["make", "-C", str(ROOT), "-n", *cmd[1:]])
    if program == "sb3-flocking":
        sub = cmd[1] if len(cmd) > 1 and not cmd[1].startswith("-") else None
        if "-h" in cmd or "--help" in cmd:
            return shlex.join(env + cmd)
        return shlex.join(env + _cap_budgets(cmd, sub))
    script = next((w for w in cmd[1:] if w.endswith(".py")), None)
    if program.startswith("python") and script is not None:
        path = Path(script)
        if path.parts and path.parts[0] in ("examples", "benchmarks") and (ROOT / path).is_file():
            text = (ROOT / path).read_text(encoding="utf-8")

            def has(option: str) -> bool:  # the script's argparse defines it
                return re.search(r"add_argument\(\s*['\"]" + option + r"['\"]", text) is not None

            if has("--quick") and "--quick" not in cmd:
                cmd = cmd + ["--quick"]
            if has("--out") and "--out" not in cmd:
                cmd = cmd + ["--out", str(workdir / f"out-{path.stem}")]
            if has("--steps"):
                cmd = _set_option(cmd, "--steps", CAPS["--steps"], add=True)
        return shlex.join(env + _cap_budgets(cmd, None))
    return shlex.join(env + cmd)


def shell_script(block: Block, workdir: Path) -> str:
    lines = ["set -euo pipefail"]
    for line in _logical_lines(block.source, console=block.lang == "console"):
        cmd = rewrite_shell_line(line, workdir)
        if cmd is not None:
            lines.append(cmd)
    return "\n".join(lines) + "\n"


def shell_env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL", "MAKEOVERRIDES")}
    keep = [d for d in env.get("PATH", "").split(os.pathsep)
            if d and Path(d).resolve() != VENV_BIN.resolve()]
    env["PATH"] = os.pathsep.join(keep)
    env.pop("VIRTUAL_ENV", None)
    env.update(MPLBACKEND="Agg", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1",
               PYTHONUNBUFFERED="1")
    return env


# ---------------------------------------------------------------------------- running


@dataclass
class Session:
    """What the blocks of one file share: a working directory, a namespace, progress."""

    workdir: Path
    namespace: dict[str, Any] = field(default_factory=dict)
    done: int = 0  # blocks 1..done have run in this process


_SESSIONS: dict[str, Session] = {}


def _session(file: str, factory: pytest.TempPathFactory) -> Session:
    if file not in _SESSIONS:
        workdir = factory.mktemp(re.sub(r"[^A-Za-z0-9]+", "_", file))
        for name in LINKED:
            if (ROOT / name).exists():
                (workdir / name).symlink_to(ROOT / name)
        _SESSIONS[file] = Session(workdir, {"__name__": "__main__"})
    return _SESSIONS[file]


def run_block(block: Block, session: Session) -> None:
    if block.kind == "python":
        _run_python(block, session)
    else:
        _run_shell(block, session)


def _run_python(block: Block, session: Session) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import torch

    torch.set_num_threads(1)
    # Line numbers in a traceback are those of the page.
    code = compile("\n" * block.line + block.source, block.file, "exec")
    cwd = os.getcwd()
    os.chdir(session.workdir)
    try:
        exec(code, session.namespace)  # noqa: S102 - running the docs is the point
    finally:
        os.chdir(cwd)


def _run_shell(block: Block, session: Session) -> None:
    script = shell_script(block, session.workdir)
    proc = subprocess.run(
        ["bash", "-c", script], check=False, cwd=session.workdir, env=shell_env(),
        capture_output=True, text=True, timeout=BLOCK_TIMEOUT_S,
    )
    if proc.returncode != 0:
        pytest.fail(
            f"{block.id} (line {block.line}) exited with {proc.returncode}.\n"
            f"--- script run\n{script}--- stdout\n{proc.stdout[-4000:]}\n"
            f"--- stderr\n{proc.stderr[-4000:]}",
            pytrace=False,
        )


@pytest.mark.parametrize(
    "block",
    [pytest.param(b, id=b.id, marks=pytest.mark.xdist_group(b.file)) for b in BLOCKS],
)
def test_block_runs(block: Block, tmp_path_factory: pytest.TempPathFactory) -> None:
    session = _session(block.file, tmp_path_factory)
    earlier = [b for b in BLOCKS if b.file == block.file and session.done < b.index < block.index]
    for b in earlier:  # this case runs alone, or on another worker than the ones before it
        try:
            run_block(b, session)
        except BaseException as e:  # noqa: BLE001
            pytest.fail(f"{b.id}, which {block.id} follows, failed: {e}", pytrace=False)
        session.done = b.index
    try:
        run_block(block, session)
    finally:
        session.done = max(session.done, block.index)


# ---------------------------------------------------------------------------- coverage checks


def test_blocks_are_found() -> None:
    files = {b.file for b in BLOCKS}
    assert "README.md" in files
    langs = {(b.file, b.kind) for b in BLOCKS}
    assert ("README.md", "python") in langs and ("README.md", "shell") in langs
    assert len(files) >= 4, files


def test_every_fence_names_its_language() -> None:
    bare = [
        f"{path.relative_to(ROOT)}:{t.map[0] + 1}"
        for path in doc_files() for t in _tokens(path)
        if t.type == "fence" and not t.info.strip()
    ]
    assert not bare, f"fences without a language (say python, bash, text, ...): {bare}"


def test_no_code_in_rst_blocks() -> None:
    """reST inside ```{eval-rst} could hide a code block from this test; keep code in fences.
    (Code blocks that autodoc brings in from docstrings are refused by docs/conf.py.)"""
    found = []
    for path in doc_files():
        for t in _tokens(path):
            if t.type == "fence" and t.info.strip().startswith("{eval-rst}"):
                for line in t.content.splitlines():
                    s = line.strip()
                    if RST_CODE.match(s) or (s.endswith("::") and not s.startswith("..")):
                        found.append(f"{path.relative_to(ROOT)}:{t.map[0] + 1}: {s}")
    assert not found, f"code inside eval-rst blocks: {found}"


def test_api_reference_covers_all() -> None:
    """docs/api.md documents every public name of the package and the model's functions."""
    import sb3_flocking

    text = (ROOT / "docs" / "api.md").read_text(encoding="utf-8")
    directive = re.compile(r"^\.\. (?:auto\w+|py:\w+):: sb3_flocking\.(\w+)\s*$", re.MULTILINE)
    documented = set(directive.findall(text))
    missing = sorted(set(sb3_flocking.__all__) - documented)
    assert not missing, f"public names missing from docs/api.md: {missing}"
    assert re.search(r"^\.\. automodule:: sb3_flocking\.physics$", text, re.MULTILINE)


def test_readme_links_exist() -> None:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    targets = re.findall(r"!?\[[^\]]*\]\(([^)\s]+)\)", text)
    local = [t.split("#")[0] for t in targets if not re.match(r"[a-z]+:", t) and t.split("#")[0]]
    assert local, "the README links into the docs"
    missing = [t for t in local if not (ROOT / t).exists()]
    assert not missing, f"README links to missing files: {missing}"


def test_every_anchor_is_a_heading_slug() -> None:
    """A link's ``#anchor`` is the slug of a heading of its page, as MyST (and GitHub) make it.
    Sphinx also resolves docutils' own ids, which drop what MyST keeps (``n-100`` for "N = 100",
    whose slug is ``n--100``), so a build without warnings does not show an anchor that is
    dead outside the site."""
    slugify = pytest.importorskip("myst_parser.mdit_to_docutils.base").default_slugify
    # deeper headings than docs/conf.py's myst_heading_anchors get no anchor
    depth = int(re.search(r"^myst_heading_anchors = (\d+)$",
                          (ROOT / "docs" / "conf.py").read_text(encoding="utf-8"),
                          re.MULTILINE).group(1))

    def heading_slugs(path: Path) -> set[str]:
        tokens = _tokens(path)  # headings only, not "#" lines inside code fences
        return {slugify(tokens[i + 1].content) for i, tok in enumerate(tokens)
                if tok.type == "heading_open" and int(tok.tag[1]) <= depth}

    pages = doc_files()
    slugs = {p.resolve(): heading_slugs(p) for p in pages}
    dead = []
    for page in pages:
        for target, anchor in re.findall(r"\]\(([^)#\s]*)#([^)\s]+)\)",
                                         page.read_text(encoding="utf-8")):
            linked = (page.parent / target).resolve() if target else page.resolve()
            if linked in slugs and anchor not in slugs[linked]:
                dead.append(f"{page.relative_to(ROOT)}: {target}#{anchor}")
    assert not dead, f"anchors that no heading's slug matches: {dead}"


@pytest.mark.parametrize(
    ("line", "expected"),
    [
        ("make demo   # builds .venv", ["make", "-C", str(ROOT), "-n", "demo"]),
        ("sb3-flocking train --out run --steps 100000",
         ["sb3-flocking", "train", "--out", "run", "--steps", "300", "--learning-starts", "100"]),
        ("sb3-flocking train --resume run --steps 200000",
         ["sb3-flocking", "train", "--resume", "run", "--steps", "600"]),
        ("sb3-flocking evaluate run/model.zip --episodes=20 --gif a.gif",
         ["sb3-flocking", "evaluate", "run/model.zip", "--episodes=2", "--gif", "a.gif"]),
        ("sb3-flocking demo --out d",
         ["sb3-flocking", "demo", "--out", "d", "--steps", "300", "--eval-episodes", "2"]),
        ("sb3-flocking train --help", ["sb3-flocking", "train", "--help"]),
        ("ls run | sort", None),
    ],
)
def test_shell_rewriting(line: str, expected: list[str] | None, tmp_path: Path) -> None:
    got = rewrite_shell_line(line, tmp_path)
    assert got == (line if expected is None else shlex.join(expected))


def test_combined_lines_with_budgets_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="one command per line"):
        rewrite_shell_line("cd x && sb3-flocking train --out r", tmp_path)


def test_example_scripts_run_quick(tmp_path: Path) -> None:
    cmd = rewrite_shell_line(".venv/bin/python examples/parameter_study.py", tmp_path)
    assert cmd is not None and "--quick" in cmd and str(tmp_path) in cmd
    cmd = rewrite_shell_line(".venv/bin/python examples/train_collective_25.py", tmp_path)
    assert cmd is not None
    words = shlex.split(cmd)
    assert words[words.index("--steps") + 1] == "300"
    assert words[words.index("--out") + 1] == str(tmp_path / "out-train_collective_25")


if __name__ == "__main__":  # list the blocks and what their shell lines become
    for b in BLOCKS:
        print(f"{b.id} line {b.line} [{b.kind}/{b.lang}]")
        if b.kind == "shell":
            print(textwrap.indent(shell_script(b, Path("<workdir>")), "    "))
    sys.exit(0)


def test_the_repository_stands_alone() -> None:
    """Issue 13 item 19: no citation of a specification that the repository does not hold
    (the decisions are in docs/physics.md and docs/environment.md), and no stray empty files
    at the top."""
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True,
                           check=True).stdout.split()
    cited = []
    for name in files:
        path = ROOT / name
        if path.suffix not in (".py", ".md", ".yml", ".cfg", ".toml", ".txt") or not path.is_file():
            continue
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if re.search(r"\bSPEC\b", line) and name != "tests/test_docs.py":
                cited.append(f"{name}:{n}")
    assert not cited, f"cites SPEC, which is not in the repository: {cited}"
    empty = [n for n in files if "/" not in n and (ROOT / n).is_file()
             and (ROOT / n).stat().st_size == 0]
    assert not empty, empty


def test_numbers_that_the_code_sets_are_the_docs_numbers() -> None:
    """Issue 13 item 3: the pages said the demo trains 8000 steps (it trained 6000) and that
    make installs three extras (it installs five)."""
    import configparser

    from sb3_flocking.cli import commands as cli

    flat = {p: re.sub(r"\s+", " ", (ROOT / "docs" / p).read_text(encoding="utf-8"))
            for p in ("quickstart.md", "evaluation.md")}
    for page, text in flat.items():
        training = re.findall(r"(\d[\d,]*) (?:env |training )?steps in (\d+)-step episodes", text)
        evaluation = re.findall(r"(\d+) unseen seeds of (\d+) steps", text)
        assert training and evaluation, page
        assert set(training) == {(str(cli.DEMO_STEPS), str(cli.DEMO_EPISODE_STEPS))}, page
        assert set(evaluation) == {(str(cli.DEMO_EVAL_EPISODES),
                                    str(cli.DEMO_EVAL_EPISODE_STEPS))}, page
        assert f'reward="{cli.DEMO_REWARD}"' in text, page
    makefile = (ROOT / "Makefile").read_text(encoding="utf-8")
    (extras,) = re.findall(r"pip install .*-e '\.\[([\w,]+)\]'", makefile)
    extras = extras.split(",")
    cfg = configparser.ConfigParser()
    cfg.read(ROOT / "setup.cfg")
    assert sorted(extras) == sorted(cfg["options.extras_require"])
    missing = [e for e in extras if f"`{e}`" not in flat["quickstart.md"]]
    assert not missing, f"docs/quickstart.md does not name the extras {missing}"


FIGURES = sorted((ROOT / "docs" / "figures").glob("*.png"))


@pytest.mark.parametrize("figure", [pytest.param(f, id=f.name) for f in FIGURES])
def test_figures_are_readable_in_the_column(figure: Path) -> None:
    """Issue 13 item 21: the site's column is about 700 px wide (alabaster); a figure much
    wider is shrunk until its labels cannot be read. At most 1000 px wide and at most twice as
    wide as high (so not a row of panels)."""
    from PIL import Image

    with Image.open(figure) as im:
        width, height = im.size
    assert width <= 1000 and width <= 2 * height, (width, height)


#: Pages whose Python blocks continue one session (a walkthrough), so a block may use the
#: names of the blocks before it. Every other page's blocks each stand alone.
CONTINUED_PAGES = {
    "docs/quickstart.md",  # a walkthrough: make an env, step it, train, predict
}


def free_names(source: str) -> list[str]:
    """The names a block of Python reads and neither imports, binds nor finds in builtins."""
    import ast
    import builtins

    bound = set(dir(builtins))
    read: list[str] = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            bound |= {(a.asname or a.name).split(".")[0] for a in node.names}
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            bound.add(node.name)
        elif isinstance(node, ast.arg):
            bound.add(node.arg)
        elif isinstance(node, ast.ExceptHandler) and node.name:
            bound.add(node.name)
        elif isinstance(node, ast.Name):
            (bound.add(node.id) if isinstance(node.ctx, (ast.Store, ast.Del))
             else read.append(node.id))
    return sorted(set(read) - bound)


@pytest.mark.parametrize(
    "block",
    [pytest.param(b, id=b.id) for b in BLOCKS
     if b.kind == "python" and b.file not in CONTINUED_PAGES],
)
def test_each_python_block_stands_alone(block: Block) -> None:
    """Issue 21 item 3: docs/evaluation.md's rendering block raised NameError save_gif when
    pasted alone (the page's first block had imported it), and the plain-SB3 block of
    docs/training.md took 89 s alone against 20 s in order, because only the page's first block
    set torch to one thread. A reader copies one block: it must hold its own imports, and a
    block that trains its own SB3 model sets torch's threads (``paper_ddpg`` does it itself)."""
    assert free_names(block.source) == [], f"{block.id} (line {block.line}) uses names it does not define"
    if ".learn(" in block.source and "paper_ddpg" not in block.source:
        assert "set_num_threads" in block.source, (
            f"{block.id} (line {block.line}) trains with plain SB3 without torch.set_num_threads(1)")


def test_free_names_finds_what_a_block_lacks() -> None:
    assert free_names("from x import save_gif\nsave_gif(frames, 'a.gif')") == ["frames"]
    assert free_names("import numpy as np\nfor t in range(3):\n    y = np.ones(t)\nprint(y)") == []


def _train_parser_options() -> list[tuple[str, str]]:
    """(option, default as its help gives it) of ``sb3-flocking train``, in help order."""
    from sb3_flocking.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    out = []
    for action in sub.choices["train"]._actions:
        if "-h" in action.option_strings:
            continue
        found = re.search(r"\(default ([^)]*)\)\s*$", action.help or "")
        out.append((action.option_strings[0], found.group(1) if found else ""))
    return out


def _training_option_table() -> list[tuple[str, str]]:
    """(option, default) of the option table of docs/training.md, one per option."""
    text = (ROOT / "docs" / "training.md").read_text(encoding="utf-8")
    table = text[text.index("| option | default | |"):].split("\n\n")[0].splitlines()[2:]
    rows = []
    for line in table:
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        flags = [re.sub(r"[` ].*", "", f.strip("` ")) for f in cells[0].split(",")]
        default = cells[1].replace("`", "")
        defaults = [default] if len(flags) == 1 else [d.strip() for d in default.split(",")]
        assert len(defaults) == len(flags), line
        rows += list(zip(flags, defaults))
    return rows


def test_the_training_option_table_is_the_parsers() -> None:
    """Issue 21 item 2: the table lacked --reward, --observation, --optimizer, --max-grad-norm
    and --gamma, and gave --n-envs and --w-action as 1 where ``train --help`` said 4 and 0 under
    --reward flocking."""
    assert _training_option_table() == _train_parser_options()


def test_the_scalars_said_to_be_in_tensorboard_are_there(tmp_path: Path) -> None:
    """Issue 21 item 2: four "TensorBoard scalars" were only in progress.csv."""
    import csv as csv_module

    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from sb3_flocking.cli import main

    text = re.sub(r"\s+", " ", (ROOT / "docs" / "training.md").read_text(encoding="utf-8"))
    section = text[text.index("The others are SB3's own"):text.index("### `episodes.csv`")]
    in_tb, only_csv = section.split("to `progress.csv` only")
    in_tb = set(re.findall(r"`((?:rollout|train|time)/\w+)`", in_tb))
    only_csv = set(re.findall(r"`((?:rollout|train|time)/\w+)`", only_csv))
    assert len(in_tb) >= 6 and len(only_csv) == 4
    out = tmp_path / "run"
    assert main(["train", "--out", str(out), "--steps", "60", "--episode-steps", "20",
                 "--learning-starts", "20", "--checkpoint-every", "0", "--no-progress",
                 "--actor-learning-rate", "3e-5"]) == 0  # an actor's own rate: its scalar too
    acc = EventAccumulator(str(out / "tensorboard"))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    assert in_tb <= tags and not only_csv & tags, (in_tb - tags, only_csv & tags)
    (progress,) = out.glob("tensorboard/**/progress.csv")
    with open(progress, newline="") as f:
        assert only_csv <= set(csv_module.DictReader(f).fieldnames)


#: Scripts that hand the arguments they do not know to ``sb3-flocking train``.
PASS_THROUGH_SCRIPTS = {"examples/v1_agents.py"}


@pytest.mark.parametrize("script", sorted(p.relative_to(ROOT).as_posix() for d in (
    "examples", "benchmarks", "tools") for p in (ROOT / d).glob("*.py")
    if "__main__" in p.read_text()))
def test_every_script_reads_its_arguments_with_argparse(script: str) -> None:
    """``--help`` answers with a usage line and an unknown argument is refused, rather than
    starting the script's job (some of which rewrite committed results)."""
    tree = ast.parse((ROOT / script).read_text())
    calls = {n.func.attr for n in ast.walk(tree)
             if isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute)}
    # parse_known_args takes unknown arguments: only where the script hands them on to a
    # command that checks them (v1_agents.py: sb3-flocking train's options, and a --tag).
    assert "parse_args" in calls or (
        script in PASS_THROUGH_SCRIPTS and "parse_known_args" in calls), script
    env = dict(os.environ, OMP_NUM_THREADS="1")
    run = lambda *args: subprocess.run(  # noqa: E731
        [sys.executable, script, *args], cwd=ROOT, env=env, capture_output=True, text=True,
        timeout=120)
    helped = run("--help")
    assert helped.returncode == 0 and helped.stdout.startswith("usage:"), helped.stderr
    refused = run("--no-such-option")  # or a required option missing, which argparse says first
    assert refused.returncode == 2 and "error:" in refused.stderr, refused.stderr


@pytest.mark.parametrize(("script", "option"), [
    ("reproduce.py", "--out"), ("flocking_results.py", "--results"), ("feedback_law.py", "--out"),
    ("parameter_study.py", "--out"), ("precision_spread.py", "--out")])
def test_a_quick_run_into_committed_results_is_refused(script: str, option: str) -> None:
    """A smoke run's tiny budgets given a folder of committed results overwrote them there
    (and left a cache that the next full run read): refused before anything runs."""
    folder = ROOT / "results" / "flocking"
    p = subprocess.run([sys.executable, str(ROOT / "examples" / script), "--quick", option,
                        str(folder)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    assert f"--quick with {option} {folder}: that folder holds committed results" in p.stderr
    sys.path.insert(0, str(ROOT / "examples"))
    try:
        from _quick import holds_committed_results
    finally:
        sys.path.remove(str(ROOT / "examples"))
    assert all(holds_committed_results(ROOT / f) for f in ("results", "docs", "docs/data"))
    assert not any(holds_committed_results(p) for p in (ROOT, ROOT / "runs", ROOT / "resultsx"))


@pytest.mark.parametrize("script", ["parameter_study.py", "reproduce.py"])
def test_a_quick_run_without_out_leaves_the_committed_files_alone(
        script: str, tmp_path: Path) -> None:
    """Their default --out is the repository (docs/, results/): --quick works in a temporary
    folder instead, and removes it. Every file under docs/ and results/ is left as it was
    (no write at all: its size and modification time are the same)."""
    def stamps() -> dict[Path, tuple[int, int]]:
        return {p: (p.stat().st_size, p.stat().st_mtime_ns) for d in ("docs", "results")
                for p in (ROOT / d).rglob("*") if p.is_file() and "_build" not in p.parts}

    committed = stamps()
    env = {**os.environ, "TMPDIR": str(tmp_path)}
    p = subprocess.run([sys.executable, str(ROOT / "examples" / script), "--quick"],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stderr
    assert "was a temporary folder, now removed" in p.stdout
    now = stamps()
    assert [p for p in committed.keys() | now.keys() if committed.get(p) != now.get(p)] == []
    assert not [q.name for q in tmp_path.iterdir() if "quick" in q.name]  # removed
