// What the web tests share: start the real frametree-server and frametree-web binaries on
// loopback (port 0, the ports read from their logs), run the CLI, compare transforms, and end
// every process a test started by its own pid.
'use strict';
const { spawn, execFileSync } = require('node:child_process');
const fs = require('node:fs');
const os = require('node:os');
const path = require('node:path');

// A missing prerequisite: the test exits 77 (ctest's SKIP_RETURN_CODE) saying what is missing.
function skip(reason) {
  console.error(`SKIP: ${reason}`);
  process.exit(77);
}
// `require(name)`, or a skip naming the package when it is not installed.
function requireOrSkip(name) {
  try {
    return require(name);
  } catch (e) {
    if (e && e.code === 'MODULE_NOT_FOUND') skip(`npm package ${name} not installed (scripts/install-deps.sh web): ${e.message.split('\n')[0]}`);
    throw e;
  }
}

const BUILD = process.env.FRAMETREE_BUILD_DIR;
const REPO = process.env.FRAMETREE_REPO;
if (!BUILD || !REPO) throw new Error('FRAMETREE_BUILD_DIR and FRAMETREE_REPO must be set (ctest sets them)');
const SERVER = path.join(BUILD, 'frametree-server');
const CLI = path.join(BUILD, 'frametree');
const GATEWAY = path.join(BUILD, 'frametree-web');
const TREE_YAML = path.join(REPO, 'docs/examples/tree.yaml');
for (const b of [SERVER, CLI, GATEWAY]) {
  if (!fs.existsSync(b)) skip(`${b} is not built`);
}

const started = [];

// A child process whose stderr is kept (`child.log`); `waitFor(re)` resolves with the first match of a line.
// `child.out` collects its stdout.
function start(binary, args) {
  const proc = spawn(binary, args, { stdio: ['ignore', 'pipe', 'pipe'] });
  started.push(proc);
  const child = { proc, log: '', out: '', waiters: [] };
  proc.stdout.setEncoding('utf8');
  proc.stdout.on('data', (chunk) => { child.out += chunk; });
  proc.stderr.setEncoding('utf8');
  proc.stderr.on('data', (chunk) => {
    child.log += chunk;
    for (const w of child.waiters.slice()) {
      const m = child.log.slice(w.from).match(w.re);
      if (m) { child.waiters.splice(child.waiters.indexOf(w), 1); w.resolve(m); }
    }
  });
  proc.on('exit', (code, signal) => {
    child.exited = { code, signal };
    for (const w of child.waiters.splice(0)) {
      w.reject(new Error(`${path.basename(binary)} exited (${code ?? signal}) before logging ${w.re}: ${child.log}`));
    }
  });
  child.waitFor = (re, timeoutMs = 20000, from = 0) => new Promise((resolve, reject) => {
    const m = child.log.slice(from).match(re);
    if (m) return resolve(m);
    if (child.exited) return reject(new Error(`exited before ${re}: ${child.log}`));
    const w = { re, from, resolve, reject };
    child.waiters.push(w);
    setTimeout(() => {
      const i = child.waiters.indexOf(w);
      if (i >= 0) { child.waiters.splice(i, 1); reject(new Error(`no ${re} within ${timeoutMs} ms: ${child.log}`)); }
    }, timeoutMs);
  });
  // Resolves with { code, signal } when the process exits by itself.
  child.wait = () => new Promise((resolve) => {
    if (child.exited) return resolve(child.exited);
    proc.once('exit', (code, sig) => resolve({ code, signal: sig }));
  });
  child.stop = (signal = 'SIGTERM') => new Promise((resolve) => {
    if (child.exited) return resolve(child.exited);
    proc.once('exit', (code, sig) => resolve({ code, signal: sig }));
    proc.kill(signal);
  });
  return child;
}

// frametree-server on 127.0.0.1 (`port` 0: a free one); resolves once it listens.
async function startServer({ port = 0, store = 'memory' } = {}) {
  const s = start(SERVER, [`--listen=127.0.0.1:${port}`, `--store=${store}`]);
  const m = await s.waitFor(/listening on \S+ \(port (\d+)\)/);
  s.port = Number(m[1]);
  s.address = `127.0.0.1:${s.port}`;
  return s;
}

// frametree-web against `server`, both ports picked by the kernel.
async function startGateway(server, extra = []) {
  const g = start(GATEWAY, [`--server=${server}`, '--http_listen=127.0.0.1:0',
    '--foxglove_listen=127.0.0.1:0', ...extra]);
  g.httpPort = Number((await g.waitFor(/http listening on http:\/\/127\.0\.0\.1:(\d+)\//))[1]);
  g.foxglovePort = Number((await g.waitFor(/foxglove listening on ws:\/\/127\.0\.0\.1:(\d+)\//))[1]);
  return g;
}

// The CLI; throws with its stderr on a non-zero exit.
function cli(server, ...args) {
  return execFileSync(CLI, [`--server=${server}`, ...args], { encoding: 'utf8', timeout: 30000 });
}
function lookupJson(server, target, source) {
  return JSON.parse(cli(server, '--json', 'lookup', target, source));
}

function tmpDir() { return fs.mkdtempSync(path.join(os.tmpdir(), 'frametree-web-test-')); }

// Asserts |a - b| <= 1e-9 for each number, naming what differs.
function near(a, b, what, tol = 1e-9) {
  if (typeof a !== 'number' || typeof b !== 'number' || !(Math.abs(a - b) <= tol)) {
    throw new Error(`${what}: ${a} != ${b} (tolerance ${tol})`);
  }
}

function sleep(ms) { return new Promise((r) => setTimeout(r, ms)); }

// Polls `fn` until it returns a truthy value (returned) or `timeoutMs` passes (throws `what`).
async function until(fn, what, timeoutMs = 10000, everyMs = 20) {
  const deadline = Date.now() + timeoutMs;
  let last;
  for (;;) {
    try { last = await fn(); if (last) return last; } catch (e) { last = e; }
    if (Date.now() > deadline) throw new Error(`${what} (last: ${last instanceof Error ? last.message : JSON.stringify(last)})`);
    await sleep(everyMs);
  }
}

function cleanup() {
  for (const p of started) if (p.exitCode === null && p.signalCode === null) p.kill('SIGKILL');
}
process.on('exit', cleanup);

// Runs `main`; exits 0 on success, 1 with the error otherwise.
function run(main) {
  main().then(() => { cleanup(); console.log('PASS'); process.exit(0); },
    (e) => { console.error('FAIL:', e && e.stack ? e.stack : e); cleanup(); process.exit(1); });
}

module.exports = { skip, requireOrSkip, BUILD, REPO, CLI, TREE_YAML, start, startServer, startGateway, cli, lookupJson,
  tmpDir, near, sleep, until, run };
