// The page's session: a WebSocket to /api/v1/session carrying protobuf frames (see proto.js).
// It opens with the chosen skeleton kind, keeps the server's playhead on the clip the page
// plays, sends pushes and hands every decoded reply to `onMessage(kind, body)`.

import { decodeServer, encodeClient, Pacing, ForceFrame, Exertion } from './proto.js';

export class Session {
  /** `url`: ws:// address; `onMessage(kind, body)`; `onEnd(reason)` once the socket closes. */
  constructor(url, topology, { mass = 70, height = 0, onMessage, onEnd }) {
    this.ws = new WebSocket(url);
    this.ws.binaryType = 'arraybuffer';
    this.onMessage = onMessage;
    this.onEnd = onEnd;
    this.opened = new Promise((resolve, reject) => {
      this.ws.onopen = () => {
        this.send({ open: { topology, mass, height, pacing: Pacing.real_time } });
      };
      this.ws.onmessage = (ev) => {
        const { kind, body } = decodeServer(new Uint8Array(ev.data));
        if (kind === 'opened') resolve(body);
        if (kind === 'error') reject(new Error(`${body.code_name}: ${body.message}`));
        this.onMessage?.(kind, body);
      };
      this.ws.onclose = (ev) => {
        reject(new Error(`closed before opened (${ev.code})`));
        this.onEnd?.(`${ev.code} ${ev.reason}`);
      };
      this.ws.onerror = () => reject(new Error('websocket error'));
    });
  }

  send(msg) {
    if (this.ws.readyState === WebSocket.OPEN) this.ws.send(encodeClient(msg));
  }

  /** Tells the server where on which stored clip the character is (seconds). */
  playhead(clipId, time) {
    this.send({ playhead: { clip_id: clipId, time } });
  }

  /** A push: exertion name (back, waist, left_shoulder, right_shoulder), heading-frame force. */
  push(eventId, exertion, force, duration) {
    this.send({
      perturb: {
        event_id: eventId, exertion: Exertion[exertion], force, frame: ForceFrame.heading, duration,
      },
    });
  }

  close() { this.ws.close(1000, 'page closed the session'); }
}
