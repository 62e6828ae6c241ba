"""Reads a vril episode with the `mcap` package and its protobuf decoder, as another
lab's tools would, and prints what it found as one JSON object: topics with message
counts, schema names, the metadata records, and the first decoded message of each
vril topic."""

import json
import sys

from google.protobuf.json_format import MessageToDict
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

path = sys.argv[1]
with open(path, "rb") as f:
    reader = make_reader(f, decoder_factories=[DecoderFactory()])
    summary = reader.get_summary()
    counts = {
        channel.topic: summary.statistics.channel_message_counts.get(cid, 0)
        for cid, channel in summary.channels.items()
    }
    schemas = {
        channel.topic: summary.schemas[channel.schema_id].name
        for channel in summary.channels.values()
    }
    metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    first = {}
    for schema, channel, message, decoded in reader.iter_decoded_messages():
        if channel.topic.startswith("/vril/") and channel.topic not in first:
            first[channel.topic] = MessageToDict(
                decoded, preserving_proto_field_name=True, always_print_fields_with_no_presence=True
            )
        if channel.topic == "/camera_hd/depth" and "hd_depth" not in first:
            first["hd_depth"] = {"encoding": decoded.encoding, "width": decoded.width,
                                 "height": decoded.height, "bytes": len(decoded.data)}
        if channel.topic == "/camera/depth" and "depth" not in first:
            first["depth"] = {"encoding": decoded.encoding, "width": decoded.width, "height": decoded.height,
                              "bytes": len(decoded.data)}
print(json.dumps({"counts": counts, "schemas": schemas, "metadata": metadata, "first": first}))
