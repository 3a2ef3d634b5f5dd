// Foxglove WebSocket clients (@foxglove/ws-protocol) that come and go, for the bridge's churn
// test:
//
//   node churn.mjs URL TOPIC PERIOD_MS SEEN
//
// Every PERIOD_MS it opens a fresh connection and client, which subscribes to every channel
// advertised. Once that client has received SEEN messages of TOPIC (or after 5 s) it leaves:
// every other one tears its socket down with no close frame, as a killed viewer's does
// ("terminate"), the others close the WebSocket cleanly ("close"). One process does all the
// cycles, so that starting node on a loaded machine does not set their pace. It prints one
// JSON line per event on stdout: {"event":"left","cycle":K,"how":H,"seen":N,"t_ns":T} (T:
// CLOCK_MONOTONIC, as libuv's hrtime on Linux) and, for a clean close, {"event":"closed",
// "cycle":K,"code":C,"clean":B} once the connection has ended. It runs until killed.
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;
const [url, topic, periodMs, seenArg] = process.argv.slice(2);
const SEEN = Number(seenArg);
const GIVE_UP_MS = 5000;
const say = (event) => process.stdout.write(`${JSON.stringify(event)}\n`);
let cycles = 0;

function cycle() {
  const k = cycles++;
  const how = k % 2 ? "terminate" : "close";
  const ws = new WebSocket(url, ["foxglove.sdk.v1"]);
  const client = new FoxgloveClient({ ws });
  const watched = new Set(); // subscription ids of TOPIC
  let seen = 0;
  let gone = false;
  const leave = () => {
    if (gone) return;
    gone = true;
    clearTimeout(timer);
    say({ event: "left", cycle: k, how, seen, t_ns: String(process.hrtime.bigint()) });
    if (how === "terminate") ws.terminate();
    else client.close();
  };
  const timer = setTimeout(leave, GIVE_UP_MS);
  client.on("error", () => {}); // a torn-down socket's errors are expected
  client.on("advertise", (channels) => {
    for (const channel of channels) {
      const id = client.subscribe(channel.id);
      if (channel.topic === topic) watched.add(id);
    }
  });
  client.on("message", ({ subscriptionId }) => {
    if (watched.has(subscriptionId) && ++seen >= SEEN) leave();
  });
  client.on("close", (event) => {
    if (how === "close" && gone) say({ event: "closed", cycle: k, code: event.code, clean: event.wasClean });
  });
}

setInterval(cycle, Number(periodMs));
cycle();
