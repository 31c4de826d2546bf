"""Reading a YAML file a person wrote: one reader for the cell configuration and the scenes.

:func:`read_yaml` returns the file's document or raises the caller's error type
with one line that names the file and what is wrong with it: it cannot be read,
it is binary, it is not UTF-8, it is not valid YAML (with the line), it is
nested too deeply, or a mapping repeats a key (YAML would silently keep the
last one). It lives in ``robot/`` because ``robot.sim.scene`` reads scenes with
it and ``robot`` may import nothing above it; ``app.config`` imports it from here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

__all__ = ["read_yaml"]


class _UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a mapping with the same key twice."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _value in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue  # '<<' merge keys may repeat
            key = self.construct_object(key_node, deep=deep)
            try:
                fresh = key not in seen
            except TypeError:  # an unhashable key: the base class names it
                break
            if not fresh:
                raise yaml.constructor.ConstructorError(
                    None,
                    None,
                    f"duplicate key {key!r}",
                    key_node.start_mark,
                )
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def read_yaml(path: Path, error: type[Exception], what: str = "YAML text") -> Any:
    """The YAML document of a text file; ``error`` naming the file when it is not one.

    ``what`` names what the file should be in the message of a binary file
    ("…: a binary file, not YAML text").
    """
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise error(f"{path}: cannot read: {err.strerror}") from None
    if b"\0" in raw:
        raise error(f"{path}: a binary file, not {what}")
    try:
        return yaml.load(raw.decode("utf-8"), Loader=_UniqueKeyLoader)  # a SafeLoader
    except UnicodeDecodeError as err:
        raise error(f"{path}: not UTF-8 text (byte {err.start})") from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        first = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise error(f"{path}: not valid YAML{where}: {first}") from None
    except RecursionError:
        raise error(f"{path}: YAML nested too deeply") from None
