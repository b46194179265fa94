"""Independent reader check of a KINO-RT recording, with the PyPI `mcap` package (no code from this project).

Decodes every message: JSON channels with json.loads, protobuf channels (the packed bus messages and the
Foxglove SDK's well-known types) through the file's own FileDescriptorSet (google.protobuf), and the packed bus bytes with the Python struct format the channel
metadata declares. Cross-checks each packed message against the JSON message of the same topic and
sequence number. Prints one JSON object with the counts and checks.

usage: mcap_check.py FILE
"""
import json
import struct
import sys

from mcap.reader import make_reader
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory


def proto_class(schema):
    fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    pool = descriptor_pool.DescriptorPool()
    files = {f.name: f for f in fds.file}
    added = set()

    def add(f):  # dependencies first (a set need not list them in that order)
        if f.name in added:
            return
        for d in f.dependency:
            if d in files:
                add(files[d])
        pool.Add(f)
        added.add(f.name)

    for f in fds.file:
        add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


def f32(x):
    return struct.unpack("<f", struct.pack("<f", x))[0]


def main(path):
    counts = {}
    schemas = {}
    classes = {}
    packed = {}   # (topic, seq) -> tuple of unpacked values
    js = {}       # (topic, seq) -> decoded JSON
    errors = []
    q_sum = 0.0
    decoded = {}  # Foxglove channels: topic -> messages decoded under their own schema
    tf_last = None
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for schema, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            schemas[channel.topic] = [schema.name if schema else "", schema.encoding if schema else "",
                                      channel.message_encoding]
            if channel.message_encoding == "json":
                v = json.loads(message.data)
                topic = channel.metadata.get("kino.topic")
                if topic:
                    js[(topic, v["header"]["seq"])] = v
            elif channel.message_encoding == "protobuf" and "kino.struct_format" not in channel.metadata:
                # A Foxglove well-known type (the SDK's schema): decoded through the file's descriptor set.
                cls = classes.get(schema.id)
                if cls is None:
                    cls = classes[schema.id] = proto_class(schema)
                m = cls.FromString(message.data)
                decoded[channel.topic] = decoded.get(channel.topic, 0) + 1
                if schema.name == "foxglove.FrameTransforms":
                    t = m.transforms[0]
                    tf_last = {"parent": t.parent_frame_id, "child": t.child_frame_id,
                               "z": t.translation.z, "stamp_ns": t.timestamp.seconds * 10**9 + t.timestamp.nanos,
                               "log_time": message.log_time, "count": len(m.transforms)}
                elif schema.name == "foxglove.RawImage" and len(m.data) != m.step * m.height:
                    errors.append(f"{channel.topic}: image of {len(m.data)} bytes, step*height {m.step * m.height}")
            elif channel.message_encoding == "protobuf":
                cls = classes.get(schema.id)
                if cls is None:
                    cls = classes[schema.id] = proto_class(schema)
                data = cls.FromString(message.data).data
                fmt = channel.metadata["kino.struct_format"]
                if struct.calcsize(fmt) != len(data):
                    errors.append(f"{channel.topic}: {len(data)} bytes, format needs {struct.calcsize(fmt)}")
                    continue
                vals = struct.unpack(fmt, data)
                topic = channel.metadata["kino.topic"]
                # Every packed message starts with the header: seq, stamp_ns, source, reserved.
                if vals[0] != message.sequence and vals[0] < 2**32:
                    errors.append(f"{channel.topic}: header seq {vals[0]} != mcap sequence {message.sequence}")
                if vals[1] != message.log_time and vals[1] != 0:
                    errors.append(f"{channel.topic}: header stamp {vals[1]} != log time {message.log_time}")
                packed[(topic, vals[0])] = vals
            else:
                errors.append(f"{channel.topic}: unexpected encoding {channel.message_encoding}")
    checked = 0
    for (topic, seq), vals in packed.items():
        v = js.get((topic, seq))
        if v is None:
            errors.append(f"{topic} seq {seq}: packed message without its JSON twin")
            continue
        if v["header"]["stamp_ns"] != vals[1] or v["header"]["source"] != vals[2]:
            errors.append(f"{topic} seq {seq}: header differs between JSON and packed")
        if topic == "robot_state":
            # Layout: header(4) tick applied base_lin_vel(3) base_ang_vel(3) imu_quat(4) gravity(3) accel(3) q(29)
            q = vals[4 + 2 + 3 + 3 + 4 + 3 + 3:][:29]
            for i in range(29):
                if v["q"][i] is None or f32(v["q"][i]) != q[i]:
                    errors.append(f"robot_state seq {seq}: q[{i}] JSON {v['q'][i]} packed {q[i]}")
                    break
            q_sum += sum(q)
        checked += 1
    out = {
        "counts": counts,
        "schemas": schemas,
        "packed_checked": checked,
        "foxglove_decoded": decoded,
        "tf_last": tf_last,
        "q_sum": q_sum,
        "has_summary": summary is not None,
        "summary_counts": {summary.channels[c].topic: n
                           for c, n in summary.statistics.channel_message_counts.items()} if summary else None,
        "errors": errors[:20],
        "error_count": len(errors),
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1])
