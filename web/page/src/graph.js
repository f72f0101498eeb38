// The forest as a graph: one box per frame (name, kind, sample rate, age of the newest sample,
// authority, revision), edges parent -> child, laid out by dagre (top to bottom). The layout
// is redone only when the tree's shape changes; otherwise the boxes' texts are updated.
import dagre from 'dagre';

const SVG = 'http://www.w3.org/2000/svg';
const W = 168;
const H = 62;

function el(name, attrs = {}, parent = null) {
  const e = document.createElementNS(SVG, name);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (parent) parent.appendChild(e);
  return e;
}

function ageText(frame, nowNs) {
  if (frame.newest_ns === null) return frame.kind === 'static' ? 'static' : 'no sample';
  const s = (nowNs - frame.newest_ns) / 1e9;
  if (s < 0) return 'in the future';
  if (s < 120) return `${s.toFixed(1)} s ago`;
  if (s < 7200) return `${(s / 60).toFixed(1)} min ago`;
  if (s < 172800) return `${(s / 3600).toFixed(1)} h ago`;
  return `${(s / 86400).toFixed(0)} d ago`;
}

export class Graph {
  constructor(svg, onPick) {
    this.svg = svg;
    this.onPick = onPick;
    this.shape = '';
    this.nodes = new Map();
  }

  // frames: the page's visible frames (parents first); sel: {a, b}; changed: names just changed.
  render(frames, sel, changed, nowNs) {
    const shape = frames.map((f) => `${f.name}<${f.parent}`).join('|');
    if (shape !== this.shape) this.layout(frames, shape);
    for (const f of frames) {
      const n = this.nodes.get(f.name);
      if (!n) continue;
      n.g.setAttribute('class', `node ${f.kind}${sel.a === f.name ? ' selected-a' : ''}` +
        `${sel.b === f.name ? ' selected-b' : ''}${changed.has(f.name) ? ' changed' : ''}`);
      const rate = f.rate_hz === null ? '' : ` · ${f.rate_hz.toFixed(f.rate_hz < 10 ? 2 : 0)} Hz`;
      n.kind.textContent = f.kind === 'static' ? 'static' : `dynamic${rate} · ${ageText(f, nowNs)}`;
      n.meta.textContent = `${f.authority || '–'} · rev ${f.revision}`;
      n.g.dataset.revision = f.revision;
    }
  }

  layout(frames, shape) {
    this.shape = shape;
    const g = new dagre.graphlib.Graph();
    g.setGraph({ rankdir: 'TB', nodesep: 18, ranksep: 34, marginx: 12, marginy: 12 });
    g.setDefaultEdgeLabel(() => ({}));
    const names = new Set(frames.map((f) => f.name));
    for (const f of frames) g.setNode(f.name, { width: W, height: H });
    for (const f of frames) if (f.parent && names.has(f.parent)) g.setEdge(f.parent, f.name);
    dagre.layout(g);
    while (this.svg.firstChild) this.svg.removeChild(this.svg.firstChild);
    this.nodes.clear();
    const { width, height } = g.graph();
    this.svg.setAttribute('width', Math.max(width || 0, 200));
    this.svg.setAttribute('height', Math.max(height || 0, 100));
    for (const e of g.edges()) {
      const pts = g.edge(e).points;
      el('path', { class: 'edge', d: `M${pts.map((p) => `${p.x},${p.y}`).join('L')}` }, this.svg);
    }
    for (const f of frames) {
      const p = g.node(f.name);
      const node = el('g', { class: 'node', transform: `translate(${p.x - W / 2},${p.y - H / 2})` }, this.svg);
      node.dataset.frame = f.name;
      el('rect', { width: W, height: H }, node);
      const name = el('text', { class: 'name', x: 8, y: 17 }, node);
      name.textContent = f.name;
      const kind = el('text', { x: 8, y: 34 }, node);
      const meta = el('text', { x: 8, y: 51 }, node);
      node.addEventListener('click', (ev) => this.onPick(f.name, ev.shiftKey));
      this.nodes.set(f.name, { g: node, kind, meta });
    }
  }
}
