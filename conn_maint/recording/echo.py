"""Render recorded messages as YAML in the layout of ``ros2 topic echo`` (nested field: value
blocks, ``---`` between messages), from any of our bags, without ROS."""

from __future__ import annotations

import dataclasses

import numpy as np
import yaml
from rosbags.serde import SerdeError

from .. import files
from ..errors import ConnMaintError
from . import bag


def _byte_fields(msg) -> set[str]:
    """The fields of ``msg``'s type declared ``byte`` (rclpy gives them as one-byte bytes)."""
    try:
        _, fields = bag.TYPESTORE.fielddefs[msg.__msgtype__]
    except (AttributeError, KeyError):
        return set()
    return {name for name, (node, spec) in fields if node == 1 and spec[0] == "byte"}


def _byte(v: int) -> str:
    """A byte as ``ros2 topic echo`` prints it: the one-character string, YAML-escaped
    (``"\0"`` for 0)."""
    return yaml.safe_dump(chr(v), default_flow_style=True).removesuffix("\n...\n").strip()


def to_yaml(msg, indent: int = 0) -> str:
    pad = "  " * indent
    lines = []
    byte_fields = _byte_fields(msg)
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
        elif f.name in byte_fields:
            lines.append(f"{pad}{f.name}: {_byte(int(v))}")
        elif isinstance(v, bool | np.bool_):
            lines.append(f"{pad}{f.name}: {'true' if v else 'false'}")  # YAML's, as ros2 prints
        else:
            lines.append(f"{pad}{f.name}: {v}")
    return "\n".join(lines)


def _yaml_str(v: str) -> str:
    """A string as YAML shows it: quoted when bare it would read as something else ('' , '0',
    'true')."""
    if not v or not isinstance(yaml.safe_load(v), str) or v != v.strip():
        return "'" + v.replace("'", "''") + "'"
    return v


class EchoError(ConnMaintError):
    """The recording or the topic cannot be shown."""


def echo(path, topic: str, first: int = 0, count: int = 1) -> tuple[str, bag.BagStatus]:
    """``count`` messages of ``topic`` from index ``first``, as YAML; and how the read went (a
    damaged or cut file is read as far as it is sound, and its status says so)."""
    out = []
    status = bag.BagStatus()
    schema = ""
    try:
        for i, (schema, _topic, _t, data) in enumerate(
            bag.scan_messages(path, topics=[topic], status=status)
        ):
            if i < first:
                continue
            if len(out) >= count:
                break
            schema = bag.full_typename(schema)
            out.append(to_yaml(bag.TYPESTORE.deserialize_cdr(data, schema)) + "\n---")
    except (SerdeError, KeyError, ValueError) as exc:  # bytes that are not the schema's message
        known = schema in bag.TYPESTORE.types
        why = (
            "its bytes are not that type's: the message is damaged"
            if known
            else "not a ROS 2 Jazzy message type this tool knows"
        )
        raise EchoError(
            f"{path}: message {len(out) + first} on {topic} cannot be decoded as {schema!r} "
            f"({type(exc).__name__}): {why}"
        ) from None
    except files.InputFileError as exc:
        raise EchoError(str(exc)) from None
    if not out:
        why = "" if status.verdict() == "complete" else f" (the file is {status.verdict()})"
        raise EchoError(f"{path}: no message on {topic!r} from index {first}{why}")
    return "\n".join(out), status
