// The gateway's cost: frametree-web following a tree of 100 dynamic frames that all change
// 100 times a second (one revision each; frametree-web-bench-writer), measured in three
// phases of --seconds each: the gateway alone, with one Foxglove subscriber of /tf, and with
// the page open in headless chromium as well. Reports the gateway's CPU (of one core, from
// /proc), the subscriber's messages per second, and the page's frame rate (requestAnimationFrame)
// and tree refreshes per second. Prints one JSON object.
//   FRAMETREE_BUILD_DIR=build FRAMETREE_REPO=. NODE_PATH=<web node_modules> \
//     node bench/web/web_bench.js [--seconds=10] [--frames=100] [--rate=100]
'use strict';
const fs = require('node:fs');
const http = require('node:http');
const path = require('node:path');
const { FoxgloveClient } = require('@foxglove/ws-protocol');
const WebSocket = require('ws');
const puppeteer = require('puppeteer-core');
const h = require('../../web/tests/harness');

const arg = (name, dflt) => {
  const a = process.argv.find((x) => x.startsWith(`--${name}=`));
  return a ? Number(a.split('=')[1]) : dflt;
};
const SECONDS = arg('seconds', 10);
const FRAMES = arg('frames', 100);
const RATE = arg('rate', 100);

// utime + stime of a process, in seconds.
function cpuSeconds(pid) {
  const fields = fs.readFileSync(`/proc/${pid}/stat`, 'utf8').split(') ')[1].split(' ');
  return (Number(fields[11]) + Number(fields[12])) / 100;  // USER_HZ is 100 on Linux
}

// The revision the gateway's mirror holds (GET /api/status).
function gatewayRevision(port) {
  return new Promise((resolve, reject) => {
    http.get({ host: '127.0.0.1', port, path: '/api/status' }, (res) => {
      let body = '';
      res.on('data', (c) => { body += c; });
      res.on('end', () => resolve(JSON.parse(body).status.revision));
    }).on('error', reject);
  });
}

// CPU of the gateway and the server, the revisions per second the gateway followed (the
// writer's rate achieved), and the rates of `counters`, over --seconds.
async function measure(gateway, server, counters) {
  const v0 = await gatewayRevision(gateway.httpPort);
  const c0 = cpuSeconds(gateway.proc.pid);
  const s0 = cpuSeconds(server.proc.pid);
  const n0 = { ...counters() };
  const t0 = Date.now();
  await h.sleep(SECONDS * 1000);
  const secs = (Date.now() - t0) / 1000;
  const n1 = counters();
  const v1 = await gatewayRevision(gateway.httpPort);
  const rates = {};
  for (const k of Object.keys(n1)) rates[k] = Number(((n1[k] - n0[k]) / secs).toFixed(1));
  return {
    gateway_cpu_percent: Number(((cpuSeconds(gateway.proc.pid) - c0) / secs * 100).toFixed(1)),
    server_cpu_percent: Number(((cpuSeconds(server.proc.pid) - s0) / secs * 100).toFixed(1)),
    revisions_per_s: Number(((v1 - v0) / secs).toFixed(1)),
    ...rates,
  };
}

h.run(async () => {
  const server = await h.startServer();
  const gateway = await h.startGateway(server.address);
  const writer = h.start(path.join(h.BUILD, 'frametree-web-bench-writer'), [
    `--server=${server.address}`, `--frames=${FRAMES}`, `--rate=${RATE}`,
    `--duration=${SECONDS * 3 + 60}s`]);  // stopped (SIGTERM) after the last phase
  await h.sleep(2000);  // the frames exist and the gateway follows
  const counts = { foxglove_messages: 0, foxglove_transforms: 0, page_refreshes: 0 };
  const result = { frames: FRAMES, rate_hz: RATE, seconds: SECONDS,
    loadavg_before: fs.readFileSync('/proc/loadavg', 'utf8').trim() };

  result.gateway_alone = await measure(gateway, server, () => ({}));

  const ws = new WebSocket(`ws://127.0.0.1:${gateway.foxglovePort}/`, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
  const fox = new FoxgloveClient({ ws });
  fox.on('advertise', (channels) => fox.subscribe(channels.find((c) => c.topic === '/tf').id));
  fox.on('message', ({ data }) => {
    counts.foxglove_messages += 1;
    counts.foxglove_transforms += JSON.parse(new TextDecoder().decode(data)).transforms.length;
  });
  await h.sleep(1000);
  result.with_foxglove = await measure(gateway, server, () => ({
    foxglove_messages_per_s: counts.foxglove_messages, foxglove_transforms_per_s: counts.foxglove_transforms }));

  const browser = await puppeteer.launch({
    executablePath: process.env.FRAMETREE_CHROMIUM || '/usr/bin/chromium', headless: true,
    args: ['--no-sandbox', '--disable-dev-shm-usage', '--enable-unsafe-swiftshader',
      '--use-angle=swiftshader', '--ignore-gpu-blocklist'],
    defaultViewport: { width: 1280, height: 800 },
  });
  try {
    const page = await browser.newPage();
    await page.goto(`http://127.0.0.1:${gateway.httpPort}/`);
    await h.until(() => page.evaluate((n) => window.frametreeView.tree && window.frametreeView.tree.frames.length >= n, FRAMES), 'the page showing the tree', 15000);
    await h.sleep(1000);
    const fps = [];
    const sampler = setInterval(async () => { fps.push(await page.evaluate(() => window.frametreeView.scene.fps)); }, 1000);
    const r0 = await page.evaluate(() => window.frametreeView.refreshes);
    const t0 = Date.now();
    result.with_foxglove_and_page = await measure(gateway, server, () => ({
      foxglove_messages_per_s: counts.foxglove_messages }));
    clearInterval(sampler);
    const r1 = await page.evaluate(() => window.frametreeView.refreshes);
    result.with_foxglove_and_page.page_refreshes_per_s = Number(((r1 - r0) / ((Date.now() - t0) / 1000)).toFixed(1));
    result.with_foxglove_and_page.page_fps_median = fps.sort((a, b) => a - b)[Math.floor(fps.length / 2)];
  } finally {
    await browser.close();
  }
  fox.close();
  const w = await writer.stop();
  // The writer's own count: {"batches", "errors", "rate"} (batches per second it reached).
  result.writer = writer.out.trim() ? JSON.parse(writer.out.trim()) : null;
  result.writer_exit = w;
  result.loadavg_after = fs.readFileSync('/proc/loadavg', 'utf8').trim();
  console.log(JSON.stringify(result, null, 2));
  await gateway.stop();
  await server.stop();
});
