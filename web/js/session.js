// The page's session: a WebSocket to /api/v1/session carrying protobuf frames (see proto.js).
// It opens with the chosen skeleton kind and keeps the server's playhead on the clip the page
// plays, or opens with a skeleton of the user's own (a posted BVH) and streams its poses; it
// sends pushes and hands every decoded reply to `onMessage(kind, body)`.

import { decodeServer, encodeClient, Pacing, ForceFrame, Exertion } from './proto.js';

/**
 * Frames per second of the replies to a played clip. The page draws at 60 and draws between
 * reply frames; at 30 a reply's predicted frames fit one WebSocket message of ~45 KB, which
 * a software-rendering browser takes in a frame or two sooner than the ~90 KB at 60.
 */
export const REPLY_RATE = 30;

export class Session {
  /**
   * `url`: ws:// address; `topology`: a database kind, or `{ skeleton }` (joints with name,
   * parent and `[x, y, z]` offset in metres, Y up; `reference` rotations `[x, y, z, w]`) for
   * the user's own; `onMessage(kind, body)`; `onEnd(reason)` once the socket closes.
   */
  constructor(url, topology, { mass = 70, height = 0, onMessage, onEnd }) {
    const open = typeof topology === 'string'
      ? { topology, mass, height, pacing: Pacing.real_time }
      : { skeleton: clientSkeleton(topology.skeleton), mass, height, pacing: Pacing.real_time };
    // The socket lives in a worker (socket-worker.js): replies reach the page whole, however
    // busy drawing keeps the main thread.
    this.worker = new Worker(new URL('./socket-worker.js', import.meta.url), { type: 'module' });
    this.open = false;
    this.onMessage = onMessage;
    this.onEnd = onEnd;
    this.opened = new Promise((resolve, reject) => {
      this.worker.onmessage = ({ data }) => {
        if (data.opened) {
          this.open = true;
          this.send({ open });
        } else if (data.message) {
          const { kind, body } = decodeServer(new Uint8Array(data.message));
          if (kind === 'opened') resolve(body);
          if (kind === 'error') reject(new Error(`${body.code_name}: ${body.message}`));
          this.onMessage?.(kind, body);
        } else if (data.error) {
          reject(new Error('websocket error'));
        } else if (data.closed) {
          this.open = false;
          const [code, reason] = data.closed;
          reject(new Error(`closed before opened (${code})`));
          this.onEnd?.(`${code} ${reason}`);
          this.worker.terminate();
        }
      };
      this.worker.onerror = (e) => reject(new Error(`socket worker: ${e.message}`));
    });
    this.worker.postMessage({ open: url });
  }

  send(msg) {
    if (!this.open) return;
    const bytes = encodeClient(msg);
    const buffer = bytes.byteOffset === 0 && bytes.buffer.byteLength === bytes.byteLength
      ? bytes.buffer
      : bytes.slice().buffer;
    this.worker.postMessage({ send: buffer }, [buffer]);
  }

  /**
   * Tells the server where on which stored clip the character is (seconds). Replies come at
   * REPLY_RATE frames per second, whatever the clip's own rate.
   */
  playhead(clipId, time) {
    this.send({ playhead: { clip_id: clipId, time, frame_rate: REPLY_RATE } });
  }

  /** A pose of the user's own skeleton (`{time, root, rotations}`, seconds increasing). */
  pose(p) {
    this.send({ pose: p });
  }

  /** A push: exertion name (back, waist, left_shoulder, right_shoulder), heading-frame force. */
  push(eventId, exertion, force, duration) {
    this.send({
      perturb: {
        event_id: eventId, exertion: Exertion[exertion], force, frame: ForceFrame.heading, duration,
      },
    });
  }

  close() { this.worker.postMessage({ close: [1000, 'page closed the session'] }); }
}

/** The `Open.skeleton` message of a skeleton as `/api/v1/bvh` answers it. */
export function clientSkeleton(skel) {
  return {
    joints: skel.joints.map((j) => ({
      name: j.name, parent: j.parent, offset: { x: j.offset[0], y: j.offset[1], z: j.offset[2] },
    })),
    reference: (skel.reference ?? []).map(([x, y, z, w]) => ({ x, y, z, w })),
  };
}
