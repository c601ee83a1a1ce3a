"""Reads an MCAP file with the `mcap` package (an independent reader) and prints, as JSON,
each channel's message count and schema, the time span, and whether every message
decodes as JSON. Used by `clients/tests/cli.rs`; by hand: python3 read_mcap.py FILE"""

import json
import sys

from mcap.reader import make_reader


def main(path):
    channels, schemas, bad = {}, {}, 0
    first, last = None, None
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            channels[channel.topic] = channels.get(channel.topic, 0) + 1
            schemas[channel.topic] = schema.name if schema else None
            first = message.log_time if first is None else min(first, message.log_time)
            last = message.log_time if last is None else max(last, message.log_time)
            try:
                json.loads(message.data)
            except ValueError:
                bad += 1
        summary = reader.get_summary()
    print(json.dumps({"channels": channels, "schemas": schemas, "first_ns": first, "last_ns": last,
                      "not_json": bad, "has_summary": summary is not None}))


if __name__ == "__main__":
    main(sys.argv[1])
