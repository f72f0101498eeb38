// web.http_api: the page's HTTP API of frametree-web (docs/web.md) against a real server:
// the page's files, /api/tree, /api/poses, /api/lookup (equal to `frametree lookup --json`
// to 1e-9, now and at a time), /api/events and /api/watch (event streams), the errors, and
// the refusal of a non-loopback listen address without --allow_remote.
'use strict';
const http = require('node:http');
const { spawnSync } = require('node:child_process');
const path = require('node:path');
const h = require('./harness');

function get(port, p) {
  return new Promise((resolve, reject) => {
    http.get({ host: '127.0.0.1', port, path: p }, (res) => {
      let body = '';
      res.setEncoding('utf8');
      res.on('data', (c) => { body += c; });
      res.on('end', () => resolve({ status: res.statusCode, type: res.headers['content-type'], body }));
    }).on('error', reject);
  });
}
async function getJson(port, p) {
  const r = await get(port, p);
  return { status: r.status, json: JSON.parse(r.body) };
}

// Reads events of an event stream until `enough(events)` (a number: that many), then closes it.
// The promise's `first` resolves when the first event came (the stream is subscribed).
function events(port, p, enough, timeoutMs = 5000) {
  const done = typeof enough === 'number' ? (got) => got.length >= enough : enough;
  let firstCame, notStream;
  const first = new Promise((r, j) => { firstCame = r; notStream = j; });
  first.catch(() => {});
  const all = new Promise((resolve, reject) => {
    const got = [];
    const req = http.get({ host: '127.0.0.1', port, path: p }, (res) => {
      if (!/text\/event-stream/.test(res.headers['content-type'])) {
        const e = new Error(`${p}: HTTP ${res.statusCode}, type ${res.headers['content-type']}`);
        notStream(e);
        reject(e);
      }
      let buf = '';
      res.setEncoding('utf8');
      res.on('data', (c) => {
        buf += c;
        let i;
        while ((i = buf.indexOf('\n\n')) >= 0) {
          const block = buf.slice(0, i);
          buf = buf.slice(i + 2);
          const data = block.split('\n').filter((l) => l.startsWith('data: ')).map((l) => l.slice(6)).join('');
          if (data) { got.push(JSON.parse(data)); firstCame(); }
          if (done(got)) { req.destroy(); resolve(got); return; }
        }
      });
    });
    req.on('error', () => {});
    setTimeout(() => { req.destroy(); reject(new Error(`not enough events from ${p}: ${JSON.stringify(got)}`)); }, timeoutMs);
  });
  all.first = first;
  return all;
}

// frametree-web with `args` and a --server nobody listens on, run to its exit (bounded).
function runGateway(args) {
  return spawnSync(path.join(h.BUILD, 'frametree-web'), ['--server=127.0.0.1:1', ...args],
    { encoding: 'utf8', timeout: 20000, killSignal: 'SIGKILL' });
}

function checkReadout(v, x, what) {
  for (let i = 0; i < 3; ++i) h.near(v.translation[i], x.translation[i], `${what} translation[${i}]`);
  for (const k of ['w', 'x', 'y', 'z']) h.near(v.quaternion[k], x.quaternion[k], `${what} quaternion.${k}`);
  for (let i = 0; i < 3; ++i) h.near(v.rpy[i], x.rpy[i], `${what} rpy[${i}]`);
}

h.run(async () => {
  // Bad flags exit 2 (usage) with a message: a listen address other than loopback without
  // --allow_remote, one that is not an IP address, a --web_root that is not a directory.
  for (const [args, re] of [
    [['--http_listen=0.0.0.0:0'], /--allow_remote/],
    [['--http_listen=127.0.0.1.example.com:0'], /--http_listen: '127\.0\.0\.1\.example\.com' is not an IP address/],
    [['--http_listen=127.0.0.1:0', '--foxglove_listen=localhost:0'], /--foxglove_listen: 'localhost' is not an IP address/],
    [['--http_listen=[::2]:0'], /--allow_remote/],
    [['--http_listen=127.0.0.1:0', '--foxglove_listen=127.0.0.1:0', '--web_root=/nonexistent/page'], /--web_root: '\/nonexistent\/page' is not a directory/],
  ]) {
    const r = runGateway(args);
    if (r.status !== 2 || !re.test(r.stderr)) throw new Error(`${args.join(' ')}: exit ${r.status ?? r.signal}: ${r.stderr}`);
  }

  const server = await h.startServer();
  h.cli(server.address, 'load', h.TREE_YAML);
  const gw = await h.startGateway(server.address);
  const port = gw.httpPort;

  const index = await get(port, '/');
  if (index.status !== 200 || !/<script src="app.js">/.test(index.body)) throw new Error(`/: ${index.status}`);
  const app = await get(port, '/app.js');
  if (app.status !== 200 || app.body.length < 10000) throw new Error(`/app.js: ${app.status}, ${app.body.length} bytes`);

  const tree = await h.until(async () => { const t = await getJson(port, '/api/tree'); return t.status === 200 && t.json.frames.length === 5 && t; }, '/api/tree');
  const names = tree.json.frames.map((f) => f.name);
  if (names[0] !== 'world') throw new Error(`parents first: ${names}`);
  const gripper = tree.json.frames.find((f) => f.name === 'gripper');
  if (gripper.kind !== 'dynamic' || gripper.samples !== 2 || gripper.rate_hz !== 1 ||
      gripper.newest_ns !== 1767225601000000000 || gripper.authority !== 'example-loader') {
    throw new Error(`gripper: ${JSON.stringify(gripper)}`);
  }
  const sub = await getJson(port, '/api/tree?root=base_link');
  if (sub.json.frames.length !== 4) throw new Error(`subtree: ${JSON.stringify(sub.json)}`);

  for (const [a, b] of [['world', 'camera'], ['camera', 'gripper'], ['lidar', 'world']]) {
    const r = await getJson(port, `/api/lookup?target=${a}&source=${b}`);
    checkReadout(r.json, h.lookupJson(server.address, a, b), `X_${a}_${b}`);
  }
  const at = await getJson(port, '/api/lookup?target=base_link&source=gripper&time=1767225600500000000');
  checkReadout(at.json, JSON.parse(h.cli(server.address, '--json', '--at=2026-01-01T00:00:00.5Z', 'lookup', 'base_link', 'gripper')), 'X_base_link_gripper at 00:00:00.5');

  // clamp=history: a time before the oldest sample reads at the oldest (the slider's end).
  const clamped = await getJson(port, '/api/lookup?target=base_link&source=gripper&time=1767225599999999000&clamp=history');
  if (clamped.status !== 200 || clamped.json.time_ns !== 1767225600000000000) throw new Error(`clamped: ${JSON.stringify(clamped)}`);
  checkReadout(clamped.json, JSON.parse(h.cli(server.address, '--json', '--at=2026-01-01T00:00:00Z', 'lookup', 'base_link', 'gripper')), 'X_base_link_gripper clamped to the oldest sample');

  const poses = await getJson(port, '/api/poses?fixed=camera');
  if (poses.json.poses.length !== 5) throw new Error(`poses: ${JSON.stringify(poses.json)}`);
  for (const p of poses.json.poses) {
    const x = h.lookupJson(server.address, 'camera', p.frame);
    for (let i = 0; i < 3; ++i) h.near(p.translation[i], x.translation[i], `X_camera_${p.frame}`);
  }

  // Errors: the code and message, with an HTTP status of their class.
  const missing = await getJson(port, '/api/lookup?target=world&source=nope');
  if (missing.status !== 404 || missing.json.error.code !== 'NOT_FOUND' || !/nope/.test(missing.json.error.message)) {
    throw new Error(`unknown frame: ${missing.status} ${JSON.stringify(missing.json)}`);
  }
  const badTime = await getJson(port, '/api/poses?fixed=world&time=soon');
  if (badTime.status !== 400 || badTime.json.error.code !== 'INVALID_ARGUMENT') throw new Error(`bad time: ${JSON.stringify(badTime)}`);
  const outOfRange = await getJson(port, '/api/lookup?target=base_link&source=gripper&time=1');
  if (outOfRange.status !== 409 || outOfRange.json.error.code !== 'OUT_OF_RANGE') throw new Error(`out of range: ${JSON.stringify(outOfRange)}`);

  // /api/events: the status first, then one event per revision with the changed frames (and
  // a status event every second in between).
  const ev = events(port, '/api/events', (got) => got.some((e) => e.type === 'revision'));
  await ev.first;
  const rev = Number(h.cli(server.address, 'put', 'lidar', '--parent=base_link', '--translation=0.1,0,0.5', '--static').match(/revision (\d+)/)[1]);
  const got = await ev;
  const first = got[0];
  if (first.type !== 'status' || first.status.state !== 'live') throw new Error(`first event ${JSON.stringify(first)}`);
  const revisionEvent = got[got.length - 1];
  if (revisionEvent.revision !== rev || JSON.stringify(revisionEvent.changed) !== '["lidar"]' ||
      JSON.stringify(revisionEvent.removed) !== '[]' || got.slice(1, -1).some((e) => e.type !== 'status')) {
    throw new Error(`events ${JSON.stringify(got)}`);
  }

  // /api/watch: X_AB now, then after a change; an unknown frame's error.
  const w = events(port, '/api/watch?target=world&source=lidar', (got) => got.length >= 2);
  await w.first;
  h.cli(server.address, 'put', 'lidar', '--parent=base_link', '--translation=0.3,0.2,0.5', '--static');
  const [now, next] = await w;
  if (now.type !== 'transform' || next.type !== 'transform' || next.revision <= now.revision) {
    throw new Error(`watch events ${JSON.stringify([now, next])}`);
  }
  checkReadout(next.value, h.lookupJson(server.address, 'world', 'lidar'), 'watched X_world_lidar');
  const [gone] = await events(port, '/api/watch?target=world&source=nope', 1);
  if (gone.error.code !== 'NOT_FOUND') throw new Error(`watch of an unknown frame: ${JSON.stringify(gone)}`);

  // A Host that is not this machine (DNS rebinding) is refused.
  const rebound = await new Promise((resolve, reject) => {
    http.get({ host: '127.0.0.1', port, path: '/api/status', headers: { Host: `evil.example:${port}` } }, (res) => {
      let body = '';
      res.on('data', (c) => { body += c; });
      res.on('end', () => resolve({ status: res.statusCode, body }));
    }).on('error', reject);
  });
  if (rebound.status !== 403 || !/PERMISSION_DENIED/.test(rebound.body)) throw new Error(`Host evil.example: ${JSON.stringify(rebound)}`);
  const named = await get(port, '/api/status');
  if (named.status !== 200) throw new Error(`Host 127.0.0.1: ${named.status}`);

  // At most 16 event streams at once: one more is answered 503. (The streams closed above give
  // their slots back within a second, when the gateway next writes to them.)
  const open = [];
  for (let i = 0; i < 16; ++i) {
    open.push(await h.until(async () => {
      const s = events(port, '/api/events', () => false, 30000);
      s.catch(() => {});
      await s.first;
      return { stream: s };  // not the promise itself, which an async function would adopt
    }, `event stream ${i + 1} of 16`, 5000, 100));
  }
  const extra = await getJson(port, '/api/events');
  if (extra.status !== 503 || extra.json.error.code !== 'UNAVAILABLE') throw new Error(`17th stream: ${JSON.stringify(extra)}`);

  const exit = await gw.stop();
  if (exit.code !== 0) throw new Error(`frametree-web exited ${JSON.stringify(exit)}`);
  await server.stop();
});
