"""The documentation's sources: the env docstrings (the generated env pages), the README's length, and links.

Every relative link and image of README.md and of the site's pages (docs/**/*.md but the build, generated and
command-output folders), every ``{doc}`` role and every file a directive reads (``{include}``,
``{literalinclude}``, ``{results-table}``, ``{image}``, ``{figure}``) resolves: to a file, or to a page the site
has or generates (``environments/<id lowercased>``, one per id ``towcable_env`` registers).
"""
import inspect
import os
import re
from pathlib import Path

import pytest
from markdown_it import MarkdownIt

from towcable_env.delivery_env import CableDeliveryEnv
from towcable_env.env import CableRendezvousEnv

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
SKIPPED = ("_build", "_generated", "results")
MAX_README_LINES = 150
GYMNASIUM_SECTIONS = ["Description", "Action Space", "Observation Space", "Rewards", "Starting State",
                      "Episode End", "Arguments", "Version History"]
#: Directives whose argument is a file, and the folder it is relative to (None: the page's own).
FILE_DIRECTIVES = {"include": None, "literalinclude": None, "image": None, "figure": None,
                   "results-table": DOCS / "results"}
CODE_DIRECTIVES = {"code-block", "code", "sourcecode", "code-cell"}


@pytest.mark.parametrize("env_class", [CableRendezvousEnv, CableDeliveryEnv])
def test_docstring_has_gymnasiums_sections_in_order(env_class):
    headings = re.findall(r"^## (.+)$", inspect.cleandoc(env_class.__doc__), flags=re.M)
    assert headings == GYMNASIUM_SECTIONS


def test_readme_is_at_most_150_lines():
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) <= MAX_README_LINES, f"README.md has {len(lines)} lines; the site holds the rest"


def pages() -> list[Path]:
    found = [README]
    for path in sorted(DOCS.rglob("*.md")):
        if not any(path.is_relative_to(DOCS / folder) for folder in SKIPPED):
            found.append(path)
    return found


def generated_docnames() -> set[str]:
    """The env pages the site writes at build time: one per id whose entry point is in towcable_env."""
    import gymnasium as gym

    import towcable_env  # noqa: F401  (registers the ids)

    names = set()
    for env_id, spec in gym.envs.registry.items():
        entry = spec.entry_point if isinstance(spec.entry_point, str) else spec.entry_point.__module__
        if entry.startswith("towcable_env"):
            names.add(f"environments/{env_id.lower()}")
    return names


def references(text: str) -> list[tuple[str, str]]:
    """(kind, target) of every link, image, ``{doc}`` role and directive file in Markdown ``text``, code left
    out; the content of a directive that is not code is looked into."""
    found = []

    def walk(children):
        for index, child in enumerate(children):
            if child.type == "link_open":
                found.append(("link", child.attrs.get("href", "")))
            elif child.type == "image":
                found.append(("image", child.attrs.get("src", "")))
            elif child.type == "code_inline" and index > 0 and children[index - 1].type == "text" \
                    and children[index - 1].content.endswith("{doc}"):
                target = child.content
                match = re.search(r"<([^>]+)>\s*$", target)
                found.append(("doc", (match.group(1) if match else target).strip()))
            if child.children:
                walk(child.children)

    for token in MarkdownIt("commonmark").parse(text):
        if token.type == "inline":
            walk(token.children or [])
        elif token.type == "fence":
            info = token.info.strip()
            if not (info.startswith("{") and "}" in info):
                continue
            name, argument = info[1:info.index("}")].strip(), info[info.index("}") + 1:].strip()
            if name in FILE_DIRECTIVES:
                found.append((name, argument))
            elif name not in CODE_DIRECTIVES:
                found.extend(references(token.content))
        elif token.type == "html_block":
            found.extend(("image", src) for src in re.findall(r"<img[^>]*\ssrc=\"([^\"]+)\"", token.content))
    return found


def unresolved(page: Path, docnames: set[str], text: str | None = None) -> list[str]:
    """What of ``page``'s references (its ``text``, read when None) does not resolve, each naming it."""
    problems = []
    text = page.read_text(encoding="utf-8") if text is None else text
    for kind, target in references(text):
        where = f"{page.relative_to(ROOT)}: {kind} {target!r}"
        if not target:
            problems.append(f"{where}: empty")
            continue
        if kind in ("link", "image") and (re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("#")):
            continue  # another site, a mail address, or an anchor on this page
        path = target.split("#")[0]
        if kind == "doc":
            if path.startswith("/"):  # from the site's root
                name = path[1:]
            else:  # from the page's folder
                folder = page.parent.relative_to(DOCS) if page.is_relative_to(DOCS) else Path()
                name = os.path.normpath(folder / path)
            name = Path(name).as_posix().removesuffix(".md")
            if not ((DOCS / f"{name}.md").is_file() or (DOCS / f"{name}.rst").is_file() or name in docnames):
                problems.append(f"{where}: no page docs/{name}.md, and the site generates none")
            continue
        base = FILE_DIRECTIVES.get(kind) or page.parent
        resolved = (base / path).resolve()
        if resolved.is_file():
            continue
        if resolved.suffix == ".md" and resolved.is_relative_to(DOCS) and \
                resolved.relative_to(DOCS).with_suffix("").as_posix() in docnames:
            continue
        problems.append(f"{where}: {resolved.relative_to(ROOT) if resolved.is_relative_to(ROOT) else resolved} "
                        "does not exist")
    return problems


@pytest.mark.parametrize("page", pages(), ids=lambda page: str(page.relative_to(ROOT)))
def test_every_relative_link_and_image_resolves(page):
    problems = unresolved(page, generated_docnames())
    assert not problems, "\n".join(problems)


def test_the_link_checker_finds_what_is_broken():
    page = DOCS / "studies" / "__link_check_example__.md"  # never written: the text is checked as if it were
    text = ("[ok](../model.md) [gone](../no-such-page.md) ![ok](../figures/robustness.png) "
            "[env](../environments/cablerendezvous-v0.md) [web](https://example.org) [here](#top) "
            "{doc}`/baselines` {doc}`the env </environments/cabledelivery-v0>` {doc}`robustness` {doc}`missing`\n\n"
            "```{include} ../results/robustness.md\n```\n\n```{results-table} no_such.csv\n```\n\n"
            "```python\nx = [1](2)\n```\n\n`[code](not-a-link.md)`\n")
    problems = unresolved(page, generated_docnames(), text)
    assert [p.split(": ", 2)[1] for p in problems] == ["link '../no-such-page.md'", "doc 'missing'",
                                                       "results-table 'no_such.csv'"]
