#!/usr/bin/env python3
"""Reads an MCAP recording of ehsd or ehs-sim with the reference Python reader (the pip
package `mcap`), independently of the Rust code that wrote it.

    read_mcap.py FILE [--recover] [--min-telemetry N] [--require-config]

Every message must decode: its channel has a JSON schema (encoding `jsonschema`, in the
subset Foxglove reads: one `type` per property, no `$ref`) and the message encoding
`json`; the message is one JSON object without NaN, whose fields are all in the schema,
with the schema's required fields and types; telemetry cycles increase. A complete file
is read through its summary as well, and its statistics must match what was decoded.
With --recover the file may be cut short (killed while recording, or the disk full: cut
anywhere, in a chunk too, possibly followed by zero bytes): it is read from the start to
its last whole message, the messages of a chunk cut short included as far as its
compressed bytes decode, and the report says how many were read and where and why the
reading stopped.

Prints a JSON report (messages per topic, messages read, events by kind, the state
changes, attachments, metadata, where the reading stopped, problems) on stdout and a
line of what was read on stderr; exits 1 on any problem or unmet requirement.
"""

import argparse
import io
import json
import struct
import sys
import zlib

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, DataEnd, Footer, Message, Metadata, Schema

FOXGLOVE_TYPES = {"number", "integer", "string", "boolean", "object", "array"}
MAGIC = b"\x89MCAP0\r\n"
# Opcode and length of a record.
RECORD_HEADER = struct.Struct("<BQ")
# A chunk's start and end time, uncompressed size and CRC, before its compression's name.
CHUNK_FIXED = struct.Struct("<QQQI")
# The length the writer leaves in the header of the chunk it is writing (filled in when
# the chunk is closed).
PLACEHOLDER = 2**64 - 1
# Compressed bytes fed at a time when decoding a chunk cut short: what one failing piece
# can lose of the output.
PIECE = 4096
# The records the report reads, by opcode (the others, indexes and statistics, are
# skipped).
RECORDS = {
    Opcode.SCHEMA: Schema,
    Opcode.CHANNEL: Channel,
    Opcode.ATTACHMENT: Attachment,
    Opcode.METADATA: Metadata,
    Opcode.DATA_END: DataEnd,
    Opcode.FOOTER: Footer,
}


class Stop(Exception):
    """The reading ends here: a record that cannot be read whole, because the file is
    `cut` short there (killed, the disk full) or because it is corrupt."""

    def __init__(self, reason, cut=False):
        super().__init__(reason)
        self.cut = cut


def data_end(data):
    """The length of `data` without its tail of zero bytes (where a full disk or a
    crash left blocks the data never reached)."""
    end = len(data)
    while end > 0:
        start = max(0, end - 65536)
        kept = data[start:end].rstrip(b"\0")
        if kept:
            return start + len(kept)
        end = start
    return 0


def parse(opcode, body):
    """The record of `opcode` whose content is `body` (complete), or None if not read."""
    stream = ReadDataStream(io.BytesIO(body))
    try:
        if opcode == Opcode.MESSAGE:
            if len(body) < 22:
                raise Stop(f"a message of {len(body)} bytes")
            return Message.read(stream, len(body))
        kind = RECORDS.get(opcode)
        return kind.read(stream) if kind else None
    except Stop:
        raise
    except Exception as e:  # a malformed record: whatever the parser raises
        raise Stop(f"opcode 0x{opcode:02x}: {type(e).__name__}: {e}") from e


def decompress(compression, data, size):
    """A whole chunk's records; raises Stop if they do not decompress to `size` bytes."""
    try:
        if compression == "zstd":
            import zstandard

            out = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        elif compression == "lz4":
            import lz4.frame

            out = lz4.frame.decompress(data)
        elif compression == "":
            out = data
        else:
            raise Stop(f"compression {compression!r}")
    except Stop:
        raise
    except Exception as e:
        raise Stop(f"{compression}: {type(e).__name__}: {e}") from e
    if len(out) != size:
        raise Stop(f"{len(out)} bytes decompressed, the header says {size}")
    return out


def decompress_prefix(compression, data):
    """As much of a chunk's records as its first compressed bytes `data` give, fed a
    piece at a time, and why it stops short (None if it does not)."""
    if compression == "":
        return data, None
    try:
        if compression == "zstd":
            import zstandard

            d = zstandard.ZstdDecompressor().decompressobj()
        elif compression == "lz4":
            import lz4.frame

            d = lz4.frame.LZ4FrameDecompressor()
        else:
            return b"", f"compression {compression!r}"
    except ImportError as e:
        return b"", str(e)
    out = []
    for i in range(0, len(data), PIECE):
        try:
            out.append(d.decompress(data[i : i + PIECE]))
        except Exception as e:  # corrupt from here on (a zero-filled tail, say)
            return b"".join(out), f"{compression} from byte {i} of its data: {e}"
    return b"".join(out), None


class Records:
    """The records of the MCAP bytes `data` in order, each chunk's opened in its place:
    to the footer, or to the last whole record before the first that cannot be read
    (then `stopped` says where and why, and `cut` whether the file ends there). Counts
    the messages read from whole chunks and from a chunk cut short. A tail of zero bytes
    counts as the file's end."""

    def __init__(self, data):
        self.data = data
        self.end = data_end(data)
        self.stopped = None
        self.cut = False
        self.footer = False
        self.whole_messages = 0
        self.cut_messages = 0

    def __iter__(self):
        if self.data[: len(MAGIC)] != MAGIC:
            self.stopped = "byte 0: no MCAP magic"
            self.cut = self.end < len(MAGIC) and MAGIC.startswith(self.data[: self.end])
            return
        pos = len(MAGIC)
        try:
            while not self.footer:
                pos = yield from self.record(pos)
        except Stop as e:
            self.stopped = f"byte {pos}: {e}"
            self.cut = e.cut

    def record(self, pos):
        """Yields the record at `pos` (a chunk's records); the position after it."""
        data, end = self.data, self.end
        if pos >= end:
            zeros = pos < len(data)
            why = "zero bytes to the end (a disk-full tail)" if zeros else "the file's end"
            raise Stop(f"{why}, without the footer", cut=True)
        if end - pos < RECORD_HEADER.size:
            raise Stop("a record's header cut short", cut=True)
        opcode, length = RECORD_HEADER.unpack_from(data, pos)
        start = pos + RECORD_HEADER.size
        if opcode == Opcode.CHUNK:
            yield from self.chunk(data[start : min(start + length, end)], length)
            return start + length
        if length > end - start:
            raise Stop(f"a record (opcode 0x{opcode:02x}) cut short", cut=True)
        if opcode == 0:
            raise Stop("opcode 0")
        record = parse(opcode, data[start : start + length])
        if isinstance(record, Message):
            self.whole_messages += 1
        if isinstance(record, DataEnd):
            if record.data_section_crc not in (0, zlib.crc32(data[:pos])):
                raise Stop("the data section's CRC does not match")
        if isinstance(record, Footer):
            rest = data[start + length : end]
            if rest != MAGIC:
                raise Stop("no MCAP magic after the footer", cut=MAGIC.startswith(rest))
            self.footer = True
        if record is not None:
            yield record
        return start + length

    def chunk(self, content, length):
        """Yields the records of the chunk `content` (declared `length`). A chunk cut
        short (being written when the file ended, or its tail lost) is read as far as its
        compressed bytes decode, and then the reading stops."""
        if len(content) < CHUNK_FIXED.size + 4:
            raise Stop("a chunk's header cut short", cut=True)
        _, _, size, crc = CHUNK_FIXED.unpack_from(content, 0)
        (name_length,) = struct.unpack_from("<I", content, CHUNK_FIXED.size)
        name_end = CHUNK_FIXED.size + 4 + name_length
        if len(content) < name_end + 8:
            raise Stop("a chunk's header cut short", cut=True)
        compression = content[CHUNK_FIXED.size + 4 : name_end].decode("utf-8", "replace")
        (compressed,) = struct.unpack_from("<Q", content, name_end)
        records = content[name_end + 8 : name_end + 8 + compressed]
        if length == PLACEHOLDER:
            why = "the chunk being written when the file ended"
        elif len(content) < length:
            why = f"a chunk cut short ({len(content)} of its {length} bytes)"
        else:
            if len(records) != compressed:
                raise Stop(f"a chunk whose records end past it ({compressed} in {length})")
            inner = decompress(compression, records, size)
            if crc not in (0, zlib.crc32(inner)):
                raise Stop("a chunk whose CRC does not match")
            yield from self.inner(inner, whole=True)
            return
        prefix, short = decompress_prefix(compression, records)
        before = self.cut_messages
        yield from self.inner(prefix, whole=False)
        read = self.cut_messages - before
        why += f": {read} messages read from its first {len(records)} compressed bytes"
        raise Stop(why + (f" ({short})" if short else ""), cut=True)

    def inner(self, data, whole):
        """Yields the whole records of a chunk's decompressed `data`; of a chunk's prefix
        (not `whole`), those before the first cut short."""
        pos = 0
        while pos < len(data):
            if len(data) - pos < RECORD_HEADER.size:
                break
            opcode, length = RECORD_HEADER.unpack_from(data, pos)
            start = pos + RECORD_HEADER.size
            if length > len(data) - start:
                break
            record = parse(opcode, data[start : start + length])
            pos = start + length
            if isinstance(record, Message):
                if whole:
                    self.whole_messages += 1
                else:
                    self.cut_messages += 1
            if record is not None:
                yield record
        if whole and pos != len(data):
            raise Stop("a chunk's records end in one cut short")


def reject_constant(name):
    raise ValueError(f"{name} is not JSON")


def type_ok(expected, value):
    if expected == "integer":
        return isinstance(value, int) and not isinstance(value, bool)
    if expected == "number":
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if expected == "string":
        return isinstance(value, str)
    if expected == "boolean":
        return isinstance(value, bool)
    if expected == "object":
        return isinstance(value, dict)
    if expected == "array":
        return isinstance(value, list)
    return False


def schema_problems(schema):
    """What Foxglove could not read in `schema` (an object schema)."""
    problems = []
    if schema.get("type") != "object" or not isinstance(schema.get("properties"), dict):
        return ["the schema is not an object schema with properties"]
    if "$ref" in json.dumps(schema):
        problems.append("the schema uses $ref")
    for name, prop in schema["properties"].items():
        if prop.get("type") not in FOXGLOVE_TYPES:
            problems.append(f"property {name}: type {prop.get('type')!r}")
    return problems


def value_problems(schema, value):
    """Why `value` does not match `schema` (empty if it does)."""
    if not isinstance(value, dict):
        return ["not a JSON object"]
    problems = []
    properties = schema["properties"]
    for key in schema.get("required", []):
        if key not in value:
            problems.append(f"missing {key}")
    for key, v in value.items():
        prop = properties.get(key)
        if prop is None:
            problems.append(f"{key} is not in the schema")
        elif not type_ok(prop["type"], v):
            problems.append(f"{key} = {v!r} is not {prop['type']}")
        elif "enum" in prop and v not in prop["enum"]:
            problems.append(f"{key} = {v!r} is not one of {prop['enum']}")
    return problems


class Report:
    def __init__(self):
        self.messages = {}
        self.undecodable = 0
        self.problems = []
        self.events = {}
        self.state_changes = []
        self.attachments = []
        self.metadata = []
        self.stopped = None
        self.schemas = {}
        self.channels = {}
        self.last_cycle = {}
        self.telemetry_t_s = [None, None]
        self.read_messages = {}
        self.cut = False

    def problem(self, text):
        if len(self.problems) < 50:
            self.problems.append(text)

    def schema(self, record):
        if record.encoding != "jsonschema":
            self.problem(f"schema {record.name}: encoding {record.encoding!r}")
            return
        try:
            schema = json.loads(record.data, parse_constant=reject_constant)
        except ValueError as e:
            self.problem(f"schema {record.name}: {e}")
            return
        for p in schema_problems(schema):
            self.problem(f"schema {record.name}: {p}")
        self.schemas[record.id] = schema

    def channel(self, record):
        if record.message_encoding != "json":
            self.problem(f"{record.topic}: message encoding {record.message_encoding!r}")
        if record.schema_id not in self.schemas:
            self.problem(f"{record.topic}: no readable schema (id {record.schema_id})")
        self.channels[record.id] = record

    def message(self, record):
        channel = self.channels.get(record.channel_id)
        topic = channel.topic if channel else f"channel {record.channel_id}"
        self.messages[topic] = self.messages.get(topic, 0) + 1
        schema = self.schemas.get(channel.schema_id) if channel else None
        try:
            value = json.loads(record.data, parse_constant=reject_constant)
        except ValueError as e:
            value, problems = None, [str(e)]
        else:
            problems = value_problems(schema, value) if schema else ["no schema"]
        if problems:
            self.undecodable += 1
            self.problem(f"{topic} message {self.messages[topic]}: {'; '.join(problems)}")
            return
        if topic.endswith("/telemetry"):
            last = self.last_cycle.get(topic)
            if last is not None and value["cycle"] <= last:
                self.problem(f"{topic}: cycle {value['cycle']} after {last}")
            self.last_cycle[topic] = value["cycle"]
            first, _ = self.telemetry_t_s
            self.telemetry_t_s = [value["t_s"] if first is None else first, value["t_s"]]
        if topic.endswith("/events"):
            self.events[value["kind"]] = self.events.get(value["kind"], 0) + 1
            if value["kind"] in ("state", "fault"):
                self.state_changes.append(value["state"])

    def read(self, data):
        """Every record from the start, up to the footer or the last whole one."""
        records = Records(data)
        for record in records:
            if isinstance(record, Schema):
                self.schema(record)
            elif isinstance(record, Channel):
                self.channel(record)
            elif isinstance(record, Message):
                self.message(record)
            elif isinstance(record, Attachment):
                self.attachments.append(
                    {
                        "name": record.name,
                        "media_type": record.media_type,
                        "bytes": len(record.data),
                        "log_time_ns": record.log_time,
                    }
                )
            elif isinstance(record, Metadata):
                self.metadata.append({"name": record.name, **record.metadata})
        self.stopped = records.stopped
        self.cut = records.cut
        self.read_messages = {
            "total": records.whole_messages + records.cut_messages,
            "from_whole_chunks": records.whole_messages,
            "from_a_chunk_cut_short": records.cut_messages,
        }

    def check_summary(self, stream):
        """A complete file: its summary's statistics against what was decoded."""
        reader = make_reader(stream, validate_crcs=True)
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            self.problem("no summary with statistics")
            return
        by_topic = {}
        for _, channel, _ in reader.iter_messages(log_time_order=False):
            by_topic[channel.topic] = by_topic.get(channel.topic, 0) + 1
        if by_topic != self.messages:
            self.problem(f"indexed messages {by_topic} != read {self.messages}")
        if summary.statistics.message_count != sum(self.messages.values()):
            self.problem(
                f"statistics: {summary.statistics.message_count} messages, "
                f"read {sum(self.messages.values())}"
            )

    def as_json(self):
        return {
            "messages": self.messages,
            "read_messages": self.read_messages,
            "undecodable": self.undecodable,
            "events": self.events,
            "state_changes": self.state_changes,
            "telemetry_t_s": self.telemetry_t_s,
            "attachments": self.attachments,
            "metadata": self.metadata,
            "stopped": self.stopped,
            "problems": self.problems,
        }


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("file")
    parser.add_argument("--recover", action="store_true", help="the file may be cut short")
    parser.add_argument("--min-telemetry", type=int, default=0, metavar="N")
    parser.add_argument("--require-config", action="store_true")
    args = parser.parse_args()

    report = Report()
    with open(args.file, "rb") as f:
        report.read(f.read())
    read = report.read_messages
    print(
        f"{args.file}: {read['total']} messages read ({read['from_whole_chunks']} whole, "
        f"{read['from_a_chunk_cut_short']} from a chunk cut short)"
        + (f"; stopped at {report.stopped}" if report.stopped else ""),
        file=sys.stderr,
    )
    if report.stopped and not (args.recover and report.cut):
        report.problem(f"the file does not read to its end: {report.stopped}")
    if not args.recover:
        with open(args.file, "rb") as f:
            try:
                report.check_summary(f)
            except Exception as e:  # a summary the reader cannot read, however it fails
                report.problem(f"summary: {type(e).__name__}: {e}")
    telemetry = sum(n for t, n in report.messages.items() if t.endswith("/telemetry"))
    if telemetry < args.min_telemetry:
        report.problem(f"{telemetry} telemetry messages, fewer than {args.min_telemetry}")
    if args.require_config:
        if not any(a["media_type"] == "application/toml" for a in report.attachments):
            report.problem("no configuration attached")
        runs = [m for m in report.metadata if m["name"] == "run"]
        if not runs or "schema_version" not in runs[0]:
            report.problem("no run metadata with schema_version")
        if not any(m["name"] == "config" and "sha256" in m for m in report.metadata):
            report.problem("no config metadata with its sha256")
    json.dump(report.as_json(), sys.stdout, indent=2)
    print()
    return 1 if report.problems else 0


if __name__ == "__main__":
    sys.exit(main())
