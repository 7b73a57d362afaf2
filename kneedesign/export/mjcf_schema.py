"""Check that an MJCF uses only the elements and attributes another MuJoCo version knows.

MuJoCo prints its own MJCF schema (``mujoco.mj_printSchema``): one element per line, indented three
spaces per level, a marker (``!`` required, ``?`` optional, ``*`` repeated, ``R`` recursive), then the
element's attributes from column 30, wrapped onto continuation lines. The world body appears as
``(world)body``: ``worldbody`` at the top, ``body`` inside it. An XML that passes the check against a
version's schema has no keyword that version's parser would refuse ("invalid keyword"), which is how
mujoco 3.11 fails on MJCF written by 4.x (e.g. ``<general input="pos">``).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

_ATTR_COLUMN = 30


@dataclass
class SchemaNode:
    """One element of a schema: its attributes and its child elements by tag."""

    name: str
    attrs: set[str] = field(default_factory=set)
    children: dict[str, "SchemaNode"] = field(default_factory=dict)
    recursive: bool = False


def parse_schema(text: str) -> SchemaNode:
    """The schema tree of ``mj_printSchema(False, False)`` output; the root is ``mujoco``."""
    stack: list[tuple[int, SchemaNode]] = []
    root = None
    for line in text.splitlines():
        if not line.strip():
            continue
        indent = len(line) - len(line.lstrip(" "))
        tokens = line.split()
        if indent >= _ATTR_COLUMN:  # continuation of the last element's attributes
            stack[-1][1].attrs.update(tokens)
            continue
        name, marker, attrs = tokens[0], tokens[1], tokens[2:]
        names = (name,)
        if name.startswith("(world)"):
            name = name[len("(world)"):]
            names = ("world" + name, name)
        node = SchemaNode(name, set(attrs), recursive=marker == "(R)")
        level = indent // 3
        while stack and stack[-1][0] >= level:
            stack.pop()
        if stack:
            for n in names:
                stack[-1][1].children[n] = node
        else:
            root = node
        stack.append((level, node))
    if root is None or root.name != "mujoco":
        raise ValueError("not an MJCF schema: the first element is not 'mujoco'")
    return root


def check_mjcf(root: ET.Element, schema: SchemaNode) -> list[str]:
    """Every element or attribute of ``root`` that ``schema`` does not know, as 'path: problem' lines."""
    problems: list[str] = []

    def walk(el: ET.Element, node: SchemaNode, path: str) -> None:
        for attr in sorted(el.attrib):
            if attr not in node.attrs:
                problems.append(f"{path}: unknown attribute {attr!r}")
        for child in el:
            if not isinstance(child.tag, str):
                continue  # comments
            sub = node.children.get(child.tag)
            if sub is None and node.recursive and child.tag == node.name:
                sub = node
            if sub is None:
                problems.append(f"{path}: unknown element <{child.tag}>")
                continue
            walk(child, sub, f"{path}/{child.tag}")

    if root.tag != schema.name:
        return [f"root element <{root.tag}> is not <{schema.name}>"]
    walk(root, schema, root.tag)
    return problems
