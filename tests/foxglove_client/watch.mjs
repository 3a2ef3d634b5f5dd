// A Foxglove WebSocket client (@foxglove/ws-protocol) that reports the server's channels as
// they come and go, for the bridge's discovery test:
//
//   node watch.mjs URL
//
// It subscribes to every channel advertised and prints one JSON line per event on stdout:
// {"event":"advertise","topic":T}, {"event":"unadvertise","topic":T} and, for every message,
// {"event":"message","topic":T,"count":N}. It exits when the server closes the connection.
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;
const [url] = process.argv.slice(2);

const topics = new Map(); // channel id -> topic
const bySubscription = new Map(); // subscription id -> topic
const counts = new Map(); // topic -> messages received
const say = (event) => process.stdout.write(`${JSON.stringify(event)}\n`);

// The Foxglove SDK's server names the v1 protocol foxglove.sdk.v1 (see client.mjs).
const ws = new WebSocket(url, ["foxglove.sdk.v1"]);
const client = new FoxgloveClient({ ws });

client.on("open", () => say({ event: "open" }));
client.on("error", (error) => say({ event: "error", message: String(error) }));
client.on("advertise", (channels) => {
  for (const channel of channels) {
    topics.set(channel.id, channel.topic);
    say({ event: "advertise", topic: channel.topic });
    bySubscription.set(client.subscribe(channel.id), channel.topic);
  }
});
client.on("unadvertise", (ids) => {
  for (const id of ids) {
    say({ event: "unadvertise", topic: topics.get(id) ?? String(id) });
    topics.delete(id);
  }
});
client.on("message", ({ subscriptionId }) => {
  const topic = bySubscription.get(subscriptionId);
  const count = (counts.get(topic) ?? 0) + 1;
  counts.set(topic, count);
  say({ event: "message", topic, count });
});
client.on("close", () => process.exit(0));
