//! The browser transport: the `Session` stream over a WebSocket at `/api/v1/session`.
//!
//! Every binary frame carries one protobuf message, the same as the gRPC stream's: the client
//! sends encoded `recoil.v1.ClientMessage`s, the server answers with encoded
//! `recoil.v1.ServerMessage`s. The session itself is `session::run`, the same task the gRPC
//! handler starts, so validation, limits and reasons cannot drift apart. Where gRPC would end
//! the stream with a status, the server sends a last `ServerMessage { error }` frame carrying
//! the status code and reason, then closes with code `4000 + code` (the reason, cut to fit, is
//! in the close frame too). A session that ends cleanly closes with 1000.
//!
//! A client that goes away (its socket closes or breaks) ends its session: the reader sees the
//! stream end, the writer's next frame fails, and the session task stops, freeing its slot.

use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll, ready};

use axum::Extension;
use axum::extract::State;
use axum::extract::ws::{CloseFrame, Message, WebSocket, WebSocketUpgrade};
use axum::response::Response;
use futures::stream::SplitSink;
use futures::{SinkExt, Stream, StreamExt};
use prost::Message as _;
use tonic::Status;

use super::auth::Principal;
use super::outbox::{self, Replies};
use super::proto as pb;
use super::{Shared, session};

/// Seconds the last frames of a cut session may take before its socket is simply closed.
const CUT_WRITE_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(1);

/// Close code of a session that ended with gRPC status `code`: `4000 + code` (the range
/// RFC 6455 leaves to applications).
pub const CLOSE_BASE: u16 = 4000;

/// The longest close reason a frame can carry, in bytes.
const MAX_CLOSE_REASON: usize = 123;

/// `GET /api/v1/session`: upgrades to a WebSocket and runs a session on it.
pub async fn upgrade(
    principal: Option<Extension<Principal>>,
    ws: WebSocketUpgrade,
    State(shared): State<Arc<Shared>>,
) -> Response {
    let limit = shared.limits.max_message_bytes;
    let principal = principal.map(|Extension(p)| p);
    ws.max_message_size(limit)
        .max_frame_size(limit)
        .on_upgrade(move |socket| serve(shared, socket, principal))
}

/// Runs one session on an upgraded socket until either side ends it.
async fn serve(shared: Arc<Shared>, socket: WebSocket, principal: Option<Principal>) {
    tracing::debug!("websocket session connected");
    let limit = shared.limits.max_message_bytes;
    let (sink, stream) = socket.split();
    let (tx, rx) = outbox::outbox(shared.limits.send_queue);
    let inbound = Frames {
        inner: stream,
        limit,
        done: false,
    };
    let task = tokio::spawn(session::run(shared, inbound, tx, principal));
    write(sink, rx).await;
    // The writer stops when the session ends or the client is gone; either way the session's
    // task sees its reply channel close and ends.
    let _ = task.await;
    tracing::debug!("websocket session closed");
}

/// Forwards the session's replies as binary frames; a status becomes the error frame and the
/// close. A session cut while a frame is stuck on a client that does not read gets its error
/// frame and close tried for [`CUT_WRITE_TIMEOUT`], then the socket is dropped.
async fn write(mut sink: SplitSink<WebSocket, Message>, mut rx: Replies) {
    while let Some(item) = rx.next().await {
        match item {
            Ok(m) => {
                let sent = tokio::select! {
                    r = sink.send(Message::Binary(m.encode_to_vec().into())) => r.is_ok(),
                    status = rx.cut() => {
                        let _ = tokio::time::timeout(CUT_WRITE_TIMEOUT, last_frames(&mut sink, &status)).await;
                        return;
                    }
                };
                if !sent {
                    return;
                }
            }
            Err(status) => {
                let _ =
                    tokio::time::timeout(CUT_WRITE_TIMEOUT, last_frames(&mut sink, &status)).await;
                return;
            }
        }
    }
    let normal = CloseFrame {
        code: 1000,
        reason: "session ended".into(),
    };
    let _ = sink.send(Message::Close(Some(normal))).await;
}

/// The error frame then the close frame of a session that ended with `status`.
async fn last_frames(sink: &mut SplitSink<WebSocket, Message>, status: &Status) {
    let frame = error_message(status).encode_to_vec();
    if sink.send(Message::Binary(frame.into())).await.is_ok() {
        let _ = sink.send(Message::Close(Some(close_frame(status)))).await;
    }
}

/// The `ServerMessage { error }` frame for a status.
pub fn error_message(status: &Status) -> pb::ServerMessage {
    pb::ServerMessage {
        msg: Some(pb::server_message::Msg::Error(pb::SessionError {
            code: status.code() as i32,
            code_name: code_name(status.code()),
            message: status.message().to_string(),
            retry_after_ms: status
                .metadata()
                .get(session::RETRY_PUSHBACK)
                .and_then(|v| v.to_str().ok()?.parse().ok())
                .unwrap_or(0),
        })),
    }
}

/// The close frame for a status: code `4000 + code`, the reason cut at a character boundary
/// to the 123 bytes a close frame holds.
fn close_frame(status: &Status) -> CloseFrame {
    let msg = status.message();
    let mut end = msg.len().min(MAX_CLOSE_REASON);
    while !msg.is_char_boundary(end) {
        end -= 1;
    }
    CloseFrame {
        code: CLOSE_BASE + status.code() as u16,
        reason: msg[..end].into(),
    }
}

/// The canonical name of a gRPC code ("INVALID_ARGUMENT"), from tonic's variant name.
pub fn code_name(code: tonic::Code) -> String {
    let mut out = String::new();
    for (i, c) in format!("{code:?}").chars().enumerate() {
        if c.is_ascii_uppercase() && i > 0 {
            out.push('_');
        }
        out.push(c.to_ascii_uppercase());
    }
    out
}

/// What one received WebSocket item means for the session.
#[derive(Debug)]
enum Step {
    /// A client message, or the status that ends the session.
    Item(Result<pb::ClientMessage, Status>),
    /// Control frames (ping, pong): nothing for the session.
    Skip,
    /// The client closed or went away: the session's half-close.
    End,
}

/// Decodes one received item: binary frames are client messages, text frames a mistake.
fn step(item: Option<Result<Message, axum::Error>>, limit: usize) -> Step {
    match item {
        None | Some(Ok(Message::Close(_))) => Step::End,
        Some(Ok(Message::Ping(_) | Message::Pong(_))) => Step::Skip,
        Some(Ok(Message::Text(_))) => Step::Item(Err(Status::invalid_argument(
            "text frame: /api/v1/session takes binary frames, each one encoded \
             recoil.v1.ClientMessage",
        ))),
        Some(Ok(Message::Binary(b))) if b.len() > limit => {
            Step::Item(Err(too_large(b.len(), limit)))
        }
        Some(Ok(Message::Binary(b))) => Step::Item(pb::ClientMessage::decode(b).map_err(|e| {
            Status::invalid_argument(format!("frame is not a recoil.v1.ClientMessage: {e}"))
        })),
        Some(Err(e)) => match e.into_inner().downcast::<tungstenite::Error>() {
            Ok(e) if matches!(*e, tungstenite::Error::Capacity(_)) => {
                Step::Item(Err(Status::resource_exhausted(format!(
                    "message too large: the limit is {limit} bytes ({e})"
                ))))
            }
            _ => Step::End,
        },
    }
}

fn too_large(len: usize, limit: usize) -> Status {
    Status::resource_exhausted(format!(
        "message too large: {len} bytes, the limit is {limit} bytes"
    ))
}

/// The client's frames as the session's [`session::Inbound`]; ends after the first error.
struct Frames<S> {
    inner: S,
    limit: usize,
    done: bool,
}

impl<S> Stream for Frames<S>
where
    S: Stream<Item = Result<Message, axum::Error>> + Unpin,
{
    type Item = Result<pb::ClientMessage, Status>;

    fn poll_next(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Self::Item>> {
        loop {
            if self.done {
                return Poll::Ready(None);
            }
            let item = ready!(self.inner.poll_next_unpin(cx));
            match step(item, self.limit) {
                Step::Skip => continue,
                Step::End => self.done = true,
                Step::Item(r) => {
                    self.done = r.is_err();
                    return Poll::Ready(Some(r));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn code_names_are_canonical() {
        assert_eq!(code_name(tonic::Code::Ok), "OK");
        assert_eq!(code_name(tonic::Code::InvalidArgument), "INVALID_ARGUMENT");
        assert_eq!(
            code_name(tonic::Code::ResourceExhausted),
            "RESOURCE_EXHAUSTED"
        );
        assert_eq!(
            code_name(tonic::Code::DeadlineExceeded),
            "DEADLINE_EXCEEDED"
        );
    }

    #[test]
    fn close_reason_fits_a_frame_and_keeps_whole_characters() {
        let long = "é".repeat(100); // 200 bytes
        let c = close_frame(&Status::invalid_argument(long));
        assert_eq!(c.code, 4003);
        assert!(c.reason.as_str().len() <= MAX_CLOSE_REASON);
        assert!(c.reason.as_str().chars().all(|ch| ch == 'é'));
    }

    #[test]
    fn frames_decode_or_fail_with_a_reason() {
        let open = pb::ClientMessage {
            msg: Some(pb::client_message::Msg::Open(pb::Open::default())),
        };
        let bin = Message::Binary(open.encode_to_vec().into());
        assert!(matches!(step(Some(Ok(bin)), 1024), Step::Item(Ok(m)) if m == open));
        let text = step(Some(Ok(Message::Text("{}".into()))), 1024);
        assert!(
            matches!(&text, Step::Item(Err(s)) if s.code() == tonic::Code::InvalidArgument
                && s.message().contains("binary frames")),
            "{text:?}"
        );
        let junk = step(Some(Ok(Message::Binary(vec![0xff; 8].into()))), 1024);
        assert!(
            matches!(&junk, Step::Item(Err(s)) if s.message().contains("not a recoil.v1.ClientMessage")),
            "{junk:?}"
        );
        let big = step(Some(Ok(Message::Binary(vec![0; 2000].into()))), 1024);
        assert!(
            matches!(&big, Step::Item(Err(s)) if s.code() == tonic::Code::ResourceExhausted),
            "{big:?}"
        );
        assert!(matches!(step(None, 1024), Step::End));
        assert!(matches!(
            step(Some(Ok(Message::Close(None))), 1024),
            Step::End
        ));
    }
}
