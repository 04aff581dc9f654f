"""ROS 2 bags in MCAP, written and read without ROS.

The container is written with ``mcap``; message definitions (``ros2msg``) and CDR serialisation
come from the ``rosbags`` type store of ROS 2 Jazzy, so schemas are exactly Jazzy's, with the
mission's own types (``conn_maint_interfaces``) registered from their ``.msg`` files
(``interfaces``). Each channel carries ``offered_qos_profiles`` as rosbag2 (Jazzy)
writes it. The resolved configuration goes into a metadata record ``conn_maint`` (key
``config_json``) and the scenario into an attachment, so a file alone reproduces its run.
"""

from __future__ import annotations

import json
import os
import struct
import threading
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any, NamedTuple

import zstandard
from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Message, MessageIndex, Metadata, Schema
from mcap.stream_reader import CRCValidationError, StreamReader
from mcap.writer import CompressionType, Writer
from rosbags.typesys import Stores, get_typestore

from .. import files
from . import interfaces, rosbag2

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
interfaces.register(TYPESTORE)  # the mission's own types, from conn_maint_interfaces' .msg files
METADATA_NAME = "conn_maint"
SCENARIO_ATTACHMENT = "scenario.yaml"

_INFINITE = "    sec: 9223372036\n    nsec: 854775807\n"


def qos_yaml(reliable: bool, depth: int = 10, transient_local: bool = False) -> str:
    """The ``offered_qos_profiles`` string rosbag2 (Jazzy) stores per channel."""
    return (
        f"- history: keep_last\n  depth: {depth}\n"
        f"  reliability: {'reliable' if reliable else 'best_effort'}\n"
        f"  durability: {'transient_local' if transient_local else 'volatile'}\n"
        f"  deadline:\n{_INFINITE}  lifespan:\n{_INFINITE}  liveliness: automatic\n"
        f"  liveliness_lease_duration:\n{_INFINITE}  avoid_ros_namespace_conventions: false\n"
    )


def full_typename(name: str) -> str:
    """``pkg/msg/Name`` for ``pkg/Name`` (as some tools name a schema), else ``name``."""
    parts = name.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else name


def msg(typename: str, **fields: Any):
    """A rosbags message object of ``typename`` (e.g. ``std_msgs/msg/Float64``)."""
    return TYPESTORE.types[typename](**fields)


def stamp(t_ns: int):
    return msg(
        "builtin_interfaces/msg/Time",
        sec=int(t_ns // 1_000_000_000),
        nanosec=int(t_ns % 1_000_000_000),
    )


def header(t_ns: int, frame_id: str = "map"):
    return msg("std_msgs/msg/Header", stamp=stamp(t_ns), frame_id=frame_id)


_MESSAGE = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, log, publish time


class _Writer(Writer):
    """mcap's Writer with a faster path for one raw message: one packed record header into the
    open chunk instead of a Message object and six writes (the recorder writes ~30 messages a
    radio tick). The file is the same, byte for byte (test_bag checks it against mcap's own
    path); on an mcap whose internals differ from the pinned one, the normal path is taken."""

    def add_raw(self, channel_id: int, log_time: int, data: bytes, sequence: int) -> None:
        chunk = getattr(self, "_Writer__chunk_builder", None)
        stats = getattr(self, "_Writer__statistics", None)
        if chunk is None or stats is None:
            self.add_message(channel_id, log_time, data, log_time, sequence)
            return
        stats.message_start_time = (
            min(log_time, stats.message_start_time) if stats.message_count else log_time
        )
        stats.message_end_time = max(log_time, stats.message_end_time)
        stats.channel_message_counts[channel_id] += 1
        stats.message_count += 1
        chunk.message_start_time = (
            min(chunk.message_start_time, log_time) if chunk.num_messages else log_time
        )
        chunk.message_end_time = max(chunk.message_end_time, log_time)
        index = chunk.message_indices.get(channel_id)
        if index is None:
            index = chunk.message_indices[channel_id] = MessageIndex(channel_id, [])
        out = chunk.record_writer
        index.records.append((log_time, out.count))
        chunk.num_messages += 1
        out.write(
            _MESSAGE.pack(Opcode.MESSAGE, 22 + len(data), channel_id, sequence, log_time, log_time)
        )
        out.write(data)
        self._Writer__maybe_finalize_chunk()


class _Syncer:
    """fsync on a thread of its own, one request at a time (a newer one replaces a pending
    one: syncing the file once covers every write before it)."""

    def __init__(self):
        self.synced = 0
        self.error: OSError | None = None
        self._want: tuple[int, int | None] | None = None
        self._cond = threading.Condition()
        self._busy = False
        self._thread: threading.Thread | None = None

    def sync(self, fd: int, t_ns: int | None) -> None:
        with self._cond:
            self._want = (fd, t_ns)
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name="bag-fsync", daemon=True)
                self._thread.start()
            self._cond.notify()

    def wait(self, timeout: float | None = None) -> None:
        """Until every requested sync is done (or ``timeout`` seconds have passed)."""
        with self._cond:
            self._cond.wait_for(lambda: self._want is None and not self._busy, timeout)

    def _run(self) -> None:
        while True:
            with self._cond:
                while self._want is None:
                    self._cond.wait()
                (fd, t_ns), self._want = self._want, None
                self._busy = True
            try:
                os.fsync(fd)
                if t_ns is not None:
                    self.synced = t_ns
            except OSError as exc:
                self.error = exc
            with self._cond:
                self._busy = False
                self._cond.notify_all()


class BagWriter:
    """Write a ROS 2 MCAP bag: ``add_topic`` once per topic, then ``write``; ``close`` finalises.

    The bag grows under ``<path>.partial`` (synced by ``flush``) and ``close`` renames it to
    ``path``: a writer that dies leaves a clearly partial file, and an earlier recording at
    ``path`` is only replaced by a finished one. ``close`` is idempotent; ``abandon`` closes
    without the rename."""

    def __init__(self, path: str | Path, chunk_size: int = 1 << 20):
        # a link's target is what is replaced; a device or FIFO is never renamed over
        self.path = files.final_path(files.require_file(path, "a recording"))
        self.partial = files.partial_path(self.path)
        # made here, or not at all: an earlier run's cut record is never overwritten, and no link
        # planted at the name is followed
        self._fh = files.create_new(self.partial, "a recording while it grows")
        self._closed = False
        self._committed = False
        self._w = _Writer(self._fh, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._w.start(profile="ros2", library="conn_maint")
        self._syncer = _Syncer()
        self.written_ns = 0
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}
        self._seq: dict[str, int] = {}
        self.counts: dict[str, int] = {}

    def add_topic(
        self,
        topic: str,
        typename: str,
        reliable: bool = True,
        depth: int = 10,
        transient_local: bool = False,
    ) -> None:
        if typename not in self._schemas:
            text = interfaces.msgdef(TYPESTORE, typename)
            self._schemas[typename] = self._w.register_schema(
                name=typename, encoding="ros2msg", data=text.encode()
            )
        cid = self._w.register_channel(
            topic=topic,
            message_encoding="cdr",
            schema_id=self._schemas[typename],
            metadata={"offered_qos_profiles": qos_yaml(reliable, depth, transient_local)},
        )
        self._channels[topic] = (cid, typename)
        self._seq[topic] = 0
        self.counts[topic] = 0

    def write(self, topic: str, message, t_ns: int) -> None:
        cid, typename = self._channels[topic]
        data = TYPESTORE.serialize_cdr(message, typename)
        self._w.add_message(
            channel_id=cid,
            log_time=int(t_ns),
            publish_time=int(t_ns),
            data=bytes(data),
            sequence=self._seq[topic],
        )
        self._seq[topic] += 1
        self.counts[topic] += 1

    def write_raw(self, topic: str, data: bytes, t_ns: int) -> None:
        """Write an already CDR-serialised message (what an rclpy raw subscription delivers)."""
        cid, _ = self._channels[topic]
        self._w.add_raw(cid, int(t_ns), data, self._seq[topic])
        self._seq[topic] += 1
        self.counts[topic] += 1

    def flush(self, t_ns: int | None = None) -> None:
        """Seal the chunk in progress and push it to disk: what is flushed survives a crash of the
        writer. The fsync runs on a thread of its own (a recorder composed with the world must not
        hold a tick back for the disk); ``synced_ns`` becomes ``t_ns`` once it is done, and a
        failed one is raised by the next flush or close."""
        self._raise_sync_error()
        self._w.flush()
        self._fh.flush()
        if t_ns is not None:
            self.written_ns = t_ns  # the file holds it whole, whatever the fsync says next
        self._syncer.sync(self._fh.fileno(), t_ns)

    @property
    def synced_ns(self) -> int:
        """The sim time of the last flush that reached the disk."""
        return self._syncer.synced

    def kept_text(self) -> str:
        """What a cut-short file holds, for a message: what was written whole, and synced."""
        self._syncer.wait(timeout=5.0)  # a sync in flight may still land
        return (
            f"sim time up to t = {self.written_ns * 1e-9:.3f} s written whole, up to "
            f"t = {self.synced_ns * 1e-9:.3f} s synced to disk"
        )

    def _raise_sync_error(self) -> None:
        if self._syncer.error is not None:
            raise self._syncer.error

    def add_metadata(self, name: str, values: dict[str, str]) -> None:
        self._w.add_metadata(name, values)

    def add_run_info(self, config_json: str, scenario_text: str, **extra: str) -> None:
        self._w.add_metadata(METADATA_NAME, {"config_json": config_json, **extra})
        self._w.add_attachment(
            create_time=0,
            log_time=0,
            name=SCENARIO_ATTACHMENT,
            media_type="application/yaml",
            data=scenario_text.encode(),
        )

    def close(self, commit: bool = True) -> Path:
        """Finish the MCAP (footer, summary) and sync it; with ``commit`` rename it to ``path``,
        else it stays at ``<path>.partial`` (a finished but incomplete record must not replace an
        earlier good one). Returns where the file is."""
        if self._closed:
            return self.path if self._committed else self.partial
        self._closed = True
        try:
            self._syncer.wait()
            self._raise_sync_error()
            self._w.finish()
            self._fh.flush()
            os.fsync(self._fh.fileno())
        finally:
            self._fh.close()
        if commit:
            files.commit(self.partial, self.path)
        self._committed = commit
        return self.path if commit else self.partial

    def abandon(self) -> None:
        """Close without finishing: the partial file stays as it was last flushed."""
        if not self._closed:
            self._closed = True
            self._syncer.wait()
            self._fh.close()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, *exc):
        if exc_type is None:
            self.close()
        else:
            self.abandon()


MCAP_MAGIC = b"\x89MCAP0\r\n"


class BagStatus(dict):
    """How a read went: ``complete`` (footer present, every chunk's CRC right, and the writer's own
    ``record_counts`` metadata, where present, says complete), ``corrupt`` (a CRC mismatch or an
    invalid record: the data is damaged, not merely cut), ``truncated`` (no footer), ``incomplete``
    (the writer recorded that topics are short), with ``error``, ``messages`` read and
    ``last_log_time`` (ns) recovered."""

    def describe(self) -> str:
        """The verdict with its cause, for a user: why a file is truncated or corrupt."""
        verdict = self.verdict()
        if verdict == "truncated":
            cause = self.get("error") or "no footer"
            return f"truncated (cut while being written: {cause})"
        if verdict == "corrupt":
            return f"corrupt ({self.get('error')})"
        if verdict == "incomplete":
            return "incomplete (its recorder said topics are short)"
        return verdict

    def verdict(self) -> str:
        """One word for a user: complete, incomplete, truncated or corrupt."""
        if self.get("corrupt"):
            return "corrupt"
        if self.get("truncated"):
            return "truncated"
        return "complete" if self.get("complete") else "incomplete"


def is_complete(path: str | Path) -> bool:
    """True when the file ends with the MCAP magic, i.e. the writer finished it."""
    with open(path, "rb") as fh:
        fh.seek(0, 2)
        if fh.tell() < 2 * len(MCAP_MAGIC):
            return False
        fh.seek(-len(MCAP_MAGIC), 2)
        return fh.read() == MCAP_MAGIC


_FOOTER = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, summary_offset_start, summary_crc


def summary_crc_ok(path: str | Path) -> bool:
    """The footer's CRC of the summary section matches its bytes (True when there is none)."""
    with open(path, "rb") as fh:
        fh.seek(0, 2)
        size = fh.tell()
        fh.seek(size - len(MCAP_MAGIC) - _FOOTER)
        footer = fh.read(_FOOTER)
        start, _, crc = struct.unpack_from("<QQI", footer, 9)
        if start == 0 or crc == 0 or start >= size:
            return True
        fh.seek(start)
        body = fh.read(size - len(MCAP_MAGIC) - _FOOTER + 9 + 16 - start)
        return zlib.crc32(body) == crc


def scan(path: str | Path, topics=None, status: BagStatus | None = None):
    """Every record of interest in file order, from complete and truncated files alike: yields
    ``("message", schema_name, topic, log_time, data)``, ``("metadata", name, dict)`` and
    ``("attachment", name, bytes)``. A truncated file is read up to the cut; ``status`` says so."""
    status = BagStatus() if status is None else status
    path = rosbag2.record_file(path)  # a rosbag2 folder: the MCAP it lists
    footer = is_complete(path)
    status.update(
        complete=footer,
        truncated=not footer,
        corrupt=False,
        incomplete=False,
        error=None,
        messages=0,
        last_log_time=None,
    )
    if footer and not summary_crc_ok(path):
        status.update(complete=False, corrupt=True, error="summary section fails its CRC")
    schemas, channels = {}, {}
    want = None if topics is None else set(topics)
    with open(files.check_regular(path, "recording"), "rb") as fh:
        try:
            for rec in StreamReader(
                fh, validate_crcs=True, record_size_limit=RECORD_LIMIT
            ).records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec.name
                elif isinstance(rec, Channel):
                    channels[rec.id] = (rec.topic, rec.schema_id)
                elif isinstance(rec, Message):
                    topic, sid = channels[rec.channel_id]
                    if want is None or topic in want:
                        status["messages"] += 1
                        status["last_log_time"] = rec.log_time
                        yield ("message", schemas.get(sid, ""), topic, rec.log_time, rec.data)
                elif isinstance(rec, Metadata):
                    _note_completeness(rec, status)
                    yield ("metadata", rec.name, dict(rec.metadata))
                elif isinstance(rec, Attachment):
                    yield ("attachment", rec.name, rec.data)
        except READ_ERRORS as exc:
            _note_damage(exc, status)


# What a damaged or cut MCAP raises while it is streamed (a bug elsewhere is not caught here).
READ_ERRORS = (
    McapError,
    EOFError,
    struct.error,
    KeyError,
    ValueError,
    UnicodeDecodeError,
    zstandard.ZstdError,
    RuntimeError,
)
RECORD_LIMIT = 1 << 30  # no record of ours comes near this: a larger length is damage, not data


def _note_damage(exc: Exception, status: BagStatus) -> None:
    status["complete"] = False
    status["error"] = f"{type(exc).__name__}: {str(exc)[:200]}"
    # a CRC mismatch or an invalid record before the end is damage; running out of bytes is a cut
    cut = isinstance(exc, (EOFError, EndOfFile, struct.error))
    if not cut or isinstance(exc, CRCValidationError):
        status["corrupt"] = True


def _note_completeness(rec: Metadata, status: BagStatus) -> None:
    if rec.name == "record_counts" and rec.metadata.get("complete") == "false":
        status["complete"] = False
        status["incomplete"] = True


class ChannelInfo(NamedTuple):
    schema: str  # the type's name, e.g. geometry_msgs/msg/PoseArray
    metadata: dict  # offered_qos_profiles among others
    encoding: str  # cdr for ROS 2 messages


def channel_info(path: str | Path) -> dict[str, ChannelInfo]:
    """topic -> ChannelInfo of every channel defined in the file, read by streaming (so a cut
    file's channels are found too)."""
    schemas, out = {}, {}
    with open(files.check_regular(rosbag2.record_file(path), "recording"), "rb") as fh:
        try:
            for rec in StreamReader(
                fh, validate_crcs=True, record_size_limit=RECORD_LIMIT
            ).records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec.name
                elif isinstance(rec, Channel):
                    schema = schemas.get(rec.schema_id, "")
                    out[rec.topic] = ChannelInfo(schema, dict(rec.metadata), rec.message_encoding)
        except READ_ERRORS:
            pass  # the damage is reported by check(); what was defined before it is usable
    return out


def check(path: str | Path) -> BagStatus:
    """Read the whole file once (every chunk's CRC) and return its status."""
    status = BagStatus()
    for _ in scan(path, status=status):
        pass
    return status


def scan_messages(path: str | Path, topics=None, status: BagStatus | None = None):
    """``(schema_name, topic, log_time, data)`` of the messages ``scan`` finds."""
    for rec in scan(path, topics, status):
        if rec[0] == "message":
            yield rec[1:]


def read_messages(path: str | Path, topics=None) -> Iterator[tuple[str, int, Any]]:
    """(topic, log_time ns, decoded message) in log-time order, decoded with mcap-ros2-support."""
    from mcap_ros2.decoder import DecoderFactory

    with open(rosbag2.record_file(path), "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, decoded in reader.iter_decoded_messages(topics=topics):
            yield channel.topic, message.log_time, decoded


def read_run_info(path: str | Path) -> dict:
    """The ``conn_maint`` metadata (config as a dict), the scenario attachment and the read
    status."""
    meta, attachments, status = {}, {}, BagStatus()
    try:
        for rec in scan(path, topics=(), status=status):
            if rec[0] == "metadata":
                meta[rec[1]] = rec[2]
            elif rec[0] == "attachment":
                attachments[rec[1]] = rec[2].decode(errors="replace")
    except OSError as exc:
        raise ValueError(f"{path}: cannot be read ({exc.strerror})") from None
    info = meta.get(METADATA_NAME)
    if info is None:
        raise ValueError(
            f"{path}: no '{METADATA_NAME}' metadata record: not a conn_maint recording"
            + ("" if status["complete"] else f" (or cut before it: {status['error']})")
        )
    return dict(
        config=json.loads(info["config_json"]),
        metadata=info,
        all_metadata=meta,
        scenario=attachments.get(SCENARIO_ATTACHMENT),
        status=status,
    )
