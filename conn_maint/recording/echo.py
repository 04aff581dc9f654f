"""Render recorded messages as YAML in the layout of ``ros2 topic echo`` (nested field: value blocks,
``---`` between messages), from any of our bags, without ROS."""

from __future__ import annotations

import dataclasses

import numpy as np
import yaml
from mcap.reader import make_reader

from . import bag


def to_yaml(msg, indent: int = 0) -> str:
    pad = "  " * indent
    lines = []
    for f in dataclasses.fields(msg):
        if (
            f.name.startswith("__") or f.name.isupper()
        ):  # ROS fields are lower case; constants are upper
            continue
        v = getattr(msg, f.name)
        if dataclasses.is_dataclass(v):
            lines.append(f"{pad}{f.name}:")
            lines.append(to_yaml(v, indent + 1))
        elif (
            isinstance(v, (list, tuple, np.ndarray)) and len(v) and dataclasses.is_dataclass(v[0])
        ):
            lines.append(f"{pad}{f.name}:")
            for item in v:
                body = to_yaml(item, indent + 1)  # every line starts with pad + two spaces
                lines.append(f"{pad}- {body[len(pad) + 2 :]}")
        elif isinstance(v, (list, tuple, np.ndarray)):
            if len(v) == 0:
                lines.append(f"{pad}{f.name}: []")
            else:
                lines.append(f"{pad}{f.name}:")
                lines += [f"{pad}- {x}" for x in (v.tolist() if isinstance(v, np.ndarray) else v)]
        elif isinstance(v, str):
            lines.append(f"{pad}{f.name}: {_yaml_str(v)}")
        else:
            lines.append(f"{pad}{f.name}: {v}")
    return "\n".join(lines)


def _yaml_str(v: str) -> str:
    """A string as YAML shows it: quoted when bare it would read as something else ('' , '0', 'true')."""
    if not v or not isinstance(yaml.safe_load(v), str) or v != v.strip():
        return "'" + v.replace("'", "''") + "'"
    return v


def echo(path, topic: str, first: int = 0, count: int = 1) -> str:
    out = []
    with open(path, "rb") as fh:
        for i, (schema, _ch, message) in enumerate(make_reader(fh).iter_messages(topics=[topic])):
            if i < first:
                continue
            if len(out) >= count:
                break
            out.append(to_yaml(bag.TYPESTORE.deserialize_cdr(message.data, schema.name)) + "\n---")
    if not out:
        raise ValueError(f"{path}: no message on {topic!r} (from index {first})")
    return "\n".join(out)
