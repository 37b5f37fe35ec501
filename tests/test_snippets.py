"""Every code block of the README and of the documentation site runs, or names the test that runs it.

The conventions (issue 20):

- a ```python block runs: a page's python blocks, in order, in one fresh interpreter whose working
  directory is a temporary one. A literal on a one-line assignment may end in
  ``# docs-test: <expression>``: the test puts the expression in place of the right-hand side
  (``total_timesteps = 200_000  # docs-test: 256``), so that a tutorial's budget shrinks here;
- a shell block (```bash, ```sh, ```shell, ```console) starts with a comment line
  ``# tested by tests/<file>.py::<test>`` (or ``::Class::test``, or a parametrized ``test[id]``)
  naming the test that runs its command, possibly with smaller arguments; several such lines
  may open it;
- every other block is data or output, in one of :data:`DATA_LANGUAGES` (output: ```text).
  An interactive session (```pycon) is not run: write it as a python block and a text block.

Pages: README.md and docs/**/*.md, not docs/_build/, docs/_generated/ or docs/results/ (what
commands write). MyST directives are looked into (a ```python block inside a ````{note}); a
``{code-block}``, ``{code}``, ``{sourcecode}`` or ``{code-cell}`` directive is a block of its
argument's language. Blocks are found by markdown-it-py (rich's and MyST's parser).
"""
from __future__ import annotations

import ast
import csv
import dataclasses
import io
import json
import os
import re
import subprocess
import sys
import textwrap
import time
import tokenize
from pathlib import Path

import pytest
from markdown_it import MarkdownIt

ROOT = Path(__file__).resolve().parents[1]
PYTHON_LANGUAGES = frozenset({"python", "py", "python3"})
SHELL_LANGUAGES = frozenset({"bash", "sh", "shell", "console"})
#: Blocks that are data or output, shown and not run.
DATA_LANGUAGES = frozenset({"text", "toml", "yaml", "json", "csv", "ini", "markdown"})
CODE_DIRECTIVES = frozenset({"code-block", "code", "sourcecode", "code-cell"})
SKIPPED_DIRECTORIES = ("docs/_build", "docs/_generated", "docs/results")
#: A page's python blocks must finish within this (s); the tutorials' docs-test budgets aim at a minute.
PAGE_TIMEOUT = 600
#: The environment the snippets run in (TOWCABLE_CACHE_DIR is left as the caller's: the test session's).
SNIPPET_ENV = {"OPENBLAS_NUM_THREADS": "1", "MPLBACKEND": "Agg", "SDL_VIDEODRIVER": "dummy"}

MARKER = re.compile(r"#\s*docs-test:(?P<expression>.*)$")
TESTED_BY = re.compile(r"^#\s*tested by\s+(?P<file>tests/[\w./-]+\.py)::(?P<name>[A-Za-z_]\w*(?:::[A-Za-z_]\w*)?)"
                       r"(?:\[[^\]]*\])?\s*$")


@dataclasses.dataclass
class Block:
    """One fenced block of a page: ``line`` is its opening fence's (1-based), ``body`` its text, whose first line
    is line ``line + 1`` (a code directive's option lines blanked)."""

    page: Path
    line: int
    language: str
    body: str
    problem: str | None = None  # why the block is malformed (an indented code block), if it is


def relative(page: Path, root: Path = ROOT) -> str:
    try:
        return str(Path(page).resolve().relative_to(root))
    except ValueError:
        return str(page)


def _blank_directive_options(body: str) -> str:
    """A code directive's leading ``:option: value`` lines (or ``---``-fenced YAML options) as blank lines."""
    lines = body.split("\n")
    if lines and lines[0].strip() == "---":
        end = next((i for i in range(1, len(lines)) if lines[i].strip() == "---"), None)
        if end is not None:
            return "\n" * (end + 1) + "\n".join(lines[end + 1:])
    count = 0
    while count < len(lines) and re.match(r"^:[\w-]+:", lines[count]):
        count += 1
    return "\n" * count + "\n".join(lines[count:])


def find_blocks(text: str, page: Path, first_line: int = 1) -> list[Block]:
    """The fenced blocks of Markdown ``text`` in order, looking into MyST directives; ``first_line``: the line
    number of ``text``'s first line in the page. An indented code block is returned with a ``problem``."""
    blocks = []
    for token in MarkdownIt("commonmark").parse(text):
        line = first_line + token.map[0] if token.map else first_line
        if token.type == "code_block":
            blocks.append(Block(page, line, "", token.content,
                                problem="an indented code block: write it fenced, with its language"))
        if token.type != "fence":
            continue
        info = token.info.strip()
        if info.startswith("{") and "}" in info:
            name, argument = info[1:info.index("}")].strip(), info[info.index("}") + 1:].strip()
            if name in CODE_DIRECTIVES:
                language = argument.split()[0].lower() if argument else ""
                blocks.append(Block(page, line, language, _blank_directive_options(token.content)))
            else:  # a directive whose content is Markdown (a note, a figure) or none: look inside
                blocks.extend(find_blocks(token.content, page, line + 1))
            continue
        blocks.append(Block(page, line, info.split()[0].lower() if info else "", token.content))
    return blocks


def page_blocks(page: Path) -> list[Block]:
    return find_blocks(Path(page).read_text(encoding="utf-8"), Path(page))


def documentation_pages(root: Path = ROOT) -> list[Path]:
    """README.md and the site's Markdown pages, without the build, generated and command-output folders."""
    pages = [root / "README.md"] if (root / "README.md").exists() else []
    skipped = [root / folder for folder in SKIPPED_DIRECTORIES]
    for path in sorted((root / "docs").rglob("*.md")):
        if not any(path.is_relative_to(folder) for folder in skipped):
            pages.append(path)
    return pages


# -- python blocks ---------------------------------------------------------------------------------------------
def _single_row_statements(source: str) -> dict[int, bool]:
    """Row (1-based) -> whether the statement (logical line) that starts on that row also ends on it."""
    starts, ends, fresh, start_row = {}, set(), True, None
    for token in tokenize.generate_tokens(io.StringIO(source).readline):
        if token.type in (tokenize.COMMENT, tokenize.NL, tokenize.INDENT, tokenize.DEDENT, tokenize.ENCODING):
            continue
        if token.type == tokenize.NEWLINE:
            ends.add((start_row, token.start[0]))
            fresh = True
            continue
        if fresh:
            start_row, fresh = token.start[0], False
    for first, last in ends:
        starts[first] = first == last
    return starts


def substitute(block: Block, root: Path = ROOT) -> tuple[str, list[str]]:
    """``block``'s source with every ``# docs-test: <expression>`` applied, and the problems found (each naming
    the page and line): a marker on a line that is not a one-line assignment, or an expression that is not one."""
    where = relative(block.page, root)
    lines = block.body.split("\n")
    problems = []
    try:
        comments = [token for token in tokenize.generate_tokens(io.StringIO(block.body).readline)
                    if token.type == tokenize.COMMENT and MARKER.match(token.string)]
        one_line = _single_row_statements(block.body)
    except (tokenize.TokenError, SyntaxError, IndentationError) as error:
        return block.body, [f"{where}:{block.line}: the python block does not tokenize: {error}"]
    for comment in comments:
        row = comment.start[0]
        line_number = block.line + row
        text = lines[row - 1]
        code = text[:comment.start[1]].rstrip()
        expression = MARKER.match(comment.string).group("expression").strip()
        statement = None
        if one_line.get(row, False):
            try:
                tree = ast.parse(code.strip())
            except SyntaxError:
                tree = None
            if tree is not None and len(tree.body) == 1 and isinstance(tree.body[0], (ast.Assign, ast.AnnAssign)) \
                    and tree.body[0].value is not None:
                statement = tree.body[0]
        if statement is None:
            problems.append(f"{where}:{line_number}: '# docs-test:' must end a one-line assignment "
                            f"(name = literal  # docs-test: expression), got {text.strip()!r}")
            continue
        try:
            ast.parse(expression, mode="eval")
        except SyntaxError:
            problems.append(f"{where}:{line_number}: '# docs-test: {expression}' is not a Python expression")
            continue
        stripped = code.strip()
        indent = code[:len(code) - len(code.lstrip())]
        prefix = stripped.encode()[:statement.value.col_offset].decode()  # col_offset counts UTF-8 bytes
        lines[row - 1] = f"{indent}{prefix}{expression}"
    return "\n".join(lines), problems


RUNNER = textwrap.dedent('''
    """Runs one page's python blocks in order in one namespace; a failure names the page and the block's line."""
    import json
    import sys
    import traceback

    if __name__ == "__main__":
        with open(sys.argv[1]) as handle:
            spec = json.load(handle)
        namespace = {"__name__": "__main__", "__builtins__": __builtins__}
        for fence_line, source in spec["blocks"]:
            # padded so that tracebacks give the page's own line numbers (and show its lines)
            code = compile("\\n" * fence_line + source, spec["filename"], "exec")
            try:
                exec(code, namespace)
            except BaseException as error:
                if isinstance(error, SystemExit) and error.code in (None, 0):
                    continue
                print(f"{spec['page']}: the python block at line {fence_line} failed:", file=sys.stderr)
                traceback.print_exc()
                sys.exit(1)
''')


def python_script(page: Path) -> tuple[list[tuple[int, str]], list[str]]:
    """The page's python blocks as (fence line, source with the substitutions), and the substitution problems."""
    blocks, problems = [], []
    for block in page_blocks(page):
        if block.language in PYTHON_LANGUAGES:
            source, found = substitute(block)
            blocks.append((block.line, source))
            problems += found
    return blocks, problems


def run_python_blocks(page: Path, workdir: Path, timeout: float = PAGE_TIMEOUT) -> tuple[bool, str, float]:
    """Run ``page``'s python blocks in one fresh interpreter in ``workdir``: (passed, report, seconds)."""
    blocks, problems = python_script(page)
    if problems:
        return False, "\n".join(problems), 0.0
    where = relative(page)
    spec = workdir / ".snippets.json"
    runner = workdir / ".snippet_runner.py"
    spec.write_text(json.dumps({"page": where, "filename": str(Path(page).resolve()), "blocks": blocks}))
    runner.write_text(RUNNER)
    started = time.perf_counter()
    try:
        done = subprocess.run([sys.executable, str(runner), str(spec)], cwd=workdir, capture_output=True, text=True,
                              timeout=timeout, env={**os.environ, **SNIPPET_ENV})
    except subprocess.TimeoutExpired as expired:
        output = (expired.stdout or b"")[-4000:]
        output = output.decode(errors="replace") if isinstance(output, bytes) else output
        return False, f"{where}: the python blocks ran past {timeout:g} s; output:\n{output}", float(timeout)
    seconds = time.perf_counter() - started
    if done.returncode == 0:
        return True, done.stdout, seconds
    report = done.stderr[-8000:] or f"{where}: exit status {done.returncode}"
    return False, f"{report}\n--- stdout (end) ---\n{done.stdout[-3000:]}", seconds


# -- the other blocks --------------------------------------------------------------------------------------------
def defines_test(path: Path, name: str) -> bool:
    """Whether the test file ``path`` defines ``name``: a function ``test...`` or ``Class::test...``."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    functions = (ast.FunctionDef, ast.AsyncFunctionDef)
    if "::" in name:
        owner, method = name.split("::")
        return any(isinstance(node, ast.ClassDef) and node.name == owner and
                   any(isinstance(item, functions) and item.name == method for item in node.body)
                   for node in tree.body) and method.startswith("test")
    return name.startswith("test") and any(isinstance(node, functions) and node.name == name for node in tree.body)


def block_problems(block: Block, root: Path = ROOT) -> list[str]:
    """What is wrong with one block, each naming the page and line (none for a good block)."""
    where = f"{relative(block.page, root)}:{block.line}"
    if block.problem:
        return [f"{where}: {block.problem}"]
    language = block.language
    if language in PYTHON_LANGUAGES:
        return []
    if language in SHELL_LANGUAGES:
        lines = [line.strip() for line in block.body.strip("\n").split("\n")]
        markers = []
        for line in lines:
            if not re.match(r"#\s*tested by", line, re.IGNORECASE):
                break
            markers.append(line)
        if not markers:
            return [f"{where}: a {language} block must start with '# tested by tests/<file>.py::<test>' naming "
                    f"the test that runs its command; it starts {lines[0]!r}"]
        problems = []
        for text in markers:
            marker = TESTED_BY.match(text)
            if marker is None:
                problems.append(f"{where}: malformed marker {text!r}: expected '# tested by tests/<file>.py::<test>'")
                continue
            test_file = root / marker.group("file")
            if not test_file.is_file():
                problems.append(f"{where}: {marker.group('file')} does not exist")
            elif not defines_test(test_file, marker.group("name")):
                problems.append(f"{where}: {marker.group('file')} defines no test {marker.group('name')}")
        return problems
    if language in ("pycon", "python-console", "pycon3"):
        return [f"{where}: an interactive session ({language}) is not run: write the code as a python block "
                "and what it prints as a text block"]
    if language in DATA_LANGUAGES:
        return []
    allowed = sorted(PYTHON_LANGUAGES | SHELL_LANGUAGES | DATA_LANGUAGES)
    shown = repr(language) if language else "no language"
    return [f"{where}: a code block with {shown}: give one of {allowed}"]


def page_problems(page: Path, root: Path = ROOT) -> list[str]:
    """Every malformed block of ``page`` and every misplaced docs-test marker."""
    problems = []
    for block in page_blocks(page):
        problems += block_problems(block, root)
        if block.language in PYTHON_LANGUAGES:
            problems += substitute(block, root)[1]
    return problems


# -- the tests ---------------------------------------------------------------------------------------------------
PAGES = documentation_pages()
PYTHON_PAGES = [page for page in PAGES if any(b.language in PYTHON_LANGUAGES for b in page_blocks(page))]


@pytest.mark.parametrize("page", PAGES, ids=[relative(page) for page in PAGES])
def test_code_blocks_follow_the_conventions(page):
    problems = page_problems(page)
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize("page", PYTHON_PAGES, ids=[relative(page) for page in PYTHON_PAGES])
def test_python_blocks_run(page, tmp_path):
    passed, report, seconds = run_python_blocks(page, tmp_path)
    assert passed, report


# -- the checker itself, on tiny pages ---------------------------------------------------------------------------
TINY_PAGE = """\
# A page

```python
steps = 200_000  # docs-test: 3
label: str = "long"  # docs-test: "short"
```

- a list item with a block:

  ~~~text
  output
  ~~~

````{note}
```python
total = steps * 2
```
````

```{code-block} python
:caption: shown with a caption

assert (steps, label, total) == (3, "short", 6)
```

<!--
```python
raise AssertionError("a comment is not rendered, so not run")
```
-->
"""


def test_blocks_are_found_in_lists_directives_and_code_directives(tmp_path):
    page = tmp_path / "page.md"
    page.write_text(TINY_PAGE)
    blocks = page_blocks(page)
    assert [(b.language, b.line) for b in blocks] == [("python", 3), ("text", 10), ("python", 15), ("python", 20)]
    assert blocks[2].body == "total = steps * 2\n"
    assert blocks[3].body.split("\n")[:3] == ["", "", "assert (steps, label, total) == (3, \"short\", 6)"]
    assert page_problems(page, tmp_path) == []


def test_substitution_replaces_the_right_hand_side_and_runs(tmp_path):
    page = tmp_path / "page.md"
    page.write_text(TINY_PAGE)
    source, problems = substitute(page_blocks(page)[0])
    assert problems == [] and source.split("\n")[:2] == ["steps = 3", 'label: str = "short"']
    passed, report, _ = run_python_blocks(page, tmp_path)
    assert passed, report


@pytest.mark.parametrize("line", ["f(steps=200,  # docs-test: 3\n  other=1)", "steps += 1  # docs-test: 3",
                                  "a = 1; b = 2  # docs-test: 3", "print(1)  # docs-test: 3"])
def test_a_misplaced_docs_test_marker_is_reported_with_its_line(tmp_path, line):
    page = tmp_path / "page.md"
    page.write_text(f"text\n\n```python\nx = 1\n{line}\n```\n")
    problems = page_problems(page, tmp_path)
    assert len(problems) == 1 and problems[0].startswith("page.md:5: '# docs-test:' must end a one-line assignment")


def test_a_docs_test_expression_must_be_one(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("```python\nx = 1  # docs-test: 2 +\n```\n")
    assert page_problems(page, tmp_path) == ["page.md:2: '# docs-test: 2 +' is not a Python expression"]


def test_a_failing_block_reports_the_page_the_blocks_line_and_the_traceback(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("```python\nx = 0\n```\n\nthen\n\n```python\ny = 1\ny / x\n```\n")
    passed, report, _ = run_python_blocks(page, tmp_path)
    assert not passed
    assert "page.md: the python block at line 7 failed:" in report
    assert "ZeroDivisionError" in report and "line 9" in report and "y / x" in report


def test_shell_blocks_must_name_an_existing_test(tmp_path):
    tests = tmp_path / "tests"
    tests.mkdir()
    (tests / "test_fake.py").write_text(
        "import pytest\n\ndef test_runs():\n    pass\n\nclass TestGroup:\n    def test_member(self):\n        pass\n\n"
        "@pytest.mark.parametrize('n', [1])\ndef test_each(n):\n    pass\n\ndef helper():\n    pass\n")
    page = tmp_path / "page.md"
    page.write_text(textwrap.dedent("""\
        ```bash
        # tested by tests/test_fake.py::test_runs
        towcable demo
        ```

        ```console
        # tested by tests/test_fake.py::TestGroup::test_member
        # tested by tests/test_fake.py::test_each[1]
        $ towcable solve
        ```

        ```bash
        towcable track
        ```

        ```sh
        # tested by tests/test_fake.py::test_missing
        # tested by tests/test_gone.py::test_runs
        # tested by tests/test_fake.py::helper
        ls
        ```

        ```
        no language
        ```

        ```pycon
        >>> 1
        ```

        ```fortran
        end
        ```

            indented
        """))
    assert page_problems(page, tmp_path) == [
        "page.md:12: a bash block must start with '# tested by tests/<file>.py::<test>' naming the test that runs "
        "its command; it starts 'towcable track'",
        "page.md:16: tests/test_fake.py defines no test test_missing",
        "page.md:16: tests/test_gone.py does not exist",
        "page.md:16: tests/test_fake.py defines no test helper",
        "page.md:23: a code block with no language: give one of " + str(sorted(PYTHON_LANGUAGES | SHELL_LANGUAGES
                                                                                | DATA_LANGUAGES)),
        "page.md:27: an interactive session (pycon) is not run: write the code as a python block and what it "
        "prints as a text block",
        "page.md:31: a code block with 'fortran': give one of " + str(sorted(PYTHON_LANGUAGES | SHELL_LANGUAGES
                                                                             | DATA_LANGUAGES)),
        "page.md:35: an indented code block: write it fenced, with its language",
    ]


def test_the_pages_are_collected_without_build_or_command_output(tmp_path):
    for folder in ("docs/_build/html", "docs/_generated", "docs/results", "docs/tutorials"):
        (tmp_path / folder).mkdir(parents=True)
        (tmp_path / folder / "page.md").write_text("text\n")
    (tmp_path / "README.md").write_text("# readme\n")
    assert [relative(p, tmp_path) for p in documentation_pages(tmp_path)] == ["README.md", "docs/tutorials/page.md"]


# -- the tutorials' commands ---------------------------------------------------------------------------------------
def test_first_agent_commands_run(tmp_path, capsys):
    """docs/tutorials/first-agent.md's two commands, smaller: ``towcable train`` on a copy of ppo.yml with a tiny
    budget and demonstrations, then ``towcable compare --model`` of its best model beside the baselines and the
    shipped agents, paired with NMPC, on two seeds."""
    import yaml

    from towcable.cli import main

    hyperparams = yaml.safe_load((ROOT / "agents" / "hyperparams" / "ppo.yml").read_text())
    hyperparams["CableRendezvous-v0"].update({"n_envs": 4, "n_steps": 64, "batch_size": 64, "n_epochs": 1})
    hyperparams["towcable"].update({"checkpoint_freq": 0, "actor_warmup_steps": 0})
    hyperparams["towcable"]["demonstrations"].update({"episodes": 3, "epochs": 1})
    path = tmp_path / "ppo_tiny.yml"
    path.write_text(yaml.safe_dump(hyperparams))
    runs = tmp_path / "runs"
    assert main(["train", "--algo", "ppo", "--hyperparams", str(path), "--n-timesteps", "256", "--max-minutes", "9.5",
                 "--eval-freq", "128", "--n-eval-episodes", "2", "--final-eval-episodes", "0", "--log-dir", str(runs),
                 "--no-progress-bar"]) == 0
    best = runs / "ppo_seed0" / "best_model.zip"
    assert best.is_file() and "towcable train: PPO on CableRendezvous-v0" in capsys.readouterr().out
    assert main(["compare", "--model", str(best), "--seeds", "1000:1002", "--reference", "NMPC", "--no-regret", "--start-seeds", "0:0", "--no-progress-bar", "--output-dir", str(tmp_path / "c")]) == 0
    with open(tmp_path / "c" / "paired.csv") as handle:
        paired = list(csv.DictReader(handle))
    assert {(r["policy"], r["reference"]) for r in paired} == {
        (label, "NMPC (N = 30, every 1 s)") for label in ("open loop", "LQR", "LQR (30 m margin, tip weight 1e+06)",
                                                         "PPO", "SAC", "best_model")}
