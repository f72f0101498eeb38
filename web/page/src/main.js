// The page: the forest as a graph, a 3D view relative to a fixed frame, X_AB of two chosen
// frames, a time slider over the retained history and a subtree filter, all live. It follows
// the gateway's event stream (/api/events) and re-reads the tree and the poses after each
// revision, one request at a time (docs/web.md); X_AB comes from its own stream (/api/watch),
// which the gateway serves with the server's WatchTransform.
import { getJson, stream } from './api.js';
import { Graph } from './graph.js';
import { Scene } from './scene.js';

const $ = (id) => document.getElementById(id);

const view = {
  tree: null,        // the last /api/tree answer
  poses: null,       // the last /api/poses answer
  fixed: '',
  subtree: '',
  sel: { a: '', b: '' },
  live: true,
  timeNs: null,      // the slider's time when not live
  changed: new Map(),  // frame -> when it last changed (ms), for the highlight
  refreshes: 0,
  status: null,
  error: '',
};
window.frametreeView = view;  // for tests and benchmarks: what the page shows

const graph = new Graph($('graph'), (name, shift) => {
  if (shift) view.sel.b = name; else view.sel.a = name;
  syncSelects();
  watchXab();
  draw();
});
const scene = new Scene($('scene'));
view.scene = scene;

function showError(text) {
  view.error = text;
  $('error').hidden = !text;
  $('error').textContent = text;
}

function setStatus(state, text) {
  $('status').dataset.state = state;
  $('status').textContent = text;
}

function showStatus(s) {
  view.status = s;
  if (s.state === 'live') setStatus('live', `live · ${s.frames} frames`);
  else {
    const why = s.last_error ? ` (${s.last_error.code}: ${s.last_error.message})` : '';
    setStatus('down', `server unreachable: ${s.state}${why}; reconnecting`);
  }
}

// The frames shown: all, or the subtree of the filter's frame.
function visibleFrames() {
  const frames = view.tree ? view.tree.frames : [];
  if (!view.subtree) return frames;
  const keep = new Set([view.subtree]);
  for (const f of frames) if (keep.has(f.parent)) keep.add(f.name);  // parents come first
  return frames.filter((f) => keep.has(f.name));
}

function fillSelect(select, names, value, blank) {
  const want = (blank ? [''] : []).concat(names).join('\n');
  if (select.dataset.options !== want) {
    select.innerHTML = '';
    for (const n of want.split('\n')) {
      const o = document.createElement('option');
      o.value = n;
      o.textContent = n || '–';
      select.appendChild(o);
    }
    select.dataset.options = want;
  }
  select.value = value;
}

function syncSelects() {
  const names = view.tree ? view.tree.frames.map((f) => f.name) : [];
  fillSelect($('fixed'), names, view.fixed, false);
  fillSelect($('frame-a'), names, view.sel.a, true);
  fillSelect($('frame-b'), names, view.sel.b, true);
  const list = $('frame-names');
  if (list.dataset.options !== names.join('\n')) {
    list.innerHTML = names.map((n) => `<option value="${n}">`).join('');
    list.dataset.options = names.join('\n');
  }
}

function timeRange() {
  let lo = Infinity;
  let hi = -Infinity;
  for (const f of view.tree ? view.tree.frames : []) {
    if (f.oldest_ns !== null) lo = Math.min(lo, f.oldest_ns);
    if (f.newest_ns !== null) hi = Math.max(hi, f.newest_ns);
  }
  return lo <= hi ? [lo, hi] : null;
}

function draw() {
  if (!view.tree) return;
  const now = performance.now();
  for (const [name, at] of view.changed) if (now - at > 1000) view.changed.delete(name);
  const frames = visibleFrames();
  graph.render(frames, view.sel, view.changed, view.tree.now_ns + (Date.now() - view.treeAt));
  if (view.poses) scene.setPoses(view.poses.poses, new Set(frames.map((f) => f.name)));
  $('revision').textContent = `revision ${view.tree.revision}`;
  const range = timeRange();
  $('time').disabled = view.live || !range;
  $('time-label').textContent = view.live ? 'latest'
    : view.timeNs === null ? '–' : new Date(view.timeNs / 1e6).toISOString();
  if (!range && !view.live) $('time-label').textContent = 'no history';
}

// Re-reads the tree and the poses; one request chain at a time, again if asked meanwhile.
let busy = false;
let again = false;
async function refresh() {
  if (busy) { again = true; return; }
  busy = true;
  try {
    do {
      again = false;
      const tree = await getJson('/api/tree');
      view.tree = tree;
      view.treeAt = Date.now();
      showStatus(tree.status);
      const names = tree.frames.map((f) => f.name);
      if (!names.includes(view.fixed)) view.fixed = names.length ? tree.frames[0].name : '';
      syncSelects();
      const time = view.live ? undefined : timeParam();
      view.poses = view.fixed
        ? await getJson('/api/poses', { fixed: view.fixed, time, clamp: time && 'history', revision: tree.revision }) : null;
      if (!view.live) await lookupAtTime();
      const missing = [view.subtree, view.sel.a, view.sel.b].filter((n) => n && !names.includes(n));
      showError(missing.length ? `frame gone: ${missing.join(', ')}` : '');
      view.refreshes += 1;
      draw();
    } while (again);
  } catch (e) {
    if (e.code === 'GATEWAY') setStatus('gateway', 'gateway unreachable; reconnecting');
    else showError(e.message);
  } finally {
    busy = false;
  }
}

function timeParam() {
  const range = timeRange();
  if (!range) return undefined;
  const v = Number($('time').value) / 1000;
  view.timeNs = Math.round(range[0] + v * (range[1] - range[0]));
  return String(view.timeNs);
}

// ---- X_AB

function showXab(ev) {
  const box = $('xab');
  if (ev.value) {
    const v = ev.value;
    const f = (x) => x.toFixed(6);
    $('xab-t').textContent = `[${v.translation.map(f).join(', ')}]`;
    $('xab-q').textContent = `[${['w', 'x', 'y', 'z'].map((k) => f(v.quaternion[k])).join(', ')}]`;
    $('xab-rpy').textContent = `[${v.rpy.map(f).join(', ')}]`;
    $('xab-error').textContent = '';
    box.dataset.state = 'value';
    box.dataset.value = JSON.stringify(v);
  } else {
    $('xab-error').textContent = ev.error ? `${ev.error.code}: ${ev.error.message}` : '';
    box.dataset.state = 'error';
    box.dataset.value = '';
  }
  $('xab-rev').textContent = String(ev.revision ?? '–');
  box.dataset.revision = String(ev.revision ?? '');
  box.dataset.pair = `${view.sel.a}|${view.sel.b}`;
}

let xabStream = null;
function watchXab() {
  if (xabStream) { xabStream.close(); xabStream = null; }
  $('xab').dataset.state = 'none';
  if (!view.sel.a || !view.sel.b) return;
  if (!view.live) { lookupAtTime(); return; }
  xabStream = stream('/api/watch', { target: view.sel.a, source: view.sel.b }, (ev) => {
    if (ev.type === 'transform') showXab(ev);
    else if (ev.type === 'disconnected') $('xab-error').textContent = `server unreachable (${ev.error.code}); reconnecting`;
  });
}

async function lookupAtTime() {
  if (!view.sel.a || !view.sel.b) return;
  try {
    const r = await getJson('/api/lookup', { target: view.sel.a, source: view.sel.b, time: timeParam(), clamp: 'history' });
    showXab({ value: r, revision: r.revision });
  } catch (e) {
    showXab({ error: { code: e.code, message: e.message } });
  }
}

// ---- controls and the event stream

$('fixed').addEventListener('change', (e) => { view.fixed = e.target.value; refresh(); });
$('frame-a').addEventListener('change', (e) => { view.sel.a = e.target.value; watchXab(); draw(); });
$('frame-b').addEventListener('change', (e) => { view.sel.b = e.target.value; watchXab(); draw(); });
$('subtree').addEventListener('change', (e) => { view.subtree = e.target.value.trim(); refresh(); });
$('live').addEventListener('change', (e) => { view.live = e.target.checked; watchXab(); refresh(); });
$('time').addEventListener('input', () => refresh());

stream('/api/events', {}, (ev) => {
  if (ev.type === 'revision') {
    const now = performance.now();
    for (const n of ev.changed.concat(ev.removed)) view.changed.set(n, now);
    if (view.live) refresh();
  } else if (ev.type === 'status') {
    const was = view.status ? view.status.state : '';
    showStatus(ev.status);
    if (was !== ev.status.state) refresh();
  } else if (ev.type === 'lost') {
    refresh();
  }
}, () => setStatus('gateway', 'gateway unreachable; reconnecting'), () => { refresh(); watchXab(); });

setInterval(draw, 500);  // the ages of the newest samples move on
