"""Keyword parameters of a class's ``__init__`` read from its source, and a YAML value's fit to an annotation.

Reading stable-baselines3's source (``ast``) instead of importing it keeps a hyperparameter
check under a second: importing SB3 imports torch, which takes seconds.
"""
from __future__ import annotations

import ast
import dataclasses
import functools
import importlib.util
from pathlib import Path

__all__ = ["Parameter", "init_parameters", "class_dict_keys", "matches"]


@dataclasses.dataclass(frozen=True)
class Parameter:
    """One parameter of an ``__init__``: name, annotation (an AST; None if unannotated), default (source text)."""

    name: str
    annotation: ast.expr | None
    default: str  # source text, "" when required

    def describe(self) -> str:
        annotation = f": {ast.unparse(self.annotation)}" if self.annotation is not None else ""
        return f"{self.name}{annotation}{' = ' + self.default if self.default else ''}"


def _source_file(module: str) -> Path:
    """The ``.py`` file of ``module``, found without importing it or its package (torch takes seconds)."""
    top, *rest = module.split(".")
    spec = importlib.util.find_spec(top)  # a top-level name: located, not imported
    for location in (spec.submodule_search_locations or []) if spec is not None else []:
        candidate = Path(location, *rest).with_suffix(".py")
        if candidate.is_file():
            return candidate
    raise RuntimeError(f"cannot find the source of {module} (is {top} installed?)")


def _class_node(module: str, name: str) -> ast.ClassDef:
    source = _source_file(module)
    for node in ast.parse(source.read_text()).body:
        if isinstance(node, ast.ClassDef) and node.name == name:
            return node
    raise RuntimeError(f"no class {name} in {source}")


@functools.lru_cache(maxsize=None)
def init_parameters(module: str, name: str) -> dict[str, Parameter]:
    """The keyword parameters of ``module.name.__init__`` (less ``self``) with annotations, from the source."""
    for node in _class_node(module, name).body:
        if isinstance(node, ast.FunctionDef) and node.name == "__init__":
            args = node.args.args[1:]
            defaults = [None] * (len(args) - len(node.args.defaults)) + list(node.args.defaults)
            pairs = list(zip(args, defaults)) + list(zip(node.args.kwonlyargs, node.args.kw_defaults))
            return {arg.arg: Parameter(arg.arg, arg.annotation, ast.unparse(default) if default is not None else "")
                    for arg, default in pairs}
    raise RuntimeError(f"{module}.{name} has no __init__")


@functools.lru_cache(maxsize=None)
def class_dict_keys(module: str, name: str, attribute: str) -> tuple:
    """The constant keys of a dict literal assigned to a class attribute (e.g. SAC's ``policy_aliases``)."""
    for node in _class_node(module, name).body:
        target = node.target if isinstance(node, ast.AnnAssign) else (
            node.targets[0] if isinstance(node, ast.Assign) and len(node.targets) == 1 else None)
        if isinstance(target, ast.Name) and target.id == attribute and isinstance(node.value, ast.Dict):
            return tuple(key.value for key in node.value.keys if isinstance(key, ast.Constant))
    raise RuntimeError(f"no dict {attribute} in {module}.{name}")


def matches(value, node) -> bool:
    """Whether a YAML value fits an annotation (an AST): int, float, bool, str, None, dict, list, tuple, unions."""
    if node is None:
        return True
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.BitOr):
        return matches(value, node.left) or matches(value, node.right)
    if isinstance(node, ast.Constant):
        if isinstance(node.value, str):  # a string annotation
            return matches(value, ast.parse(node.value, mode="eval").body)
        return node.value is None and value is None
    base, args = node, []
    if isinstance(node, ast.Subscript):
        base = node.value
        args = list(node.slice.elts) if isinstance(node.slice, ast.Tuple) else [node.slice]
    name = base.attr if isinstance(base, ast.Attribute) else getattr(base, "id", "")
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    checks = {
        "Any": lambda: True,
        "Optional": lambda: value is None or matches(value, args[0]),
        "Union": lambda: any(matches(value, arg) for arg in args),
        "int": lambda: isinstance(value, int) and not isinstance(value, bool),
        "float": lambda: number,
        "bool": lambda: isinstance(value, bool),
        "str": lambda: isinstance(value, str),
        "dict": lambda: isinstance(value, dict), "Dict": lambda: isinstance(value, dict),
        "list": lambda: isinstance(value, list), "List": lambda: isinstance(value, list),
        "tuple": lambda: isinstance(value, (list, tuple)) and (
            not args or (len(args) == len(value) and all(matches(v, a) for v, a in zip(value, args)))),
    }
    return checks.get(name, lambda: False)()  # classes, schedules, devices: not settable from a YAML
