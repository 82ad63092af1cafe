#!/usr/bin/env python3
"""Independent check of an MCAP file written by carp (ingest/src/mcap/export.rs).

Reads every message with the official `mcap` package (`mcap.reader.make_reader`) and checks:
- each channel's schema has encoding `jsonschema`, parses as JSON, is an object schema with a
  `properties` map, and has the schema name expected for well-known topics;
- each channel's message encoding is `json`;
- every message parses as a JSON object holding the schema's `required` top-level fields
  (and, for `timestamp`, a {sec, nsec} object whose value in ns equals the MCAP log time);
- the summary statistics' message count equals the number of messages read.

Prints a JSON object {"messages": N, "per_topic": {topic: count}} on success (exit 0); prints the
problems and exits 1 otherwise. Usage: check_mcap.py FILE
"""

import json
import sys

from mcap.reader import make_reader

EXPECTED = {
    "/map": "foxglove.SceneUpdate",
    "/agents": "foxglove.SceneUpdate",
    "/traffic_lights/markers": "foxglove.SceneUpdate",
    "/tf": "foxglove.FrameTransform",
    "/ego/pose": ("foxglove.PoseInFrame", "carp.EgoState"),
    "/objects": "carp.TrackedObjects",
    "/traffic_lights": "carp.TrafficLights",
    "/scenario_tags": "carp.ScenarioTags",
    "/scenes": "carp.Scene",
    "/metrics": "carp.Metrics",
    "/plan": "foxglove.PosesInFrame",
    "/ground_truth": "foxglove.PosesInFrame",
    "/routes": "foxglove.PosesInFrame",
}


def check(path):
    problems = []
    per_topic = {}
    checked_schemas = {}
    total = 0
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for schema, channel, message in reader.iter_messages():
            total += 1
            topic = channel.topic
            per_topic[topic] = per_topic.get(topic, 0) + 1
            if channel.id not in checked_schemas:
                checked_schemas[channel.id] = check_schema(schema, channel, problems)
            required = checked_schemas[channel.id]
            if required is None:
                continue
            try:
                msg = json.loads(message.data)
            except ValueError as e:
                problems.append(f"{topic} seq {message.sequence}: not JSON: {e}")
                continue
            if not isinstance(msg, dict):
                problems.append(f"{topic} seq {message.sequence}: not a JSON object")
                continue
            missing = [k for k in required if k not in msg]
            if missing:
                problems.append(f"{topic} seq {message.sequence}: missing required {missing}")
            ts = msg.get("timestamp")
            if isinstance(ts, dict):
                ns = ts.get("sec", -1) * 1_000_000_000 + ts.get("nsec", 0)
                if ns != message.log_time:
                    problems.append(
                        f"{topic} seq {message.sequence}: timestamp {ns} ns != log_time {message.log_time}"
                    )
    if summary is None or summary.statistics is None:
        problems.append("no summary statistics")
    elif summary.statistics.message_count != total:
        problems.append(
            f"statistics message_count {summary.statistics.message_count} != {total} read"
        )
    return total, per_topic, problems


def check_schema(schema, channel, problems):
    """Returns the schema's required top-level fields, or None when the schema is unusable."""
    topic = channel.topic
    if channel.message_encoding != "json":
        problems.append(f"{topic}: message encoding {channel.message_encoding!r}, expected json")
    if schema is None:
        problems.append(f"{topic}: no schema")
        return None
    if schema.encoding != "jsonschema":
        problems.append(f"{topic}: schema encoding {schema.encoding!r}, expected jsonschema")
        return None
    want = EXPECTED.get(topic)
    if want is not None:
        allowed = want if isinstance(want, tuple) else (want,)
        if schema.name not in allowed:
            problems.append(f"{topic}: schema name {schema.name!r}, expected {allowed}")
    try:
        doc = json.loads(schema.data)
    except ValueError as e:
        problems.append(f"{topic}: schema {schema.name} is not JSON: {e}")
        return None
    if not isinstance(doc, dict) or doc.get("type") != "object":
        problems.append(f"{topic}: schema {schema.name} is not an object schema")
        return None
    props = doc.get("properties")
    if not isinstance(props, dict) or not props:
        problems.append(f"{topic}: schema {schema.name} has no properties")
        return None
    required = doc.get("required", [])
    for k in required:
        if k not in props:
            problems.append(f"{topic}: schema {schema.name} requires {k!r} but does not define it")
    return required


def main():
    if len(sys.argv) != 2:
        print("usage: check_mcap.py FILE", file=sys.stderr)
        return 2
    try:
        total, per_topic, problems = check(sys.argv[1])
    except Exception as e:  # a reader failure is a failed check, reported, not a traceback
        print(f"{sys.argv[1]}: cannot read: {e!r}", file=sys.stderr)
        return 1
    if problems:
        for p in problems[:50]:
            print(p, file=sys.stderr)
        print(f"{len(problems)} problems", file=sys.stderr)
        return 1
    print(json.dumps({"messages": total, "per_topic": per_topic}, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
