"""The mission's own message types (the ``conn_maint_interfaces`` package), known without ROS.

Their definitions are the package's ``.msg`` files: from this source tree beside the Python
package (a checkout, or the editable install ``make setup`` makes), from ``<prefix>/share`` where
they were installed (``make setup`` builds the package into the venv's prefix; colcon into the
workspace's), or from the ament index. They are registered with the rosbags type store of Jazzy
(``register``), so recordings are written with, and decoded by, the same definitions that rosidl
generated the live types from. ``msgdef`` gives the MCAP schema text as rosbag2 writes it: the
``.msg`` text as installed, comments and all, then each type it uses after a line of 80 ``=``.
"""

from __future__ import annotations

import os
import sys
from functools import cache
from pathlib import Path

from ..errors import ConnMaintError

PACKAGE = "conn_maint_interfaces"
# every message of the package, in an order where each one's dependencies come first
MESSAGES = ("InboxEntry", "Packet", "Inbox", "Perception", "Telemetry", "Progress")
SEPARATOR = "=" * 80


class InterfacesMissing(ConnMaintError, RuntimeError):
    """The package's definitions are nowhere to be found."""


def typename(name: str) -> str:
    """``Packet`` -> ``conn_maint_interfaces/msg/Packet``."""
    return f"{PACKAGE}/msg/{name}"


def _candidates() -> list[Path]:
    here = Path(__file__).resolve().parents[2] / PACKAGE / "msg"
    prefixes = [Path(sys.prefix)] + [
        Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p
    ]
    return [here] + [p / "share" / PACKAGE / "msg" for p in prefixes]


@cache
def msg_dir() -> Path:
    """The folder of the package's ``.msg`` files."""
    for d in _candidates():
        if all((d / f"{m}.msg").is_file() for m in MESSAGES):
            return d
    raise InterfacesMissing(
        f"the {PACKAGE} message definitions are not found (looked in "
        + ", ".join(str(d) for d in _candidates())
        + "); `make setup` builds the package"
    )


@cache
def definitions() -> dict[str, str]:
    """typename -> the ``.msg`` text of each of the package's messages."""
    return {typename(m): (msg_dir() / f"{m}.msg").read_text() for m in MESSAGES}


def register(typestore) -> None:
    """Add the package's types to a rosbags type store (once; a second call is harmless)."""
    from rosbags.typesys import get_types_from_msg

    if typename(MESSAGES[-1]) in typestore.types:
        return
    types = {}
    for name, text in definitions().items():
        types.update(get_types_from_msg(text, name))
    typestore.register(types)


def msgdef(typestore, name: str) -> str:
    """The MCAP schema (``ros2msg``) of ``name``: ours with their comments, as rosbag2's
    LocalMessageDefinitionSource writes them; a standard type as the type store generates it."""
    own = definitions()
    if name not in own:
        text, _ = typestore.generate_msgdef(name, ros_version=2)
        return text
    parts = [own[name].rstrip("\n")]
    for dep in _dependencies(typestore, name):
        body = own[dep].rstrip("\n") if dep in own else _own_text(typestore, dep)
        parts.append(f"{SEPARATOR}\nMSG: {_short(dep)}\n{body}")
    return "\n".join(parts) + "\n"


def _own_text(typestore, name: str) -> str:
    """The fields of a standard type alone (generate_msgdef gives it with its dependencies)."""
    text, _ = typestore.generate_msgdef(name, ros_version=2)
    return text.split(f"\n{SEPARATOR}\n", 1)[0].rstrip("\n")


def _short(name: str) -> str:
    pkg, _, msg = name.split("/")
    return f"{pkg}/{msg}"


def _dependencies(typestore, name: str, seen=None) -> list[str]:
    """Every message type ``name`` uses, depth first, each once."""
    seen = [] if seen is None else seen
    _, fields = typestore.fielddefs[name]
    for _field, (node, spec) in fields:
        if node in (3, 4):  # an array or a sequence: ((element node, element spec), length)
            node, spec = spec[0]
        if node == 2 and spec not in seen:  # a message type
            seen.append(spec)
            _dependencies(typestore, spec, seen)
    return seen
