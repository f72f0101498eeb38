// web.foxglove: @foxglove/ws-protocol's own client (npm) against frametree-web and a real
// frametree-server. It subscribes to /tf, decodes foxglove.FrameTransforms, and checks that it
// gets every edge of docs/examples/tree.yaml and then every change made with the CLI, one
// message per revision holding the changed edges only, each equal to `frametree lookup --json`
// of its parent/child pair to 1e-9, stamped with the sample's stamp.
'use strict';
const h = require('./harness');
const { FoxgloveClient } = h.requireOrSkip('@foxglove/ws-protocol');
const WebSocket = h.requireOrSkip('ws');

// A subscriber of /tf: `edges` holds the newest transform per child, `messages` every message.
function subscribe(port) {
  const ws = new WebSocket(`ws://127.0.0.1:${port}/`, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
  const client = new FoxgloveClient({ ws });
  const sub = { client, edges: new Map(), messages: [], channels: [], serverInfo: null };
  client.on('serverInfo', (info) => { sub.serverInfo = info; });
  client.on('advertise', (channels) => {
    sub.channels.push(...channels);
    const tf = channels.find((c) => c.topic === '/tf');
    if (tf) sub.subscription = client.subscribe(tf.id);
  });
  client.on('message', ({ subscriptionId, timestamp, data }) => {
    if (subscriptionId !== sub.subscription) throw new Error(`message for subscription ${subscriptionId}`);
    const text = new TextDecoder().decode(new Uint8Array(data.buffer, data.byteOffset, data.byteLength));
    const msg = JSON.parse(text);
    sub.messages.push({ timestamp, msg });
    for (const t of msg.transforms) sub.edges.set(t.child_frame_id, t);
  });
  client.on('error', (e) => { sub.error = e; });
  return sub;
}

// The edge parent -> child as decoded equals X_parent_child from the CLI.
function checkEdge(server, t) {
  const x = h.lookupJson(server, t.parent_frame_id, t.child_frame_id);
  const what = `X_${t.parent_frame_id}_${t.child_frame_id}`;
  h.near(t.translation.x, x.translation[0], `${what} translation.x`);
  h.near(t.translation.y, x.translation[1], `${what} translation.y`);
  h.near(t.translation.z, x.translation[2], `${what} translation.z`);
  for (const k of ['w', 'x', 'y', 'z']) h.near(t.rotation[k], x.quaternion[k], `${what} rotation.${k}`);
}

function stampNs(t) { return BigInt(t.timestamp.sec) * 1000000000n + BigInt(t.timestamp.nsec); }

h.run(async () => {
  const server = await h.startServer();
  h.cli(server.address, 'load', h.TREE_YAML);
  const gateway = await h.startGateway(server.address);

  // A handshake without the subprotocol is refused.
  await new Promise((resolve, reject) => {
    const plain = new WebSocket(`ws://127.0.0.1:${gateway.foxglovePort}/`);
    plain.on('open', () => reject(new Error('a handshake without foxglove.websocket.v1 was accepted')));
    plain.on('unexpected-response', (_req, res) => {
      if (res.statusCode !== 400) reject(new Error(`status ${res.statusCode}`)); else resolve();
    });
    plain.on('error', () => {});
  });
  // A page of another site (its Origin) is refused (403); a loopback one is not.
  const handshake = (origin) => new Promise((resolve) => {
    const ws = new WebSocket(`ws://127.0.0.1:${gateway.foxglovePort}/`, ['foxglove.websocket.v1'], { origin });
    ws.on('open', () => { ws.close(); resolve(101); });
    ws.on('unexpected-response', (_req, res) => resolve(res.statusCode));
    ws.on('error', () => {});
  });
  for (const [origin, want] of [['http://evil.example', 403], ['http://127.0.0.1.evil.example:8080', 403],
    ['http://localhost:8080', 101], ['http://127.0.0.1:9', 101]]) {
    const got = await handshake(origin);
    if (got !== want) throw new Error(`Origin ${origin}: ${got}, expected ${want}`);
  }

  // Bad client messages: one status per message (its first problem), 64 subscriptions at most.
  await new Promise((resolve, reject) => {
    const ws = new WebSocket(`ws://127.0.0.1:${gateway.foxglovePort}/`, ['foxglove.websocket.v1']);
    const statuses = [];
    ws.on('open', () => {
      ws.send(JSON.stringify({ op: 'subscribe' }));
      ws.send(JSON.stringify({ op: 'subscribe', subscriptions: [{ id: 2 ** 32, channelId: 1 }, { id: 1, channelId: 9 }] }));
      ws.send(JSON.stringify({ op: 'subscribe', subscriptions: Array.from({ length: 70 }, (_, i) => ({ id: i, channelId: 1 })) }));
    });
    ws.on('message', (data, binary) => {
      if (binary) return;
      const m = JSON.parse(data.toString());
      if (m.op !== 'status') return;
      statuses.push(m);
      if (statuses.length < 3) return;
      setTimeout(() => {
        ws.close();
        const want = [/"subscriptions" must be an array/, /id \(uint32\)/, /at most 64 subscriptions/];
        if (statuses.length !== 3 || !want.every((re, i) => re.test(statuses[i].message) && statuses[i].level === 2)) {
          reject(new Error(`statuses ${JSON.stringify(statuses)}`));
        } else resolve();
      }, 300);
    });
    ws.on('error', reject);
  });

  const sub = subscribe(gateway.foxglovePort);
  // The whole tree first: every non-root frame of tree.yaml.
  const edgesOfTree = ['base_link', 'lidar', 'camera', 'gripper'];
  await h.until(() => edgesOfTree.every((c) => sub.edges.has(c)), 'the tree\'s edges on /tf');
  const tf = sub.channels.find((c) => c.topic === '/tf');
  if (tf.schemaName !== 'foxglove.FrameTransforms' || tf.encoding !== 'json') {
    throw new Error(`advertised ${JSON.stringify(tf)}`);
  }
  const schema = JSON.parse(tf.schema);
  if (!schema.properties.transforms.items.properties.rotation.properties.w) throw new Error('schema without rotation.w');
  if (sub.serverInfo.name !== 'frametree-web') throw new Error(`serverInfo ${JSON.stringify(sub.serverInfo)}`);
  if (sub.messages.length !== 1) throw new Error(`${sub.messages.length} messages for the first tree, not 1`);
  if (sub.edges.has('world')) throw new Error('a root got an edge');
  for (const c of edgesOfTree) checkEdge(server.address, sub.edges.get(c));
  // The dynamic frame carries its newest sample's stamp (2026-01-01T00:00:01Z).
  if (stampNs(sub.edges.get('gripper')) !== 1767225601000000000n) {
    throw new Error(`gripper stamped ${stampNs(sub.edges.get('gripper'))}`);
  }

  // Every later change: one message per revision, with the changed edges only.
  const changes = [
    { args: ['put', 'base_link', '--parent=world', '--translation=3,-1.5,0.25', '--rpy=0.1,-0.2,2.5', '--static'], changed: ['base_link'] },
    { args: ['put', 'gripper', '--parent=base_link', '--translation=0.9,0.1,0.3', '--rpy=0,0.3,0.7', '--stamp=2026-01-01T00:00:02.25Z'], changed: ['gripper'], stamp: 1767225602250000000n },
    { args: ['put', 'tool', '--parent=gripper', '--translation=0,0,0.12', '--quaternion=0.5,0.5,0.5,0.5', '--static'], changed: ['tool'] },
    { args: ['put', 'camera', '--parent=lidar', '--translation=0.05,0,0.1', '--static'], changed: ['camera'] },
    // The load writes every frame again; gripper's older samples do not change its newest one
    // (02.25 stays newest), so its edge is not sent again.
    { args: ['load', h.TREE_YAML], changed: ['base_link', 'lidar', 'camera'] },
  ];
  for (const change of changes) {
    const before = sub.messages.length;
    h.cli(server.address, ...change.args);
    await h.until(() => sub.messages.length > before, `a message after ${change.args.join(' ')}`, 5000);
    await h.sleep(200);  // no second message for the same revision
    if (sub.messages.length !== before + 1) {
      throw new Error(`${sub.messages.length - before} messages after ${change.args.join(' ')}`);
    }
    const { msg, timestamp } = sub.messages[before];
    const got = msg.transforms.map((t) => t.child_frame_id).sort();
    const want = change.changed.slice().sort();
    if (JSON.stringify(got) !== JSON.stringify(want)) throw new Error(`changed ${got}, expected ${want}`);
    for (const t of msg.transforms) checkEdge(server.address, t);
    if (change.stamp !== undefined && stampNs(msg.transforms[0]) !== change.stamp) {
      throw new Error(`stamp ${stampNs(msg.transforms[0])}, expected ${change.stamp}`);
    }
    if (typeof timestamp !== 'bigint' || timestamp <= 0n) throw new Error(`log time ${timestamp}`);
  }
  // Every edge held by the subscriber is the server's.
  for (const t of sub.edges.values()) checkEdge(server.address, t);

  // A late subscriber gets the current tree (tool included) in its first message.
  const late = subscribe(gateway.foxglovePort);
  await h.until(() => late.messages.length === 1, 'the late subscriber\'s first message');
  const lateChildren = late.messages[0].msg.transforms.map((t) => t.child_frame_id).sort();
  if (JSON.stringify(lateChildren) !== JSON.stringify([...edgesOfTree, 'tool'].sort())) {
    throw new Error(`late subscriber got ${lateChildren}`);
  }
  for (const t of late.messages[0].msg.transforms) checkEdge(server.address, t);

  // Unsubscribe: no more messages on that subscription.
  late.client.unsubscribe(late.subscription);
  await h.sleep(100);
  const lateCount = late.messages.length;
  h.cli(server.address, 'put', 'lidar', '--parent=base_link', '--translation=0.25,0,0.4', '--static');
  await h.until(() => sub.edges.get('lidar').translation.x === 0.25, 'lidar moved');
  checkEdge(server.address, sub.edges.get('lidar'));
  await h.sleep(200);
  if (late.messages.length !== lateCount) throw new Error('a message after unsubscribe');

  sub.client.close();
  late.client.close();
  const exit = await gateway.stop();
  if (exit.code !== 0) throw new Error(`frametree-web exited ${JSON.stringify(exit)} on SIGTERM`);
  await server.stop();
});
