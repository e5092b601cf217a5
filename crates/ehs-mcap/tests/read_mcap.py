#!/usr/bin/env python3
"""Reads an MCAP recording of ehsd or ehs-sim with the reference Python reader (the pip
package `mcap`), independently of the Rust code that wrote it.

    read_mcap.py FILE [--recover] [--min-telemetry N] [--require-config]

Every message must decode: its channel has a JSON schema (encoding `jsonschema`, in the
subset Foxglove reads: one `type` per property, no `$ref`) and the message encoding
`json`; the message is one JSON object without NaN, whose fields are all in the schema,
with the schema's required fields and types; telemetry cycles increase. A complete file
is read through its summary as well, and its statistics must match what was decoded.
With --recover the file may be cut short (killed while recording): it is read from the
start up to the first record that cannot be read, as the reader's recovery does.

Prints a JSON report (messages per topic, events by kind, the state changes,
attachments, metadata, problems) on stdout; exits 1 on any problem or unmet requirement.
"""

import argparse
import json
import sys

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

FOXGLOVE_TYPES = {"number", "integer", "string", "boolean", "object", "array"}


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

    def read(self, stream):
        """Every record from the start, up to the end or the first unreadable one."""
        try:
            for record in StreamReader(stream, validate_crcs=True).records:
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
        except (McapError, ValueError, EOFError) as e:
            self.stopped = f"{type(e).__name__}: {e}"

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
        report.read(f)
    if report.stopped and not args.recover:
        report.problem(f"the file does not read to its end: {report.stopped}")
    if not args.recover:
        with open(args.file, "rb") as f:
            try:
                report.check_summary(f)
            except (McapError, ValueError, EOFError) as e:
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
