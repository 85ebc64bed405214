// Foxglove's own WebSocket client library (@foxglove/ws-protocol, the protocol's reference
// TypeScript implementation, over the `ws` package) against `lidarnav … --foxglove`: connects
// with the printed URL, checks serverInfo and the advertised channels, subscribes to all,
// decodes what arrives for SECONDS and prints a JSON summary (per topic: messages, bytes,
// bytes/s). Exits 1 with "FAIL: …" when something is wrong.
// Usage: node foxglove_peer.cjs WS_URL SECONDS   (NODE_PATH = the install's node_modules)
"use strict";
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const WebSocket = require("ws");

const [url, secondsArg] = process.argv.slice(2);
const seconds = Number(secondsArg || "20");
const fail = (msg) => {
  console.log(`FAIL: ${msg}`);
  process.exit(1);
};
const want = {
  "/lidarnav/pose": "foxglove.PoseInFrame",
  "/tf": "foxglove.FrameTransform",
  "/lidarnav/plan": "foxglove.PosesInFrame",
  "/lidarnav/points": "foxglove.PointCloud",
  "/lidarnav/map": "foxglove.PointCloud",
};

const client = new FoxgloveClient({
  ws: new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]),
});
const topicOf = new Map(); // subscription id → topic
const stats = {}; // topic → { messages, bytes }
let serverInfo = null;
let firstPose = null;
let mapPoints = 0;
let started = null;
const decoder = new TextDecoder();

client.on("error", (e) => fail(`client error: ${e && e.message ? e.message : e}`));
client.on("close", (e) => {
  if (started === null || Date.now() - started < seconds * 1000) {
    fail(`the connection closed early (code ${e && e.code})`);
  }
});
client.on("serverInfo", (m) => {
  serverInfo = m;
});
client.on("status", (m) => fail(`status from the server: ${JSON.stringify(m)}`));
client.on("advertise", (channels) => {
  if (!serverInfo) fail("advertise before serverInfo");
  for (const [topic, schemaName] of Object.entries(want)) {
    const c = channels.find((x) => x.topic === topic);
    if (!c) fail(`no channel ${topic} in ${JSON.stringify(channels.map((x) => x.topic))}`);
    if (c.schemaName !== schemaName || c.encoding !== "json" || c.schemaEncoding !== "jsonschema") {
      fail(`${topic}: ${c.schemaName} ${c.encoding} ${c.schemaEncoding}`);
    }
    if (JSON.parse(c.schema).title !== schemaName) fail(`${topic}: schema title`);
  }
  for (const c of channels) {
    topicOf.set(client.subscribe(c.id), c.topic);
    stats[c.topic] = { messages: 0, bytes: 0 };
  }
  started = Date.now();
  setTimeout(finish, seconds * 1000);
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  const topic = topicOf.get(subscriptionId);
  if (!topic) fail(`a message for unknown subscription ${subscriptionId}`);
  const s = stats[topic];
  s.messages += 1;
  s.bytes += data.byteLength + 13; // the frame: opcode, subscription id, log time, payload
  const msg = JSON.parse(decoder.decode(data));
  const stamp = BigInt(msg.timestamp.sec) * 1000000000n + BigInt(msg.timestamp.nsec);
  if (stamp !== timestamp) fail(`${topic}: stamp ${stamp} ≠ log time ${timestamp}`);
  if (topic === "/lidarnav/pose" && !firstPose) firstPose = msg;
  if (topic === "/lidarnav/map") {
    mapPoints = Buffer.from(msg.data, "base64").length / msg.point_stride;
  }
});

function finish() {
  const p = firstPose && firstPose.pose;
  if (!p) fail("no pose received");
  const q = p.orientation;
  const n = q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w;
  if (firstPose.frame_id !== "map" || Math.abs(n - 1) > 1e-6 || !isFinite(p.position.x)) {
    fail(`implausible pose ${JSON.stringify(firstPose)}`);
  }
  for (const t of ["/lidarnav/pose", "/tf", "/lidarnav/points", "/lidarnav/map"]) {
    if (!stats[t] || stats[t].messages === 0) fail(`nothing on ${t}: ${JSON.stringify(stats)}`);
  }
  const dt = (Date.now() - started) / 1000;
  let total = 0;
  for (const s of Object.values(stats)) {
    s.bytes_per_s = Math.round(s.bytes / dt);
    total += s.bytes;
  }
  console.log(
    JSON.stringify({
      server: serverInfo.name,
      seconds: dt,
      first_pose: p.position,
      map_voxels_last: mapPoints,
      bytes_per_s: Math.round(total / dt),
      topics: stats,
    })
  );
  client.close();
  process.exit(0);
}
