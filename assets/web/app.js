// The authoring page of `choreo serve`: the song's timeline, the whole dance in 3D, and a bar's
// 6 candidates (2 x 3) with like, reject, more, use this, free and undo. The server sends poses
// (points per frame, with the renderer's figure: limb and joint radii, head, colour); three.js
// draws them as capsule bodies on a floor with a blob shadow, as the project's videos do.

import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const $ = (id) => document.getElementById(id);
const audio = new Audio('/music');
audio.preload = 'auto';

// What the tests (and a curious person in the console) can read.
const app = (window.choreo = { session: null, state: null, round: null, busy: 0, errors: [], version: -1, danceFrame: 0 });

function status(text, error = false) {
  $('status').innerHTML = '';
  const s = document.createElement('span');
  s.textContent = text;
  if (error) s.className = 'error';
  $('status').appendChild(s);
}

async function api(method, path, body) {
  app.busy++;
  try {
    const r = await fetch(path, { method, headers: body ? { 'content-type': 'application/json' } : {}, body: body ? JSON.stringify(body) : undefined });
    const json = await r.json().catch(() => ({ error: `${r.status} ${r.statusText}` }));
    if (!r.ok) {
      const e = new Error(json.error || `${r.status}`);
      e.status = r.status;
      throw e;
    }
    return json;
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

// One action at a time: a click while another action is on its way to the server is ignored
// (the page shows it is busy), so two clicks never race for the session and a response never
// lands on a round or a bar the person has since left.
let acting = false;
async function act(fn) {
  if (acting) return;
  acting = true;
  document.body.classList.add('acting');
  try {
    await fn();
  } catch (_) {
    /* shown in the status line by api() */
  } finally {
    acting = false;
    document.body.classList.remove('acting');
  }
}

// ---------------------------------------------------------------- the clock

const clock = { playing: false, t0: 0, off: 0, loop: null };
const mod = (a, n) => ((a % n) + n) % n;

function musicTime() {
  let t = clock.off;
  if (clock.playing) {
    t = clock.off + (performance.now() - clock.t0) / 1000;
    // The audio's own clock where it is really playing: the dance follows the music.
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
  clock.off = t;
  clock.t0 = performance.now();
  try { audio.currentTime = t; } catch (_) { /* not loaded yet */ }
}

function play(loop) {
  clock.loop = loop;
  const start = loop ? loop.start : (clock.off >= (app.state?.duration_s ?? 0) - 0.05 ? 0 : clock.off);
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
  $('play-bar').innerHTML = clock.playing && clock.loop ? '&#10073;&#10073; Bar' : '&#9654; Bar';
}

// ---------------------------------------------------------------- drawing a dancer

const UP = new THREE.Vector3(0, 1, 0);

function floor(scene) {
  const grid = new THREE.GridHelper(20, 40, 0xb8bec9, 0xd5d9e0);
  grid.position.y = 0.001;
  scene.add(grid);
  const ground = new THREE.Mesh(new THREE.PlaneGeometry(40, 40), new THREE.MeshLambertMaterial({ color: 0xeef0f3 }));
  ground.rotation.x = -Math.PI / 2;
  scene.add(ground);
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
const BLOB = blobTexture();

// One dancer: a cylinder per visible limb and a sphere per visible joint (a capsule body),
// a larger head, feet that light up in contact, a blob shadow.
class Figure {
  constructor(scene, poses) {
    this.poses = poses;
    this.group = new THREE.Group();
    scene.add(this.group);
    const color = new THREE.Color().setRGB(...poses.color, THREE.SRGBColorSpace);
    this.body = new THREE.MeshStandardMaterial({ color, roughness: 0.55, metalness: 0.05 });
    this.contact = new THREE.MeshStandardMaterial({ color: 0xffc727, roughness: 0.5 });
    const sphere = new THREE.SphereGeometry(1, 16, 12);
    const cyl = new THREE.CylinderGeometry(1, 1, 1, 14, 1, true);
    this.joints = [];
    this.limbs = [];
    for (let j = 0; j < poses.points; j++) {
      if (poses.hidden[j]) continue;
      const r = j === poses.head ? Math.max(0.1, poses.joint_radius[j] * 1.9) : poses.joint_radius[j];
      const m = new THREE.Mesh(sphere, this.body);
      m.scale.setScalar(r);
      this.group.add(m);
      this.joints.push({ j, m });
      const p = poses.parents[j];
      if (p >= 0 && !poses.hidden[p]) {
        const l = new THREE.Mesh(cyl, this.body);
        this.group.add(l);
        this.limbs.push({ j, p, r: poses.radius[j], m: l });
      }
    }
    this.shadow = new THREE.Mesh(new THREE.PlaneGeometry(1, 1), new THREE.MeshBasicMaterial({ map: BLOB, transparent: true, depthWrite: false }));
    this.shadow.rotation.x = -Math.PI / 2;
    this.shadow.position.y = 0.002;
    this.shadow.scale.setScalar(1.1);
    scene.add(this.shadow);
    this.a = new THREE.Vector3();
    this.b = new THREE.Vector3();
  }
  point(f, j, out) {
    const P = this.poses, k = (f * P.points + j) * 3;
    return out.set(P.positions[k] / 1000, P.positions[k + 1] / 1000, P.positions[k + 2] / 1000);
  }
  frameAt(t) {
    const P = this.poses;
    return Math.max(0, Math.min(P.frames - 1, Math.round((t - P.start_s) * P.fps)));
  }
  show(f) {
    for (const { j, m } of this.joints) {
      this.point(f, j, m.position);
      if (this.poses.feet[j] && j !== this.poses.head) m.material = m.position.y < 0.06 ? this.contact : this.body;
    }
    for (const { j, p, r, m } of this.limbs) {
      this.point(f, j, this.a);
      this.point(f, p, this.b);
      const d = this.a.clone().sub(this.b);
      const len = d.length();
      m.position.copy(this.a).add(this.b).multiplyScalar(0.5);
      m.scale.set(r, Math.max(len, 1e-4), r);
      if (len > 1e-6) m.quaternion.setFromUnitVectors(UP, d.divideScalar(len));
    }
    this.point(f, 0, this.a);
    this.shadow.position.x = this.a.x;
    this.shadow.position.z = this.a.z;
  }
  root(f, out = new THREE.Vector3()) {
    return this.point(f, 0, out);
  }
  dispose(scene) {
    scene.remove(this.group);
    scene.remove(this.shadow);
    // Free what this figure made on the GPU (a round's 6 previews are replaced each round).
    const seen = new Set();
    for (const o of [this.group, this.shadow]) {
      o.traverse((m) => {
        for (const x of [m.geometry, ...(Array.isArray(m.material) ? m.material : [m.material])]) {
          if (x && !seen.has(x)) {
            seen.add(x);
            x.dispose();
          }
        }
      });
    }
  }
}

// A three.js view on a canvas, drawn when its size or content changes each frame.
class View {
  constructor(canvas, orbit) {
    this.canvas = canvas;
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    this.scene = new THREE.Scene();
    floor(this.scene);
    this.camera = new THREE.PerspectiveCamera(32, 1, 0.05, 100);
    this.camera.position.set(1.5, 1.7, 6.5);
    this.controls = orbit ? new OrbitControls(this.camera, canvas) : null;
    if (this.controls) {
      this.controls.target.set(0, 0.9, 0);
      this.controls.enableDamping = true;
    }
    this.figure = null;
  }
  setPoses(poses) {
    if (this.figure) this.figure.dispose(this.scene);
    this.figure = new Figure(this.scene, poses);
  }
  resize() {
    const w = this.canvas.clientWidth, h = this.canvas.clientHeight;
    if (w && h && (this.canvas.width !== Math.floor(w * this.renderer.getPixelRatio()) || this.camera.aspect !== w / h)) {
      this.renderer.setSize(w, h, false);
      this.camera.aspect = w / h;
      this.camera.updateProjectionMatrix();
    }
  }
  draw() {
    this.resize();
    if (this.controls) this.controls.update();
    this.renderer.render(this.scene, this.camera);
  }
}

// ---------------------------------------------------------------- the dance

const dance = new View($('dance'), true);
let followed = null;

function showDance(t) {
  const fig = dance.figure;
  if (!fig) return;
  const f = fig.frameAt(t);
  app.danceFrame = f;
  fig.show(f);
  // The camera follows the dancer: the orbit's target moves with the smoothed root.
  const root = fig.root(f);
  root.y = 0.9;
  if (!followed) followed = root.clone();
  const step = root.clone().sub(followed).multiplyScalar(0.08);
  followed.add(step);
  dance.controls.target.add(step);
  dance.camera.position.add(step);
}

async function loadDance() {
  const d = await api('GET', `/api/sessions/${app.session}/dance`);
  dance.setPoses(d.poses);
  app.version = d.version;
  followed = null;
  $('dance-info').textContent = `${(d.poses.frames / d.poses.fps).toFixed(1)} s, ${d.poses.frames} frames`;
}

// ---------------------------------------------------------------- the timeline

function renderTimeline() {
  const s = app.state;
  const tl = $('timeline');
  tl.innerHTML = '';
  const maxRms = Math.max(...s.bars.map((b) => b.rms), 1e-9);
  for (const b of s.bars) {
    const el = document.createElement('div');
    el.className = 'bar' + (b.fixed ? ' fixed' : ' filled') + (b.rounds > 0 ? ' searched' : '') + (app.round && app.round.bar === b.bar ? ' selected' : '');
    el.dataset.bar = b.bar;
    el.dataset.segment = b.segment;
    el.style.flexGrow = String(b.end_s - b.start_s);
    el.title = `bar ${b.bar} (${b.start_s.toFixed(2)}-${b.end_s.toFixed(2)} s): segment ${b.segment}${b.fixed ? ', fixed' : ''}${b.s_seg != null ? `, S_seg ${b.s_seg.toFixed(2)}` : ''}\n${b.source}`;
    const level = document.createElement('div');
    level.className = 'level';
    level.style.height = `${Math.max(8, (100 * b.rms) / maxRms)}%`;
    el.appendChild(level);
    for (const t of b.beats_s.slice(0, -1)) {
      const tick = document.createElement('span');
      tick.className = 'beat';
      tick.style.left = `${(100 * (t - b.start_s)) / (b.end_s - b.start_s)}%`;
      el.appendChild(tick);
    }
    el.addEventListener('click', () => act(() => openBar(b.bar)));
    tl.appendChild(el);
  }
  const head = document.createElement('div');
  head.id = 'playhead';
  tl.appendChild(head);
  $('undo').disabled = !s.can_undo;
  $('redo').disabled = !s.can_redo;
  $('song').textContent = `${s.music} | ${s.tempo_bpm.toFixed(1)} BPM | ${s.bars.length} bars | ${s.db} (${s.segments} segments) | mean junction S_seg ${s.mean_s_seg.toFixed(3)}`;
}

function movePlayhead(t) {
  const s = app.state, head = $('playhead');
  if (!s || !head || !s.bars.length) return;
  const a = s.bars[0].start_s, z = s.bars[s.bars.length - 1].end_s;
  head.style.left = `${(100 * Math.max(0, Math.min(1, (t - a) / (z - a))))}%`;
}

async function setState(s) {
  app.state = s;
  renderTimeline();
  if (s.version !== app.version) await loadDance();
  status(`server ${s.server_ms.toFixed(0)} ms`);
}

// ---------------------------------------------------------------- a bar's candidates

const cells = [];
for (let i = 0; i < 6; i++) {
  const cell = document.createElement('div');
  cell.className = 'cell';
  cell.dataset.index = i;
  const canvas = document.createElement('canvas');
  const caption = document.createElement('div');
  caption.className = 'caption';
  const actions = document.createElement('div');
  actions.className = 'actions';
  const like = Object.assign(document.createElement('button'), { className: 'like-btn', textContent: 'Like' });
  const reject = Object.assign(document.createElement('button'), { className: 'reject-btn', textContent: 'Reject' });
  const use = Object.assign(document.createElement('button'), { className: 'use-btn', textContent: 'Use this' });
  actions.append(like, reject, use);
  cell.append(canvas, caption, actions);
  $('grid').appendChild(cell);
  const view = new View(canvas, false);
  const c = { cell, canvas, caption, view, segment: null, center: new THREE.Vector3() };
  like.addEventListener('click', () => act(() => judge(c, 'like')));
  reject.addEventListener('click', () => act(() => judge(c, 'reject')));
  use.addEventListener('click', () => act(() => fix(c)));
  cells.push(c);
}

function showRound(r) {
  app.round = r;
  $('candidates-panel').hidden = false;
  $('round-title').textContent = `Bar ${r.bar}, round ${r.round + 1} (tau ${r.tau.toFixed(2)}, rho ${r.rho.toFixed(2)}, mean D ${r.diversity.toFixed(2)})`;
  $('free').disabled = r.fixed_segment == null;
  // With the learned feedback, what it has learned so far, in words.
  const words = (r.learned || []).map((l) => `${l.weight > 0 ? 'more' : 'less'} ${l.feature}`);
  $('learned').textContent = r.feedback === 'learned'
    ? (words.length ? `Learned so far: ${words.join(', ')}` : 'Learning from your likes and rejections')
    : '';
  r.candidates.forEach((cand, i) => {
    const c = cells[i];
    c.segment = cand.segment;
    c.cell.hidden = false;
    c.cell.dataset.segment = cand.segment;
    c.view.setPoses(cand.poses);
    // A fixed camera on the candidate's mean root, three-quarters from the front.
    const P = cand.poses, ctr = new THREE.Vector3(), v = new THREE.Vector3();
    for (let f = 0; f < P.frames; f++) ctr.add(c.view.figure.root(f, v));
    ctr.divideScalar(Math.max(1, P.frames));
    c.view.camera.position.set(ctr.x + 1.6, 1.5, ctr.z + 4.6);
    c.view.camera.lookAt(ctr.x, 0.85, ctr.z);
    c.caption.innerHTML = '';
    // The segment and its music fit always show; the take's file gives way where space is short.
    const take = cand.source.split('/').pop();
    const l = Object.assign(document.createElement('span'), { textContent: `segment ${cand.segment} | fit ${cand.rel.toFixed(2)}` });
    const rr = Object.assign(document.createElement('span'), { textContent: take, title: cand.source });
    c.caption.append(l, rr);
    setVerdict(c, cand.verdict);
    c.cell.classList.toggle('chosen', r.fixed_segment === cand.segment);
  });
  for (let i = r.candidates.length; i < 6; i++) cells[i].cell.hidden = true;
  if (app.state) app.state.can_undo = r.can_undo;
  $('undo').disabled = !r.can_undo;
  if (r.can_redo !== undefined) $('redo').disabled = !r.can_redo;
  renderTimeline();
  status(`server ${r.server_ms.toFixed(0)} ms`);
}

function setVerdict(c, v) {
  c.verdict = v;
  c.cell.classList.toggle('like', v === 'like');
  c.cell.classList.toggle('reject', v === 'reject');
}

async function openBar(bar) {
  showRound(await api('POST', `/api/sessions/${app.session}/open`, { bar }));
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
}

async function fix(c) {
  const bar = app.round.bar;
  await setState(await api('POST', `/api/sessions/${app.session}/fix`, { bar, segment: c.segment }));
  app.round.fixed_segment = c.segment;
  cells.forEach((x) => x.cell.classList.toggle('chosen', x.segment === c.segment));
  $('free').disabled = false;
}

$('more').addEventListener('click', () => act(async () => showRound(await api('POST', `/api/sessions/${app.session}/more`, { bar: app.round.bar }))));
$('free').addEventListener('click', () => act(async () => {
  const bar = app.round.bar;
  await setState(await api('POST', `/api/sessions/${app.session}/free`, { bar }));
  await openBar(bar);
}));
$('close').addEventListener('click', () => {
  $('candidates-panel').hidden = true;
  app.round = null;
  if (clock.loop) pause();
  renderTimeline();
});
$('undo').addEventListener('click', () => act(async () => {
  await setState(await api('POST', `/api/sessions/${app.session}/undo`));
  if (app.round) await openBar(app.round.bar);
}));
$('redo').addEventListener('click', () => act(async () => {
  await setState(await api('POST', `/api/sessions/${app.session}/redo`));
  if (app.round) await openBar(app.round.bar);
}));
$('play').addEventListener('click', () => (clock.playing && !clock.loop ? pause() : play(null)));
$('play-bar').addEventListener('click', () => {
  if (clock.playing && clock.loop) return pause();
  if (app.round) play({ start: app.round.start_s, end: app.round.end_s });
});
document.addEventListener('keydown', (e) => {
  if (e.code === 'Space' && e.target === document.body) {
    e.preventDefault();
    $('play').click();
  }
});

// ---------------------------------------------------------------- the frame loop

function frame() {
  const t = musicTime();
  showDance(t);
  dance.draw();
  movePlayhead(t);
  if (app.round) {
    // Previews loop over the bar: on the music's clock while it plays the bar, else on their own.
    const a = app.round.start_s, len = app.round.end_s - app.round.start_s;
    const pt = clock.playing ? a + mod(t - a, len) : a + mod(performance.now() / 1000, len);
    for (const c of cells) {
      if (c.cell.hidden || !c.view.figure) continue;
      c.view.figure.show(c.view.figure.frameAt(pt));
      c.view.draw();
    }
  }
  requestAnimationFrame(frame);
}

// An MP4 export waits in the server's export queue, apart from the searching and fixing: the
// page says where it stands (its place in the queue, then the share rendered) and downloads it
// when it is done.
let exporting = false;
async function exportVideo() {
  if (exporting) return;
  exporting = true;
  try {
    let job = await api('POST', `/api/sessions/${app.session}/export.mp4`);
    for (;;) {
      if (job.state === 'queued') status(`Video: number ${job.position} in the export queue…`);
      else if (job.state === 'running') status(`Video: rendering, ${Math.round(job.progress * 100)} %…`);
      else if (job.state === 'failed') { status(`Video failed: ${job.error}`, true); return; }
      if (job.state === 'done') break;
      await new Promise((r) => setTimeout(r, 500));
      job = await api('GET', `/api/sessions/${app.session}/exports/${job.job}`);
    }
    status('Video ready.');
    const a = document.createElement('a');
    a.href = job.file;
    a.download = `choreo-${app.session}.mp4`;
    document.body.appendChild(a);
    a.click();
    a.remove();
  } catch (_) {
    /* shown in the status line by api() */
  } finally {
    exporting = false;
  }
}

async function start() {
  // A reload of the page goes on with its session (kept per tab); a new tab starts its own.
  let s = null;
  // A session named in the address (a resumed one: `choreo serve --resume LOG`), else this tab's.
  const kept = new URLSearchParams(location.search).get('session') || sessionStorage.getItem('choreo-session');
  if (kept) s = await fetch(`/api/sessions/${kept}`).then((r) => (r.ok ? r.json() : null)).catch(() => null);
  // Ended to make room, or from before a restart of the server: back from its log if it can be.
  if (kept && !s) {
    s = await fetch(`/api/sessions/${kept}/resume`, { method: 'POST' }).then((r) => (r.ok ? r.json() : null)).catch(() => null);
  }
  if (!s) s = await api('POST', '/api/sessions');
  sessionStorage.setItem('choreo-session', s.session);
  app.session = s.session;
  $('export-bvh').href = `/api/sessions/${s.session}/export.bvh`;
  $('export-mp4').href = `/api/sessions/${s.session}/export.mp4`;
  $('export-mp4').addEventListener('click', (ev) => {
    ev.preventDefault();
    exportVideo();
  });
  $('export-log').href = `/api/sessions/${s.session}/log.jsonl`;
  await setState(s);
  requestAnimationFrame(frame);
}

start().catch((e) => status(`could not start: ${e.message || e}`, true));
