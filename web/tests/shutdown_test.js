// web.shutdown: frametree-web stops cleanly while the tree changes fast. A writer
// (frametree-web-bench-writer) changes 50 frames 200 times a second; with a Foxglove subscriber
// and an event stream open, the gateway gets SIGTERM (three times, a new gateway each) and must
// exit 0, not crash. Its error paths under the same load: a port in use exits 1 naming it.
'use strict';
const http = require('node:http');
const path = require('node:path');
const h = require('./harness');
const WebSocket = h.requireOrSkip('ws');

function getJson(port, p) {
  return new Promise((resolve, reject) => {
    http.get({ host: '127.0.0.1', port, path: p }, (res) => {
      let body = '';
      res.setEncoding('utf8');
      res.on('data', (c) => { body += c; });
      res.on('end', () => { try { resolve(JSON.parse(body)); } catch (e) { reject(e); } });
    }).on('error', reject);
  });
}

// An /api/events stream left open; resolves with the request once its first event came.
function openEvents(port) {
  return new Promise((resolve, reject) => {
    const req = http.get({ host: '127.0.0.1', port, path: '/api/events' }, (res) => {
      res.once('data', () => resolve(req));
      res.on('error', () => {});
    });
    req.on('error', (e) => reject(e));
  });
}

// A /tf subscriber; resolves once its first message data (binary) came.
function openFoxglove(port) {
  return new Promise((resolve, reject) => {
    const ws = new WebSocket(`ws://127.0.0.1:${port}/`, ['foxglove.websocket.v1']);
    ws.on('open', () => ws.send(JSON.stringify({ op: 'subscribe', subscriptions: [{ id: 7, channelId: 1 }] })));
    ws.on('message', (data, binary) => { if (binary) resolve(ws); });
    ws.on('error', () => {});
    setTimeout(() => reject(new Error('no /tf message within 10 s')), 10000);
  });
}

// Runs the gateway with `args` to its exit (bounded): { code, signal, log }.
async function runToExit(args) {
  const g = h.start(path.join(h.BUILD, 'frametree-web'), args);
  const timer = setTimeout(() => g.stop('SIGKILL'), 20000);
  const exit = await g.wait();
  clearTimeout(timer);
  return { ...exit, log: g.log };
}

h.run(async () => {
  const server = await h.startServer();
  h.cli(server.address, 'load', h.TREE_YAML);
  const writer = h.start(path.join(h.BUILD, 'frametree-web-bench-writer'),
    [`--server=${server.address}`, '--frames=50', '--rate=200', '--duration=60s']);

  for (let round = 0; round < 3; ++round) {
    const gw = await h.startGateway(server.address);
    const before = await h.until(async () => {
      const s = await getJson(gw.httpPort, '/api/status');
      return s.status.state === 'live' && s.status.frames > 50 && s.status.revision;
    }, 'the gateway live with the writer\'s frames');
    const events = await openEvents(gw.httpPort);
    const fox = await openFoxglove(gw.foxglovePort);
    await h.until(async () => (await getJson(gw.httpPort, '/api/status')).status.revision > before + 20,
      'the tree changing under the gateway');
    const exit = await gw.stop('SIGTERM');
    events.destroy();
    fox.terminate();
    if (exit.code !== 0 || exit.signal) {
      throw new Error(`round ${round}: SIGTERM under load: exit ${JSON.stringify(exit)}: ${gw.log}`);
    }
  }

  // The error paths, under the same load: the HTTP port, then the Foxglove port, in use.
  const gw = await h.startGateway(server.address);
  const httpBusy = await runToExit([`--server=${server.address}`, `--http_listen=127.0.0.1:${gw.httpPort}`,
    '--foxglove_listen=127.0.0.1:0']);
  if (httpBusy.code !== 1 || !new RegExp(`127\\.0\\.0\\.1:${gw.httpPort}`).test(httpBusy.log)) {
    throw new Error(`--http_listen in use: exit ${httpBusy.code ?? httpBusy.signal}: ${httpBusy.log}`);
  }
  const foxBusy = await runToExit([`--server=${server.address}`, '--http_listen=127.0.0.1:0',
    `--foxglove_listen=127.0.0.1:${gw.foxglovePort}`]);
  if (foxBusy.code !== 1 || !/--foxglove_listen/.test(foxBusy.log)) {
    throw new Error(`--foxglove_listen in use: exit ${foxBusy.code ?? foxBusy.signal}: ${foxBusy.log}`);
  }
  const exit = await gw.stop();
  if (exit.code !== 0) throw new Error(`frametree-web exited ${JSON.stringify(exit)}`);
  await writer.stop();
  await server.stop();
});
