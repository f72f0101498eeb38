// The 3D view: axes (x red, y green, z blue) and a label for every frame, placed at X_F_frame
// relative to the chosen fixed frame F, as the gateway computed them (/api/poses): the page
// does no transform math of its own.
import * as THREE from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';

function label(text) {
  const canvas = document.createElement('canvas');
  const ctx = canvas.getContext('2d');
  ctx.font = '28px sans-serif';
  canvas.width = Math.ceil(ctx.measureText(text).width) + 12;
  canvas.height = 38;
  ctx.font = '28px sans-serif';
  ctx.fillStyle = 'rgba(255,255,255,0.8)';
  ctx.fillRect(0, 0, canvas.width, canvas.height);
  ctx.fillStyle = '#1d2430';
  ctx.fillText(text, 6, 28);
  const texture = new THREE.CanvasTexture(canvas);
  const sprite = new THREE.Sprite(new THREE.SpriteMaterial({ map: texture, depthTest: false }));
  sprite.scale.set((canvas.width / canvas.height) * 0.1, 0.1, 1);
  sprite.position.set(0.03, 0.03, 0.05);
  return sprite;
}

export class Scene {
  constructor(container) {
    this.container = container;
    this.frames = new Map();
    this.fps = 0;
    try {
      this.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    } catch (e) {
      this.error = `no WebGL: ${e.message}`;
      container.textContent = this.error;
      return;
    }
    this.renderer.setPixelRatio(window.devicePixelRatio || 1);
    container.appendChild(this.renderer.domElement);
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0xf8f9fb);
    // z up, as robots have it.
    this.camera = new THREE.PerspectiveCamera(50, 1, 0.01, 1000);
    this.camera.up.set(0, 0, 1);
    this.camera.position.set(4, -4, 3);
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.target.set(1.5, 1, 0);
    const grid = new THREE.GridHelper(10, 20, 0xb8c0cc, 0xdde2e8);
    grid.rotation.x = Math.PI / 2;  // the grid in the fixed frame's x-y plane
    this.scene.add(grid);
    this.root = new THREE.Group();
    this.scene.add(this.root);
    new ResizeObserver(() => this.resize()).observe(container);
    this.resize();
    let count = 0;
    let since = performance.now();
    const tick = () => {
      this.controls.update();
      this.renderer.render(this.scene, this.camera);
      count += 1;
      const now = performance.now();
      if (now - since >= 1000) {
        this.fps = (count * 1000) / (now - since);
        count = 0;
        since = now;
      }
      requestAnimationFrame(tick);
    };
    requestAnimationFrame(tick);
  }

  resize() {
    const w = this.container.clientWidth || 300;
    const h = this.container.clientHeight || 300;
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
  }

  // poses: [{frame, translation: [x, y, z], quaternion: {w, x, y, z}} | {frame, error}];
  // `visible`: the names to draw.
  setPoses(poses, visible) {
    if (!this.scene) return;
    const seen = new Set();
    for (const p of poses) {
      if (p.error || !visible.has(p.frame)) continue;
      seen.add(p.frame);
      let obj = this.frames.get(p.frame);
      if (!obj) {
        obj = new THREE.Group();
        obj.add(new THREE.AxesHelper(0.3));
        obj.add(label(p.frame));
        this.root.add(obj);
        this.frames.set(p.frame, obj);
      }
      obj.position.set(p.translation[0], p.translation[1], p.translation[2]);
      const q = p.quaternion;
      obj.quaternion.set(q.x, q.y, q.z, q.w);  // three.js takes (x, y, z, w)
    }
    for (const [name, obj] of this.frames) {
      if (!seen.has(name)) {
        this.root.remove(obj);
        this.frames.delete(name);
      }
    }
    this.container.dataset.frames = [...seen].sort().join(',');
    const key = [...seen].sort().join(',');
    if (key !== this.fitted) this.fit(key);
  }

  // Points the camera at the frames shown (once per set of frames, not on every change, so
  // that the user's own view is kept).
  fit(key) {
    this.fitted = key;
    const box = new THREE.Box3();
    for (const obj of this.frames.values()) box.expandByPoint(obj.position);
    if (box.isEmpty()) return;
    const center = box.getCenter(new THREE.Vector3());
    const radius = Math.max(box.getSize(new THREE.Vector3()).length() / 2, 0.5);
    this.controls.target.copy(center);
    this.camera.position.copy(center).add(new THREE.Vector3(0.9, -1.3, 1.1).normalize().multiplyScalar(radius * 4.5));
    this.controls.update();
  }
}
