"""Build a py_trees tree from a BehaviorTree.CPP v4 XML file of ``trees/``.

``build_tree(name_or_path, backends)``:

1. resolves ``name_or_path`` (a tree name of ``trees/``, e.g.
   ``"reconstruct_cables"``, or the path of a user's XML file);
2. reads it and every ``<include path=…>`` (BT.CPP v4 spelling; ``file=`` /
   ``src=`` also accepted, relative to the including file, then to
   ``trees/``) with line numbers, into one document;
3. checks every node: an unknown tag, an attribute that is neither a port
   nor a constructor option, a ``{key}`` given to a non-port option, or a
   SubTree ID that does not exist raises :class:`TreeXMLError` naming the
   file, the line and the name;
4. fills the main tree's ``touch_attempts`` from the parameters
   (1 + ``touch_retries``) and parses the document with py_trees 2.6's
   ``parse_behaviour_tree_xml`` and the registry of
   :mod:`trees.registry` (backends injected by ``functools.partial``);
5. returns a :class:`py_trees.trees.BehaviourTree` (not set up).
"""

from __future__ import annotations

import os
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from xml.parsers import expat

import py_trees
from py_trees.parsers import behaviour_tree_xml as bt_xml

from behaviours.backends import Backends
from trees.registry import (
    BUILTIN_COMPOSITES,
    BUILTIN_DECORATORS,
    allowed_attributes,
    node_classes,
    node_registry,
)

TREES_DIR = Path(__file__).resolve().parent
STRUCTURAL = {"root", "behaviortree", "subtree", "subtreeplus", "include", "import",
              "treenodesmodel"}


class TreeXMLError(ValueError):
    """An XML tree that cannot be built; the message names file, line and node."""


@dataclass
class _Where:
    file: str
    line: int


def list_trees() -> list[str]:
    """Names of the trees shipped in ``trees/``."""
    return sorted(p.stem for p in TREES_DIR.glob("*.xml"))


def resolve_tree(name_or_path: str | os.PathLike) -> Path:
    """The XML file of a tree name of ``trees/`` or of a path; FileNotFoundError otherwise."""
    p = Path(name_or_path)
    if p.suffix == ".xml" and p.is_file():
        return p.resolve()
    for candidate in (TREES_DIR / f"{name_or_path}.xml", TREES_DIR / str(name_or_path)):
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(
        f"tree '{name_or_path}' not found: not an XML file and not one of {list_trees()}")


def _parse_with_lines(path: Path) -> tuple[ET.Element, dict[int, _Where]]:
    """Parse ``path`` into an Element tree, remembering each element's line."""
    where: dict[int, _Where] = {}
    stack: list[ET.Element] = []
    root: list[ET.Element] = []
    parser = expat.ParserCreate()

    def start(tag: str, attrs: dict[str, str]) -> None:
        el = ET.Element(tag, attrs)
        where[id(el)] = _Where(str(path), parser.CurrentLineNumber)
        if stack:
            stack[-1].append(el)
        else:
            root.append(el)
        stack.append(el)

    def end(tag: str) -> None:
        stack.pop()

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    try:
        parser.Parse(path.read_bytes(), True)
    except expat.ExpatError as e:
        raise TreeXMLError(f"{path}:{e.lineno}: malformed XML: {expat.errors.messages[e.code]}"
                           ) from e
    return root[0], where


def load_document(path: Path) -> tuple[ET.Element, dict[int, _Where]]:
    """The XML of ``path`` with its includes inlined (BehaviorTree elements appended)."""
    root, where = _parse_with_lines(path)
    seen = {path.resolve()}
    _inline(root, path, where, seen)
    return root, where


def _inline(root: ET.Element, path: Path, where: dict[int, _Where], seen: set[Path]) -> None:
    ids = {bt.get("ID") for bt in root.findall("BehaviorTree")}
    for inc in [c for c in root if c.tag.lower() in ("include", "import")]:
        w = where[id(inc)]
        src = inc.get("path") or inc.get("file") or inc.get("src")
        if not src:
            raise TreeXMLError(f"{w.file}:{w.line}: <{inc.tag}> needs a 'path' attribute")
        cands = [Path(src)] if Path(src).is_absolute() else [path.parent / src, TREES_DIR / src]
        target = next((c for c in cands if c.is_file()), None)
        if target is None:
            raise TreeXMLError(f"{w.file}:{w.line}: included file '{src}' not found")
        root.remove(inc)
        if target.resolve() in seen:
            continue
        seen.add(target.resolve())
        sub, sub_where = _parse_with_lines(target)
        where.update(sub_where)
        _inline(sub, target, where, seen)
        for bt in sub.findall("BehaviorTree"):
            if bt.get("ID") in ids:
                continue  # the including file overrides a tree of the same ID
            ids.add(bt.get("ID"))
            root.append(bt)


def validate(root: ET.Element, where: dict[int, _Where]) -> None:
    """Raise :class:`TreeXMLError` for the first unknown node, port or SubTree."""
    classes = node_classes()
    ids = {bt.get("ID") for bt in root.findall("BehaviorTree")}
    for bt in root.findall("BehaviorTree"):
        for el in bt.iter():
            w = where.get(id(el), _Where("?", 0))
            tag, low = el.tag, el.tag.lower()
            label = f"{w.file}:{w.line}: <{tag}"
            if el.get("name"):
                label += f" name='{el.get('name')}'"
            label += ">"
            if tag in classes:
                cls = classes[tag]
                allowed = allowed_attributes(cls)
                ports = set(cls.input_ports()) | set(cls.output_ports())
                for attr, value in el.attrib.items():
                    if attr not in allowed:
                        raise TreeXMLError(
                            f"{label}: unknown port or option '{attr}' "
                            f"(allowed: {', '.join(sorted(allowed - {'name'}))})")
                    if attr not in ports and "{" in value:
                        raise TreeXMLError(
                            f"{label}: option '{attr}' is not a port, so it cannot take "
                            f"a blackboard key ('{value}')")
            elif low in BUILTIN_DECORATORS:
                allowed = allowed_attributes(BUILTIN_DECORATORS[low])
                for attr in el.attrib:
                    if attr not in allowed:
                        raise TreeXMLError(f"{label}: unknown option '{attr}' of {tag} "
                                           f"(allowed: {', '.join(sorted(allowed - {'name'}))})")
                if len(el) != 1:
                    raise TreeXMLError(f"{label}: a decorator needs exactly one child, "
                                       f"got {len(el)}")
            elif low in ("subtree", "subtreeplus"):
                if el.get("ID") not in ids:
                    raise TreeXMLError(f"{label}: unknown SubTree ID '{el.get('ID')}' "
                                       f"(trees: {', '.join(sorted(i for i in ids if i))})")
            elif low in BUILTIN_COMPOSITES or low in STRUCTURAL:
                continue
            else:
                raise TreeXMLError(f"{label}: unknown node '{tag}'")


def build_tree(name_or_path: str | os.PathLike, backends: Backends,
               main_tree_id: str | None = None) -> py_trees.trees.BehaviourTree:
    """Build (not set up) the tree of ``name_or_path`` with ``backends`` injected."""
    path = resolve_tree(name_or_path)
    root, where = load_document(path)
    validate(root, where)
    main = main_tree_id or root.get("main_tree_to_execute")
    bts = {bt.get("ID"): bt for bt in root.findall("BehaviorTree")}
    if main not in bts:
        raise TreeXMLError(f"{path}: main tree '{main}' not found (trees: {sorted(bts)})")
    mappings = {}
    if "touch_attempts" in bts[main].attrib:
        mappings["touch_attempts"] = str(1 + backends.params.touch_retries)
    with tempfile.NamedTemporaryFile("wb", suffix=".xml", delete=False) as tmp:
        tmp.write(ET.tostring(root))
        tmp_path = tmp.name
    try:
        node = bt_xml.parse_behaviour_tree_xml(
            tmp_path, main_tree_id=main, node_registry=node_registry(backends),
            input_mappings=mappings or None)
    except TreeXMLError:
        raise
    except (ValueError, KeyError, TypeError, NotImplementedError, RuntimeError,
            bt_xml.XMLParserError) as e:
        raise TreeXMLError(f"{path}: {type(e).__name__}: {e}") from e
    finally:
        os.unlink(tmp_path)
    return py_trees.trees.BehaviourTree(root=node)
