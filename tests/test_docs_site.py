"""The documentation site's machinery: the results-table directive, the environment pages, the GIFs' key.

The whole site is built by `towcable docs` in .ci/run, not here.
"""
import importlib
import inspect
import json
import pkgutil
import re
import shutil
import sys
from pathlib import Path

import pytest

pytest.importorskip("sphinx")
pytest.importorskip("myst_parser")

from towcable import docs  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs" / "_ext"))
import towcable_docs  # noqa: E402

CSV = """policy,turbulence,physics,success_rate,miss_median_m,note
LQR,none,on,0.925,1.23456,
"NMPC (N = 30, every 1 s)",none,on,0.99,0.5,fast
LQR,light,on,0.5,12.5,
LQR,none,off,1.0,nan,x
"""


@pytest.fixture
def results(tmp_path):
    path = tmp_path / "study.csv"
    path.write_text(CSV)
    return path


def test_results_table_columns_where_labels_formats(results):
    header, rows = towcable_docs.results_table(
        results, columns="policy, success_rate, miss_median_m", where="physics=on, turbulence=none",
        labels="success_rate=success, miss_median_m=median miss (m)", formats="success_rate=percent, miss_median_m=.3g")
    assert header == ["policy", "success", "median miss (m)"]
    assert rows == [["LQR", "92.5%", "1.23"], ["NMPC (N = 30, every 1 s)", "99.0%", "0.5"]]


def test_results_table_defaults_are_everything_raw(results):
    header, rows = towcable_docs.results_table(results)
    assert header == ["policy", "turbulence", "physics", "success_rate", "miss_median_m", "note"]
    assert len(rows) == 4 and rows[0] == ["LQR", "none", "on", "0.925", "1.23456", ""]


def test_results_table_where_quotes_commas_and_compares_numbers(results):
    _, rows = towcable_docs.results_table(results, columns="policy", where='policy="NMPC (N = 30, every 1 s)"')
    assert rows == [["NMPC (N = 30, every 1 s)"]]
    _, rows = towcable_docs.results_table(results, columns="turbulence", where="success_rate=1")  # 1 == 1.0
    assert rows == [["none"]]


def test_results_table_format_keeps_empty_cells(results):
    _, rows = towcable_docs.results_table(results, columns="note", formats="note=.2f", where="turbulence=light")
    assert rows == [[""]]


@pytest.mark.parametrize("options, message", [
    ({"columns": "policy, succes_rate"}, r"unknown column\(s\) 'succes_rate'.*its columns: policy, turbulence"),
    ({"where": "physic=on"}, r":where: unknown column\(s\) 'physic'"),
    ({"labels": "nope=x"}, r":labels: unknown column\(s\) 'nope'"),
    ({"formats": "success_rate=.3q"}, r"bad format '.3q'"),
    ({"formats": "policy=.2f"}, r"column 'policy': value 'LQR' is not a number"),
    ({"where": "turbulence=severe"}, r"matches no row.*turbulence: light, none"),
    ({"where": "physics on"}, r"is not COLUMN=VALUE"),
    ({"columns": "policy", "labels": "note=n"}, r"that :columns: leaves out"),
])
def test_results_table_errors_name_the_bad_value_and_what_exists(results, options, message):
    with pytest.raises(ValueError, match=message):
        towcable_docs.results_table(results, **options)


def test_results_table_missing_file_names_the_csvs_there(results):
    with pytest.raises(FileNotFoundError, match=r"no CSV 'robustnes.csv'.*there are: study.csv"):
        towcable_docs.results_table(results.parent / "robustnes.csv")


def test_table_node_has_the_header_and_the_rows():
    table = towcable_docs.table_node(["a", "b"], [["x", "1"], ["y", "2.5%"]])
    group = table.children[0]
    head, body = group.children[-2], group.children[-1]
    assert [entry.astext() for entry in head.children[0].children] == ["a", "b"]
    assert [[entry.astext() for entry in row.children] for row in body.children] == [["x", "1"], ["y", "2.5%"]]
    assert "text-right" in body.children[0].children[1]["classes"]  # numbers right-aligned, text not
    assert "text-right" not in body.children[0].children[0]["classes"]


def _sphinx_build(tmp_path, page: str, strict: bool = True):
    from sphinx.cmd.build import build_main

    source = tmp_path / "site"
    (source / "results").mkdir(parents=True)
    (source / "results" / "study.csv").write_text(CSV)
    (source / "conf.py").write_text(
        f"import sys\nsys.path.insert(0, {str(ROOT / 'docs' / '_ext')!r})\n"
        "extensions = ['myst_parser', 'towcable_docs']\nsource_suffix = {'.md': 'markdown'}\n"
        "towcable_env_pages = False\n")
    (source / "index.md").write_text(page)
    status = build_main(["-b", "html", "-q", *(["-W"] if strict else []), str(source), str(tmp_path / "html")])
    return status, tmp_path / "html" / "index.html"


def test_the_directive_in_a_page(tmp_path):
    status, html = _sphinx_build(tmp_path, "# T\n\n```{results-table} study.csv\n:columns: policy, success_rate\n"
                                           ":where: turbulence=light\n:formats: success_rate=percent\n```\n")
    assert status == 0
    text = html.read_text()
    assert "results-table" in text and "50.0%" in text and "99.0%" not in text


def test_a_bad_directive_fails_a_strict_build(tmp_path, capsys):
    status, _ = _sphinx_build(tmp_path, "# T\n\n```{results-table} study.csv\n:columns: polcy\n```\n")
    assert status != 0
    assert "unknown column(s) 'polcy'" in capsys.readouterr().err


# -- the environment pages ------------------------------------------------------------------------------------

def test_env_ids_are_the_towcable_registrations():
    import gymnasium as gym

    ids = docs.env_ids()
    assert "CableRendezvous-v0" in ids and "CableDelivery-v0" in ids
    for env_id in ids:
        assert str(gym.spec(env_id).entry_point).startswith("towcable_env.")
    assert not any(env_id.startswith("CartPole") for env_id in ids)


@pytest.fixture(scope="module")
def pages(tmp_path_factory):
    directory = tmp_path_factory.mktemp("docs")
    (directory / "environments").mkdir()
    (directory / "environments" / "index.md").write_text("# hand-written\n")
    (directory / "environments" / "gone-v9.md").write_text(docs.GENERATED_MARK + "\n# Gone-v9\n")
    written = docs.write_env_pages(directory, animations=False)
    return directory, written


def test_a_page_per_id_with_the_docstring_verbatim(pages):
    directory, written = pages
    assert sorted(path.name for path in written) == sorted(f"{env_id.lower()}.md" for env_id in docs.env_ids())
    for env_id in docs.env_ids():
        text = (directory / "environments" / f"{env_id.lower()}.md").read_text()
        assert f"# {env_id}\n" in text
        docstring = inspect.cleandoc(docs.env_class(env_id).__doc__)
        assert text.endswith(docstring + "\n")  # the docstring is the page's sections, untouched
        assert "## Description" in docstring


def test_stale_generated_pages_go_and_hand_written_ones_stay(pages):
    directory, _ = pages
    assert not (directory / "environments" / "gone-v9.md").exists()
    assert (directory / "environments" / "index.md").read_text() == "# hand-written\n"


@pytest.mark.parametrize("env_id", docs.env_ids())
def test_the_make_snippet_runs(pages, env_id, tmp_path, monkeypatch):
    directory, _ = pages
    text = (directory / "environments" / f"{env_id.lower()}.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) == 1 and f'gym.make("{env_id}")' in blocks[0] and f'gym.make_vec("{env_id}"' in blocks[0]
    monkeypatch.chdir(tmp_path)
    namespace = {}
    exec(compile(blocks[0], f"{env_id} page", "exec"), namespace)
    assert namespace["observation"].shape == (17,) and namespace["observations"].shape == (8, 17)


def test_the_page_shows_the_animation_and_its_episode(tmp_path):
    record = {"episode": {"policy": "the LQR tracker", "seed": 3, "end_s": 41.4, "end": "touchdown",
                          "success": True, "miss_m": 0.5, "touchdown_speed_m_s": 79.6}}
    text = docs.env_page("CableRendezvous-v0", record)
    assert "```{figure} ../_generated/animations/cablerendezvous-v0.gif" in text
    assert "reset(seed=3)" in text and "0.50 m from the target at 79.6 m/s: a success" in text


def test_environments_index_lists_every_id():
    text = (ROOT / "docs" / "environments" / "index.md").read_text()
    for env_id in docs.env_ids():
        assert f"[{env_id}]({env_id.lower()}.md)" in text


def test_api_reference_documents_every_module():
    documented = set()
    for page in (ROOT / "docs" / "api").glob("*.md"):
        documented |= set(re.findall(r"^\.\. automodule:: (\S+)$", page.read_text(), flags=re.M))
    for package in ("towcable_env", "baselines", "agents", "towcable"):
        modules = {package} | {f"{package}.{info.name}" for info in pkgutil.iter_modules(
            importlib.import_module(package).__path__) if info.name != "__main__"}
        assert modules <= documented, f"docs/api/{package}.md misses {sorted(modules - documented)}"


# -- the GIFs' key and cache ----------------------------------------------------------------------------------

def test_the_key_changes_with_every_input(tmp_path):
    for package in docs.ANIMATION_SOURCES:
        shutil.copytree(ROOT / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__"))
    base = docs.animation_key("CableRendezvous-v0", root=tmp_path)
    assert base == docs.animation_key("CableRendezvous-v0", root=tmp_path)
    assert base["sources_sha256"] == docs.source_digest(ROOT)  # the copy's sources are the checkout's
    settings = docs.AnimationSettings()
    for changed in (dict(seed=1), dict(stride=7), dict(size=(640, 384)), dict(colors=64), dict(frame_ms=80)):
        other = docs.AnimationSettings(**{**settings.__dict__, **changed})
        assert docs.animation_key("CableRendezvous-v0", other, root=tmp_path) != base, changed
    assert docs.animation_key("CableRendezvousTurbulent-v0", root=tmp_path) != base
    model = tmp_path / "towcable_env" / "model.py"
    model.write_text(model.read_text() + "\n# changed\n")
    assert docs.animation_key("CableRendezvous-v0", root=tmp_path)["sources_sha256"] != base["sources_sha256"]
    digest = docs.source_digest(tmp_path)
    (tmp_path / "baselines" / "new_policy.py").write_text("")  # a new file enters it too
    assert docs.source_digest(tmp_path) != digest


def test_a_gif_is_made_again_only_when_its_key_changes(tmp_path, monkeypatch):
    import numpy as np

    calls = []

    def frames(env_id, settings):
        calls.append(env_id)
        film = [np.full((540, 900, 3), 40 * i, dtype=np.uint8) for i in range(3)]
        return film, {"policy": "test", "seed": settings.seed, "steps": 3, "end_s": 0.3, "end": "time limit",
                      "success": False, "miss_m": float("nan"), "touchdown_speed_m_s": float("nan")}

    monkeypatch.setattr(docs, "episode_frames", frames)
    settings = docs.AnimationSettings(size=(120, 72))
    gif, record = docs.write_animation("CableRendezvous-v0", tmp_path, settings)
    assert gif == tmp_path / "_generated" / "animations" / "cablerendezvous-v0.gif" and len(calls) == 1
    stored = json.loads(gif.with_suffix(".json").read_text())
    assert stored["key"] == docs.animation_key("CableRendezvous-v0", settings) and stored["frames"] == 3
    docs.write_animation("CableRendezvous-v0", tmp_path, settings)
    assert len(calls) == 1  # cached
    docs.write_animation("CableRendezvous-v0", tmp_path, docs.AnimationSettings(size=(120, 72), seed=5))
    assert len(calls) == 2  # another seed: made again
    gif.unlink()
    docs.write_animation("CableRendezvous-v0", tmp_path, settings)
    assert len(calls) == 3  # the GIF gone: made again


def test_an_oversized_gif_is_an_error(tmp_path, monkeypatch):
    import numpy as np

    rng = np.random.default_rng(0)
    monkeypatch.setattr(docs, "episode_frames", lambda env_id, settings: (
        [rng.integers(0, 255, (540, 900, 3), dtype=np.uint8) for _ in range(3)], {}))
    monkeypatch.setattr(docs, "MAX_ANIMATION_BYTES", 10_000)
    with pytest.raises(RuntimeError, match=r"over 0.01 MB: raise the stride"):
        docs.write_animation("CableRendezvous-v0", tmp_path, docs.AnimationSettings(size=(200, 120)))
    assert not (tmp_path / "_generated" / "animations" / "cablerendezvous-v0.gif").exists()


def test_a_real_episode_is_an_animated_gif(tmp_path):
    from PIL import Image

    settings = docs.AnimationSettings(stride=100, size=(180, 108), colors=32)
    gif, record = docs.write_animation("CableRendezvous-v0", tmp_path, settings)
    episode = record["episode"]
    with Image.open(gif) as image:
        assert image.size == (180, 108) and image.n_frames == record["frames"]
    assert record["frames"] == 2 + (episode["steps"] - 1) // 100  # the first, every 100th step, the last
    assert episode["end"] in ("touchdown", "time_limit", "aircraft_too_low") and episode["end_s"] > 10


@pytest.mark.parametrize("bad", [dict(stride=0), dict(size=(10, 10)), dict(colors=300), dict(seed=-1)])
def test_bad_settings_are_refused(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        docs.AnimationSettings(**bad)


# -- the command and the docstring fixes ----------------------------------------------------------------------

def test_missing_docs_extra_names_the_install_command(monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "furo" else real(name, *a))
    with pytest.raises(ImportError, match=r'furo.*pip install -e "\.\[docs\]"'):
        docs.require_docs_extra()


def test_the_docs_command_is_registered():
    from towcable.cli import build_parser

    args = build_parser().parse_args(["docs", "--output", "out", "--no-strict"])
    assert args.run.__name__ == "docs" and args.output == "out" and args.no_strict and args.builder == "html"
    assert build_parser().parse_args(["docs", "--animations-only"]).animations_only


def test_build_refuses_a_folder_without_conf(tmp_path):
    with pytest.raises(FileNotFoundError, match="conf.py missing"):
        docs.build(tmp_path / "out", docs_directory=tmp_path)


@pytest.mark.parametrize("line, fixed", [
    ("scaled to max |b| = 1", r"scaled to max \|b\| = 1"),
    ("``|x|`` stays", "``|x|`` stays"),
    ("in ``spawn``ed workers", r"in ``spawn``\ ed workers"),
    ("``10 I`` and ``I``. In", "``10 I`` and ``I``. In"),
    ("| a | b |", "| a | b |"),
])
def test_plain_text_fixes(line, fixed):
    assert towcable_docs.plain_text_fixes(line) == fixed
