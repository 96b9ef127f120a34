// Two meshes side by side in one WebGL canvas (left: source, right: target), one shared camera driven by one
// OrbitControls, so the two views are linked. Each mesh is shown normalised (bounding-box centre at the origin,
// bounding radius 1); picking and markers work in model units and convert.
import {
  BufferAttribute, BufferGeometry, Color, DirectionalLight, HemisphereLight, Mesh, MeshLambertMaterial,
  MeshBasicMaterial, PerspectiveCamera, Raycaster, Scene, SphereGeometry, Vector2, Vector3, WebGLRenderer,
} from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';

const SLOTS = ['src', 'tgt'];
const DRAG_PIXELS = 5;

export class Viewer {
  /**
   * @param {HTMLCanvasElement} canvas
   * @param {{onPick?: (pick: {slot: string, face: number, bary: number[], vertex: number}) => void,
   *          onCameraChange?: () => void}} hooks
   */
  constructor(canvas, hooks = {}) {
    this.canvas = canvas;
    this.hooks = hooks;
    this.renderer = new WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(Math.min(2, window.devicePixelRatio || 1));
    this.renderer.setScissorTest(true);
    this.camera = new PerspectiveCamera(35, 1, 0.01, 100);
        this.controls = new OrbitControls(this.camera, canvas);
    this.controls.enableDamping = false;
    this.controls.addEventListener('start', () => { this.userMoved = true; });
    this.controls.addEventListener('change', () => { this.requestRender(); if (hooks.onCameraChange) hooks.onCameraChange(); });
    this.slots = {};
    for (const slot of SLOTS) {
      const scene = new Scene();
      scene.background = new Color(0x2a2c30);
      scene.add(new HemisphereLight(0xffffff, 0x404048, 1.1));
      const sun = new DirectionalLight(0xffffff, 1.5);
      scene.add(sun);
      scene.add(sun.target);
      this.slots[slot] = { scene, sun, mesh: null, centre: new Vector3(), scale: 1, markers: [] };
    }
    this.raycaster = new Raycaster();
    this.pending = false;
    this.down = null;
    canvas.addEventListener('pointerdown', (e) => { this.down = { x: e.clientX, y: e.clientY }; });
    canvas.addEventListener('pointerup', (e) => {
      if (!this.down) return;
      const moved = Math.hypot(e.clientX - this.down.x, e.clientY - this.down.y);
      this.down = null;
      if (moved <= DRAG_PIXELS) this.pickAt(e.clientX, e.clientY);
    });
    new ResizeObserver(() => this.resize()).observe(canvas);
    this.resize();
  }

  resize() {
    const w = Math.max(2, this.canvas.clientWidth), h = Math.max(2, this.canvas.clientHeight);
    this.renderer.setSize(w, h, false);
    this.camera.aspect = (w / 2) / h;
    this.camera.updateProjectionMatrix();
    if (!this.userMoved) this.fit();
    this.requestRender();
  }

  /** Shows a mesh: positions #V*3 (model units), indices #F*3. Removes its markers and colours. */
  setMesh(slot, positions, indices) {
    const s = this.slots[slot];
    if (s.mesh) { s.scene.remove(s.mesh); s.mesh.geometry.dispose(); s.mesh.material.dispose(); }
    this.clearMarkers(slot);
    const geom = new BufferGeometry();
    geom.setAttribute('position', new BufferAttribute(new Float32Array(positions), 3));
    geom.setIndex(new BufferAttribute(new Uint32Array(indices), 1));
    geom.computeBoundingBox();
    const centre = geom.boundingBox.getCenter(new Vector3());
    let r = 0;
    const p = geom.attributes.position.array;
    for (let i = 0; i < p.length; i += 3) r = Math.max(r, Math.hypot(p[i] - centre.x, p[i + 1] - centre.y, p[i + 2] - centre.z));
    const scale = r > 0 ? 1 / r : 1;
    geom.computeVertexNormals();
    const grey = new Float32Array(p.length).fill(0.72);
    geom.setAttribute('color', new BufferAttribute(grey, 3));
    const mesh = new Mesh(geom, new MeshLambertMaterial({ vertexColors: true }));
    mesh.scale.setScalar(scale);
    mesh.position.copy(centre).multiplyScalar(-scale);
    s.scene.add(mesh);
    Object.assign(s, { mesh, centre, scale });
    this.requestRender();
  }

  /** Per-vertex colours, #V*3 in [0,1]. */
  setColours(slot, rgb) {
    const s = this.slots[slot];
    if (!s.mesh) return;
    s.mesh.geometry.setAttribute('color', new BufferAttribute(new Float32Array(rgb), 3));
    this.requestRender();
  }

  clearMarkers(slot) {
    const s = this.slots[slot];
    for (const m of s.markers) { s.scene.remove(m); m.geometry.dispose(); m.material.dispose(); }
    s.markers = [];
    this.requestRender();
  }

  /** Adds a marker at a point given in the mesh's model units. */
  addMarker(slot, point, colour = 0xff2bd6) {
    const s = this.slots[slot];
    if (!s.mesh) return;
    const m = new Mesh(new SphereGeometry(0.035, 16, 12), new MeshBasicMaterial({ color: colour, depthTest: false }));
    m.renderOrder = 10;
    m.position.set(point[0], point[1], point[2]).sub(s.centre).multiplyScalar(s.scale);
    s.scene.add(m);
    s.markers.push(m);
    this.requestRender();
  }

  /** Places the camera so that the unit sphere (every normalised mesh) fits in each half, seen from the front. */
  fit() {
    const vfov = (this.camera.fov * Math.PI) / 180;
    const hfov = 2 * Math.atan(Math.tan(vfov / 2) * this.camera.aspect);
    const d = 1.08 / Math.sin(Math.min(vfov, hfov) / 2);
    const dir = new Vector3(0, 0.25, 1).normalize();
    this.controls.target.set(0, 0, 0);
    this.camera.position.copy(dir.multiplyScalar(d));
    this.controls.update();
  }

  /** Camera as [px, py, pz, tx, ty, tz] (normalised view units). */
  getCamera() {
    const p = this.camera.position, t = this.controls.target;
    return [p.x, p.y, p.z, t.x, t.y, t.z];
  }

  setCamera(v) {
    if (!Array.isArray(v) || v.length !== 6 || !v.every(Number.isFinite)) return;
    this.userMoved = true;
    this.camera.position.set(v[0], v[1], v[2]);
    this.controls.target.set(v[3], v[4], v[5]);
    this.controls.update();
    this.requestRender();
  }

  pickAt(clientX, clientY) {
    const rect = this.canvas.getBoundingClientRect();
    const half = rect.width / 2;
    const x = clientX - rect.left, y = clientY - rect.top;
    const slot = x < half ? 'src' : 'tgt';
    const s = this.slots[slot];
    if (!s.mesh) return null;
    const lx = slot === 'src' ? x : x - half;
    const ndc = new Vector2((lx / half) * 2 - 1, -(y / rect.height) * 2 + 1);
    this.raycaster.setFromCamera(ndc, this.camera);
    const hit = this.raycaster.intersectObject(s.mesh, false)[0];
    if (!hit) return null;
    const idx = s.mesh.geometry.index.array, pos = s.mesh.geometry.attributes.position.array;
    const f = hit.faceIndex;
    const corners = [idx[3 * f], idx[3 * f + 1], idx[3 * f + 2]];
    const local = s.mesh.worldToLocal(hit.point.clone());
    const d = corners.map((v) => Math.hypot(pos[3 * v] - local.x, pos[3 * v + 1] - local.y, pos[3 * v + 2] - local.z));
    const vertex = corners[d.indexOf(Math.min(...d))];
    const pick = { slot, face: f, vertex };
    if (this.hooks.onPick) this.hooks.onPick(pick);
    return pick;
  }

  /** Screen position (client pixels) of a vertex of a slot's mesh, for tests. */
  vertexToClient(slot, vertex) {
    const s = this.slots[slot];
    if (!s.mesh) return null;
    const pos = s.mesh.geometry.attributes.position.array;
    const v = new Vector3(pos[3 * vertex], pos[3 * vertex + 1], pos[3 * vertex + 2]);
    s.mesh.localToWorld(v);
    v.project(this.camera);
    const rect = this.canvas.getBoundingClientRect();
    const half = rect.width / 2;
    return { x: rect.left + (slot === 'src' ? 0 : half) + (v.x + 1) / 2 * half, y: rect.top + (1 - v.y) / 2 * rect.height };
  }

  requestRender() {
    if (this.pending) return;
    this.pending = true;
    requestAnimationFrame(() => { this.pending = false; this.render(); });
  }

  render() {
    const size = this.renderer.getSize(new Vector2());
    const half = Math.floor(size.x / 2);
    SLOTS.forEach((slot, i) => {
      const s = this.slots[slot];
      s.sun.position.copy(this.camera.position).add(new Vector3(0.5, 1, 0));
      s.sun.target.position.copy(this.controls.target);
      const x = i * half, w = i === 0 ? half : size.x - half;
      this.renderer.setViewport(x, 0, w, size.y);
      this.renderer.setScissor(x, 0, w, size.y);
      this.renderer.render(s.scene, this.camera);
    });
  }
}
