"""What a robustness-study job's key holds besides its cell, seeds and env (:func:`agents.robustness.job_key`):
the policy's settings (:func:`policy_settings`), the SHA-256 of the sources that determine its episodes
(:func:`source_sha256`) and the versions of the numerical packages (:func:`key_versions`).

The sources are every module of :data:`SOURCE_PACKAGES` (the env), :data:`SOURCE_FILES` (the runner), the policy's
own module and, for an agent, :data:`AGENT_SOURCE_MODULES`, closed over the project modules they import
(:func:`source_files`), and the shipped optima (:data:`SOURCE_GLOBS`). Each file counts by its code
(:func:`code_bytes`): a docstring or a comment edited keeps a kept row, a changed line of code does not; a change
to a module no policy imports (another baseline's) keeps its rows too.
"""
from __future__ import annotations

import ast
import functools
import hashlib
import json
import platform
import re
from importlib import metadata as package_metadata
from pathlib import Path

__all__ = ["PROJECT_ROOT", "SOURCE_PACKAGES", "PROJECT_PACKAGES", "SOURCE_FILES", "AGENT_SOURCE_MODULES",
           "SOURCE_GLOBS", "KEY_PACKAGES", "policy_settings", "module_file", "imported_modules", "source_files",
           "source_sha256", "code_bytes", "key_versions", "policy_source_modules", "key_json", "key_digest"]

PROJECT_ROOT = Path(__file__).resolve().parent.parent
#: What determines an episode besides the key's other entries: every module of these packages, these files of
#: agents/ (the runner and the env ids) and the shipped optima it tracks.
SOURCE_PACKAGES = ("towcable_env",)
#: The project's packages, whose modules an episode's sources are followed into (:func:`source_files`).
PROJECT_PACKAGES = ("towcable_env", "baselines", "agents", "towcable")
SOURCE_FILES = ("agents/episodes.py", "agents/env_ids.py")
#: What an agent's episodes depend on besides the runner: how its file is loaded and acts on raw observations. In
#: an agent's key only: a baseline's episodes never run this code, so a new learner (say, another algorithm class
#: to load) leaves the baselines' kept rows as they are.
AGENT_SOURCE_MODULES = ("agents.loading", "agents.residual")
SOURCE_GLOBS = ("agents/trained/solution*.npz",)
#: The packages whose versions go into the key (the numerics of the dynamics, the solver, the agents).
KEY_PACKAGES = ("numpy", "scipy", "numba", "casadi", "gymnasium", "torch", "stable-baselines3")


def policy_settings(policy) -> dict:
    """What identifies a policy in a kept cell's key: an agent's class and model file's SHA-256, a baseline's
    class and ``repr`` (its constructor's settings)."""
    kind = f"{type(policy).__module__}.{type(policy).__qualname__}"
    digest = getattr(policy, "model_sha256", None)
    if digest is not None:
        return {"class": kind, "model_sha256": digest}
    text = repr(policy)
    if re.search(r" at 0x[0-9a-fA-F]+", text):
        raise ValueError(f"{kind}'s repr {text!r} holds a memory address, not its settings: a policy of the study "
                         "needs a __repr__ of its constructor's settings (its kept files' key)")
    return {"class": kind, "repr": text}


def module_file(name: str) -> Path | None:
    """The project's file of module ``name`` (a module or a package's ``__init__``), None outside the project."""
    if name.split(".")[0] not in PROJECT_PACKAGES:
        return None
    base = PROJECT_ROOT.joinpath(*name.split("."))
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


def imported_modules(path: Path) -> set[str]:
    """Every project module ``path`` imports anywhere (at its top or inside a function: the lazy imports too),
    and every package above each; but not what a package's ``__getattr__`` (PEP 562) imports for a name the
    package exports lazily (``agents.load_agent``): that runs only when the name is asked of the package, which
    importing one of its modules does not do, so it is a source of the rows of the policies that ask for it
    (:data:`AGENT_SOURCE_MODULES`), not of every policy whose module is in the package."""
    parts = path.relative_to(PROJECT_ROOT).with_suffix("").parts
    package = parts[:-1]  # a module's package; an __init__'s own
    tree = ast.parse(path.read_bytes())
    if path.name == "__init__.py":
        tree.body = [node for node in tree.body if not (isinstance(node, ast.FunctionDef) and node.name == "__getattr__")]
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = list(package[:len(package) - node.level + 1]) if node.level else []
            module = ".".join([*base, *(node.module.split(".") if node.module else [])])
            names.add(module)
            names |= {f"{module}.{alias.name}" for alias in node.names}  # `from baselines import lgl`
    found = set()
    for name in names:
        pieces = name.split(".")
        found |= {".".join(pieces[:k]) for k in range(1, len(pieces) + 1)}
    return {name for name in found if module_file(name) is not None}


def source_files(roots) -> list[Path]:
    """The sources that determine an episode flown by a policy of module(s) ``roots``: every module of
    :data:`SOURCE_PACKAGES` (the env), :data:`SOURCE_FILES` (the runner), ``roots``, and every project module
    any of them imports (closed over imports, lazy ones too: an import anywhere in a file), and the files of
    :data:`SOURCE_GLOBS`; in path order."""
    paths = {path for package in SOURCE_PACKAGES for path in (PROJECT_ROOT / package).rglob("*.py")}
    paths |= {PROJECT_ROOT / name for name in SOURCE_FILES}
    paths |= {path for path in map(module_file, roots) if path is not None}
    pending = sorted(paths)
    while pending:
        for name in imported_modules(pending.pop()):
            path = module_file(name)
            if path not in paths:
                paths.add(path)
                pending.append(path)
    paths |= {path for pattern in SOURCE_GLOBS for path in PROJECT_ROOT.glob(pattern)}
    return sorted(paths)


@functools.lru_cache(maxsize=None)
def source_sha256(roots: tuple = ()) -> str:
    """The SHA-256 of :func:`source_files` of ``roots`` (module names): each file's path and its code
    (:func:`code_bytes`), in path order. Once per process and roots. A change to a module no policy of
    ``roots`` imports (another baseline's), or to a docstring or comment, leaves it, and so the kept rows of
    those policies, as they were."""
    paths = source_files(tuple(roots))
    digest = hashlib.sha256()
    for path in sorted(paths):
        digest.update(path.relative_to(PROJECT_ROOT).as_posix().encode() + b"\0")
        digest.update(hashlib.sha256(code_bytes(path)).digest())
    return digest.hexdigest()


def code_bytes(path: Path) -> bytes:
    """What of a file determines an episode: a Python module's syntax tree without its docstrings (comments
    are not in it), any other file's bytes (the shipped optima)."""
    if path.suffix != ".py":
        return path.read_bytes()
    tree = ast.parse(path.read_bytes())
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if (isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and body
                and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant)
                and isinstance(body[0].value.value, str)):
            node.body = body[1:] or [ast.Pass()]
    return ast.dump(tree, include_attributes=False).encode()


@functools.lru_cache(maxsize=None)
def key_versions() -> dict:
    def version(name):
        try:
            return package_metadata.version(name)
        except package_metadata.PackageNotFoundError:
            return "not installed"  # towcable run from a checkout: the sources' hash still tells the code apart

    return {"towcable": version("towcable"), "python": platform.python_version(),
            **{name: version(name) for name in KEY_PACKAGES}}


def policy_source_modules(policy) -> tuple[str, ...]:
    """The modules whose sources (closed over their imports, :func:`source_files`) determine ``policy``'s episodes
    besides the env and the runner: its own class's, and for an agent (a policy with a model file's SHA-256)
    :data:`AGENT_SOURCE_MODULES` too."""
    own = (type(policy).__module__,)
    return own + AGENT_SOURCE_MODULES if getattr(policy, "model_sha256", None) is not None else own


def key_json(key: dict) -> str:
    """A key's canonical JSON (sorted, one entry a line): what a kept cell's ``.json`` holds and its digest hashes."""
    return json.dumps(key, sort_keys=True, indent=1, default=repr)


def key_digest(key: dict) -> str:
    """16 hex digits of the SHA-256 of ``key``'s canonical JSON: the kept file's name's last part."""
    return hashlib.sha256(key_json(key).encode()).hexdigest()[:16]
