// Unit tests of the page's non-drawing logic: node --test web/test/
import test from 'node:test';
import assert from 'node:assert/strict';

import { decode, decodeServer, encode, encodeClient, SCHEMA } from '../js/proto.js';
import { strength, forceVector, direction, problem, aimFromDrag } from '../js/push.js';
import { frameAt, replyFrame, FrameMeter, ResolutionScaler, blendPoses, poseAt } from '../js/timing.js';

const hex = (s) => Uint8Array.from(s.match(/../g).map((b) => parseInt(b, 16)));

test('a playhead encodes as protobuf does', () => {
  // ClientMessage{playhead{clip_id: 300, time: 1.5}}: field 3 (LEN) of 11 bytes, holding
  // field 1 varint 300 (ac 02) and field 2 double 1.5 (00..f8 3f).
  const bytes = encodeClient({ playhead: { clip_id: 300, time: 1.5 } });
  assert.deepEqual([...bytes], [...hex('1a0c08ac0211000000000000f83f')]);
});

test('an opened message decodes, skipping fields it does not know', () => {
  // ServerMessage{opened{session_id "s1", joints 31, (unknown field 9 varint 7)}}.
  const inner = hex('0a027331101f' + '4807');
  const msg = new Uint8Array([0x0a, inner.length, ...inner]);
  const { kind, body } = decodeServer(msg);
  assert.equal(kind, 'opened');
  assert.equal(body.session_id, 's1');
  assert.equal(body.joints, 31);
});

test('poses survive a round trip with every rotation', () => {
  const pose = {
    time: 0.25,
    root: { x: 1, y: 0.5, z: -2 },
    rotations: [{ x: 0, y: 0, z: 0, w: 1 }, { x: 0.5, y: 0.5, z: 0.5, w: 0.5 }],
  };
  const back = decode(SCHEMA.Pose, encode(SCHEMA.Pose, pose));
  assert.deepEqual(back, pose);
});

test('an open with a client skeleton writes the root parent -1 as protobuf does', () => {
  // Joint{name "Hips", parent -1}: name (0a 04 ...), then field 2 varint -1 as ten bytes.
  const joint = encode(SCHEMA.Joint, { name: 'Hips', parent: -1 });
  assert.deepEqual([...joint], [...hex('0a0448697073' + '10ffffffffffffffffff01')]);
  const skeleton = {
    joints: [
      { name: 'Hips', parent: -1, offset: { x: 0, y: 0, z: 0 } },
      { name: 'Spine', parent: 0, offset: { x: 0, y: 0.1, z: 0 } },
    ],
    reference: [{ x: 0, y: 0, z: 0, w: 1 }, { x: 0, y: 0, z: 0, w: 1 }],
  };
  const open = { mass: 70, pacing: 1, skeleton };
  const back = decode(SCHEMA.ClientMessage, encodeClient({ open })).open;
  assert.deepEqual(back.skeleton.joints.map((j) => j.parent), [-1, 0]);
  assert.equal(back.skeleton.joints[1].name, 'Spine');
  assert.ok(Math.abs(back.skeleton.joints[1].offset.y - 0.1) < 1e-7);
  assert.equal(back.skeleton.reference.length, 2);
  assert.throws(() => encode(SCHEMA.Joint, { parent: 2 ** 31 }), /out of range/);
});

test('a retrieval decodes its stage timings, the motion stage too', () => {
  // ServerMessage{retrieval{timings{motion_us 300, classify_us 20, total_us 500}}}.
  const timings = hex('38ac02' + '3014' + '28f403');
  const retrieval = new Uint8Array([0x52, timings.length, ...timings]);
  const { kind, body } = decodeServer(new Uint8Array([0x1a, retrieval.length, ...retrieval]));
  assert.equal(kind, 'retrieval');
  assert.deepEqual(body.timings, { motion_us: 300, classify_us: 20, total_us: 500 });
});

test('a continuation with its flags and an error frame decode', () => {
  const cont = encode(SCHEMA.ServerMessage[4][2], {
    event_id: 7, frame_time: 0.25, offset: 3, total: 10, poses: [], last: true,
  });
  const { kind, body } = decodeServer(new Uint8Array([0x22, cont.length, ...cont]));
  assert.equal(kind, 'continuation');
  assert.equal(body.event_id, 7);
  assert.equal(body.last, true);
  assert.equal(body.offset, 3);
  const err = encode(SCHEMA.ServerMessage[5][2], { code: 3, code_name: 'INVALID_ARGUMENT', message: 'pose.root is not finite' });
  const e = decodeServer(new Uint8Array([0x2a, err.length, ...err]));
  assert.equal(e.kind, 'error');
  assert.equal(e.body.code, 3);
  assert.match(e.body.message, /not finite/);
});

test('truncated frames are refused, not misread', () => {
  assert.throws(() => decodeServer(hex('0a05')), /truncated/);
  assert.throws(() => decodeServer(new Uint8Array([])), /no known field/);
});

test('strength levels follow the impulse bands, scaled to the body mass', () => {
  assert.equal(strength(100, 0.1).level, 'A'); // 10 N·s
  assert.equal(strength(140, 0.1).level, 'B'); // 14 N·s: B's floor
  assert.equal(strength(279, 0.1).level, 'B');
  assert.equal(strength(280, 0.1).level, 'C');
  assert.equal(strength(30, 0.1).below, true); // 3 N·s: under A's floor, still A
  assert.equal(strength(30, 0.1).level, 'A');
  // 20 N·s on a 140 kg body means what 10 N·s means on 70 kg.
  assert.equal(strength(200, 0.1, 140).level, 'A');
  assert.ok(Math.abs(strength(200, 0.1, 140).scaled - 10) < 1e-9);
});

test('directions map onto the heading frame as the server bins them', () => {
  assert.deepEqual(forceVector(100, 0), { x: 0, y: 0, z: 100 });
  assert.equal(direction(forceVector(100, 0)), 'back');
  assert.equal(direction(forceVector(100, 90)), 'right');
  assert.equal(direction(forceVector(100, 180)), 'front');
  assert.equal(direction(forceVector(100, 270)), 'left');
  assert.equal(problem(100, 0.1), null);
  assert.match(problem(5000, 0.1), /400/);
  assert.match(problem(100, 0), /duration/);
  assert.match(problem(NaN, 0.1), /force/);
});

test('frame clocks loop clips and end replies', () => {
  assert.equal(frameAt(0, 1 / 120, 100), 0);
  assert.equal(frameAt(0.5, 0.25, 4), 2);
  assert.equal(frameAt(1.25, 0.25, 4), 1); // looped
  assert.equal(replyFrame(10.12, 10, 0.05, [1, 2, 3]), 2);
  assert.equal(replyFrame(11, 10, 0.05, [1, 2, 3]), null);
  const m = new FrameMeter(10);
  for (let i = 0; i <= 20; i++) m.tick(i * 16);
  const s = m.stats();
  assert.ok(Math.abs(s.fps - 62.5) < 1e-9, `${s.fps}`);
  assert.equal(s.worstMs, 16);
  assert.equal(s.frames, 11);
});

test('a drag aims the push the way it goes, whatever the heading', () => {
  for (const yaw of [0, 0.7, -2.1, Math.PI]) {
    for (const angle of [0, 45, 90, 180, 270, 333]) {
      // The world direction a force from `angle` takes for this heading (scene.js headingToWorld).
      const h = forceVector(1, angle);
      const c = Math.cos(yaw), s = Math.sin(yaw);
      const w = { x: c * h.x + s * h.z, z: -s * h.x + c * h.z };
      const aim = aimFromDrag(0.4 * w.x, 0.4 * w.z, yaw, 0.1);
      assert.equal(aim.angle, angle, `yaw ${yaw}, angle ${angle}`);
      assert.equal(aim.newtons, 400);
    }
  }
  // Farther is harder, within 20-2000 N and the server's impulse limit.
  assert.equal(aimFromDrag(0.001, 0, 0, 0.1).newtons, 20);
  assert.equal(aimFromDrag(5, 0, 0, 0.1).newtons, 2000);
  assert.equal(aimFromDrag(5, 0, 0, 0.5).newtons, 800);
  assert.ok(aimFromDrag(0.3, 0, 0, 0.1).newtons < aimFromDrag(0.6, 0, 0, 0.1).newtons);
});

test('dynamic resolution drops to what fits, climbs back, and settles', () => {
  // A display of 60 Hz; a frame costs `ms(scale)` and is shown at the next vsync.
  const run = (s, ms, frames) => {
    let now = 0;
    const scales = [];
    for (let i = 0; i < frames; i++) {
      now += Math.max(1000 / 60, ms(s.scale));
      const next = s.tick(now);
      if (next !== null) scales.push(next);
    }
    return scales;
  };
  // Full resolution costs 33 ms (30 frames/s), pixels cost time: a frame at scale k costs 33 k².
  const slow = new ResolutionScaler();
  const cost = (k) => 33 * k * k;
  const seen = run(slow, cost, 3000);
  assert.ok(seen.length > 0 && seen[0] < 0.75 && seen[0] >= 0.4, `first drop ${seen[0]}`);
  // It ends where a frame fits in a vsync, not far under it.
  assert.ok(cost(slow.scale) <= 1000 / 60 / (1 - slow.slack), `ends at ${slow.scale}`);
  assert.ok(slow.scale > 0.55, `settled too low: ${slow.scale}`);
  // Rises that fail make the next try wait longer: far fewer changes in the second half.
  const changes = run(slow, cost, 3000).length;
  assert.ok(changes < seen.length, `${changes} changes after settling, ${seen.length} before`);
  // A page that keeps up stays at full resolution; one that cannot stops at the floor.
  const fast = new ResolutionScaler();
  assert.deepEqual(run(fast, () => 5, 600), []);
  assert.equal(fast.scale, 1);
  const hopeless = new ResolutionScaler({ min: 0.4 });
  run(hopeless, () => 100, 600);
  assert.equal(hopeless.scale, 0.4);
  // One stalled window (a reply decoded, a plot drawn) costs no resolution.
  const stall = new ResolutionScaler();
  let at = 0;
  for (let i = 0; i < 400; i++) {
    at += i >= 100 && i < 120 ? 40 : 1000 / 60;
    assert.equal(stall.tick(at), null, `frame ${i}`);
  }
  // A long gap (hidden tab) is not a slow frame.
  const hidden = new ResolutionScaler();
  let now = 0;
  for (let i = 0; i < 100; i++) { now += i % 10 === 0 ? 5000 : 1000 / 60; assert.equal(hidden.tick(now), null); }
});

test('reply frames are drawn between, on the shorter way round', () => {
  const h = Math.SQRT1_2;
  const a = { time: 0, root: { x: 0, y: 1, z: 0 }, rotations: [{ x: 0, y: 0, z: 0, w: 1 }, { x: 0, y: 0, z: 0, w: 1 }] };
  // The second rotation of b is 90° about y written with a negative w: the same turn as +w.
  const b = { time: 0.1, root: { x: 1, y: 1, z: 0 }, rotations: [{ x: 0, y: h, z: 0, w: h }, { x: 0, y: -h, z: 0, w: -h }] };
  const m = blendPoses(a, b, 0.5);
  assert.ok(Math.abs(m.root.x - 0.5) < 1e-12 && Math.abs(m.time - 0.05) < 1e-12);
  for (const r of m.rotations) {
    // Halfway is 45° about +y either way the quaternion was written.
    const angle = 2 * Math.atan2(Math.abs(r.y), Math.abs(r.w));
    assert.ok(Math.abs(angle - Math.PI / 4) < 1e-9, `angle ${angle}`);
    assert.ok(Math.abs(Math.hypot(r.x, r.y, r.z, r.w) - 1) < 1e-12);
  }
  // The ends are the frames themselves; past the last frame, the last frame.
  const poses = [a, b];
  assert.ok(Math.abs(poseAt(0, 0, 0.1, poses).root.x) < 1e-12);
  assert.equal(poseAt(0.35, 0, 0.1, poses), b);
  assert.ok(Math.abs(poseAt(0.025, 0, 0.1, poses).root.x - 0.25) < 1e-12);
  assert.ok(Math.abs(poseAt(-1, 0, 0.1, poses).root.x) < 1e-12, 'before the start: the first frame');
  assert.equal(poseAt(0, 0, 0.1, []), null);
});
