"""Reads an `eval --record` replay with Python's mcap reader (issue 18): the schema names, the
transform tree's frame ids, and the base pose of the transforms against the simulator's state
message at the same time. Prints OK or raises."""
import json
import sys

from mcap.reader import make_reader

path, links_json = sys.argv[1], sys.argv[2]
links = json.loads(links_json)  # [[name, parent or null], ...]
schemas, tf, state, scene = set(), {}, {}, None
with open(path, "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages():
        schemas.add(schema.name)
        m = json.loads(message.data)
        if channel.topic == "/tf":
            tf.setdefault(message.log_time, {})[m["child_frame_id"]] = m
        elif channel.topic == "/locowm/state":
            state[message.log_time] = m
        elif channel.topic == "/scene":
            scene = m
assert {"foxglove.FrameTransform", "foxglove.SceneUpdate", "locowm.Go2wState"} <= schemas, schemas
t = sorted(tf)[len(tf) // 2]
frames = tf[t]
for name, parent in links:
    assert name in frames, (name, sorted(frames))
    assert frames[name]["parent_frame_id"] == (parent or "world"), (name, frames[name]["parent_frame_id"])
assert frames["payload"]["parent_frame_id"] == "world"
root = next(n for n, p in links if p is None)
pos = frames[root]["translation"]
want = state[t]["base"]["position"]
assert max(abs(pos[k] - w) for k, w in zip("xyz", want)) < 2e-6, (pos, want)
ids = {e["id"] for e in scene["entities"]}
assert "terrain" in ids and "payload" in ids and f"link/{root}" in ids, ids
print("OK", len(tf), "steps")
