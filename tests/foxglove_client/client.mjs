// A Foxglove WebSocket client built on Foxglove's own libraries, for the bridge tests:
// @foxglove/ws-protocol speaks the protocol, @foxglove/rosmsg parses the ros2msg schemas and
// @foxglove/rosmsg2-serialization decodes and encodes the CDR, as the Foxglove app does.
//
//   node client.mjs URL OUT.json [--act] [--stall]
//
// It subscribes to every channel advertised, decodes every message and, at the end (the
// server closes the connection), writes what it received to OUT.json. With --act, once the
// graph runs, it calls every service advertised and sets /flutter/str.beta to a good and then
// to a bad value. With --stall it subscribes, then stops reading the socket and stays
// connected until it is killed.
import fs from "node:fs";
import wsProtocol from "@foxglove/ws-protocol";
import rosmsg from "@foxglove/rosmsg";
import serialization from "@foxglove/rosmsg2-serialization";
import WebSocket from "ws";

// CommonJS packages: their exports come through the default import.
const { FoxgloveClient } = wsProtocol;
const { parse } = rosmsg;
const { MessageReader, MessageWriter } = serialization;

const [url, outPath, ...flags] = process.argv.slice(2);
const act = flags.includes("--act");
const stall = flags.includes("--stall");
const GOOD_BETA = 0.99;
const BAD_BETA = 2.0;
const PARAM = "/flutter/str.beta";

const out = { messages: {}, advertised: [], unadvertised: [], services: {}, params: {}, statuses: [], times: 0, errors: [] };
const readers = new Map();
const services = new Map();
let acted = false;
let stalling = false;

// ws.pause(), not its socket's: ws resumes the socket whenever its parser drains. A socket
// that is not read keeps no event loop alive, so node would exit (code 0, a few seconds on)
// and the connection with it: the timer keeps the client there, not reading.
function stopReading() {
  ws.pause();
  setInterval(() => {}, 60_000);
}

function plain(value) {
  if (typeof value === "bigint") return Number(value);
  if (ArrayBuffer.isView(value)) return Array.from(value, plain);
  if (Array.isArray(value)) return value.map(plain);
  if (value && typeof value === "object") {
    return Object.fromEntries(Object.entries(value).map(([k, v]) => [k, plain(v)]));
  }
  return value;
}

function write() {
  fs.writeFileSync(outPath, JSON.stringify(out));
}

// The Foxglove SDK's server speaks the v1 protocol under the name foxglove.sdk.v1 (the same
// messages as foxglove.websocket.v1; ws-protocol lets the socket choose the name).
const ws = new WebSocket(url, ["foxglove.sdk.v1"]);
const client = new FoxgloveClient({ ws });

client.on("error", (error) => out.errors.push(String(error)));
client.on("advertise", (channels) => {
  for (const channel of channels) {
    out.advertised.push({ topic: channel.topic, encoding: channel.encoding, schemaName: channel.schemaName, schemaEncoding: channel.schemaEncoding, schema: channel.schema });
    readers.set(channel.id, { topic: channel.topic, reader: new MessageReader(parse(channel.schema, { ros2: true })) });
    out.messages[channel.topic] ??= [];
    client.subscribe(channel.id);
  }
  if (stall && !stalling) {
    stalling = true;
    setTimeout(stopReading, 200);
  }
});
client.on("unadvertise", (ids) => {
  for (const id of ids) out.unadvertised.push(readers.get(id)?.topic ?? id);
});
client.on("message", ({ subscriptionId, data }) => {
  // Subscription ids are given in channel order here: map back through the subscribe call.
  const entry = subscriptions.get(subscriptionId);
  const message = entry.reader.readMessage(new Uint8Array(data.buffer, data.byteOffset, data.byteLength));
  out.messages[entry.topic].push(plain(message));
  if (act && !acted && entry.topic === "/flutter/str_state") {
    acted = true;
    steer();
  }
});
client.on("time", () => { out.times += 1; });
client.on("status", (status) => out.statuses.push(status));
client.on("advertiseServices", (list) => {
  for (const service of list) {
    const schema = (s) => parse(s.schema, { ros2: true });
    services.set(service.id, {
      name: service.name,
      writer: new MessageWriter(schema(service.request)),
      reader: new MessageReader(schema(service.response)),
    });
  }
});
client.on("serviceCallResponse", ({ serviceId, callId, data }) => {
  const service = services.get(serviceId);
  out.services[service.name] = { callId, response: plain(service.reader.readMessage(new Uint8Array(data.buffer, data.byteOffset, data.byteLength))) };
});
client.on("serviceCallFailure", (failure) => out.errors.push(`service call failed: ${failure.message}`));
client.on("parameterValues", ({ parameters, id }) => {
  out.params[id ?? "unsolicited"] = parameters;
});
client.on("close", () => {
  write();
  process.exit(0);
});

// FoxgloveClient.subscribe returns the subscription id: keep which channel it is for.
const subscriptions = new Map();
const subscribe = client.subscribe.bind(client);
client.subscribe = (channelId) => {
  const id = subscribe(channelId);
  subscriptions.set(id, readers.get(channelId));
  return id;
};

const REQUESTS = {
  "/flutter/release_stores": { reason: "foxglove client test" },
  "/flutter/set_controller_mode": { mode: 2, effective_sample: 0n },
};

const view = (bytes) => new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);

function steer() {
  let callId = 1;
  for (const [id, service] of services) {
    const request = REQUESTS[service.name];
    if (!request) continue;
    client.sendServiceCallRequest({ serviceId: id, callId: callId++, encoding: "cdr", data: view(service.writer.writeMessage(request)) });
  }
  client.setParameters([{ name: PARAM, value: GOOD_BETA }], "good");
  setTimeout(() => {
    client.setParameters([{ name: PARAM, value: BAD_BETA }], "bad");
    setTimeout(() => client.getParameters([PARAM], "after"), 300);
  }, 300);
}
