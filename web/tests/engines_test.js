// web.engines: the npm packages pinned by web/package-lock.json run on Debian 12's nodejs
// (18.19), the oldest node the project supports: every entry's `engines.node` accepts 18.19.0,
// and the packages the tests load with require() load as CommonJS. A node that can require()
// an ES module (20.19 and later) would hide an ESM-only package, so require() is tried with
// that turned off where node has the switch.
'use strict';
const { spawnSync } = require('node:child_process');
const fs = require('node:fs');
const path = require('node:path');

const DEBIAN_NODE = '18.19.0';
const REQUIRED = ['puppeteer-core', '@foxglove/ws-protocol', 'ws'];

function skip(reason) { console.error(`SKIP: ${reason}`); process.exit(77); }
function fail(why) { console.error(`FAIL: ${why}`); process.exit(1); }

let semver;
try { semver = require('semver'); } catch (e) { skip(`npm package semver not installed (scripts/install-deps.sh web): ${e.message.split('\n')[0]}`); }

const lock = JSON.parse(fs.readFileSync(path.join(__dirname, '..', 'package-lock.json'), 'utf8'));
const bad = [];
let checked = 0;
for (const [where, entry] of Object.entries(lock.packages)) {
  const range = entry.engines && entry.engines.node;
  if (!where || !range) continue;
  ++checked;
  if (!semver.satisfies(DEBIAN_NODE, range)) bad.push(`${where}@${entry.version} needs node ${range}`);
}
if (bad.length) fail(`packages that do not run on node ${DEBIAN_NODE}:\n  ${bad.join('\n  ')}`);
if (checked < 10) fail(`only ${checked} lockfile entries name engines.node: not the lockfile expected`);

const args = [];
if (process.allowedNodeEnvironmentFlags.has('--no-experimental-require-module')) {
  args.push('--no-experimental-require-module');
}
const script = REQUIRED.map((n) => `require(${JSON.stringify(n)});`).join(' ');
const r = spawnSync(process.execPath, [...args, '-e', script],
  { encoding: 'utf8', timeout: 30000, killSignal: 'SIGKILL', env: process.env });
if (r.status !== 0) fail(`require() of ${REQUIRED.join(', ')} as CommonJS: exit ${r.status ?? r.signal}: ${r.stderr}`);
console.log(`PASS (${checked} packages accept node ${DEBIAN_NODE}; ${REQUIRED.join(', ')} load with require()${args.length ? ' ' + args[0] : ''})`);
