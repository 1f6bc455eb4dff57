"""`--help` text for every CLI flag, from the config classes' `Args:` docstrings (the one source).

LeRobot documents config fields in an `Args:` section of the class docstring; draccus only reads comments
next to a field. `documented(cls)` parses the section (of the class and its dataclass bases) and hands each
entry to draccus as the field's help, recursively for nested config dataclasses, so `--help` shows a
description and the default of every flag without a second copy of the text.
"""

import dataclasses
import re
import types
import typing

_ENTRY = re.compile(r"^(\s*)([A-Za-z_][A-Za-z0-9_]*)\s*(?:\([^)]*\))?:\s*(.*)$")


def parse_args_section(doc: str | None) -> dict[str, str]:
    """{field name: its description} from a Google-style `Args:` section (continuation lines joined)."""
    if not doc or "Args:" not in doc:
        return {}
    lines = doc.split("Args:", 1)[1].splitlines()
    entries: dict[str, str] = {}
    name, indent = None, None
    for line in lines:
        if not line.strip():
            continue
        m = _ENTRY.match(line)
        depth = len(line) - len(line.lstrip())
        if indent is not None and depth < indent:  # dedented past the entries: the section is over
            break
        if m and (indent is None or depth == indent):
            indent, name = depth, m.group(2)
            entries[name] = m.group(3).strip()
        elif name is not None and depth > (indent or 0):
            entries[name] = f"{entries[name]} {line.strip()}".strip()
        else:  # a line at the entries' indent that is not an entry ends the section
            break
    return entries


def _dataclass_types(tp) -> list[type]:
    """The dataclasses a field's annotation can hold (`X`, `X | None`, `Optional[X]`)."""
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return [tp]
    if isinstance(tp, types.UnionType) or typing.get_origin(tp) is typing.Union:
        return [t for arg in typing.get_args(tp) for t in _dataclass_types(arg)]
    return []


def documented(cls: type) -> type:
    """Give every field of `cls` (and of its nested config dataclasses) its `Args:` entry as draccus help.

    Fields without an entry are left to draccus. Returns `cls`, so it works as a class decorator.
    """
    seen: set[type] = set()

    def visit(c: type) -> None:
        if c in seen:
            return
        seen.add(c)
        docs: dict[str, str] = {}
        for base in reversed(c.__mro__):  # subclasses' entries win
            if dataclasses.is_dataclass(base):
                docs.update(parse_args_section(base.__doc__))
        hints = typing.get_type_hints(c)
        for f in dataclasses.fields(c):
            text = docs.get(f.name)
            custom = dict(f.metadata.get("custom_args", {}))
            if text and "help" not in custom:
                custom["help"] = text
                f.metadata = types.MappingProxyType({**f.metadata, "custom_args": custom})
            for sub in _dataclass_types(hints.get(f.name, f.type)):
                visit(sub)

    visit(cls)
    return cls
