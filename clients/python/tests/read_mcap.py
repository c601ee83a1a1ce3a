"""Reads an MCAP file with the `mcap` package (an independent reader) and prints, as JSON,
each channel's message count and schema name, the time span, whether every message
decodes as JSON, the verbs of the `events` channel, and — validated with the `jsonschema`
package against the channel's own JSON schema — how many messages of each channel do not
match it and which fields each schema names, and the file's metadata records. Used by `clients/cli/tests/cli.rs`; by hand:
python3 read_mcap.py FILE"""

import json
import sys

import jsonschema
from mcap.reader import make_reader


def fields(schema):
    """The field names a JSON schema gives its messages (its top-level properties)."""
    return sorted((schema or {}).get("properties", {}).keys())


def main(path):
    channels, schemas, bad = {}, {}, 0
    invalid, schema_fields, verbs, first_error = {}, {}, [], {}
    validators = {}
    first, last = None, None
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            topic = channel.topic
            channels[topic] = channels.get(topic, 0) + 1
            schemas[topic] = schema.name if schema else None
            first = message.log_time if first is None else min(first, message.log_time)
            last = message.log_time if last is None else max(last, message.log_time)
            try:
                data = json.loads(message.data)
            except ValueError:
                bad += 1
                continue
            if topic.endswith("/events"):
                verbs.append(data.get("verb"))
            if schema is None or schema.encoding != "jsonschema":
                invalid[topic] = invalid.get(topic, 0) + 1
                continue
            if topic not in validators:
                s = json.loads(schema.data)
                schema_fields[topic] = fields(s)
                cls = jsonschema.validators.validator_for(s)
                cls.check_schema(s)
                validators[topic] = cls(s)
            errors = list(validators[topic].iter_errors(data))
            if errors:
                invalid[topic] = invalid.get(topic, 0) + 1
                first_error.setdefault(topic, errors[0].message)
        summary = reader.get_summary()
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    print(json.dumps({"channels": channels, "schemas": schemas, "first_ns": first, "last_ns": last,
                      "not_json": bad, "has_summary": summary is not None, "invalid": invalid,
                      "first_error": first_error, "schema_fields": schema_fields, "verbs": verbs,
                      "metadata": metadata}))


if __name__ == "__main__":
    main(sys.argv[1])
