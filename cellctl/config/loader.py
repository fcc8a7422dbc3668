"""YAML in, typed objects out, with errors that say where.

Every problem of a file is reported at once as a :class:`ConfigIssue`: the file, the key path in the
form ``robot.limits.velocity[2]``, the line in the YAML, what was found and what was expected.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ValidationError

__all__ = ["ConfigIssue", "ConfigError", "load_yaml", "validate", "format_loc"]

M = TypeVar("M", bound=BaseModel)


@dataclass(frozen=True)
class ConfigIssue:
    file: str
    path: str
    line: int | None
    found: str
    expected: str

    def __str__(self) -> str:
        where = f"{self.file}:{self.line}" if self.line else self.file
        key = self.path or "(top level)"
        return f"{where}: {key}: found {self.found}; expected {self.expected}"


class ConfigError(Exception):
    """A config file that is not valid; ``issues`` lists every problem found."""

    def __init__(self, issues: list[ConfigIssue]):
        self.issues = list(issues)
        super().__init__("\n".join(str(i) for i in self.issues))


def format_loc(loc: tuple[Any, ...]) -> str:
    """``('robot', 'limits', 'velocity', 2)`` → ``robot.limits.velocity[2]``."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


class _Node:
    """The YAML node tree with line marks, walked along a pydantic ``loc``."""

    def __init__(self, root: yaml.Node | None):
        self.root = root

    def line_of(self, loc: tuple[Any, ...]) -> int | None:
        node = self.root
        line = node.start_mark.line + 1 if node is not None else None
        for part in loc:
            if isinstance(node, yaml.MappingNode):
                nxt = None
                for k, v in node.value:
                    if isinstance(k, yaml.ScalarNode) and k.value == str(part):
                        nxt = v
                        line = k.start_mark.line + 1
                        break
                if nxt is None:
                    return line
                node = nxt
            elif isinstance(node, yaml.SequenceNode) and isinstance(part, int) and part < len(node.value):
                node = node.value[part]
                line = node.start_mark.line + 1
            else:
                return line
        return line


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def load_yaml(path: str | Path) -> tuple[Any, _Node]:
    """Parse a YAML file; syntax errors and unreadable files raise :class:`ConfigError`."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ConfigError([ConfigIssue(str(p), "", None, f"an unreadable file ({exc.strerror})",
                                       "a readable YAML file")]) from None
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError([ConfigIssue(str(p), "", mark.line + 1 if mark else None,
                                       f"invalid YAML ({problem})", "well-formed YAML")]) from None
    return data, _Node(node)


def validate(model: type[M], data: Any, file: str, node: _Node, context: dict[str, Any] | None = None,
             prefix: tuple[Any, ...] = ()) -> M:
    """Validate ``data`` into ``model``; every pydantic error becomes a :class:`ConfigIssue`."""
    if data is None:
        data = {}
    try:
        return model.model_validate(data, context=context)
    except ValidationError as exc:
        raise ConfigError(issues_from(exc, file, node, prefix, data)) from None


def issues_from(exc: ValidationError, file: str, node: _Node, prefix: tuple[Any, ...] = (),
                data: Any = None) -> list[ConfigIssue]:
    """Turn pydantic's errors into :class:`ConfigIssue` s with key paths and YAML lines."""
    issues = []
    for err in exc.errors(include_url=False):
        loc = tuple(prefix) + _user_loc(err["loc"], data)
        kind = err["type"]
        if kind == "missing":
            found, expected = "nothing (the key is missing)", "this key to be set"
        elif kind == "extra_forbidden":
            found, expected = "an unknown key", "only the documented keys (is it misspelt?)"
        else:
            found = _short(err.get("input"))
            msg = err["msg"]
            expected = msg.removeprefix("Value error, ").removeprefix("Assertion failed, ")
            expected = expected[:1].lower() + expected[1:]
        issues.append(ConfigIssue(file, format_loc(loc), node.line_of(loc), found, expected))
    return issues


def _user_loc(loc: tuple[Any, ...], data: Any) -> tuple[Any, ...]:
    """Drop the parts pydantic adds that are not keys of the file (discriminated-union tags)."""
    out: list[Any] = []
    cur = data
    for part in loc:
        if isinstance(cur, dict) and part not in cur and cur.get("kind") == part:
            continue  # the tag of a discriminated union, e.g. camera.link.<network>.port
        out.append(part)
        if isinstance(cur, dict):
            cur = cur.get(part)
        elif isinstance(cur, list) and isinstance(part, int) and part < len(cur):
            cur = cur[part]
        else:
            cur = None
    return tuple(out)
