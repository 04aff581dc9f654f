"""Recordings as rosbag2 directories: ``metadata.yaml`` beside the MCAP, as ``ros2 bag record -s
mcap -o NAME`` lays a bag out (``NAME/NAME_0.mcap``), so ``ros2 bag info``, rosbag2's player and
rosbags' rosbag2 ``Reader`` open it.

The MCAP is written as always (under ``<file>.partial`` inside the folder, renamed when complete);
``metadata.yaml`` (rosbag2 format version 9, Jazzy's) is written last, from the finished file's
summary, and atomically: a folder without it holds a record that did not finish. Every reader of
conn_maint (``record_file``) takes the folder or the file.
"""

from __future__ import annotations

import os
from pathlib import Path

import yaml

from .. import files

VERSION = 9  # rosbag2's metadata format of Jazzy
METADATA = "metadata.yaml"
STORAGE = "mcap"


class BagDirError(files.InputFileError):
    """A folder that is not a bag this project can read; the message says why."""


def layout(out: str | Path) -> tuple[Path, Path]:
    """(the bag folder, the MCAP inside it) for ``--out NAME`` or ``NAME.mcap``."""
    p = Path(out)
    folder = p.with_suffix("") if p.suffix == ".mcap" else p
    return folder, folder / f"{folder.name}_0.mcap"


def make_folder(folder: Path) -> None:
    """Create the bag's folder; an existing one (a bag, a file, a planted link) is refused, never
    written into, as ``ros2 bag record`` refuses it."""
    try:
        os.mkdir(folder)
    except FileExistsError:
        raise files.OutputFileError(
            f"{folder} exists: a rosbag2 folder is made new for each record (move it away or "
            "name another)"
        ) from None
    except OSError as exc:
        raise files.OutputFileError(
            f"output {str(folder)!r}: the bag folder cannot be created ({exc.strerror})"
        ) from None


def _qos(text: str) -> list:
    return yaml.safe_load(text) if text else []


def metadata(mcap_path: str | Path) -> dict:
    """rosbag2's ``metadata.yaml`` content for a finished MCAP (its summary's statistics)."""
    from mcap.reader import make_reader

    from . import bag

    path = Path(mcap_path)
    with open(files.check_regular(path, "recording"), "rb") as fh:
        summary = make_reader(fh).get_summary()
    if summary is None or summary.statistics is None:
        raise BagDirError(f"{path}: no summary section: not a finished recording")
    stats = summary.statistics
    topics = []
    for cid, ch in sorted(summary.channels.items()):
        typename = bag.full_typename(summary.schemas[ch.schema_id].name)
        topics.append(
            {
                "topic_metadata": {
                    "name": ch.topic,
                    "type": typename,
                    "serialization_format": ch.message_encoding,
                    "offered_qos_profiles": _qos(ch.metadata.get("offered_qos_profiles", "")),
                    "type_description_hash": bag.TYPESTORE.hash_rihs01(typename),
                },
                "message_count": stats.channel_message_counts.get(cid, 0),
            }
        )
    start = stats.message_start_time if stats.message_count else 0
    duration = stats.message_end_time - start if stats.message_count else 0

    def span():  # a new dict each time: YAML would otherwise write anchors and aliases
        return {
            "starting_time": {"nanoseconds_since_epoch": start},
            "duration": {"nanoseconds": duration},
        }

    return {
        "rosbag2_bagfile_information": {
            "version": VERSION,
            "storage_identifier": STORAGE,
            "relative_file_paths": [path.name],
            **span(),
            "message_count": stats.message_count,
            "topics_with_message_count": topics,
            "compression_format": "",
            "compression_mode": "",
            "files": [{"path": path.name, **span(), "message_count": stats.message_count}],
            "custom_data": {},
            "ros_distro": "jazzy",
        }
    }


def write_metadata(mcap_path: str | Path) -> Path:
    """``metadata.yaml`` beside a finished MCAP, atomically; returns the bag's folder."""
    path = Path(mcap_path)
    text = yaml.safe_dump(metadata(path), sort_keys=False)
    files.write_text(path.parent / METADATA, text)
    return path.parent


def record_file(path: str | Path) -> Path:
    """The MCAP a path names: itself, or the one a rosbag2 folder's ``metadata.yaml`` lists (a
    folder without one: its single ``.mcap`` or ``.mcap.partial``, a record that did not
    finish). For a folder, raises files.InputFileError naming what is wrong."""
    p = Path(path)
    if not p.is_dir():
        return p  # a file (or nothing): the caller's reading says what is wrong with it
    meta = p / METADATA
    if meta.is_file():
        try:
            info = yaml.safe_load(files.check_regular(meta, "bag metadata").read_text())
            names = info["rosbag2_bagfile_information"]["relative_file_paths"]
            storage = info["rosbag2_bagfile_information"]["storage_identifier"]
        except (yaml.YAMLError, KeyError, TypeError) as exc:
            raise BagDirError(f"{meta}: not rosbag2 metadata ({exc})") from None
        if storage != STORAGE or len(names) != 1:
            raise BagDirError(
                f"{p}: a bag of {len(names)} file(s) in storage {storage!r}; conn_maint reads "
                "one MCAP"
            )
        return files.check_regular(p / Path(names[0]).name, "recording")
    found = sorted(p.glob("*.mcap")) or sorted(p.glob("*.mcap.partial"))
    if len(found) != 1:
        raise BagDirError(
            f"{p}: a folder with no {METADATA} and {len(found)} MCAP files: not a recording"
        )
    return files.check_regular(found[0], "recording")
