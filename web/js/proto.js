// The protobuf wire format for the few recoil.v1 messages the page speaks (proto/recoil/v1/).
// A schema maps field numbers to [name, kind, nested schema?, repeated?]; kinds are the wire
// types the page needs: varint numbers (int32 for the signed ones), 32-bit floats, 64-bit
// doubles, strings, bools and nested messages. Unknown fields are skipped, so a newer server still decodes. No drawing here: the
// node tests exercise it directly.

const VEC3 = { 1: ['x', 'float'], 2: ['y', 'float'], 3: ['z', 'float'] };
const QUAT = { 1: ['x', 'float'], 2: ['y', 'float'], 3: ['z', 'float'], 4: ['w', 'float'] };
const POSE = { 1: ['time', 'double'], 2: ['root', 'msg', VEC3], 3: ['rotations', 'msg', QUAT, true] };
const SUBSET = {
  1: ['motion', 'varint'], 2: ['exertion', 'varint'], 3: ['strength', 'varint'], 4: ['direction', 'varint'],
};
const TIMINGS = {
  1: ['predict_us', 'varint'], 2: ['locate_us', 'varint'], 3: ['retrieve_us', 'varint'],
  4: ['blend_us', 'varint'], 5: ['total_us', 'varint'], 6: ['classify_us', 'varint'],
  7: ['motion_us', 'varint'],
};
const CANDIDATE = {
  1: ['clip_id', 'varint'], 2: ['db_event_id', 'varint'], 3: ['score', 'float'], 4: ['cost', 'float'],
};

export const SCHEMA = {
  Vec3: VEC3,
  Quat: QUAT,
  Pose: POSE,
  ClipFrames: { 1: ['clip_id', 'varint'], 2: ['frame_time', 'float'], 3: ['poses', 'msg', POSE, true] },
  Joint: { 1: ['name', 'string'], 2: ['parent', 'int32'], 3: ['offset', 'msg', VEC3] },
};
SCHEMA.ClientSkeleton = {
  1: ['joints', 'msg', SCHEMA.Joint, true], 2: ['reference', 'msg', QUAT, true],
};
Object.assign(SCHEMA, {
  Open: {
    1: ['topology', 'string'], 2: ['mass', 'float'], 3: ['height', 'float'], 4: ['pacing', 'varint'],
    5: ['skeleton', 'msg', SCHEMA.ClientSkeleton],
  },
  Playhead: { 1: ['clip_id', 'varint'], 2: ['time', 'double'], 3: ['frame_rate', 'double'] },
  Perturb: {
    1: ['event_id', 'varint'], 2: ['exertion', 'varint'], 3: ['joint', 'string'],
    4: ['force', 'msg', VEC3], 5: ['frame', 'varint'], 6: ['duration', 'float'],
  },
});
SCHEMA.ClientMessage = {
  1: ['open', 'msg', SCHEMA.Open], 2: ['pose', 'msg', POSE], 3: ['playhead', 'msg', SCHEMA.Playhead],
  4: ['perturb', 'msg', SCHEMA.Perturb],
};
SCHEMA.ServerMessage = {
  1: ['opened', 'msg', {
    1: ['session_id', 'string'], 2: ['joints', 'varint'], 3: ['max_poses_per_second', 'float'],
    4: ['max_events_per_second', 'float'], 5: ['idle_timeout', 'float'],
  }],
  2: ['predicted', 'msg', { 1: ['event_id', 'varint'], 2: ['frame_time', 'float'], 3: ['poses', 'msg', POSE, true] }],
  3: ['retrieval', 'msg', {
    1: ['event_id', 'varint'], 2: ['clip_id', 'varint'], 3: ['clip_name', 'string'],
    4: ['db_event_id', 'varint'], 5: ['subset', 'msg', SUBSET], 6: ['fallback', 'bool'],
    7: ['requested', 'msg', SUBSET], 8: ['score', 'float'], 9: ['runner_ups', 'msg', CANDIDATE, true],
    10: ['timings', 'msg', TIMINGS], 11: ['layered', 'bool'], 12: ['cost', 'float'],
    13: ['delta_l', 'msg', VEC3],
  }],
  4: ['continuation', 'msg', {
    1: ['event_id', 'varint'], 2: ['frame_time', 'float'], 3: ['offset', 'varint'],
    4: ['total', 'varint'], 5: ['poses', 'msg', POSE, true], 6: ['last', 'bool'],
  }],
  5: ['error', 'msg', { 1: ['code', 'varint'], 2: ['code_name', 'string'], 3: ['message', 'string'] }],
};

const WIRE = { varint: 0, int32: 0, bool: 0, double: 1, string: 2, msg: 2, float: 5 };

/** Reads the bytes of a message and of the messages nested in it, up to `end`. */
class Reader {
  constructor(bytes) {
    this.b = bytes;
    this.view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
    this.pos = 0;
    this.end = bytes.length;
  }
  varint() {
    // Numbers up to 2^53 are exact; the page's ids and counts are far below that.
    let v = 0, scale = 1;
    for (let i = 0; i < 10; i++) {
      if (this.pos >= this.end) throw new Error('truncated varint');
      const byte = this.b[this.pos++];
      v += (byte & 0x7f) * scale;
      if (byte < 0x80) return v;
      scale *= 128;
    }
    throw new Error('varint longer than 10 bytes');
  }
  /** A signed int32: negatives arrive as ten-byte two's-complement varints. */
  int32() {
    let v = 0n, shift = 0n;
    for (let i = 0; i < 10; i++) {
      if (this.pos >= this.end) throw new Error('truncated varint');
      const byte = this.b[this.pos++];
      v |= BigInt(byte & 0x7f) << shift;
      if (byte < 0x80) return Number(BigInt.asIntN(32, v));
      shift += 7n;
    }
    throw new Error('varint longer than 10 bytes');
  }
  /** Checks that `n` more bytes are there; the position they start at. */
  need(n) {
    if (this.pos + n > this.end) throw new Error(`truncated field: ${n} bytes past the end`);
    const at = this.pos;
    this.pos += n;
    return at;
  }
  take(n) {
    const at = this.need(n);
    return this.b.subarray(at, at + n);
  }
  float() { return this.view.getFloat32(this.need(4), true); }
  double() { return this.view.getFloat64(this.need(8), true); }
  skip(wire) {
    if (wire === 0) this.varint();
    else if (wire === 1) this.need(8);
    else if (wire === 2) this.need(this.varint());
    else if (wire === 5) this.need(4);
    else throw new Error(`unsupported wire type ${wire}`);
  }
}

// A schema's fields by number in an array, and its repeated fields' names, made once per schema:
// a reply holds thousands of nested rotations, each decoded with the same small schema.
const COMPILED = new WeakMap();
function compiled(schema) {
  let c = COMPILED.get(schema);
  if (!c) {
    const fields = [];
    const repeated = [];
    for (const [number, field] of Object.entries(schema)) {
      fields[Number(number)] = field;
      if (field[3]) repeated.push(field[0]);
    }
    c = { fields, repeated };
    COMPILED.set(schema, c);
  }
  return c;
}

const UTF8 = new TextDecoder();

/** Decodes the message from the reader's position to its `end` with `schema`. */
function decodeFields(schema, r) {
  const { fields, repeated } = compiled(schema);
  const out = {};
  for (const name of repeated) out[name] = [];
  while (r.pos < r.end) {
    const key = r.varint();
    const field = fields[Math.floor(key / 8)];
    const wire = key & 7;
    if (!field || WIRE[field[1]] !== wire) { r.skip(wire); continue; }
    const [name, kind, nested, isRepeated] = field;
    let v;
    switch (kind) {
      case 'varint': v = r.varint(); break;
      case 'int32': v = r.int32(); break;
      case 'bool': v = r.varint() !== 0; break;
      case 'float': v = r.float(); break;
      case 'double': v = r.double(); break;
      case 'string': v = UTF8.decode(r.take(r.varint())); break;
      case 'msg': {
        const n = r.varint();
        const outer = r.end;
        const end = r.need(n) + n;
        r.pos = end - n;
        r.end = end;
        v = decodeFields(nested, r);
        r.end = outer;
        break;
      }
    }
    if (isRepeated) out[name].push(v); else out[name] = v;
  }
  return out;
}

/** Decodes `bytes` (Uint8Array) with `schema` into a plain object. */
export function decode(schema, bytes) {
  return decodeFields(schema, new Reader(bytes));
}

/** Writes one message. */
class Writer {
  constructor() { this.parts = []; this.len = 0; }
  push(bytes) { this.parts.push(bytes); this.len += bytes.length; }
  varint(v) {
    if (!(Number.isInteger(v) && v >= 0)) throw new Error(`varint ${v} is not a non-negative integer`);
    const out = [];
    while (v >= 0x80) { out.push((v % 128) | 0x80); v = Math.floor(v / 128); }
    out.push(v);
    this.push(Uint8Array.from(out));
  }
  /** A signed int32 (a negative one sign-extended to 64 bits, as protobuf writes it). */
  int32(v) {
    if (!(Number.isInteger(v) && v >= -(2 ** 31) && v < 2 ** 31)) throw new Error(`int32 ${v} is out of range`);
    let u = BigInt.asUintN(64, BigInt(v));
    const out = [];
    while (u >= 0x80n) { out.push(Number(u & 0x7fn) | 0x80); u >>= 7n; }
    out.push(Number(u));
    this.push(Uint8Array.from(out));
  }
  fixed(bytes, set) { const b = new Uint8Array(bytes); set(new DataView(b.buffer)); this.push(b); }
  bytes() {
    const out = new Uint8Array(this.len);
    let at = 0;
    for (const p of this.parts) { out.set(p, at); at += p.length; }
    return out;
  }
}

/** Encodes a plain object with `schema`; fields left undefined are not written. */
export function encode(schema, obj) {
  const w = new Writer();
  for (const [num, [name, kind, nested, repeated]] of Object.entries(schema)) {
    const value = obj[name];
    if (value === undefined || value === null) continue;
    for (const v of repeated ? value : [value]) {
      w.varint(Number(num) * 8 + WIRE[kind]);
      switch (kind) {
        case 'varint': w.varint(v); break;
        case 'int32': w.int32(v); break;
        case 'bool': w.varint(v ? 1 : 0); break;
        case 'float': w.fixed(4, (d) => d.setFloat32(0, v, true)); break;
        case 'double': w.fixed(8, (d) => d.setFloat64(0, v, true)); break;
        case 'string': { const s = new TextEncoder().encode(v); w.varint(s.length); w.push(s); break; }
        case 'msg': { const m = encode(nested, v); w.varint(m.length); w.push(m); break; }
      }
    }
  }
  return w.bytes();
}

/** One ClientMessage frame: `{open: {...}}`, `{pose: {...}}`, `{playhead: {...}}` or `{perturb: {...}}`. */
export const encodeClient = (msg) => encode(SCHEMA.ClientMessage, msg);

/** One ServerMessage frame as `{kind, body}` (kind: opened, predicted, retrieval, …). */
export function decodeServer(bytes) {
  const m = decode(SCHEMA.ServerMessage, bytes);
  const kind = Object.keys(m)[0];
  if (!kind) throw new Error('server message with no known field set');
  return { kind, body: m[kind] };
}

// Enum values of proto/recoil/v1/types.proto.
export const Exertion = { back: 1, waist: 2, left_shoulder: 3, right_shoulder: 4 };
export const ForceFrame = { world: 1, heading: 2 };
export const Pacing = { real_time: 1, as_fast_as_possible: 2 };
export const MOTION = ['unspecified', 'walk', 'run', 'jump'];
export const EXERTION = ['unspecified', 'back', 'waist', 'left shoulder', 'right shoulder'];
export const STRENGTH = ['unspecified', 'A', 'B', 'C'];
export const DIRECTION = ['unspecified', 'front', 'back', 'left', 'right'];
