// Decode topics of a wheelarm .mcap bag with Foxglove's own npm parsers
// (@mcap/core, @foxglove/rosmsg, @foxglove/rosmsg2-serialization), the way
// Foxglove decodes them. Prints one JSON line; on any failure one stderr line
// and a non-zero exit.
// Usage: node check.mjs BAG.mcap [TOPIC ...]   (default: /robot_markers /controller/state)
import { open } from "node:fs/promises";
import { McapIndexedReader } from "@mcap/core";
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";

const LINE_STRIP = 4; // visualization_msgs/Marker: the trail

function fail(msg) {
  process.stderr.write(`foxglove_npm_check: ${msg}\n`);
  process.exit(1);
}

async function main() {
  const [path, ...argTopics] = process.argv.slice(2);
  if (!path) fail("usage: node check.mjs BAG.mcap [TOPIC ...]");
  const topics = argTopics.length ? argTopics : ["/robot_markers", "/controller/state"];

  const fh = await open(path, "r");
  try {
    const { size } = await fh.stat();
    const readable = {
      size: async () => BigInt(size),
      read: async (offset, length) => {
        const buf = new Uint8Array(Number(length));
        const { bytesRead } = await fh.read(buf, 0, buf.length, Number(offset));
        if (bytesRead !== buf.length) throw new Error(`short read at ${offset}`);
        return buf;
      },
    };
    // The project's writer stores chunks uncompressed (compression ""); a compressed
    // chunk makes @mcap/core throw "Unsupported compression ...", reported below.
    const reader = await McapIndexedReader.Initialize({ readable });

    const out = { bag: path, topics: {} };
    const readers = new Map(); // channel id -> {topic, reader}
    for (const topic of topics) {
      const channels = [...reader.channelsById.values()].filter((c) => c.topic === topic);
      if (channels.length !== 1) fail(`${topic}: ${channels.length} channels in the bag (want 1)`);
      const ch = channels[0];
      if (ch.messageEncoding !== "cdr") fail(`${topic}: message encoding ${ch.messageEncoding}`);
      const schema = reader.schemasById.get(ch.schemaId);
      if (!schema) fail(`${topic}: no schema (id ${ch.schemaId})`);
      if (schema.encoding !== "ros2msg") fail(`${topic}: schema encoding ${schema.encoding}`);
      const definitions = parse(new TextDecoder().decode(schema.data), { ros2: true });
      readers.set(ch.id, { topic, reader: new MessageReader(definitions) });
      out.topics[topic] = { schema: schema.name, messages: 0 };
    }

    const ns = new Set();
    const frames = new Set();
    const lastTrail = {}; // ns -> point count of its trail in the last message with one
    for await (const rec of reader.readMessages({ topics, validateCrcs: true })) {
      const r = readers.get(rec.channelId);
      let msg;
      try {
        msg = r.reader.readMessage(rec.data);
      } catch (e) {
        fail(`${r.topic}: message at log time ${rec.logTime} does not decode: ${e.message}`);
      }
      const t = out.topics[r.topic];
      t.messages += 1;
      // The DDS writer pads each message to a multiple of 4 bytes with zeros; more
      // than that, or any non-zero byte, means the schema does not fit the data.
      const tail = rec.data.subarray(r.reader.lastReadByteLength());
      if (tail.length > 3 || tail.some((b) => b !== 0)) {
        fail(`${r.topic}: message at log time ${rec.logTime}: ${tail.length} bytes left after decoding`);
      }
      if (r.topic === "/robot_markers") {
        if (!Array.isArray(msg.markers)) fail(`/robot_markers: no markers array`);
        for (const m of msg.markers) {
          ns.add(m.ns);
          frames.add(m.header.frame_id);
          if (m.type === LINE_STRIP) lastTrail[m.ns] = m.points.length;
        }
      }
    }
    for (const [topic, t] of Object.entries(out.topics)) {
      if (t.messages === 0) fail(`${topic}: no messages`);
    }
    if (out.topics["/robot_markers"]) {
      Object.assign(out.topics["/robot_markers"], {
        namespaces: [...ns].sort(),
        frame_ids: [...frames].sort(),
        last_trail_points: lastTrail,
      });
    }
    process.stdout.write(JSON.stringify(out) + "\n");
  } finally {
    await fh.close();
  }
}

main().catch((e) => fail(String(e?.message ?? e).split("\n")[0]));
