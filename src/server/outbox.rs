//! A session's bounded send queue: the session never waits on its client.
//!
//! The session task queues replies with [`Outbox::send`], which never blocks: when the queue
//! holds `limits.send_queue` replies the transport has not taken, the client has stopped
//! reading, and the session is cut. Its last status then jumps the queue ([`Outbox::end`]), so
//! the transport ([`Replies`]) hands it over next and drops the backlog, and the session's slot
//! and memory are freed at once. A stuck client therefore costs at most one queue of replies
//! and never holds back the server's other sessions, which have queues and tasks of their own.

use std::future::Future as _;
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};

use futures::Stream;
use tokio::sync::{mpsc, oneshot};
use tonic::Status;

use super::proto as pb;

type Item = Result<pb::ServerMessage, Status>;

/// The session's side of the queue. Clones share the queue.
#[derive(Clone, Debug)]
pub struct Outbox {
    queue: mpsc::Sender<Item>,
    cut: Arc<Mutex<Option<oneshot::Sender<Status>>>>,
}

/// The transport's side: the replies in order, or the cut status first when there is one.
#[derive(Debug)]
pub struct Replies {
    queue: mpsc::Receiver<Item>,
    cut: Option<oneshot::Receiver<Status>>,
    done: bool,
}

/// The queue is full: the client is not reading.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Full {
    /// Replies waiting (the queue's capacity).
    pub waiting: usize,
}

impl Full {
    /// The status a session cut for this ends with.
    pub fn status(self) -> Status {
        Status::resource_exhausted(format!(
            "the client is not reading its replies: {} are waiting (limits.send_queue); \
             session cut",
            self.waiting
        ))
    }
}

/// A queue of at most `capacity` replies (at least 1).
pub fn outbox(capacity: usize) -> (Outbox, Replies) {
    let (tx, rx) = mpsc::channel(capacity.max(1));
    let (cut_tx, cut_rx) = oneshot::channel();
    (
        Outbox {
            queue: tx,
            cut: Arc::new(Mutex::new(Some(cut_tx))),
        },
        Replies {
            queue: rx,
            cut: Some(cut_rx),
            done: false,
        },
    )
}

impl Outbox {
    /// Queues a reply without waiting. A reply to a client that has gone is dropped (`Ok`):
    /// the session notices through [`Outbox::closed`].
    pub fn send(&self, m: pb::ServerMessage) -> Result<(), Full> {
        match self.queue.try_send(Ok(m)) {
            Ok(()) | Err(mpsc::error::TrySendError::Closed(_)) => Ok(()),
            Err(mpsc::error::TrySendError::Full(_)) => Err(Full {
                waiting: self.queue.max_capacity(),
            }),
        }
    }

    /// Ends the stream with `status`: after the queued replies when there is room, else ahead
    /// of them (the client is cut, and what it has not read is dropped). True when it was cut.
    pub fn end(&self, status: Status) -> bool {
        match self.queue.try_send(Err(status)) {
            Ok(()) | Err(mpsc::error::TrySendError::Closed(_)) => false,
            Err(mpsc::error::TrySendError::Full(Err(status))) => {
                if let Some(cut) = self.cut.lock().expect("cut lock").take() {
                    let _ = cut.send(status);
                }
                metrics::counter!("recoil_clients_cut_total").increment(1);
                true
            }
            Err(mpsc::error::TrySendError::Full(Ok(_))) => unreachable!("an error was sent"),
        }
    }

    /// Resolves when the transport dropped its side (the client is gone).
    pub async fn closed(&self) {
        self.queue.closed().await
    }

    pub fn is_closed(&self) -> bool {
        self.queue.is_closed()
    }
}

impl Replies {
    /// Resolves with the cut status once the session was cut; never when it was not.
    pub async fn cut(&mut self) -> Status {
        if let Some(rx) = self.cut.as_mut() {
            let r = rx.await;
            self.cut = None;
            if let Ok(status) = r {
                self.done = true;
                return status;
            }
        }
        std::future::pending().await
    }
}

impl Stream for Replies {
    type Item = Item;

    fn poll_next(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Item>> {
        if self.done {
            return Poll::Ready(None);
        }
        if let Some(rx) = self.cut.as_mut() {
            match Pin::new(rx).poll(cx) {
                Poll::Ready(Ok(status)) => {
                    self.cut = None;
                    self.done = true;
                    return Poll::Ready(Some(Err(status)));
                }
                Poll::Ready(Err(_)) => self.cut = None,
                Poll::Pending => {}
            }
        }
        let item = std::task::ready!(self.queue.poll_recv(cx));
        if matches!(item, None | Some(Err(_))) {
            self.done = true;
        }
        Poll::Ready(item)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use futures::StreamExt;

    fn msg() -> pb::ServerMessage {
        pb::ServerMessage::default()
    }

    #[tokio::test]
    async fn an_error_follows_the_replies_when_there_is_room() {
        let (tx, mut rx) = outbox(3);
        tx.send(msg()).unwrap();
        assert!(!tx.end(Status::invalid_argument("bad")));
        assert!(rx.next().await.unwrap().is_ok());
        let st = rx.next().await.unwrap().unwrap_err();
        assert_eq!(st.code(), tonic::Code::InvalidArgument);
        assert!(rx.next().await.is_none());
    }

    #[tokio::test]
    async fn a_full_queue_is_refused_and_the_cut_jumps_it() {
        let (tx, mut rx) = outbox(2);
        tx.send(msg()).unwrap();
        tx.send(msg()).unwrap();
        let full = tx.send(msg()).unwrap_err();
        assert_eq!(full, Full { waiting: 2 });
        assert!(tx.end(full.status()));
        let st = rx.next().await.unwrap().unwrap_err();
        assert_eq!(st.code(), tonic::Code::ResourceExhausted);
        assert!(st.message().contains("not reading"), "{st:?}");
        assert!(rx.next().await.is_none(), "the backlog is dropped");
    }

    #[tokio::test]
    async fn the_cut_wakes_a_waiting_writer() {
        let (tx, mut rx) = outbox(1);
        tx.send(msg()).unwrap();
        let waiter = tokio::spawn(async move { rx.cut().await });
        assert!(tx.end(Status::resource_exhausted("cut")));
        assert_eq!(waiter.await.unwrap().message(), "cut");
    }
}
