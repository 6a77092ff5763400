"""Scenario YAML text checked before Drake's typed loader reads it.

Drake's ``yaml_load_typed`` checks the schema (unknown keys, wrong types) but lets PyYAML's
syntax errors through as multi-line tracebacks and keeps the last of two equal keys. Here
a file must be UTF-8 text (:func:`read_yaml_text`), and its YAML well-formed with every key
once per mapping (:func:`check_yaml`); each failure is one
:class:`~handover_drake.errors.ScenarioError` naming the file, line and column.
"""

from __future__ import annotations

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
