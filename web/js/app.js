// The viewer: picks a stored clip (or reads the user's own BVH through the server, on its own
// skeleton), plays it on a capsule figure, sends pushes over the WebSocket session and draws
// the reply as it streams (predicted frames as a ghost, the continuation on the character, the
// unperturbed capture beside it), then plots the momenta and the COM path. `window.recoil`
// exposes what the browser test reads.

import * as THREE from 'three';
import { decode, encode, SCHEMA, MOTION, EXERTION, STRENGTH, DIRECTION } from './proto.js';
import { strength, forceVector, direction, problem, aimFromDrag } from './push.js';
import { frameAt, replyFrame, poseAt, emptyPose, FrameMeter, ResolutionScaler } from './timing.js';
import { View, Figure, headingToWorld } from './scene.js';
import { meanMagnitudes, drawMomentum, drawCom } from './plots.js';
import { Session } from './session.js';

const $ = (id) => document.getElementById(id);
/** Seconds of motion compared before and after a push (the paper's 10 samples at 1/6 s). */
const WINDOW = 1.5;
/** Seconds the last reply frame holds before the clip plays on. */
const HOLD = 0.8;
/** Metres between the character and the unperturbed capture beside it. */
const SIDE = new THREE.Vector3(1.2, 0, 0);
/** Seconds between the poses a session on the user's own skeleton is sent. */
const POSE_EVERY = 1 / 30;

const state = {
  clips: [], clip: null, skeleton: null, frames: null, trace: null,
  mode: 'clip', clipStart: 0, clipTime: 0, framesDrawn: 0,
  reply: null, lastReply: null, eventId: 0, errors: [],
  latency: {}, plots: { bars: 0, comPoints: 0 }, meter: new FrameMeter(240), resolution: 1,
  own: null, posesSent: 0, lastPoseAt: -Infinity,
};
window.recoil = state;

const view = new View($('view'));
// Software rendering (no GPU) can draw the whole view at 30 frames/s or less: the view then
// draws fewer pixels rather than fewer frames. `?resolution=full` turns that off.
const scaler = new URLSearchParams(location.search).get('resolution') === 'full' ? null : new ResolutionScaler();
state.snapshot = () => view.snapshot();
let figures = null, session = null;

function status(text, isError = false) {
  $('status').textContent = text;
  if (isError) state.errors.push(text);
}

/**
 * The bearer token of a server that wants one (auth.tokens_file): given once in the page's
 * address as `#token=…` (a fragment never reaches the server or its logs), then kept for the
 * tab in sessionStorage; or typed into the form the page shows on a 401.
 */
function token() {
  const m = location.hash.match(/(?:^#|&)token=([^&]+)/);
  if (m) {
    sessionStorage.setItem('recoil.token', decodeURIComponent(m[1]));
    history.replaceState(null, '', location.pathname + location.search);
  }
  return sessionStorage.getItem('recoil.token');
}

/** Shows the token form: the server said 401. */
function askToken(reason) {
  const form = $('auth');
  form.hidden = false;
  $('auth-why').textContent = reason;
  form.onsubmit = (ev) => {
    ev.preventDefault();
    sessionStorage.setItem('recoil.token', $('auth-token').value.trim());
    location.reload();
  };
}

async function fetchOk(url, init = {}) {
  const t = token();
  const headers = new Headers(init.headers);
  if (t) headers.set('Authorization', `Bearer ${t}`);
  const r = await fetch(url, { ...init, headers });
  if (r.status === 401) {
    const why = (await r.text()).trim();
    askToken(`this server wants a token (${why})`);
    throw new Error(`${url}: 401 ${why}`);
  }
  if (!r.ok) throw new Error(`${url}: ${r.status} ${await r.text()}`);
  return r;
}

async function loadClips() {
  state.clips = await (await fetchOk('/api/v1/clips')).json();
  const sel = $('clip');
  sel.innerHTML = '';
  for (const c of state.clips) {
    const o = document.createElement('option');
    o.value = c.id;
    o.textContent = `${c.motion} · ${c.name} (${c.duration.toFixed(1)} s)`;
    sel.append(o);
  }
  if (!state.clips.length) throw new Error('the server has no clips');
}

/** Loads a clip: skeleton, frames (about 60 per second), its trace, and a session. */
async function selectClip(id) {
  const clip = state.clips.find((c) => c.id === id);
  const step = Math.max(1, Math.round(1 / 60 / clip.frame_time));
  const [skel, frames] = await Promise.all([
    fetchOk(`/api/v1/skeletons/${encodeURIComponent(clip.topology)}`).then((r) => r.json()),
    fetchOk(`/api/v1/clips/${id}/frames?step=${step}`).then((r) => r.arrayBuffer()),
  ]);
  const decoded = decode(SCHEMA.ClipFrames, new Uint8Array(frames));
  $('clip-info').textContent = `${clip.motion}, ${clip.frames} frames at ${(1 / clip.frame_time).toFixed(0)} Hz, ` +
    `${clip.events} labelled pushes, skeleton ${skel.joints.length} joints`;
  await show(clip, skel, decoded);
}

/**
 * The user's own capture: the file goes to the server, which reads it as it reads its own
 * (naming, up axis and unit detected) and maps its skeleton; the session then opens on that
 * skeleton and is streamed its poses, and the reply comes back on it.
 */
async function importBvh(file) {
  status(`reading ${file.name}…`);
  const body = await file.arrayBuffer();
  const imp = await (await fetchOk(`/api/v1/bvh?name=${encodeURIComponent(file.name)}`, { method: 'POST', body })).json();
  const m = imp.mapping;
  const clip = {
    id: 0, name: imp.name, topology: imp.skeleton.topology, motion: 'own capture', own: true,
    frames: imp.poses.length, frame_time: imp.frame_time, duration: imp.poses.length * imp.frame_time,
    events: 0, mass: 0, height: 0,
  };
  state.own = imp;
  $('clip-info').textContent = `${imp.name}: your skeleton, ${imp.skeleton.joints.length} joints` +
    `${imp.scale !== 1 ? ` (×${imp.scale.toPrecision(3)} to metres)` : ''}, mapped onto ${m.topology} ` +
    `(coverage ${(m.coverage * 100).toFixed(0)} %, roles ${m.confidence.toFixed(2)})` +
    `${m.warnings.length ? `; ${m.warnings.join('; ')}` : ''}`;
  await show(clip, imp.skeleton, { frame_time: imp.frame_time, poses: imp.poses });
}

/** Plays `frames` of `clip` on skeleton `skel`, with a session for it. */
async function show(clip, skel, frames) {
  state.frames = frames;
  state.trace = await trace(clip, frames.frame_time, frames.poses);
  const skeletonChanged = clip.own || state.clip?.own || state.skeleton?.topology !== skel.topology;
  state.clip = clip;
  state.skeleton = skel;
  if (skeletonChanged || !figures) {
    figures?.forEach((f) => view.scene.remove(f.group));
    figures = [
      new Figure(view.scene, skel, { color: 0x3f6fb5 }),
      new Figure(view.scene, skel, { color: 0x3cb371, opacity: 0.35, radius: 0.04 }),
      new Figure(view.scene, skel, { color: 0x8a8f96, opacity: 0.3 }),
    ];
    // The ghost and the side-by-side figure are hidden until a reply comes: compile their
    // shaders now, not on the frame that draws the reply.
    view.compile();
    session?.close();
    session = openSession(clip.own ? { skeleton: skel } : clip.topology);
  }
  state.mode = 'clip';
  state.clipStart = performance.now() / 1000;
  status(`playing ${clip.name}`);
}

/** Sends a session on the user's own skeleton the pose on screen (page seconds, increasing). */
function streamPose(t, force = false) {
  if (!state.clip?.own || !session?.isOpen || (!force && t - state.lastPoseAt < POSE_EVERY)) return;
  const fr = state.frames;
  const p = fr.poses[frameAt(state.clipTime, fr.frame_time, fr.poses.length)];
  // A frame's timestamp can precede an event handled before it: times must increase.
  const time = Math.max(t, state.lastPoseAt + 1e-3);
  session.pose({ time, root: p.root, rotations: p.rotations });
  state.lastPoseAt = time;
  state.posesSent += 1;
}

function openSession(topology) {
  const t = token();
  // Browsers cannot set headers on a WebSocket: the token goes in the query.
  const q = t ? `?access_token=${encodeURIComponent(t)}` : '';
  const url = `${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/api/v1/session${q}`;
  const s = new Session(url, topology, { onMessage, onEnd: (why) => status(`session closed: ${why}`) });
  s.opened.then((o) => {
    s.isOpen = true;
    state.sessionId = o.session_id;
    status(`session ${o.session_id} open`);
  }).catch((e) => status(`session: ${e.message}`, true));
  return s;
}

/** The server's trace (momenta, COM, headings) of poses `frameTime` apart. */
async function trace(clip, frameTime, poses) {
  const body = encode(SCHEMA.ClipFrames, { clip_id: clip.id, frame_time: frameTime, poses });
  const q = `topology=${encodeURIComponent(clip.topology)}&mass=${clip.mass || 0}&height=${clip.height || 0}`;
  return (await fetchOk(`/api/v1/trace?${q}`, { method: 'POST', body })).json();
}

function pushSettings() {
  const newtons = Number($('force').value), duration = Number($('duration').value);
  const angle = Number($('angle').value);
  return { newtons, duration, angle, exertion: $('exertion').value, force: forceVector(newtons, angle) };
}

function showStrength() {
  const p = pushSettings();
  const s = strength(p.newtons, p.duration, state.clip?.mass || 70);
  $('angle-out').textContent = `${p.angle}° (${direction(p.force)})`;
  $('force-out').textContent = `${p.newtons} N`;
  $('duration-out').textContent = `${p.duration.toFixed(2)} s`;
  $('impulse').textContent = `${s.impulse.toFixed(1)} N·s`;
  $('level').textContent = s.below ? 'A (under A)' : s.level;
  $('level').className = `level ${s.level}`;
  return s;
}

function push() {
  if (!state.frames || !session) return;
  const p = pushSettings();
  const why = problem(p.newtons, p.duration);
  if (why) return status(why, true);
  const f = frameAt(state.clipTime, state.frames.frame_time, state.frames.poses.length);
  state.eventId += 1;
  state.reply = {
    id: state.eventId, push: p, frame: f, clipTime: f * state.frames.frame_time,
    sentAt: performance.now(), predicted: null, continuation: [], frameTime: 0, done: false,
  };
  if (state.clip.own) streamPose(performance.now() / 1000, true);
  else session.playhead(state.clip.id, Math.min(state.reply.clipTime, state.clip.duration * 0.9999));
  session.push(state.eventId, p.exertion, p.force, p.duration);
  status(`push ${state.eventId} sent`);
}

function onMessage(kind, body) {
  const r = state.reply;
  if (kind === 'error') return status(`${body.code_name}: ${body.message}`, true);
  if (!r || body.event_id !== r.id) return;
  const now = performance.now();
  if (!r.firstAt) {
    r.firstAt = now;
    state.latency = { sendToMessageMs: now - r.sentAt };
  }
  if (kind === 'predicted') {
    r.predicted = body;
    startReply(r, now);
  } else if (kind === 'retrieval') {
    showRetrieval(body);
    r.retrieval = body;
  } else if (kind === 'continuation') {
    r.frameTime = body.frame_time;
    r.continuation.push(...body.poses);
    r.total = body.total;
    if (!r.start) startReply(r, now);
    if (body.last) { r.done = true; finishReply(r); }
  }
}

function startReply(r, now) {
  r.start = now / 1000;
  state.mode = 'reply';
}

function showRetrieval(r) {
  const k = r.subset ?? {};
  $('r-clip').textContent = `${r.clip_name} (event ${r.db_event_id})`;
  $('r-subset').textContent = `${MOTION[k.motion ?? 0]} · ${EXERTION[k.exertion ?? 0]} · ${STRENGTH[k.strength ?? 0]} · ${DIRECTION[k.direction ?? 0]}`;
  $('r-score').textContent = `S = ${r.score?.toFixed(3)}, cost ${(r.cost ?? 0).toFixed(3)}`;
  $('r-flags').textContent = [r.fallback ? 'fallback' : null, r.layered ? 'layered' : 'blended'].filter(Boolean).join(', ');
  const t = r.timings ?? {};
  $('r-timings').textContent = `motion ${t.motion_us ?? 0} · classify ${t.classify_us ?? 0} · predict ${t.predict_us ?? 0} · locate ${t.locate_us ?? 0} · ` +
    `retrieve ${t.retrieve_us ?? 0} · blend ${t.blend_us ?? 0} · total ${t.total_us ?? 0} µs`;
}

/** Plots the finished reply: momenta 1.5 s before against 1.5 s after, and the COM path. */
async function finishReply(r) {
  state.lastReply = r;
  $('replay').disabled = false;
  const tr = state.trace;
  const s0 = Math.max(0, Math.round((r.clipTime - WINDOW) / tr.interval));
  const s1 = Math.round(r.clipTime / tr.interval);
  const f0 = Math.max(0, Math.round((r.clipTime - WINDOW) / tr.frame_time));
  try {
    const after = await trace(state.clip, r.frameTime, r.continuation);
    const n = Math.round(WINDOW / after.interval);
    const joints = tr.joints;
    const struck = state.skeleton.exertion_joints.find(([e]) => e === r.push.exertion)?.[1];
    const dl = r.retrieval?.delta_l;
    state.plots.bars = drawMomentum($('momentum'), {
      joints,
      before: meanMagnitudes(tr.momentum.slice(s0, s1 + 1), joints.length),
      after: meanMagnitudes(after.momentum.slice(0, n + 1), joints.length),
      struck,
      deltaL: dl ? Math.hypot(dl.x ?? 0, dl.y ?? 0, dl.z ?? 0) : 0,
    });
    const yaw = tr.yaw[r.frame] ?? 0;
    const fw = headingToWorld(r.push.force, yaw);
    const before = tr.com.slice(f0, r.frame + 1).map(([x, , z]) => [x, z]);
    state.plots.comPoints = drawCom($('com'), {
      before,
      after: after.com.map(([x, , z]) => [x, z]),
      push: before[before.length - 1],
      force: [fw.x, fw.z],
    });
  } catch (e) {
    status(`plots: ${e.message}`, true);
  }
}

function replay() {
  const r = state.lastReply;
  if (!r) return;
  state.reply = r;
  startReply(r, performance.now());
}

// Poses drawn between two reply frames, reused from frame to frame.
const between = { ghost: emptyPose(), char: emptyPose() };

/** Draws the reply at time `t` (s); false once it has played out. */
function drawReply(t) {
  const r = state.reply;
  const [char, ghost, side] = figures;
  const elapsed = t - r.start;
  const p = r.predicted?.poses ?? [];
  const gi = r.predicted ? replyFrame(t, r.start, r.predicted.frame_time, p) : null;
  ghost.visible = gi !== null;
  if (gi !== null) ghost.set(poseAt(t, r.start, r.predicted.frame_time, p, between.ghost));
  const frames = r.continuation;
  if (frames.length) {
    // Drawn between reply frames; rAF timestamps can precede the message's arrival time,
    // and frames still on their way hold the last one that came.
    char.set(poseAt(t, r.start, r.frameTime, frames, between.char));
    const fr = state.frames;
    const k = Math.max(0, Math.min(r.frame + Math.floor(elapsed / fr.frame_time), fr.poses.length - 1));
    side.set(fr.poses[k], SIDE);
    $('r-frames').textContent = `${p.length} predicted, ${frames.length}/${r.total ?? '?'} continuation`;
  } else if (p.length && gi !== null) {
    char.set(p[gi]);
  }
  if (r.sentAt && !state.latency.sendToDrawMs && (frames.length || gi !== null)) {
    state.latency.sendToDrawMs = performance.now() - r.sentAt;
    $('r-latency').textContent = `${state.latency.sendToMessageMs.toFixed(1)} ms to the first message, ` +
      `${state.latency.sendToDrawMs.toFixed(1)} ms to its first drawing`;
  }
  const length = Math.max(frames.length * (r.frameTime || 0), p.length * (r.predicted?.frame_time || 0));
  return !(r.done && elapsed > length + HOLD);
}

function frame(now) {
  requestAnimationFrame(frame);
  state.meter.tick(now);
  const scale = scaler?.tick(now);
  if (scale) {
    view.setScale(scale);
    state.resolution = scale;
  }
  view.resize();
  const t = now / 1000;
  if (figures && state.frames) {
    const [char, ghost, side] = figures;
    side.visible = state.mode === 'reply' && $('side').checked;
    if (state.mode === 'reply' && !drawReply(t)) {
      // Play on from where the reaction ended.
      state.clipStart = t - state.reply.clipTime - state.reply.continuation.length * state.reply.frameTime;
      state.mode = 'clip';
      view.arrow.visible = false;
    }
    if (state.mode === 'clip') {
      ghost.visible = false;
      state.clipTime = t - state.clipStart;
      const fr = state.frames;
      char.set(fr.poses[frameAt(state.clipTime, fr.frame_time, fr.poses.length)]);
      streamPose(t);
      aimArrow();
    }
    view.follow(char.positions[0]);
    state.framesDrawn++;
  }
  view.render();
  if (state.framesDrawn % 30 === 0) {
    const s = state.meter.stats();
    const at = state.resolution < 1 ? ` at ${Math.round(100 * state.resolution)} % resolution` : '';
    $('fps').textContent = `${s.fps.toFixed(0)} frames/s drawn${at} (worst gap ${s.worstMs.toFixed(0)} ms)`;
  }
}

/** The force arrow on the chosen body part while the clip plays. */
function aimArrow() {
  const p = pushSettings();
  const name = state.skeleton.exertion_joints.find(([e]) => e === p.exertion)?.[1];
  const j = state.skeleton.joints.findIndex((x) => x.name === name);
  const pos = figures[0].positions;
  if (j < 0 || !pos) return;
  const f = frameAt(state.clipTime, state.frames.frame_time, state.frames.poses.length);
  const dir = headingToWorld(p.force, state.trace.yaw[f] ?? 0);
  view.showArrow(pos[j], dir, 0.25 + 0.5 * Math.min(p.newtons * p.duration / 40, 1));
}

/** The pointer of event `ev` in normalized device coordinates of the view. */
function ndcOf(ev) {
  const rect = $('view').getBoundingClientRect();
  return new THREE.Vector2(((ev.clientX - rect.left) / rect.width) * 2 - 1, -((ev.clientY - rect.top) / rect.height) * 2 + 1);
}

/** Pixels from the pointer within which a press picks an exertion point the ray missed. */
const PICK_PX = 48;

/**
 * Pressing on the character picks the exertion point nearest to where it was hit, or, when the
 * ray misses the thin capsules, the one nearest the pointer on the screen (within PICK_PX);
 * returns the world point pressed, or null.
 */
function pick(ev) {
  const pos = figures?.[0].positions;
  if (!pos) return null;
  const hit = view.pick(figures[0], ndcOf(ev));
  let best = null;
  for (const [exertion, name] of state.skeleton.exertion_joints) {
    const j = state.skeleton.joints.findIndex((x) => x.name === name);
    if (j < 0) continue;
    const c = view.toClient(pos[j]);
    const d = hit ? pos[j].distanceTo(hit.point) : Math.hypot(c.x - ev.clientX, c.y - ev.clientY);
    if (!best || d < best.d) best = { exertion, d, j };
  }
  if (!best || (!hit && best.d > PICK_PX)) return null;
  $('exertion').value = best.exertion;
  status(`body part: ${best.exertion.replace('_', ' ')}`);
  return hit ? hit.point : pos[best.j].clone();
}

/**
 * Drag to aim: press on the character (which picks the body part), drag the way the push
 * should go — farther is harder — and release to send it. The camera does not orbit meanwhile.
 */
function dragStart(ev) {
  if (!figures || state.mode !== 'clip') return;
  const at = pick(ev);
  if (!at) return;
  state.drag = { y: at.y, start: at.clone(), moved: 0 };
  view.controls.enabled = false;
  $('view').setPointerCapture?.(ev.pointerId);
}

function dragMove(ev) {
  const d = state.drag;
  if (!d) return;
  const at = view.groundPoint(ndcOf(ev), d.y);
  if (!at) return;
  const dx = at.x - d.start.x, dz = at.z - d.start.z;
  d.moved = Math.hypot(dx, dz);
  if (d.moved < 0.03) return;
  const f = frameAt(state.clipTime, state.frames.frame_time, state.frames.poses.length);
  const aim = aimFromDrag(dx, dz, state.trace.yaw[f] ?? 0, Number($('duration').value));
  $('angle').value = aim.angle;
  $('force').value = aim.newtons;
  showStrength();
}

function dragEnd() {
  const d = state.drag;
  if (!d) return;
  state.drag = null;
  view.controls.enabled = true;
  // A press without a drag only picked the body part.
  if (d.moved >= 0.03) push();
}

/** Client pixels of an exertion point on the character (the browser test drags from there). */
state.screenOf = (exertion) => {
  const name = state.skeleton?.exertion_joints.find(([e]) => e === exertion)?.[1];
  const j = state.skeleton?.joints.findIndex((x) => x.name === name);
  const p = figures?.[0].positions?.[j];
  return p ? view.toClient(p) : null;
};

async function main() {
  for (const id of ['angle', 'force', 'duration']) $(id).addEventListener('input', showStrength);
  $('push').addEventListener('click', push);
  $('replay').addEventListener('click', replay);
  $('clip').addEventListener('change', (e) => selectClip(Number(e.target.value)).catch((x) => status(x.message, true)));
  $('bvh').addEventListener('change', (e) => {
    const f = e.target.files?.[0];
    if (f) importBvh(f).catch((x) => status(x.message, true));
  });
  $('view').addEventListener('pointerdown', dragStart);
  $('view').addEventListener('pointermove', dragMove);
  $('view').addEventListener('pointerup', dragEnd);
  $('view').addEventListener('pointercancel', dragEnd);
  showStrength();
  requestAnimationFrame(frame);
  await loadClips();
  await selectClip(state.clips[0].id);
  // Keep the session's idle timer fed while nothing is pushed.
  setInterval(() => { if (state.clip && !state.clip.own) session?.playhead(state.clip.id, (state.clipTime % state.clip.duration) * 0.9999); }, 5000);
  state.ready = true;
}

main().catch((e) => status(e.message, true));
