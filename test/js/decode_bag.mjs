// Decode every message of an MCAP file the way Foxglove does: @mcap/core reads the file, each channel's
// ros2msg schema is parsed by @foxglove/rosmsg and its CDR decoded by @foxglove/rosmsg2-serialization.
//
//   usage: node decode_bag.mjs FILE.mcap
//
// Prints one JSON object: per topic its schema name, message count, the decoding errors (the first few)
// and the first message decoded (64-bit integers as numbers, byte and number arrays as arrays).
import { open } from 'node:fs/promises';

import { McapIndexedReader } from '@mcap/core';
import { FileHandleReadable } from '@mcap/nodejs';
import { parse } from '@foxglove/rosmsg';
import { MessageReader } from '@foxglove/rosmsg2-serialization';

function plain(value) {
  if (typeof value === 'bigint') return Number(value);
  if (ArrayBuffer.isView(value)) return Array.from(value, plain);
  if (Array.isArray(value)) return value.map(plain);
  if (value !== null && typeof value === 'object') {
    return Object.fromEntries(Object.entries(value).map(([k, v]) => [k, plain(v)]));
  }
  if (typeof value === 'number' && !Number.isFinite(value)) return String(value);  // JSON has no NaN
  return value;
}

const handle = await open(process.argv[2], 'r');
const reader = await McapIndexedReader.Initialize({ readable: new FileHandleReadable(handle) });
const decoders = new Map();
const topics = {};
for (const [id, channel] of reader.channelsById) {
  const schema = reader.schemasById.get(channel.schemaId);
  const entry = { schema: schema?.name ?? null, encoding: schema?.encoding ?? null, count: 0, errors: [],
                  first: null };
  topics[channel.topic] = entry;
  try {
    if (schema?.encoding !== 'ros2msg') throw new Error(`schema encoding ${schema?.encoding}`);
    const text = new TextDecoder().decode(schema.data);
    decoders.set(id, new MessageReader(parse(text, { ros2: true })));
  } catch (error) {
    entry.errors.push(`schema: ${error.message}`);
  }
}
for await (const message of reader.readMessages()) {
  const channel = reader.channelsById.get(message.channelId);
  const entry = topics[channel.topic];
  entry.count += 1;
  const decoder = decoders.get(message.channelId);
  if (decoder === undefined) continue;
  try {
    const decoded = decoder.readMessage(message.data);
    if (entry.first === null) entry.first = plain(decoded);
  } catch (error) {
    if (entry.errors.length < 3) entry.errors.push(`message at ${message.logTime}: ${error.message}`);
  }
}
await handle.close();
process.stdout.write(JSON.stringify({ topics }));
