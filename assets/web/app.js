// The authoring page of `choreo serve`: choose or upload a song, the song's timeline (bar
// numbers, a ruler to seek and scrub, zoom, loops), the whole dance in 3D, and a bar's 6
// candidates (2 x 3) with like, reject, shortlist, use, more, free, undo and redo, every one by
// keyboard too. The server sends poses in a compact binary payload (the figure once, each
// frame's root as float32 and the other points as int16 millimetres from it); one WebGL
// renderer draws the dance and every preview, each in its own region of one canvas (the
// three.js manual's "multiple scenes" pattern).

import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const $ = (id) => document.getElementById(id);
const audio = new Audio();
audio.preload = 'auto';

// What the tests (and a curious person in the console) can read.
const app = (window.choreo = {
  session: null, state: null, round: null, busy: 0, errors: [], version: -1, danceFrame: 0,
  selected: 0, rangeEnd: null, zoom: 1, cursor: null, shortlist: {}, fps: 0, songs: [],
  // Whether the dance is a couple's (null until the first dance is drawn: no mirror before).
  payloadBytes: 0, couple: null,
});

function status(text, error = false) {
  $('status').innerHTML = '';
  const s = document.createElement('span');
  s.textContent = text;
  if (error) s.className = 'error';
  $('status').appendChild(s);
}

async function request(method, path, body, raw = false) {
  app.busy++;
  try {
    const init = { method };
    if (body instanceof Blob || body instanceof ArrayBuffer) init.body = body;
    else if (body !== undefined) {
      init.headers = { 'content-type': 'application/json' };
      init.body = JSON.stringify(body);
    }
    const r = await fetch(path, init);
    if (!r.ok) {
      const json = await r.json().catch(() => ({ error: `${r.status} ${r.statusText}` }));
      const e = new Error(json.error || `${r.status}`);
      e.status = r.status;
      throw e;
    }
    return raw ? await r.arrayBuffer() : await r.json();
  } catch (e) {
    app.errors.push(String(e.message || e));
    status(String(e.message || e), true);
    // A session ended to make room while the server was full comes back from its log.
    if (e.status === 410 && app.session) {
      const b = document.createElement('button');
      b.id = 'resume';
      b.textContent = 'Resume this session';
      b.setAttribute('aria-label', 'Resume this session from its log');
      b.addEventListener('click', () => act(async () => {
        await setState(await api('POST', `/api/sessions/${app.session}/resume`));
        status('Resumed from its log.');
      }));
      $('status').appendChild(b);
    }
    throw e;
  } finally {
    app.busy--;
  }
}
const api = (method, path, body) => request(method, path, body);
const binary = (path) => request('GET', path, undefined, true);

// One action at a time: a key or click while another action is on its way to the server is
// ignored (the page shows it is busy), so two never race for the session.
let acting = false;
async function act(fn) {
  if (acting) return;
  acting = true;
  document.body.classList.add('acting');
  try {
    await fn();
  } catch (e) {
    // A request's error is already shown by request(); anything else is the page's own fault.
    if (!(e && e.status)) {
      app.errors.push(`page: ${e && e.stack ? e.stack : e}`);
      status(`Something went wrong on the page: ${e && e.message ? e.message : e}`, true);
    }
  } finally {
    acting = false;
    document.body.classList.remove('acting');
  }
}

// ---------------------------------------------------------------- the payload

// Reads the server's "CHPO" payload (src/render/poses.rs documents it): one entry per dancer.
function decodePoses(buf) {
  const dv = new DataView(buf);
  const magic = String.fromCharCode(...new Uint8Array(buf, 0, 4));
  if (magic !== 'CHPO' || dv.getUint32(4, true) !== 1) throw new Error('the server sent poses this page cannot read');
  const n = dv.getUint32(8, true);
  const header = JSON.parse(new TextDecoder().decode(new Uint8Array(buf, 12, n)));
  let at = 12 + n;
  return header.dancers.map((d) => {
    const root = new Float32Array(buf, at, d.frames * 3);
    at += d.frames * 12;
    const off = new Int16Array(buf, at, d.frames * d.visible.length * 3);
    at += d.frames * d.visible.length * 6;
    at = Math.ceil(at / 4) * 4;
    const vi = new Int32Array(d.points).fill(-1);
    d.visible.forEach((j, i) => { vi[j] = i; });
    return { ...d, root, off, vi };
  });
}

// ---------------------------------------------------------------- the clock

const clock = { playing: false, t0: 0, off: 0, loop: null };
const mod = (a, n) => ((a % n) + n) % n;

function musicTime() {
  let t = clock.off;
  if (clock.playing) {
    t = clock.off + (performance.now() - clock.t0) / 1000;
    // The audio's own clock where it is really playing: the dance follows the music, and the
    // page's clock is set to it again each frame so that the two never part for good.
    if (!audio.paused && audio.currentTime > 0) {
      t = audio.currentTime;
      clock.off = t;
      clock.t0 = performance.now();
    }
  }
  if (clock.loop && (t >= clock.loop.end || t < clock.loop.start)) {
    t = clock.loop.start + mod(t - clock.loop.start, clock.loop.end - clock.loop.start);
    seek(t);
  }
  return t;
}

function seek(t) {
  const d = app.state?.duration_s ?? 0;
  t = Math.max(0, d ? Math.min(t, d) : t);
  clock.off = t;
  clock.t0 = performance.now();
  try { audio.currentTime = t; } catch (_) { /* not loaded yet */ }
  reframe = true;
}

function play(loop, from) {
  clock.loop = loop;
  const start = loop ? loop.start : from ?? (clock.off >= (app.state?.duration_s ?? 0) - 0.05 ? 0 : clock.off);
  seek(start);
  clock.playing = true;
  audio.play().catch(() => { /* no audio device: the clock runs alone */ });
  updatePlayButtons();
}

function pause() {
  clock.off = musicTime();
  clock.playing = false;
  clock.loop = null;
  audio.pause();
  updatePlayButtons();
}

function updatePlayButtons() {
  $('play').innerHTML = clock.playing && !clock.loop ? '&#10073;&#10073; Pause' : '&#9654; Play';
  $('play-bar').innerHTML = clock.playing && clock.loop && app.round ? '&#10073;&#10073; Bar' : '&#9654; Bar';
  $('loop').setAttribute('aria-pressed', String(!!(clock.playing && clock.loop)));
}

// ---------------------------------------------------------------- drawing dancers

const UP = new THREE.Vector3(0, 1, 0);
const SPHERE = new THREE.SphereGeometry(1, 10, 6);
const CYLINDER = new THREE.CylinderGeometry(1, 1, 1, 8, 1, true);
// Lambert shading: the videos' look at a fraction of the standard material's cost per pixel.
const MATERIAL = new THREE.MeshLambertMaterial();
const CONTACT = new THREE.Color(0xffc727);
// Left arm and leg warmer, right cooler, the rest the dancer's own colour.
const LEFT = new THREE.Color(0xd2453c), RIGHT = new THREE.Color(0x2e9e6a);

function textSprite(text) {
  const c = document.createElement('canvas');
  c.width = 128; c.height = 48;
  const g = c.getContext('2d');
  g.font = 'bold 30px sans-serif';
  g.fillStyle = '#9a5a2a';
  g.textAlign = 'center';
  g.fillText(text, 64, 34);
  const s = new THREE.Sprite(new THREE.SpriteMaterial({ map: new THREE.CanvasTexture(c), depthWrite: false }));
  s.scale.set(0.8, 0.3, 1);
  return s;
}

// The floor: a grid, its front edge marked (the audience's side, +z) with an arrow and a word.
function floor(scene) {
  const grid = new THREE.GridHelper(20, 40, 0xb8bec9, 0xd5d9e0);
  grid.position.y = 0.001;
  scene.add(grid);
  // No ground mesh: the background is the floor's colour (one full view of shading less,
  // which software GL feels).
  const shape = new THREE.Shape([new THREE.Vector2(-0.35, 0), new THREE.Vector2(0.35, 0), new THREE.Vector2(0, 0.45)]);
  const arrow = new THREE.Mesh(new THREE.ShapeGeometry(shape), new THREE.MeshBasicMaterial({ color: 0xd9703a }));
  arrow.rotation.x = -Math.PI / 2;
  arrow.rotation.z = Math.PI;
  arrow.position.set(0, 0.003, 3.2);
  scene.add(arrow);
  const front = textSprite('front');
  front.position.set(0, 0.25, 3.9);
  scene.add(front);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x9aa3b0, 1.6));
  const sun = new THREE.DirectionalLight(0xffffff, 1.4);
  sun.position.set(3, 6, 4);
  scene.add(sun);
  scene.background = new THREE.Color(0xeef0f3);
}

function blobTexture() {
  const c = document.createElement('canvas');
  c.width = c.height = 64;
  const g = c.getContext('2d');
  const grad = g.createRadialGradient(32, 32, 0, 32, 32, 32);
  grad.addColorStop(0, 'rgba(0,0,0,0.45)');
  grad.addColorStop(1, 'rgba(0,0,0,0)');
  g.fillStyle = grad;
  g.fillRect(0, 0, 64, 64);
  return new THREE.CanvasTexture(c);
}
const BLOB = new THREE.MeshBasicMaterial({ map: blobTexture(), transparent: true, depthWrite: false });

// One dancer: a capsule body (a sphere per visible joint, a cylinder per visible limb), drawn
// as two instanced meshes; a larger head, feet that light up in contact, a blob shadow.
class Figure {
  constructor(scene, poses) {
    this.poses = poses;
    this.scene = scene;
    const base = new THREE.Color().setRGB(...poses.color, THREE.SRGBColorSpace);
    this.left = base.clone().lerp(LEFT, 0.6);
    this.right = base.clone().lerp(RIGHT, 0.6);
    const tint = (j) => (poses.side[j] < 0 ? this.left : poses.side[j] > 0 ? this.right : base);
    this.joints = [];
    this.limbs = [];
    for (const j of poses.visible) {
      const r = j === poses.head ? Math.max(0.1, poses.joint_radius[j] * 1.9) : poses.joint_radius[j];
      this.joints.push({ j, r, color: tint(j) });
      const p = poses.parents[j];
      if (p >= 0 && !poses.hidden[p]) this.limbs.push({ j, p, r: poses.radius[j], color: tint(j) });
    }
    this.spheres = new THREE.InstancedMesh(SPHERE, MATERIAL, Math.max(1, this.joints.length));
    this.cylinders = new THREE.InstancedMesh(CYLINDER, MATERIAL, Math.max(1, this.limbs.length));
    this.joints.forEach((x, i) => this.spheres.setColorAt(i, x.color));
    this.limbs.forEach((x, i) => this.cylinders.setColorAt(i, x.color));
    for (const m of [this.spheres, this.cylinders]) {
      m.frustumCulled = false;
      scene.add(m);
    }
    this.shadow = new THREE.Mesh(new THREE.PlaneGeometry(1, 1), BLOB);
    this.shadow.rotation.x = -Math.PI / 2;
    this.shadow.position.y = 0.002;
    this.shadow.scale.setScalar(1.1);
    scene.add(this.shadow);
    this.a = new THREE.Vector3();
    this.b = new THREE.Vector3();
    this.m = new THREE.Matrix4();
    this.q = new THREE.Quaternion();
    this.s = new THREE.Vector3();
    this.d = new THREE.Vector3();
  }
  point(f, j, out) {
    const P = this.poses, r = f * 3;
    const i = P.vi[j];
    if (j === 0 || i < 0) return out.set(P.root[r], P.root[r + 1], P.root[r + 2]);
    const k = (f * P.visible.length + i) * 3;
    return out.set(P.root[r] + P.off[k] / 1000, P.root[r + 1] + P.off[k + 1] / 1000, P.root[r + 2] + P.off[k + 2] / 1000);
  }
  frameAt(t) {
    const P = this.poses;
    return Math.max(0, Math.min(P.frames - 1, Math.round((t - P.start_s) * P.fps)));
  }
  show(f) {
    const { a, b, m, q, s, d } = this;
    this.joints.forEach((x, i) => {
      this.point(f, x.j, a);
      m.compose(a, q.identity(), s.setScalar(x.r));
      this.spheres.setMatrixAt(i, m);
      if (this.poses.feet[x.j] && x.j !== this.poses.head) this.spheres.setColorAt(i, a.y < 0.06 ? CONTACT : x.color);
    });
    this.limbs.forEach((x, i) => {
      this.point(f, x.j, a);
      this.point(f, x.p, b);
      d.copy(a).sub(b);
      const len = d.length();
      if (len > 1e-6) q.setFromUnitVectors(UP, d.divideScalar(len));
      else q.identity();
      m.compose(a.add(b).multiplyScalar(0.5), q, s.set(x.r, Math.max(len, 1e-4), x.r));
      this.cylinders.setMatrixAt(i, m);
    });
    for (const mesh of [this.spheres, this.cylinders]) {
      mesh.instanceMatrix.needsUpdate = true;
      if (mesh.instanceColor) mesh.instanceColor.needsUpdate = true;
    }
    this.point(f, 0, a);
    this.shadow.position.x = a.x;
    this.shadow.position.z = a.z;
  }
  // Grows `box` by the figure's visible points on frame f.
  bound(f, box) {
    for (const x of this.joints) box.expandByPoint(this.point(f, x.j, this.a));
    return box;
  }
  dispose() {
    for (const o of [this.spheres, this.cylinders]) {
      this.scene.remove(o);
      o.dispose();
    }
    this.scene.remove(this.shadow);
    this.shadow.geometry.dispose();
  }
}

// ---------------------------------------------------------------- one renderer, many views

const canvas = $('gl');
const renderer = new THREE.WebGLRenderer({ canvas, antialias: false, alpha: true });
renderer.setPixelRatio(1);
renderer.setClearColor(0x000000, 0);

// A region of the page (an element) with its own scene and camera, drawn by the one renderer.
class View {
  constructor(el, orbit) {
    this.el = el;
    this.scene = new THREE.Scene();
    floor(this.scene);
    this.camera = new THREE.PerspectiveCamera(32, 1, 0.05, 200);
    this.camera.position.set(1.5, 2.4, 6.5);
    this.controls = orbit ? new OrbitControls(this.camera, el) : null;
    if (this.controls) {
      this.controls.target.set(0, 0.9, 0);
      this.controls.enableDamping = true;
      this.controls.addEventListener('start', () => { this.userMoved = true; });
    }
    this.figures = [];
  }
  setDancers(dancers) {
    for (const f of this.figures) f.dispose();
    this.figures = dancers.map((p) => new Figure(this.scene, p));
  }
  show(f) {
    for (const fig of this.figures) fig.show(f);
  }
  frameAt(t) {
    return this.figures.length ? this.figures[0].frameAt(t) : 0;
  }
  box(frames) {
    const box = new THREE.Box3();
    for (const f of frames) for (const fig of this.figures) fig.bound(f, box);
    return box;
  }
  rect() {
    return this.el.getBoundingClientRect();
  }
  // Frames the dancers' box: the target moves to its centre (at once, or `follow` of the way),
  // and the camera backs off along its own direction until the whole box is in view.
  frame(box, follow = 1) {
    if (box.isEmpty()) return;
    this.lastBox = box;
    const c = box.getCenter(new THREE.Vector3());
    const target = this.controls ? this.controls.target : (this.target ||= c.clone());
    const offset = this.camera.position.clone().sub(target);
    target.lerp(c, follow);
    const r = box.getBoundingSphere(new THREE.Sphere()).radius + target.distanceTo(c);
    const vfov = (this.camera.fov * Math.PI) / 180;
    const hfov = 2 * Math.atan(Math.tan(vfov / 2) * Math.max(0.2, this.camera.aspect));
    const need = (1.25 * Math.max(r, 0.6)) / Math.sin(Math.min(vfov, hfov) / 2);
    const dist = follow < 1 || this.userMoved ? Math.max(offset.length(), need) : need;
    this.camera.position.copy(target).add(offset.normalize().multiplyScalar(dist));
    this.camera.lookAt(target);
  }
  // The dancers' bounding box on screen in the view's pixels, on frame f (for the tests).
  screenBox(f) {
    const r = this.rect(), v = new THREE.Vector3();
    let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
    this.camera.updateMatrixWorld();
    for (const fig of this.figures) {
      for (const x of fig.joints) {
        fig.point(f, x.j, v).project(this.camera);
        const px = ((v.x + 1) / 2) * r.width, py = ((1 - v.y) / 2) * r.height;
        x0 = Math.min(x0, px); x1 = Math.max(x1, px); y0 = Math.min(y0, py); y1 = Math.max(y1, py);
      }
    }
    return { x0, y0, x1, y1, width: r.width, height: r.height };
  }
}

const views = [];
// The canvas covers only the union of the views on screen (less to clear and to composite),
// moved when that changes (a panel opened, a scroll, a resize).
const placed = { x: -1, y: -1, w: -1, h: -1 };
function drawViews() {
  const W = window.innerWidth, H = window.innerHeight;
  const shown = [];
  let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
  for (const v of views) {
    if (v.hidden()) continue;
    const r = v.view.rect();
    if (r.width < 2 || r.height < 2 || r.bottom < 0 || r.top > H || r.right < 0 || r.left > W) continue;
    shown.push([v, r]);
    x0 = Math.min(x0, r.left); y0 = Math.min(y0, r.top); x1 = Math.max(x1, r.right); y1 = Math.max(y1, r.bottom);
  }
  if (!shown.length) return;
  x0 = Math.max(0, Math.floor(x0)); y0 = Math.max(0, Math.floor(y0));
  x1 = Math.min(W, Math.ceil(x1)); y1 = Math.min(H, Math.ceil(y1));
  const w = x1 - x0, h = y1 - y0;
  if (placed.x !== x0 || placed.y !== y0 || placed.w !== w || placed.h !== h) {
    Object.assign(canvas.style, { left: `${x0}px`, top: `${y0}px`, width: `${w}px`, height: `${h}px` });
    renderer.setSize(w, h, false);
    Object.assign(placed, { x: x0, y: y0, w, h });
  }
  // Transparent outside the views (each scene's background sets the clear colour it draws with).
  renderer.setClearColor(0x000000, 0);
  renderer.setScissorTest(false);
  renderer.clear();
  renderer.setScissorTest(true);
  for (const [v, r] of shown) {
    const aspect = r.width / r.height;
    if (v.view.camera.aspect !== aspect) {
      v.view.camera.aspect = aspect;
      v.view.camera.updateProjectionMatrix();
      // A view of another shape frames its dancers again.
      if (v.view === dance) showDance(musicTime(), true);
      else if (v.view.lastBox) v.view.frame(v.view.lastBox);
    }
    const left = r.left - x0, y = h - (r.bottom - y0);
    renderer.setViewport(left, y, r.width, r.height);
    renderer.setScissor(left, y, r.width, r.height);
    renderer.render(v.view.scene, v.view.camera);
  }
}

// ---------------------------------------------------------------- the dance

const dance = new View($('dance'), true);
views.push({ view: dance, hidden: () => false });
let reframe = true;

function showDance(t, snap = false) {
  if (!dance.figures.length) return;
  const f = dance.frameAt(t);
  app.danceFrame = f;
  dance.show(f);
  // The dancer always in view: framed at once after a step or a seek, followed while it plays.
  dance.frame(dance.box([f]), reframe || snap ? 1 : 0.08);
  reframe = false;
  dance.controls.update();
}
app.danceBox = () => dance.screenBox(app.danceFrame);

async function loadDance() {
  const buf = await binary(`/api/sessions/${app.session}/dance`);
  app.payloadBytes = buf.byteLength;
  const dancers = decodePoses(buf);
  dance.setDancers(dancers);
  app.version = app.state.version;
  dance.userMoved = false;
  reframe = true;
  const P = dancers[0];
  // The legend shows the first dancer's own left and right colours.
  const fig = dance.figures[0];
  document.querySelector('.limb-legend .left').style.background = `#${fig.left.getHexString(THREE.SRGBColorSpace)}`;
  document.querySelector('.limb-legend .right').style.background = `#${fig.right.getHexString(THREE.SRGBColorSpace)}`;
  $('export-follow').hidden = dancers.length < 2;
  app.couple = dancers.length === 2;
  $('mirror').disabled = app.couple;
  $('mirror').title = app.couple ? 'A couple is not mirrored: the partners\' hold would change hands' : MIRROR_TITLE;
  $('dance-info').textContent = `${dancers.length === 2 ? 'a couple, ' : ''}${(P.frames / P.fps).toFixed(1)} s`;
}

// ---------------------------------------------------------------- the timeline

const bars = () => app.state?.bars ?? [];
const songSpan = () => [0, app.state?.duration_s || 1];

function selectedRange() {
  const a = app.selected, b = app.rangeEnd ?? app.selected;
  return [Math.min(a, b), Math.max(a, b)];
}

function barLabel(b) {
  const kept = (app.shortlist[b.bar] || []).length;
  const how = (b.fixed ? 'fixed by you' : 'filled in by the system') + (b.mirrored ? ', mirrored' : '');
  const smooth = b.s_seg != null ? `, joins ${b.s_seg.toFixed(2)} smoothly` : '';
  return `Bar ${b.bar + 1}, ${b.start_s.toFixed(1)} s: ${how}${kept ? `, ${kept} on the shortlist` : ''}${b.rounds ? `, searched ${b.rounds} rounds` : ''}${smooth}`;
}

function renderTimeline() {
  const s = app.state;
  if (!s) return;
  const tl = $('timeline');
  tl.innerHTML = '';
  $('timeline-inner').style.width = `${100 * app.zoom}%`;
  const [t0, t1] = songSpan();
  const maxRms = Math.max(...s.bars.map((b) => b.rms), 1e-9);
  const [lo, hi] = selectedRange();
  for (const b of s.bars) {
    const el = document.createElement('button');
    const kept = (app.shortlist[b.bar] || []).length > 0;
    el.className = 'bar' + (b.fixed ? ' fixed' : ' filled') + (b.rounds > 0 ? ' searched' : '') + (kept ? ' kept' : '')
      + (b.mirrored ? ' mirrored' : '')
      + (app.round && app.round.bar === b.bar ? ' open' : '') + (b.bar >= lo && b.bar <= hi ? ' selected' : '');
    el.dataset.bar = b.bar;
    el.dataset.segment = b.segment;
    el.tabIndex = b.bar === app.selected ? 0 : -1;
    el.style.left = `${(100 * (b.start_s - t0)) / (t1 - t0)}%`;
    el.style.width = `${(100 * (b.end_s - b.start_s)) / (t1 - t0)}%`;
    el.setAttribute('aria-label', barLabel(b));
    el.title = `${barLabel(b)}\n${b.source}`;
    const level = document.createElement('div');
    level.className = 'level';
    level.style.height = `${Math.max(8, (70 * b.rms) / maxRms)}%`;
    el.appendChild(level);
    const num = Object.assign(document.createElement('span'), { className: 'num', textContent: String(b.bar + 1) });
    el.appendChild(num);
    if (kept) el.appendChild(Object.assign(document.createElement('span'), { className: 'star', textContent: '\u2605' }));
    if (b.mirrored) el.appendChild(Object.assign(document.createElement('span'), { className: 'mirror', textContent: '\u21c4' }));
    for (const t of b.beats_s.slice(0, -1)) {
      const tick = document.createElement('span');
      tick.className = 'beat';
      tick.style.left = `${(100 * (t - b.start_s)) / (b.end_s - b.start_s)}%`;
      el.appendChild(tick);
    }
    el.addEventListener('click', (ev) => {
      if (ev.shiftKey) {
        app.rangeEnd = b.bar;
        renderTimeline();
        return;
      }
      selectBar(b.bar, false);
      act(() => openBar(b.bar));
    });
    tl.appendChild(el);
  }
  renderRuler();
  const sel = s.bars[app.selected];
  $('mirror').setAttribute('aria-pressed', String(!!sel?.mirrored));
  $('mirror').disabled = app.couple !== false;
  $('undo').disabled = !s.can_undo;
  $('redo').disabled = !s.can_redo;
  $('song').textContent = `${s.tempo_bpm.toFixed(1)} beats a minute, ${s.bars.length} bars; ${s.db} (${s.segments} segments)`;
  updatePosition();
}

function renderRuler() {
  const r = $('ruler');
  r.innerHTML = '';
  const [t0, t1] = songSpan();
  const len = t1 - t0;
  const px = $('timeline-scroll').clientWidth * app.zoom;
  // A label every 1, 2, 5, 10, 15, 30 or 60 s, at least 60 px apart.
  const step = [1, 2, 5, 10, 15, 30, 60].find((s) => (s / len) * px >= 60) ?? 60;
  for (let t = Math.ceil(t0 / step) * step; t <= t1; t += step) {
    const tick = document.createElement('span');
    tick.className = 'tick';
    tick.style.left = `${(100 * (t - t0)) / len}%`;
    tick.textContent = `${Math.floor(t / 60)}:${String(Math.round(t % 60)).padStart(2, '0')}`;
    r.appendChild(tick);
  }
  r.setAttribute('aria-valuemax', String(Math.round(t1)));
}

function timeAt(clientX) {
  const r = $('timeline-inner').getBoundingClientRect();
  const [t0, t1] = songSpan();
  return t0 + ((clientX - r.left) / r.width) * (t1 - t0);
}

// Click the ruler to seek, drag to scrub (the dance follows while paused too).
let scrubbing = false;
$('ruler').addEventListener('pointerdown', (e) => {
  scrubbing = true;
  $('ruler').setPointerCapture(e.pointerId);
  seek(timeAt(e.clientX));
});
$('ruler').addEventListener('pointermove', (e) => { if (scrubbing) seek(timeAt(e.clientX)); });
$('ruler').addEventListener('pointerup', () => { scrubbing = false; });

// The playhead moves by a transform (no layout each frame); the ruler's value in whole seconds.
function movePlayhead(t) {
  const [t0, t1] = songSpan();
  const w = $('timeline-inner').clientWidth;
  $('playhead').style.transform = `translateX(${w * Math.max(0, Math.min(1, (t - t0) / (t1 - t0)))}px)`;
  const s = String(Math.round(t));
  if ($('ruler').getAttribute('aria-valuenow') !== s) $('ruler').setAttribute('aria-valuenow', s);
}

function updatePosition() {
  const [lo, hi] = selectedRange();
  $('position').textContent = lo === hi ? `Bar ${lo + 1} of ${bars().length}` : `Bars ${lo + 1} to ${hi + 1} of ${bars().length}`;
}

function selectBar(k, focus = true, extend = false) {
  const n = bars().length;
  if (!n) return;
  k = Math.max(0, Math.min(n - 1, k));
  if (extend) app.rangeEnd = k;
  else {
    app.selected = k;
    app.rangeEnd = null;
  }
  renderTimeline();
  const el = $('timeline').querySelector(`[data-bar="${extend ? app.selected : k}"]`);
  const shown = $('timeline').querySelector(`[data-bar="${k}"]`);
  if (shown) shown.scrollIntoView({ block: 'nearest', inline: 'nearest' });
  if (focus && el) el.focus();
}

function setZoom(z) {
  app.zoom = Math.max(1, Math.min(32, z));
  renderTimeline();
  const el = $('timeline').querySelector(`[data-bar="${app.selected}"]`);
  if (el) el.scrollIntoView({ block: 'nearest', inline: 'center' });
}

async function setState(s) {
  app.state = s;
  app.shortlist = Object.fromEntries(s.bars.filter((b) => b.shortlist.length).map((b) => [b.bar, b.shortlist]));
  if (app.selected >= s.bars.length) app.selected = 0;
  renderTimeline();
  if (s.version !== app.version) await loadDance();
  reframe = true;
  renderShortlist();
  refreshCells();
  status(`Ready (server ${s.server_ms.toFixed(0)} ms).`);
}

// ---------------------------------------------------------------- the shortlist

// Kept by the session (a step in its log, so undo takes it back and a resumed session has
// it), per bar, across rounds.
function toggleShortlist(bar, segment) {
  const keep = !(app.shortlist[bar] || []).includes(segment);
  act(async () => {
    await setState(await api('POST', `/api/sessions/${app.session}/shortlist`, { bar, segment, keep }));
    status(keep ? `Segment ${segment} is on bar ${bar + 1}'s shortlist.` : `Segment ${segment} is off the shortlist.`);
  });
}

function renderShortlist() {
  const el = $('shortlist');
  el.innerHTML = '';
  if (!app.round) return;
  const l = app.shortlist[app.round.bar] || [];
  el.appendChild(Object.assign(document.createElement('span'), {
    className: 'meta',
    textContent: l.length ? `Shortlist for bar ${app.round.bar + 1}:` : 'Shortlist: star a candidate (S) to keep it for this bar across rounds.',
  }));
  for (const seg of l) {
    const chip = Object.assign(document.createElement('span'), { className: 'chip' });
    chip.dataset.segment = seg;
    chip.appendChild(Object.assign(document.createElement('span'), { textContent: `\u2605 segment ${seg}` }));
    const use = Object.assign(document.createElement('button'), { textContent: 'Use', className: 'use-kept' });
    use.setAttribute('aria-label', `Use shortlisted segment ${seg} on bar ${app.round.bar + 1}`);
    use.addEventListener('click', () => act(() => fixSegment(seg)));
    const drop = Object.assign(document.createElement('button'), { textContent: '\u00d7' });
    drop.setAttribute('aria-label', `Take segment ${seg} off the shortlist`);
    drop.addEventListener('click', () => toggleShortlist(app.round.bar, seg));
    chip.append(use, drop);
    el.appendChild(chip);
  }
}

// ---------------------------------------------------------------- a bar's candidates

const cells = [];
for (let i = 0; i < 6; i++) {
  const cell = document.createElement('div');
  cell.className = 'cell';
  cell.dataset.index = i;
  cell.tabIndex = 0;
  const region = document.createElement('div');
  region.className = 'preview view';
  const caption = document.createElement('div');
  caption.className = 'caption';
  const actions = document.createElement('div');
  actions.className = 'actions';
  const mk = (cls, text, key) => {
    const b = Object.assign(document.createElement('button'), { className: cls, textContent: text });
    b.setAttribute('aria-keyshortcuts', key);
    return b;
  };
  const like = mk('like-btn', 'Like', String(i + 1));
  const reject = mk('reject-btn', 'Reject', `Shift+${i + 1}`);
  const star = mk('star-btn', '\u2606 Keep', 'S');
  const use = mk('use-btn', 'Use this', 'F');
  actions.append(like, reject, star, use);
  cell.append(region, caption, actions);
  $('grid').appendChild(cell);
  const view = new View(region, false);
  const c = { i, cell, caption, view, like, reject, star, use, segment: null };
  views.push({ view, hidden: () => !app.round || cell.hidden || $('candidates-panel').hidden });
  like.addEventListener('click', () => act(() => judge(c, 'like')));
  reject.addEventListener('click', () => act(() => judge(c, 'reject')));
  star.addEventListener('click', () => toggleShortlist(app.round.bar, c.segment));
  use.addEventListener('click', () => act(() => fixSegment(c.segment)));
  cell.addEventListener('focus', () => setCursor(i));
  cells.push(c);
}

function setCursor(i) {
  app.cursor = i;
  cells.forEach((c) => c.cell.classList.toggle('cursor', c.i === i));
}

function refreshCells() {
  if (!app.round) return;
  const kept = app.shortlist[app.round.bar] || [];
  for (const c of cells) {
    if (c.cell.hidden || c.segment == null) continue;
    const on = kept.includes(c.segment);
    c.star.textContent = on ? '\u2605 Kept' : '\u2606 Keep';
    c.star.setAttribute('aria-pressed', String(on));
    c.star.setAttribute('aria-label', `${on ? 'Take candidate off' : 'Keep candidate'} ${c.i + 1} (segment ${c.segment}) ${on ? 'the' : 'on the'} shortlist`);
    c.cell.classList.toggle('kept', on);
    c.like.setAttribute('aria-pressed', String(c.verdict === 'like'));
    c.reject.setAttribute('aria-pressed', String(c.verdict === 'reject'));
    c.like.setAttribute('aria-label', `Like candidate ${c.i + 1} (segment ${c.segment})`);
    c.reject.setAttribute('aria-label', `Reject candidate ${c.i + 1} (segment ${c.segment})`);
    c.use.setAttribute('aria-label', `Use candidate ${c.i + 1} (segment ${c.segment}) on bar ${app.round.bar + 1}`);
    c.cell.classList.toggle('chosen', app.round.fixed_segment === c.segment);
    c.cell.setAttribute('aria-label', `Candidate ${c.i + 1}: segment ${c.segment}, fit to the music ${c.rel.toFixed(2)}${c.verdict !== 'none' ? `, ${c.verdict}d` : ''}${on ? ', on the shortlist' : ''}`);
  }
}

async function showRound(r) {
  app.round = r;
  $('candidates-panel').hidden = false;
  $('round-title').textContent = `Bar ${r.bar + 1}, round ${r.round + 1}: variety ${r.diversity.toFixed(2)}`;
  $('free').disabled = r.fixed_segment == null;
  $('details-body').textContent = `tau ${r.tau.toFixed(3)} (the music-fit threshold), rho ${r.rho.toFixed(3)} (the variety weight), mean D ${r.diversity.toFixed(3)} (the candidates' mean distance), feedback ${r.feedback}; fit to the music is rel, how smoothly a bar joins is S_seg.`;
  // With the learned feedback, what it has learned so far, in words.
  const words = (r.learned || []).map((l) => `${l.weight > 0 ? 'more' : 'less'} ${l.feature}`);
  $('learned').textContent = r.feedback === 'learned'
    ? (words.length ? `Learned so far: ${words.join(', ')}` : 'Learning from your likes and rejections')
    : '';
  const dancers = decodePoses(await binary(`/api/sessions/${app.session}/previews?bar=${r.bar}`));
  const per = r.dancers_per_candidate || 1;
  r.candidates.forEach((cand, i) => {
    const c = cells[i];
    c.segment = cand.segment;
    c.rel = cand.rel;
    c.cell.hidden = false;
    c.cell.dataset.segment = cand.segment;
    c.view.setDancers(dancers.slice(i * per, (i + 1) * per));
    // A fixed camera, three-quarters from the front, that holds the whole bar's motion.
    c.view.camera.position.set(1.6, 1.5, 4.6);
    c.view.target = null;
    const P = c.view.figures[0].poses;
    const frames = [];
    for (let f = 0; f < P.frames; f += 3) frames.push(f);
    const box = c.view.box(frames);
    c.view.camera.position.add(box.getCenter(new THREE.Vector3()));
    c.view.frame(box);
    c.caption.innerHTML = '';
    // The segment and its fit to the music always show; the take's file gives way where space is short.
    const take = cand.source.split('/').pop();
    const l = Object.assign(document.createElement('span'), { textContent: `${i + 1} \u00b7 segment ${cand.segment} \u00b7 fit to the music ${cand.rel.toFixed(2)}` });
    const rr = Object.assign(document.createElement('span'), { textContent: take, title: cand.source });
    c.caption.append(l, rr);
    setVerdict(c, cand.verdict);
  });
  for (let i = r.candidates.length; i < 6; i++) cells[i].cell.hidden = true;
  if (app.state) app.state.can_undo = r.can_undo;
  $('undo').disabled = !r.can_undo;
  if (r.can_redo !== undefined) $('redo').disabled = !r.can_redo;
  refreshCells();
  renderShortlist();
  renderTimeline();
  status(`Bar ${r.bar + 1}: 6 candidates (server ${r.server_ms.toFixed(0)} ms).`);
}

function setVerdict(c, v) {
  c.verdict = v;
  c.cell.classList.toggle('like', v === 'like');
  c.cell.classList.toggle('reject', v === 'reject');
  refreshCells();
}

// Opens a bar's round (and selects the bar), or shows the open one again after a change
// (`select` false: the selection stays where the person left it).
async function openBar(bar, select = true) {
  if (select) app.selected = bar;
  await showRound(await api('POST', `/api/sessions/${app.session}/open`, { bar }));
}

async function judge(c, v) {
  const verdict = c.verdict === v ? 'none' : v;
  const r = await api('POST', `/api/sessions/${app.session}/judge`, { bar: app.round.bar, segment: c.segment, verdict });
  setVerdict(c, r.verdict);
  const cand = app.round.candidates.find((x) => x.segment === c.segment);
  if (cand) cand.verdict = r.verdict;
  if (app.state) app.state.can_undo = r.can_undo;
  $('undo').disabled = !r.can_undo;
  if (r.can_redo !== undefined) $('redo').disabled = !r.can_redo;
  status(`Candidate ${c.i + 1} ${r.verdict === 'none' ? 'cleared' : `${r.verdict}d`}.`);
}

async function fixSegment(segment) {
  const bar = app.round.bar;
  await setState(await api('POST', `/api/sessions/${app.session}/fix`, { bar, segment }));
  app.round.fixed_segment = segment;
  refreshCells();
  $('free').disabled = false;
  seek(bars()[bar].start_s);
  status(`Segment ${segment} is on bar ${bar + 1}; the other bars were filled in again.`);
}

async function freeBar() {
  const bar = app.round.bar;
  await setState(await api('POST', `/api/sessions/${app.session}/free`, { bar }));
  await openBar(bar, false);
}

async function undoRedo(which) {
  await setState(await api('POST', `/api/sessions/${app.session}/${which}`));
  if (app.round) await openBar(app.round.bar, false);
  status(which === 'undo' ? 'Took back the last step.' : 'Took the step again.');
}

function closeRound() {
  $('candidates-panel').hidden = true;
  app.round = null;
  if (clock.loop) pause();
  renderTimeline();
}

$('more').addEventListener('click', () => act(async () => showRound(await api('POST', `/api/sessions/${app.session}/more`, { bar: app.round.bar }))));
$('free').addEventListener('click', () => act(freeBar));
$('close').addEventListener('click', closeRound);
$('undo').addEventListener('click', () => act(() => undoRedo('undo')));
$('redo').addEventListener('click', () => act(() => undoRedo('redo')));
$('play').addEventListener('click', () => (clock.playing && !clock.loop ? pause() : play(null)));
$('play-bar').addEventListener('click', () => {
  if (clock.playing && clock.loop) return pause();
  if (app.round) play({ start: app.round.start_s, end: app.round.end_s });
});
$('play-from').addEventListener('click', () => play(null, bars()[app.selected]?.start_s ?? 0));
$('loop').addEventListener('click', () => {
  if (clock.playing && clock.loop) return pause();
  const [lo, hi] = selectedRange();
  if (bars().length) play({ start: bars()[lo].start_s, end: bars()[hi].end_s });
});
// Repeat a phrase: copy the selected bars, paste them at the selected bar (each fixed with the
// segment its source bar has; one step, one undo).
$('copy').addEventListener('click', () => {
  const [lo, hi] = selectedRange();
  app.clipboard = { from: lo, bars: hi - lo + 1 };
  $('paste').disabled = false;
  status(`Copied bar${hi > lo ? `s ${lo + 1} to ${hi + 1}` : ` ${lo + 1}`}: choose where they go and paste (V).`);
});
$('paste').addEventListener('click', () => act(async () => {
  const c = app.clipboard;
  if (!c) return;
  const to = app.selected;
  await setState(await api('POST', `/api/sessions/${app.session}/repeat`, { from: c.from, to, bars: c.bars }));
  if (app.round) await openBar(app.round.bar, false);
  selectBar(to, true);
  status(`Bars ${c.from + 1}-${c.from + c.bars} are danced again at ${to + 1}-${to + c.bars}.`);
}));
// Mirror the selected bar's move left-right (it becomes fixed; again: the mirror comes off). A
// couple is not mirrored (the server says why).
const MIRROR_TITLE = $('mirror').title;
$('mirror').addEventListener('click', () => act(async () => {
  const bar = app.selected;
  await setState(await api('POST', `/api/sessions/${app.session}/mirror`, { bar }));
  if (app.round) await openBar(app.round.bar, false);
  selectBar(bar, true);
  const on = app.state.bars[bar].mirrored;
  status(`Bar ${bar + 1} is danced ${on ? 'mirrored, left and right swapped' : 'as it was captured'}; the bars around it were filled in again.`);
}));
$('zoom-in').addEventListener('click', () => setZoom(app.zoom * 2));
$('zoom-out').addEventListener('click', () => setZoom(app.zoom / 2));
$('timeline-scroll').addEventListener('wheel', (e) => {
  if (!e.ctrlKey) return;
  e.preventDefault();
  setZoom(app.zoom * (e.deltaY < 0 ? 1.25 : 0.8));
}, { passive: false });
$('help-btn').addEventListener('click', () => toggleHelp());
$('help-close').addEventListener('click', () => toggleHelp(false));

function toggleHelp(show) {
  const h = $('help');
  const on = show ?? h.hidden;
  h.hidden = !on;
  if (on) $('help-close').focus();
}

// ---------------------------------------------------------------- the keyboard

document.addEventListener('keydown', (e) => {
  if (e.ctrlKey || e.metaKey || e.altKey) return;
  const t = e.target;
  if (t instanceof HTMLInputElement || t instanceof HTMLSelectElement || t instanceof HTMLTextAreaElement) return;
  if (!$('help').hidden) {
    if (e.key === 'Escape' || e.key === '?') { e.preventDefault(); toggleHelp(false); }
    return;
  }
  // Digits by their key position, so Shift+1 is Shift and 1 on every layout.
  const digit = /^Digit([1-6])$/.exec(e.code);
  const key = e.key.length === 1 ? e.key.toLowerCase() : e.key;
  const cand = (i) => (app.round && !cells[i].cell.hidden ? cells[i] : null);
  let done = true;
  if (digit) {
    const c = cand(Number(digit[1]) - 1);
    if (c) {
      setCursor(c.i);
      act(() => judge(c, e.shiftKey ? 'reject' : 'like'));
    }
  } else if (key === ' ' && !(t instanceof HTMLButtonElement)) {
    $('play').click();
  } else if (e.key === 'ArrowRight' || e.key === 'ArrowLeft') {
    const to = (e.shiftKey ? app.rangeEnd ?? app.selected : app.selected) + (e.key === 'ArrowRight' ? 1 : -1);
    selectBar(to, true, e.shiftKey);
  } else if (e.key === 'Home' || e.key === 'End') {
    selectBar(e.key === 'Home' ? 0 : bars().length - 1);
  } else if (e.key === 'Enter' && !(t instanceof HTMLButtonElement && !t.classList.contains('bar'))) {
    act(() => openBar(app.selected));
  } else if (key === 's' && app.round && app.cursor != null && cand(app.cursor)) {
    toggleShortlist(app.round.bar, cells[app.cursor].segment);
  } else if (key === 'f' && app.round && app.cursor != null && cand(app.cursor)) {
    act(() => fixSegment(cells[app.cursor].segment));
  } else if (key === 'm' && app.round) {
    $('more').click();
  } else if (key === 'x' && app.round && !$('free').disabled) {
    act(freeBar);
  } else if (key === 'z') {
    act(() => undoRedo(e.shiftKey ? 'redo' : 'undo'));
  } else if (key === 'c') {
    $('copy').click();
  } else if (key === 'v') {
    $('paste').click();
  } else if (key === 'r' && !$('mirror').disabled) {
    $('mirror').click();
  } else if (key === 'p') {
    $('play-from').click();
  } else if (key === 'l') {
    $('loop').click();
  } else if (key === '+' || key === '=') {
    setZoom(app.zoom * 2);
  } else if (key === '-') {
    setZoom(app.zoom / 2);
  } else if (key === 'e') {
    exportVideo();
  } else if (key === 'g') {
    act(() => toggleGrid());
  } else if (key === 't' && !$('grid-panel').hidden) {
    tap();
  } else if (key === '?') {
    toggleHelp(true);
  } else if (e.key === 'Escape') {
    if (app.round) closeRound();
  } else {
    done = false;
  }
  if (done) e.preventDefault();
});

// ---------------------------------------------------------------- the frame loop

let frames = 0, since = performance.now();
function frame() {
  const t0 = performance.now();
  const t = musicTime();
  showDance(t);
  movePlayhead(t);
  if (app.round) {
    // Previews loop over the bar: on the music's clock while it plays the bar, else on their own.
    const a = app.round.start_s, len = app.round.end_s - app.round.start_s;
    const pt = clock.playing ? a + mod(t - a, len) : a + mod(performance.now() / 1000, len);
    for (const c of cells) {
      if (c.cell.hidden || !c.view.figures.length) continue;
      c.view.show(c.view.frameAt(pt));
    }
  }
  const t1 = performance.now();
  drawViews();
  const t2 = performance.now();
  app.frameMs = [t1 - t0, t2 - t1];
  frames++;
  const now = performance.now();
  if (now - since >= 1000) {
    app.fps = (frames * 1000) / (now - since);
    frames = 0;
    since = now;
  }
  requestAnimationFrame(frame);
}

// ---------------------------------------------------------------- exports

// A video waits in the server's export queue, apart from the searching and fixing: the page
// says where it stands (its place in the queue, then the share rendered) and downloads it
// when it is done.
let exporting = false;
async function exportVideo() {
  if (exporting) return;
  exporting = true;
  try {
    let job = await api('POST', `/api/sessions/${app.session}/export.mp4`);
    app.exportJob = job;
    for (;;) {
      if (job.state === 'queued') status(`Video: number ${job.position} in the export queue…`);
      else if (job.state === 'running') status(`Video: rendering, ${Math.round(job.progress * 100)} %…`);
      else if (job.state === 'failed') { status(`Video failed: ${job.error}`, true); return; }
      if (job.state === 'done') break;
      await new Promise((r) => setTimeout(r, 500));
      job = await api('GET', `/api/sessions/${app.session}/exports/${job.job}`);
      app.exportJob = job;
    }
    status('Video ready.');
    const a = document.createElement('a');
    a.href = job.file;
    a.download = `choreo-${app.session}.mp4`;
    document.body.appendChild(a);
    a.click();
    a.remove();
  } catch (_) {
    /* shown in the status line by request() */
  } finally {
    exporting = false;
  }
}

// ---------------------------------------------------------------- the beat grid

// The corrected beats and bar starts, as the server computes them (src/music/grid.rs): drawn
// while the person corrects, before a new session dances to them.
function correctedGrid(g, c) {
  const det = g.detected.beats_s;
  let beats = det.slice();
  let phase = Math.max(0, det.indexOf(g.detected.bars_s[0]));
  if (c.tap_bpm && det.length) {
    const step = 60 / c.tap_bpm, n = Math.max(0, Math.floor((g.duration_s - det[0]) / step));
    beats = Array.from({ length: n + 1 }, (_, k) => det[0] + k * step);
    phase = 0;
  }
  if (c.tempo_factor === 0.5) {
    beats = beats.filter((_, i) => i % 2 === 0);
    phase = Math.floor(phase / 2);
  } else if (c.tempo_factor === 2) {
    const twice = [];
    for (let i = 0; i + 1 < beats.length; i++) twice.push(beats[i], (beats[i] + beats[i + 1]) / 2);
    if (beats.length) twice.push(beats[beats.length - 1]);
    beats = twice;
    phase *= 2;
  }
  const before = beats.length;
  beats = beats.map((t) => t + c.offset_s).filter((t) => t >= 0 && t <= g.duration_s);
  const dropped = c.offset_s < 0 ? before - beats.length : 0;
  const per = g.beats_per_bar;
  phase = mod(phase - dropped + c.downbeat_shift, per);
  const bars = [];
  for (let k = phase; k + per < beats.length; k += per) bars.push(beats[k]);
  const n = beats.length;
  const bpm = n >= 8 ? (60 * (n - 1)) / (beats[n - 1] - beats[0]) : g.detected.tempo_bpm * c.tempo_factor;
  return { beats, bars, bpm };
}

function drawGrid() {
  const g = app.grid, c = app.pending;
  if (!g) return;
  const cv = $('wave'), ctx = cv.getContext('2d');
  cv.width = cv.clientWidth;
  const W = cv.width, H = cv.height, x = (t) => (t / g.duration_s) * W;
  ctx.clearRect(0, 0, W, H);
  ctx.fillStyle = '#9aa7bd';
  const n = g.waveform_min.length;
  for (let i = 0; i < n; i++) {
    const a = H / 2 - g.waveform_max[i] * (H / 2), b = H / 2 - g.waveform_min[i] * (H / 2);
    ctx.fillRect(x(i * g.waveform_step_s), a, Math.max(1, W / n), Math.max(1, b - a));
  }
  const grid = correctedGrid(g, c);
  ctx.fillStyle = 'rgba(29,35,48,0.35)';
  for (const t of grid.beats) ctx.fillRect(x(t), 0, 1, H);
  ctx.fillStyle = '#d9703a';
  for (const t of grid.bars) ctx.fillRect(x(t) - 1, 0, 2, H);
  const changes = [];
  if (c.tap_bpm) changes.push(`tapped ${c.tap_bpm.toFixed(1)}`);
  if (c.tempo_factor !== 1) changes.push(c.tempo_factor === 2 ? 'double tempo' : 'half tempo');
  if (c.downbeat_shift) changes.push(`downbeat ${c.downbeat_shift > 0 ? '+' : ''}${c.downbeat_shift} beat${Math.abs(c.downbeat_shift) > 1 ? 's' : ''}`);
  if (c.offset_s) changes.push(`nudged ${Math.round(c.offset_s * 1000)} ms`);
  const p = g.proposal;
  const proposal = p ? ` The dances in the database run ${p.low_bpm.toFixed(0)}-${p.high_bpm.toFixed(0)} beats a minute; proposed: ${p.tempo_factor === 1 ? 'the tempo as it is' : p.tempo_factor === 2 ? 'double tempo' : 'half tempo'}.` : '';
  $('grid-info').textContent = `${grid.bpm.toFixed(1)} beats a minute, ${grid.bars.length} bars${changes.length ? ` (${changes.join(', ')})` : ' (as detected)'}.${proposal}`;
  app.gridPreview = grid;
}

async function toggleGrid(show) {
  const on = show ?? $('grid-panel').hidden;
  $('grid-panel').hidden = !on;
  $('grid-btn').setAttribute('aria-expanded', String(on));
  if (!on) return;
  app.grid = await api('GET', `/api/sessions/${app.session}/grid`);
  app.pending = { ...app.grid.correction };
  app.taps = [];
  drawGrid();
  $('grid-half').focus();
}

function correct(f) {
  if (!app.pending) return;
  f(app.pending);
  drawGrid();
}
$('grid-btn').addEventListener('click', () => act(() => toggleGrid()));
$('grid-half').addEventListener('click', () => correct((c) => { c.tempo_factor = c.tempo_factor === 2 ? 1 : 0.5; }));
$('grid-double').addEventListener('click', () => correct((c) => { c.tempo_factor = c.tempo_factor === 0.5 ? 1 : 2; }));
$('grid-earlier').addEventListener('click', () => correct((c) => { c.downbeat_shift = Math.max(-16, c.downbeat_shift - 1); }));
$('grid-later').addEventListener('click', () => correct((c) => { c.downbeat_shift = Math.min(16, c.downbeat_shift + 1); }));
$('grid-nudge-minus').addEventListener('click', () => correct((c) => { c.offset_s = Math.max(-1, Math.round((c.offset_s - 0.01) * 1000) / 1000); }));
$('grid-nudge-plus').addEventListener('click', () => correct((c) => { c.offset_s = Math.min(1, Math.round((c.offset_s + 0.01) * 1000) / 1000); }));
$('grid-reset').addEventListener('click', () => correct((c) => Object.assign(c, { tempo_factor: 1, downbeat_shift: 0, offset_s: 0, tap_bpm: null })));
$('grid-propose').addEventListener('click', () => correct((c) => { if (app.grid.proposal) c.tempo_factor = app.grid.proposal.tempo_factor; }));
// Tap tempo: the median gap of the last taps (a gap over 2 s starts again).
function tap() {
  const now = performance.now() / 1000;
  if (app.taps.length && now - app.taps[app.taps.length - 1] > 2) app.taps = [];
  app.taps.push(now);
  if (app.taps.length >= 4) {
    const gaps = app.taps.slice(1).map((t, i) => t - app.taps[i]).sort((a, b) => a - b);
    const bpm = 60 / gaps[Math.floor(gaps.length / 2)];
    if (bpm >= 30 && bpm <= 300) correct((c) => { c.tap_bpm = Math.round(bpm * 10) / 10; });
  } else {
    $('grid-info').textContent = `Tap ${4 - app.taps.length} more time${app.taps.length === 3 ? '' : 's'} with the beat…`;
  }
}
$('grid-tap').addEventListener('click', tap);
$('grid-apply').addEventListener('click', () => act(async () => {
  const grid = { ...app.pending };
  await newSession(app.state.song, grid);
  toggleGrid(false);
  status(`A new session on the corrected grid: ${app.state.tempo_bpm.toFixed(1)} beats a minute, ${app.state.bars.length} bars.`);
}));

// ---------------------------------------------------------------- songs and sessions

async function loadSongs(current) {
  const list = await api('GET', '/api/songs');
  app.songs = list.songs;
  const sel = $('song-select');
  sel.innerHTML = '';
  for (const s of list.songs) {
    const o = Object.assign(document.createElement('option'), { value: s.id, textContent: s.uploaded ? `${s.name} (uploaded)` : s.name });
    sel.appendChild(o);
  }
  if (current) sel.value = current;
  $('upload-label').hidden = list.upload_limit === 0;
  app.uploadLimit = list.upload_limit;
}

// A session: its links, its shortlist, its song's audio, the dance.
async function useSession(s) {
  sessionStorage.setItem('choreo-session', s.session);
  app.session = s.session;
  app.version = -1;
  app.round = null;
  $('candidates-panel').hidden = true;
  history.replaceState(null, '', `/?session=${s.session}`);
  $('export-bvh').href = `/api/sessions/${s.session}/export.bvh`;
  $('export-follow').href = `/api/sessions/${s.session}/export.follow.bvh`;
  $('export-mp4').href = `/api/sessions/${s.session}/export.mp4`;
  $('export-log').href = `/api/sessions/${s.session}/log.jsonl`;
  pause();
  clock.off = 0;
  audio.src = `/api/sessions/${s.session}/music`;
  await loadSongs(s.song);
  await setState(s);
}

// A new song starts a new session (the old one stays in its log).
async function newSession(song, grid) {
  await useSession(await api('POST', '/api/sessions', song ? (grid ? { song, grid } : { song }) : undefined));
  status(`A new session on ${$('song-select').selectedOptions[0]?.textContent ?? 'the song'}.`);
}

$('song-select').addEventListener('change', (e) => act(() => newSession(e.target.value)));
$('upload').addEventListener('change', (e) => act(async () => {
  const file = e.target.files[0];
  e.target.value = '';
  if (!file) return;
  if (app.uploadLimit && file.size > app.uploadLimit) {
    status(`${file.name}: ${(file.size / 1e6).toFixed(1)} MB, more than this server takes (${(app.uploadLimit / 1e6).toFixed(0)} MB).`, true);
    return;
  }
  status(`Uploading and analysing ${file.name}…`);
  const song = await request('POST', `/api/songs?name=${encodeURIComponent(file.name)}`, file);
  await newSession(song.id);
}));
$('resume-btn').addEventListener('click', () => act(async () => {
  const id = window.prompt('The id of the session to resume (its log is <id>.jsonl in the log folder):', '');
  if (!id) return;
  await useSession(await api('POST', `/api/sessions/${encodeURIComponent(id.trim())}/resume`));
  status('Resumed from its log.');
}));
$('export-mp4').addEventListener('click', (ev) => {
  ev.preventDefault();
  exportVideo();
});
window.addEventListener('resize', () => { renderRuler(); reframe = true; });

async function start() {
  // A reload goes on with its session (kept per tab); a new tab starts its own.
  let s = null;
  // A session named in the address (a resumed one: `choreo serve --resume LOG`), else this tab's.
  const kept = new URLSearchParams(location.search).get('session') || sessionStorage.getItem('choreo-session');
  if (kept) s = await fetch(`/api/sessions/${kept}`).then((r) => (r.ok ? r.json() : null)).catch(() => null);
  // Ended to make room, or from before a restart of the server: back from its log if it can be.
  if (kept && !s) {
    s = await fetch(`/api/sessions/${kept}/resume`, { method: 'POST' }).then((r) => (r.ok ? r.json() : null)).catch(() => null);
  }
  if (!s) s = await api('POST', '/api/sessions');
  await useSession(s);
  requestAnimationFrame(frame);
}

start().catch((e) => status(`could not start: ${e.message || e}`, true));
