"""Scenario YAML text checked before Drake's typed loader reads it.

Drake's ``yaml_load_typed`` checks the schema (unknown keys, wrong types) but lets PyYAML's
syntax errors through as multi-line tracebacks and keeps the last of two equal keys. Here
a file must be UTF-8 text (:func:`read_yaml_text`), and its YAML well-formed with every key
once per mapping (:func:`check_yaml`), and every key and value fitting the schema
(:func:`check_schema`: an unknown key is named with its full path, line and the closest
valid key, a value of the wrong kind with its path, line and what it must be); each failure
is one :class:`~handover_drake.errors.ScenarioError` naming the file and line.
"""

from __future__ import annotations

import dataclasses
import difflib
import typing
from pathlib import Path

import yaml

from handover_drake.errors import ScenarioError


def read_yaml_text(path) -> str:
    """The text of the YAML file ``path``, which must be UTF-8 (a byte-order mark is allowed)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ScenarioError(f"cannot read scenario file {path}: {exc.strerror}") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        utf16 = data[:2] in (b"\xff\xfe", b"\xfe\xff")
        raise ScenarioError(
            f"scenario {path} is not UTF-8 text (byte 0x{data[exc.start]:02x} at offset "
            f"{exc.start}{'; it looks like UTF-16' if utf16 else ''}); save it as UTF-8"
        ) from None


def _unique_key_loader():
    class UniqueKeyLoader(yaml.SafeLoader):
        """A SafeLoader that refuses a key given twice in one mapping."""

    def construct_mapping(loader, node, deep=False):
        seen: dict = {}
        for key_node, _ in node.value:
            key = loader.construct_object(key_node, deep=deep)
            try:
                first = seen.get(key)
            except TypeError:  # an unhashable key: the schema check will refuse it
                continue
            if first is not None:
                raise yaml.constructor.ConstructorError(
                    None, None,
                    f"the key {key!r} is given twice (first on line {first.line + 1}); keep one",
                    key_node.start_mark,
                )
            seen[key] = key_node.start_mark
        return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)

    UniqueKeyLoader.add_constructor(
        yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, construct_mapping
    )
    return UniqueKeyLoader


def check_yaml(text: str, source: str = "<string>") -> None:
    """Raise :class:`ScenarioError` (file, line, column, problem) unless ``text`` is
    well-formed YAML with no key repeated within a mapping."""
    try:
        yaml.load(text, Loader=_unique_key_loader())
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f", line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = exc.problem or exc.context or "malformed YAML"
        problem = problem.replace("character '\\t'", "a tab")
        hint = " (YAML indents with spaces, never tabs)" if "a tab" in problem else ""
        raise ScenarioError(f"scenario {source}{where}: {problem}{hint}") from None
    except yaml.YAMLError as exc:
        msg = " ".join(str(exc).split())
        raise ScenarioError(f"scenario {source} is not valid YAML: {msg}") from None


def _schema_fields(schema) -> dict:
    """``{name: type}`` of a dataclass or of a Drake config class (``__fields__``)."""
    if dataclasses.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        return {f.name: hints[f.name] for f in dataclasses.fields(schema)}
    fields = getattr(schema, "__fields__", None)
    if fields is not None:
        return {f.name: f.type for f in fields}
    return {}


def _where(node) -> str:
    return f", line {node.start_mark.line + 1}"


def _shown(node) -> str:
    """A node as the error shows it: a scalar's text, or what kind of collection it is."""
    if isinstance(node, yaml.ScalarNode):
        return repr(node.value)
    return "a list" if isinstance(node, yaml.SequenceNode) else "a mapping"


def _check_scalar(value_node, kind, path, source) -> None:
    """A scalar node against ``float``, ``int``, ``bool`` or ``str``."""
    text = value_node.value
    value = yaml.safe_load(text) if value_node.style is None else text
    ok = {
        float: isinstance(value, int | float) and not isinstance(value, bool),
        int: isinstance(value, int) and not isinstance(value, bool),
        bool: isinstance(value, bool),
        str: isinstance(value, str),
    }.get(kind, True)
    if not ok:
        what = {float: "a number", int: "a whole number", bool: "true or false",
                str: "a word in quotes or plain"}[kind]
        raise ScenarioError(f"scenario {source}{_where(value_node)}: {path} must be {what}; "
                            f"got {text!r}")


def check_schema(text: str, schema, source: str = "<string>") -> None:
    """Raise :class:`ScenarioError` naming the key's full path, its line and a close match
    for the first key of ``text`` that ``schema`` (a dataclass) does not have, or the first
    value of the wrong kind (a word for a number, a number for a list, ...)."""
    root = yaml.compose(text)
    if root is not None:
        _check_node(root, schema, "", source)


def _check_node(node, kind, path, source) -> None:
    origin = typing.get_origin(kind)
    if origin is list:
        if not isinstance(node, yaml.SequenceNode):
            raise ScenarioError(f"scenario {source}{_where(node)}: {path} must be a list "
                                f"([...]); got {_shown(node)}")
        (item,) = typing.get_args(kind) or (None,)
        for i, child in enumerate(node.value):
            _check_node(child, item, f"{path}[{i}]", source)
        return
    fields = _schema_fields(kind) if kind is not None else {}
    if fields:
        if not isinstance(node, yaml.MappingNode):
            what = path or "the scenario"
            raise ScenarioError(f"scenario {source}{_where(node)}: {what} must be a mapping "
                                f"(key: value, ...); got {_shown(node)}")
        for key_node, value_node in node.value:
            key = key_node.value
            full = f"{path}.{key}" if path else key
            if key not in fields:
                close = difflib.get_close_matches(key, list(fields), n=1)
                where = f"in {path!r}" if path else "at the top level"
                hint = (f"did you mean {close[0]!r}?" if close
                        else f"the keys {where} are {sorted(fields)}")
                raise ScenarioError(
                    f"scenario {source}{_where(key_node)}: unknown key {full!r}; {hint}")
            _check_node(value_node, fields[key], full, source)
        return
    if isinstance(node, yaml.ScalarNode) and kind in (float, int, bool, str):
        _check_scalar(node, kind, path, source)
    elif kind in (float, int, bool, str):
        raise ScenarioError(f"scenario {source}{_where(node)}: {path} must be a single value, "
                            "not a list or mapping")
