"""The site's Sphinx extension: the environment pages and the ``results-table`` directive.

Before every build (``builder-inited``) :func:`towcable.docs.write_env_pages` writes one page
per registered ``towcable_env`` id, ``environments/<id lowercased>.md``, with its GIF
(``towcable_env_pages = False`` in a conf.py turns it off). In the API reference an env
class's docstring (Markdown: its page's text) is replaced by a link to its page, and
docstrings written as plain text are made to parse as reST (:func:`plain_text_fixes`;
``towcable_docstrings_as_text`` lists those shown verbatim).

``results-table`` renders a CSV of ``docs/results/`` (path relative to it) as a table::

    ```{results-table} robustness.csv
    :columns: policy, turbulence, physics, success_rate, miss_median_m
    :where: physics=on, turbulence=none
    :labels: success_rate=success, miss_median_m=median miss (m)
    :formats: success_rate=percent, miss_median_m=.3g
    ```

``:columns:`` the columns in order (default: all); ``:where:`` comma-separated
``column=value`` equalities, all of which a row must meet (text equal, or both numbers
and equal; a value with a comma in double quotes: ``policy="NMPC (N = 30, every 1 s)"``);
``:labels:`` headers for some columns (default: the column's name);
``:formats:`` per column ``percent`` (the value times 100, one decimal, ``%``) or a
Python format spec applied to the value as a float (default: the CSV's text; an empty
cell stays empty). A missing file, an unknown column, a bad format or a ``:where:`` that
matches no row is an error naming it and what exists (with ``-W`` the build fails).
"""
from __future__ import annotations

import csv
import functools
import math
import re
from pathlib import Path

from docutils import nodes
from docutils.parsers.rst import directives
from sphinx.util import logging
from sphinx.util.docutils import SphinxDirective

logger = logging.getLogger(__name__)

__all__ = ["RESULTS_DIRECTORY", "parse_columns", "parse_pairs", "format_value", "results_table", "table_node",
           "ResultsTable", "setup"]

#: The CSVs' folder, relative to the docs folder.
RESULTS_DIRECTORY = "results"


def _split(text: str) -> list[str]:
    """``text`` split at commas outside double quotes, each part stripped."""
    parts, current, quoted = [], [], False
    for char in text:
        if char == '"':
            quoted = not quoted
        if char == "," and not quoted:
            parts.append("".join(current).strip())
            current = []
        else:
            current.append(char)
    if quoted:
        raise ValueError(f"unbalanced double quote in {text!r}")
    parts.append("".join(current).strip())
    return parts


def _unquote(text: str) -> str:
    return text[1:-1] if len(text) >= 2 and text[0] == text[-1] == '"' else text


def parse_columns(text: str | None) -> list[str] | None:
    """``"a, b"`` -> ``["a", "b"]``; None (the option absent) stays None."""
    if text is None:
        return None
    columns = [_unquote(part) for part in _split(text)]
    if not all(columns):
        raise ValueError(f"empty column name in {text!r}: expected comma-separated names")
    return columns


def parse_pairs(text: str | None, option: str) -> dict[str, str]:
    """``'a=1, b=x y, c="p, q"'`` -> ``{"a": "1", "b": "x y", "c": "p, q"}``: a value with a comma in double
    quotes (``option`` names the option in errors)."""
    pairs: dict[str, str] = {}
    for part in _split(text or ""):
        if not part:
            continue
        name, equals, value = part.partition("=")
        name, value = _unquote(name.strip()), _unquote(value.strip())
        if not equals or not name:
            raise ValueError(f":{option}: entry {part!r} is not COLUMN=VALUE (comma-separated; a value with a "
                             'comma in double quotes)')
        if name in pairs:
            raise ValueError(f":{option}: column {name!r} given twice")
        pairs[name] = value
    return pairs


def _number(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def _matches(cell: str, wanted: str) -> bool:
    if cell.strip() == wanted:
        return True
    a, b = _number(cell), _number(wanted)
    return a is not None and b is not None and (a == b or (math.isnan(a) and math.isnan(b)))


def format_value(text: str, spec: str | None, column: str = "?") -> str:
    """A cell through ``spec``: None -> the text; ``"percent"`` -> ``f"{100 v:.1f}%"``; else ``format(v, spec)``
    with ``v = float(text)``. An empty cell stays empty; a non-number with a spec is a ``ValueError``."""
    if spec is None or not text.strip():
        return text
    value = _number(text)
    if value is None:
        raise ValueError(f"column {column!r}: value {text!r} is not a number, so format {spec!r} cannot apply")
    if spec == "percent":
        return f"{100.0 * value:.1f}%"
    try:
        return format(value, spec)
    except ValueError as error:
        raise ValueError(f"column {column!r}: bad format {spec!r} ({error}); use 'percent' or a Python format "
                         "spec for a float, e.g. '.3g', '.2f', ',.0f'") from None


def results_table(path, columns: str | None = None, where: str | None = None, labels: str | None = None,
                  formats: str | None = None) -> tuple[list[str], list[list[str]]]:
    """``(header, rows)`` of the CSV at ``path`` under the directive's options (their text, as written).

    Raises ``FileNotFoundError`` for a missing file (naming the CSVs beside it) and ``ValueError`` for an
    unknown column (naming the columns), a bad format, or a ``where`` that no row meets.
    """
    path = Path(path)
    if not path.is_file():
        available = sorted(p.name for p in path.parent.glob("*.csv")) if path.parent.is_dir() else []
        raise FileNotFoundError(f"no CSV {path.name!r} in {path.parent}; there are: {', '.join(available) or 'none'}")
    with path.open(newline="") as handle:
        reader = csv.DictReader(handle)
        fields = list(reader.fieldnames or [])
        table = list(reader)
    if not fields:
        raise ValueError(f"{path} has no header row")
    selected = parse_columns(columns) or fields
    conditions, names, specs = parse_pairs(where, "where"), parse_pairs(labels, "labels"), parse_pairs(formats, "formats")
    for option, wanted in (("columns", selected), ("where", conditions), ("labels", names), ("formats", specs)):
        unknown = [column for column in wanted if column not in fields]
        if unknown:
            raise ValueError(f":{option}: unknown column(s) {', '.join(map(repr, unknown))} in {path.name}; "
                             f"its columns: {', '.join(fields)}")
    outside = [column for column in (*names, *specs) if column not in selected]
    if outside:
        raise ValueError(f":labels:/:formats: name column(s) {', '.join(map(repr, outside))} that :columns: leaves "
                         f"out; shown: {', '.join(selected)}")
    kept = [row for row in table if all(_matches(row[column] or "", value) for column, value in conditions.items())]
    if not kept:
        seen = {column: sorted({row[column] for row in table}) for column in conditions}
        raise ValueError(f":where: {where!r} matches no row of {path.name}; its values: "
                         + "; ".join(f"{column}: {', '.join(values)}" for column, values in seen.items()))
    rows = [[format_value(row[column] or "", specs.get(column), column) for column in selected] for row in kept]
    return [names.get(column, column) for column in selected], rows


def table_node(header: list[str], rows: list[list[str]]) -> nodes.table:
    """A docutils table: one header row, then ``rows``; columns of numbers are right-aligned."""
    table = nodes.table(classes=["results-table"])
    group = nodes.tgroup(cols=len(header))
    table += group
    numeric = [all(_number(row[i].rstrip("%")) is not None or not row[i].strip() for row in rows) for i in
               range(len(header))]
    for _ in header:
        group += nodes.colspec(colwidth=1)

    def row_node(cells, header_row=False):
        row = nodes.row()
        for i, cell in enumerate(cells):
            entry = nodes.entry(classes=["text-right"] if numeric[i] and not header_row else [])
            entry += nodes.paragraph(text=cell)
            row += entry
        return row

    head = nodes.thead()
    head += row_node(header, header_row=True)
    group += head
    body = nodes.tbody()
    for cells in rows:
        body += row_node(cells)
    group += body
    return table


class ResultsTable(SphinxDirective):
    """``results-table``: a CSV of ``docs/results/`` as a table (see the module docstring)."""

    required_arguments = 1
    has_content = False
    option_spec = {"columns": directives.unchanged, "where": directives.unchanged,
                   "labels": directives.unchanged, "formats": directives.unchanged}

    def run(self):
        name = self.arguments[0]
        results = Path(self.env.srcdir) / RESULTS_DIRECTORY
        path = (results / name).resolve()
        if not path.is_relative_to(results.resolve()):
            raise self.error(f"results-table: {name!r} is outside {RESULTS_DIRECTORY}/")
        self.env.note_dependency(str(path))
        try:
            header, rows = results_table(path, **{key: self.options.get(key) for key in self.option_spec})
        except (OSError, ValueError) as error:
            raise self.error(f"results-table {name}: {error}") from None
        return [table_node(header, rows)]


def _write_env_pages(app) -> None:
    if not app.config.towcable_env_pages:
        return
    from towcable.docs import write_env_pages

    write_env_pages(app.srcdir, progress=logger.info)


@functools.cache
def _env_class_pages() -> dict[str, list[str]]:
    """``module.Class`` -> the docnames of the ids it backs."""
    from towcable.docs import env_class, env_ids, page_name

    pages: dict[str, list[str]] = {}
    for env_id in env_ids():
        cls = env_class(env_id)
        pages.setdefault(f"{cls.__module__}.{cls.__qualname__}", []).append(f"environments/{page_name(env_id)}")
    return pages


def _point_env_docstrings(app, what, name, obj, options, lines) -> None:
    """An env class's docstring (Markdown) is its environment page's text: the API reference links there."""
    if what != "class":
        return
    pages = _env_class_pages()
    if name in pages:
        lines[:] = ["The environment's documentation (its docstring) is on its page: "
                    + ", ".join(f":doc:`/{page}`" for page in pages[name]) + "."]


# Outside inline literals (``...``, `...`): bars around a word, |x|, are absolute values, not reST
# substitutions; an inline literal glued to a word (``spawn``ed) needs reST's escaped space.
_LITERALS = re.compile(r"``.+?``|`[^`]+`")
_BARS = re.compile(r"(?<!\\)\|(?=\S)([^|]*?\S)\|")


def plain_text_fixes(line: str) -> str:
    """``line`` with absolute-value bars (|x|) escaped outside inline literals, and reST's escaped space
    (a backslash and a space) after a double-backtick literal glued to a word ("``spawn``ed"), so that
    docstrings written as plain text parse as reST."""
    out, position = [], 0
    for match in _LITERALS.finditer(line):
        out += [_BARS.sub(r"\\|\1\\|", line[position:match.start()]), match.group(0)]
        position = match.end()
        if match.group(0).startswith("``") and position < len(line) and (line[position].isalnum()
                                                                          or line[position] == "_"):
            out.append("\\ ")
    out.append(_BARS.sub(r"\\|\1\\|", line[position:]))
    return "".join(out)


_UNDERLINE = re.compile(r"\s*-{3,}\s*")


def _fix_docstrings(app, what, name, obj, options, lines) -> None:
    if what not in ("attribute", "data", "property") and any(_UNDERLINE.fullmatch(line) for line in lines):
        from sphinx.ext.napoleon import Config, NumpyDocstring

        # numpy-style sections (Parameters / ----------) as reST fields
        lines[:] = NumpyDocstring(lines, Config(napoleon_google_docstring=False), app, what, name, obj,
                                  options).lines()
    if name in app.config.towcable_docstrings_as_text:
        text = [line for line in lines]
        lines[:] = ["::", "", *("    " + line for line in text), ""]
        return
    lines[:] = [plain_text_fixes(line) for line in lines]


def setup(app):
    app.setup_extension("sphinx.ext.autodoc")  # its docstring event
    app.add_directive("results-table", ResultsTable)
    app.connect("builder-inited", _write_env_pages)
    app.add_config_value("towcable_env_pages", True, "env", types=[bool])  # write environments/*.md and GIFs
    app.add_config_value("towcable_docstrings_as_text", [], "env", types=[list])
    app.connect("autodoc-process-docstring", _fix_docstrings)
    app.connect("autodoc-process-docstring", _point_env_docstrings)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
