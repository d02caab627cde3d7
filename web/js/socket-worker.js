// The session's WebSocket, held in a worker. The page's main thread is busy drawing (all of it,
// in software, when there is no GPU), and a reply of ~45 KB reaching a busy main thread waits
// for it once per piece the browser cuts it into. Here the socket reads on a thread of its own
// and hands each whole message over at once (its buffer moved, not copied).
//
// Page → worker: { open: url } | { send: ArrayBuffer } | { close: [code, reason] }.
// Worker → page: { opened: true } | { message: ArrayBuffer } | { error: true } |
//                { closed: [code, reason] }.

let ws = null;

self.onmessage = ({ data }) => {
  if (data.open) {
    ws = new WebSocket(data.open);
    ws.binaryType = 'arraybuffer';
    ws.onopen = () => self.postMessage({ opened: true });
    ws.onmessage = (ev) => self.postMessage({ message: ev.data }, [ev.data]);
    ws.onerror = () => self.postMessage({ error: true });
    ws.onclose = (ev) => self.postMessage({ closed: [ev.code, ev.reason] });
  } else if (data.send && ws?.readyState === WebSocket.OPEN) {
    ws.send(data.send);
  } else if (data.close) {
    ws?.close(...data.close);
  }
};
