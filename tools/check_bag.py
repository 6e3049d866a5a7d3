#!/usr/bin/env python3
"""Decode a ROS 2 MCAP bag with the reference Python tooling and print what it holds.

An independent check of the bags spectramap writes: the `mcap` reader and the
`mcap-ros2-support` CDR decoder (which parses our ros2msg schema texts) must read every message.
Prints per-topic counts, schema and encoding, and the first message's fields
(header stamp and frame_id, image size/encoding/step/data length, or camera_info K and D).

Usage:   pip install mcap mcap-ros2-support
         python3 tools/check_bag.py walk.mcap [more.mcap ...]
Exit code 0 if every message decoded, 1 otherwise.
"""

import sys
from collections import OrderedDict

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def describe(msg):
    """The first message's fields worth seeing, as a short dict."""
    out = OrderedDict()
    header = getattr(msg, "header", None)
    if header is not None:
        out["stamp"] = f"{header.stamp.sec}.{header.stamp.nanosec:09d}"
        out["frame_id"] = header.frame_id
    for field in ("height", "width", "encoding", "is_bigendian", "step", "distortion_model"):
        if hasattr(msg, field):
            out[field] = getattr(msg, field)
    if hasattr(msg, "data"):
        out["data_len"] = len(msg.data)
    for field in ("k", "d"):
        if hasattr(msg, field):
            out[field] = [round(float(x), 6) for x in getattr(msg, field)]
    if not out:
        out["type"] = type(msg).__name__
    return out


def check(path):
    counts = OrderedDict()
    first = {}
    failures = 0
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        if summary is not None and summary.statistics is not None:
            print(f"{path}: {summary.statistics.message_count} messages, profile "
                  f"{reader.get_header().profile!r}, {len(summary.chunk_indexes)} chunks "
                  f"({', '.join(sorted({c.compression or 'none' for c in summary.chunk_indexes}))})")
        try:
            for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
                key = channel.topic
                counts.setdefault(key, [0, schema.name if schema else "", schema.encoding if schema else "", channel.message_encoding])
                counts[key][0] += 1
                first.setdefault(key, decoded)
        except Exception as e:  # noqa: BLE001 - report any decoder failure
            print(f"  FAILED after {sum(c[0] for c in counts.values())} messages: {type(e).__name__}: {e}")
            failures += 1
    for topic, (n, schema, schema_enc, msg_enc) in counts.items():
        print(f"  {topic}: {n} x {schema} ({schema_enc}/{msg_enc})")
        print(f"    first: {dict(describe(first[topic]))}")
    return failures == 0 and bool(counts)


def main(argv):
    if len(argv) < 2:
        print(__doc__)
        return 2
    ok = all([check(p) for p in argv[1:]])
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
