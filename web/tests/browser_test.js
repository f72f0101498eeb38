// web.browser: Debian's chromium, headless, driven by puppeteer-core (npm), against a real
// frametree-server and frametree-web. The page shows every frame of docs/examples/tree.yaml in
// the graph and the 3D view; a change made with the CLI appears within 1 s; the X_AB readout
// equals `frametree lookup --json` to 1e-9, live; the subtree filter; the time slider reads the
// history; the page recovers after a server restart; a deleted frame is reported. The
// screenshot is saved to the build directory (web-view.png).
'use strict';
const path = require('node:path');
const fs = require('node:fs');
const h = require('./harness');
const puppeteer = h.requireOrSkip('puppeteer-core');

const FRAMES = ['world', 'base_link', 'lidar', 'camera', 'gripper'];
const CHROMIUM = process.env.FRAMETREE_CHROMIUM;
if (!CHROMIUM || !fs.existsSync(CHROMIUM)) h.skip(`chromium not found at configure time (FRAMETREE_CHROMIUM='${CHROMIUM || ''}'; scripts/install-deps.sh web)`);

function revisionOf(out) { return Number(out.match(/revision (\d+)/)[1]); }

// The readout's value equals lookup --json of A, B to 1e-9. It is read from the readout's
// data-value attribute (the JSON of the value at full precision), not from the shown text,
// which is rounded for reading.
function checkReadout(v, x, what) {
  for (let i = 0; i < 3; ++i) h.near(v.translation[i], x.translation[i], `${what} translation[${i}]`);
  for (const k of ['w', 'x', 'y', 'z']) h.near(v.quaternion[k], x.quaternion[k], `${what} quaternion.${k}`);
  for (let i = 0; i < 3; ++i) h.near(v.rpy[i], x.rpy[i], `${what} rpy[${i}]`);
}

h.run(async () => {
  const dir = h.tmpDir();
  const store = path.join(dir, 'frametree.db');
  let server = await h.startServer({ store });
  const port = server.port;
  h.cli(server.address, 'load', h.TREE_YAML);
  const gateway = await h.startGateway(server.address);
  const browser = await puppeteer.launch({
    executablePath: CHROMIUM,
    headless: true,
    // As root (CI containers) chromium needs --no-sandbox; containers' /dev/shm is small; WebGL
    // through SwiftShader, the software renderer, since headless has no GPU.
    args: ['--no-sandbox', '--disable-dev-shm-usage', '--enable-unsafe-swiftshader', '--use-angle=swiftshader',
      '--ignore-gpu-blocklist', '--window-size=1400,900'],
    defaultViewport: { width: 1400, height: 900 },
  });
  try {
    const page = await browser.newPage();
    const pageErrors = [];
    page.on('pageerror', (e) => pageErrors.push(e.message));
    await page.goto(`http://127.0.0.1:${gateway.httpPort}/`);

    // Every frame, in the graph and in the 3D view.
    const shown = () => page.evaluate(() => ({
      graph: [...document.querySelectorAll('#graph .node')].map((n) => n.dataset.frame).sort(),
      scene: document.getElementById('scene').dataset.frames || '',
      status: document.getElementById('status').dataset.state,
    }));
    await h.until(async () => {
      const s = await shown();
      return JSON.stringify(s.graph) === JSON.stringify(FRAMES.slice().sort()) &&
        s.scene === FRAMES.slice().sort().join(',') && s.status === 'live';
    }, 'every frame of tree.yaml in the graph and the 3D view', 15000);

    // The 3D view's poses are the server's X_world_frame.
    const poses = await page.evaluate(() => window.frametreeView.poses);
    if (poses.fixed !== 'world') throw new Error(`fixed frame ${poses.fixed}`);
    for (const p of poses.poses) {
      const x = h.lookupJson(server.address, 'world', p.frame);
      for (let i = 0; i < 3; ++i) h.near(p.translation[i], x.translation[i], `X_world_${p.frame} t[${i}]`);
      for (const k of ['w', 'x', 'y', 'z']) h.near(p.quaternion[k], x.quaternion[k], `X_world_${p.frame} q.${k}`);
    }

    // A change made with the CLI appears within 1 s.
    async function changeAppears(args, frame) {
      const t0 = Date.now();
      const rev = revisionOf(h.cli(server.address, ...args));
      await h.until(() => page.evaluate((f, r) => {
        const n = document.querySelector(`#graph .node[data-frame="${f}"]`);
        return n && Number(n.dataset.revision) === r;
      }, frame, rev), `${frame} at revision ${rev} in the graph`, 5000, 10);
      const ms = Date.now() - t0;
      if (ms > 1000) throw new Error(`${args.join(' ')} appeared after ${ms} ms (> 1 s)`);
      return ms;
    }
    const ms = await changeAppears(['put', 'lidar', '--parent=base_link', '--translation=0.25,0.05,0.45', '--static'], 'lidar');
    console.log(`a change appeared in the page ${ms} ms after the CLI was started`);

    // X_AB: A = world, B = camera, live.
    await page.select('#frame-a', 'world');
    await page.select('#frame-b', 'camera');
    const readout = () => page.evaluate(() => {
      const b = document.getElementById('xab');
      return { state: b.dataset.state, pair: b.dataset.pair, revision: Number(b.dataset.revision),
        value: b.dataset.value ? JSON.parse(b.dataset.value) : null,
        error: document.getElementById('xab-error').textContent };
    });
    let r = await h.until(async () => { const x = await readout(); return x.state === 'value' && x.pair === 'world|camera' && x; }, 'the X_AB readout');
    checkReadout(r.value, h.lookupJson(server.address, 'world', 'camera'), 'X_world_camera');
    // It follows a change of the path within 1 s.
    const t1 = Date.now();
    const rev = revisionOf(h.cli(server.address, 'put', 'base_link', '--parent=world', '--translation=2.5,0.5,0.1', '--rpy=0,0.1,1.2', '--static'));
    r = await h.until(async () => { const x = await readout(); return x.revision >= rev && x; }, 'X_AB after the change', 5000, 10);
    if (Date.now() - t1 > 1000) throw new Error(`X_AB updated after ${Date.now() - t1} ms`);
    checkReadout(r.value, h.lookupJson(server.address, 'world', 'camera'), 'X_world_camera after the change');

    // The screenshot of the page showing the tree with X_AB selected.
    await h.sleep(300);
    const shot = path.join(h.BUILD, 'web-view.png');
    await page.screenshot({ path: shot });
    console.log(`screenshot: ${shot}`);

    // The subtree filter: base_link and its descendants only, in the graph and the 3D view.
    await page.$eval('#subtree', (e) => { e.value = 'base_link'; e.dispatchEvent(new Event('change')); });
    const SUBTREE = ['base_link', 'camera', 'gripper', 'lidar'];
    await h.until(async () => {
      const s = await shown();
      return JSON.stringify(s.graph) === JSON.stringify(SUBTREE) && s.scene === SUBTREE.join(',');
    }, 'the subtree filter showing base_link\'s subtree');
    await page.$eval('#subtree', (e) => { e.value = ''; e.dispatchEvent(new Event('change')); });
    await h.until(async () => (await shown()).graph.length === FRAMES.length, 'every frame again');

    // The time slider: X_base_link_gripper at the oldest retained time is the first sample's.
    await page.select('#frame-a', 'base_link');
    await page.select('#frame-b', 'gripper');
    await page.click('#live');
    await page.$eval('#time', (e) => { e.value = '0'; e.dispatchEvent(new Event('input')); });
    r = await h.until(async () => { const x = await readout(); return x.state === 'value' && x.pair === 'base_link|gripper' && x.value.time_ns === 1767225600000000000 && x; }, 'X_AB at the slider\'s time');
    checkReadout(r.value, JSON.parse(h.cli(server.address, '--json', '--at=2026-01-01T00:00:00Z', 'lookup', 'base_link', 'gripper')), 'X_base_link_gripper at the oldest sample');
    await page.click('#live');

    // The server restarts (same port, same store): the page says so, then recovers by itself.
    await server.stop();
    await h.until(async () => (await shown()).status === 'down', 'the page reporting the server down', 10000);
    server = await h.startServer({ port, store });
    await h.until(async () => (await shown()).status === 'live', 'the page live again', 15000);
    await page.select('#frame-a', 'world');
    await page.select('#frame-b', 'camera');
    const msAfter = await changeAppears(['put', 'camera', '--parent=base_link', '--translation=0.35,0,0.3', '--static'], 'camera');
    console.log(`after the restart, a change appeared in ${msAfter} ms`);
    r = await h.until(async () => {
      const x = await readout();
      if (x.state !== 'value') return false;
      const want = h.lookupJson(server.address, 'world', 'camera');
      return Math.abs(x.value.translation[0] - want.translation[0]) <= 1e-9 && x;
    }, 'X_AB after the restart', 5000);
    checkReadout(r.value, h.lookupJson(server.address, 'world', 'camera'), 'X_world_camera after the restart');

    // A frame deleted: the readout reports the error and the page names the frame gone.
    h.cli(server.address, 'delete', 'camera');
    r = await h.until(async () => { const x = await readout(); return x.state === 'error' && x; }, 'X_AB error after the delete');
    if (!/NOT_FOUND/.test(r.error)) throw new Error(`readout error ${r.error}`);
    await h.until(() => page.evaluate(() => /frame gone: camera/.test(document.getElementById('error').textContent)), 'the "frame gone" banner');

    if (pageErrors.length) throw new Error(`errors in the page: ${pageErrors.join('; ')}`);
  } finally {
    await browser.close();
  }
  await gateway.stop();
  await server.stop();
});
