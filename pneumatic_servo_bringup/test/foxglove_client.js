// An independent client of the run's Foxglove WebSocket server, for test_foxglove_client.py.
//
//   node --experimental-websocket foxglove_client.js ws://127.0.0.1:PORT SECONDS
//
// Foxglove's own protocol client (@foxglove/ws-protocol) with Foxglove's own ros2msg parser
// and CDR reader (@foxglove/rosmsg, @foxglove/rosmsg2-serialization): what the Foxglove app
// uses. It subscribes to every channel, decodes each message with the schema the server
// advertised, lists the parameters, sets a valid gain (then waits for controller_state's
// gains_hash to change), sets one that violates Theorem 1 (expects a refusal: a status
// message and the old value back), calls ~/reset_estimates, counts for SECONDS of wall time
// and prints one JSON object with what it saw.

const { FoxgloveClient } = require("@foxglove/ws-protocol");
const { parse } = require("@foxglove/rosmsg");
const { MessageReader } = require("@foxglove/rosmsg2-serialization");

const [url, secondsText] = process.argv.slice(2);
const seconds = Number(secondsText || "3");
const C1 = "/absmc_controller.gains.c1";
const C3 = "/absmc_controller.gains.c3";

const out = {
  subprotocol: null, channels: {}, counts: {}, decode_errors: 0, first_measurement: null,
  measurement_in_window: 0, time_messages: 0, parameters: 0, c1_before: null,
  c1_after_valid: null, hash_before: null, hash_after: null, c3_before: null,
  c3_after_invalid: null, statuses: [], services: [], reset_estimates: null, errors: [],
};
const readers = new Map(); // subscription id -> {topic, reader}
let latestHash = null;
let step = "list";

const ws = new WebSocket(url, ["foxglove.sdk.v1"]);
const client = new FoxgloveClient({ ws });
const finish = () => {
  out.subprotocol = ws.protocol;
  process.stdout.write(JSON.stringify(out) + "\n");
  client.close();
  process.exit(0);
};
setTimeout(finish, (seconds + 12) * 1000); // never hang the test

client.on("error", (e) => out.errors.push(String(e && e.message ? e.message : e)));
client.on("open", () => client.getParameters([], "list"));
client.on("advertise", (channels) => {
  for (const ch of channels) {
    out.channels[ch.topic] = { encoding: ch.encoding, schemaName: ch.schemaName,
      schemaEncoding: ch.schemaEncoding, schemaBytes: ch.schema.length };
    const reader = new MessageReader(parse(ch.schema, { ros2: true }));
    readers.set(client.subscribe(ch.id), { topic: ch.topic, reader });
  }
});
client.on("advertiseServices", (services) => {
  for (const s of services) {
    out.services.push(s.name);
    if (s.name === "/absmc_controller/reset_estimates") {
      // std_srvs/Trigger_Request: CDR little-endian header, then its one placeholder byte.
      client.sendServiceCallRequest({ serviceId: s.id, callId: 1, encoding: "cdr",
        data: new DataView(new Uint8Array([0, 1, 0, 0, 0]).buffer) });
    }
  }
});
client.on("serviceCallResponse", (r) => {
  const reader = new MessageReader(parse("bool success\nstring message", { ros2: true }));
  const bytes = new Uint8Array(r.data.buffer, r.data.byteOffset, r.data.byteLength);
  out.reset_estimates = reader.readMessage(bytes);
});
client.on("serviceCallFailure", (f) => out.errors.push(`service: ${f.message}`));
client.on("time", () => { out.time_messages += 1; });
client.on("status", (s) => out.statuses.push(s.message));
client.on("message", (m) => {
  const sub = readers.get(m.subscriptionId);
  if (!sub) return;
  let msg;
  try {
    msg = sub.reader.readMessage(new Uint8Array(m.data.buffer, m.data.byteOffset,
                                                m.data.byteLength));
  } catch (e) {
    out.decode_errors += 1;
    return;
  }
  out.counts[sub.topic] = (out.counts[sub.topic] || 0) + 1;
  if (sub.topic.endsWith("/measurement")) {
    if (out.first_measurement === null) {
      out.first_measurement = { position: msg.position, sequence: Number(msg.sequence) };
      out.window_start = Date.now();
      const tryFinish = () => (step === "done" ? finish() : setTimeout(tryFinish, 50));
      setTimeout(tryFinish, seconds * 1000);
    }
    if (Date.now() - out.window_start <= seconds * 1000) out.measurement_in_window += 1;
  }
  if (sub.topic.endsWith("/controller_state")) {
    latestHash = msg.gains_hash;
    if (step === "wait_hash" && latestHash !== out.hash_before) {
      out.hash_after = latestHash;
      step = "invalid";
      client.setParameters([{ name: C3, value: 0.001, type: "float64" }], "invalid");
    }
  }
});
const valueOf = (params, name) => {
  const p = params.find((q) => q.name === name);
  return p === undefined ? null : p.value;
};
client.on("parameterValues", (event) => {
  if (event.id === "list") {
    out.parameters = event.parameters.length;
    out.c1_before = valueOf(event.parameters, C1);
    out.c3_before = valueOf(event.parameters, C3);
    const waitHash = () => {
      if (latestHash === null) { setTimeout(waitHash, 20); return; }
      out.hash_before = latestHash;
      step = "valid";
      client.setParameters([{ name: C1, value: out.c1_before - 10, type: "float64" }],
        "valid");
    };
    waitHash();
  } else if (event.id === "valid") {
    out.c1_after_valid = valueOf(event.parameters, C1);
    step = "wait_hash";
  } else if (event.id === "invalid") {
    out.c3_after_invalid = valueOf(event.parameters, C3);
    step = "done";
  }
});
