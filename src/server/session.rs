//! The `Session` stream: one task per stream drives the client's messages, the engine jobs
//! (off the reactor, on the engine's own threads, [`super::limits::EnginePool`]) and the paced
//! continuation frames.
//!
//! The task knows nothing of its transport: gRPC ([`super::grpc`]) and the WebSocket
//! ([`super::ws`]) both hand it an [`Inbound`] stream of decoded client messages and a [`Tx`]
//! for its replies, so validation, limits and error codes are the same on both.
//!
//! The task ends, freeing the session's slot at once, when the client goes away (its half of
//! the stream errors or the response stream is dropped), on the idle timeout, on a bad message
//! (INVALID_ARGUMENT) or a broken limit (RESOURCE_EXHAUSTED), and on server shutdown
//! (UNAVAILABLE, once the pushes already read are answered). A client that half-closes gets its
//! pending reactions first, then OK.
//!
//! Overload: a push past `limits.max_pushes_in_flight` (across the server) is shed at once,
//! ending its session with RESOURCE_EXHAUSTED and a retry hint; replies go through a bounded
//! [`Outbox`], and a client that stops reading is cut when it is full.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use futures::{Stream, StreamExt};
use tokio::time::{Instant, sleep_until};
use tonic::Status;

use super::convert;
use super::limits::{Bucket, PushPermit, Slot};
pub use super::outbox::Outbox as Tx;
use super::proto as pb;
use super::proto::client_message::Msg as In;
use super::proto::server_message::Msg as Out;
use super::skeletons::Resolved;
use super::{Shared, Snapshot};
use crate::engine::{EngineError, Perturbation, Reaction, Session};
use crate::mocap::Skeleton;

/// The client's messages as a transport decoded them, in order. `None` is a half-close; an
/// `Err` ends the session with that status (OUT_OF_RANGE, tonic's "message too large", is
/// reported as RESOURCE_EXHAUSTED).
pub trait Inbound: Stream<Item = Result<pb::ClientMessage, Status>> + Unpin + Send {}
impl<S> Inbound for S where S: Stream<Item = Result<pb::ClientMessage, Status>> + Unpin + Send {}

/// The trailer (metadata key) of a shed push's retry hint, in milliseconds, as gRPC's retry
/// design names it.
pub const RETRY_PUSHBACK: &str = "grpc-retry-pushback-ms";

/// The next client message; `Ok(None)` once the client half-closed.
async fn message(inbound: &mut impl Inbound) -> Result<Option<pb::ClientMessage>, Status> {
    inbound.next().await.transpose()
}

/// A reaction being computed.
struct Job {
    event_id: u64,
    received: Instant,
    handle: tokio::sync::oneshot::Receiver<Result<Result<Reaction, EngineError>, String>>,
    /// Its place among the pushes in flight, freed once the reaction is answered.
    _permit: PushPermit,
}

/// Continuation frames being sent.
struct Outgoing {
    event_id: u64,
    received: Option<Instant>,
    frame_time: f32,
    poses: Vec<pb::Pose>,
    next: usize,
    started: Instant,
    fast: bool,
}

impl Outgoing {
    fn due(&self) -> Instant {
        if self.fast {
            return self.started;
        }
        self.started + Duration::from_secs_f64(self.next as f64 * self.frame_time as f64)
    }
}

/// Poses a session counts before adding them to `recoil_poses_total` (about a second's).
const POSES_COUNTED_EVERY: u64 = 32;

/// A pose or playhead waiting for the session while a reaction holds it.
enum Motion {
    Pose(crate::engine::Pose),
    /// Position of the clip in the index, seconds, the replies' frame rate (`None`: the
    /// clip's).
    Playhead(usize, f64, Option<f32>),
}

/// Per-stream state.
struct Driver {
    shared: Arc<Shared>,
    /// The database this session opened on; a reload swaps in a new one for new sessions only.
    snap: Arc<Snapshot>,
    tx: Tx,
    /// The database kind's skeleton the engine works on.
    skel: Arc<Skeleton>,
    /// Set when the client brought its own skeleton: poses in and frames out are retargeted.
    client: Option<ClientSide>,
    topology: String,
    session: Arc<Mutex<Session>>,
    fast: bool,
    /// How reply frames carry their rotations.
    encoding: convert::PoseEncoding,
    last_time: Option<f64>,
    /// A pose or playhead has been received.
    has_motion: bool,
    backlog: Vec<Motion>,
    queued: VecDeque<(u64, Instant, Perturbation, PushPermit)>,
    poses: Bucket,
    events: Bucket,
    /// `recoil_poses_total`, looked up once: a pose is the most frequent message, and the
    /// macro's lookup in the recorder's registry on every one showed in the server's profile.
    poses_total: metrics::Counter,
    /// Poses not yet added to `poses_total`: the counter is one atomic all the workers write,
    /// so a session adds its poses every [`POSES_COUNTED_EVERY`], at each push and at its end.
    poses_uncounted: u64,
    _slot: Slot,
    /// The session's place in its bearer token's quota.
    _token_slot: Option<Slot>,
}

/// A session opened with the client's own skeleton.
struct ClientSide {
    resolved: Arc<Resolved>,
    /// The client's last streamed local rotations: joints the database kind does not drive
    /// keep them in the frames sent back.
    last: Option<Vec<glam::Quat>>,
    /// Floor height (m) under the client's streamed feet: frames sent back are raised so no
    /// foot goes below it.
    floor: Option<f32>,
    /// The client's last streamed root and where it was mapped to on the database kind: an
    /// intended path is carried over relative to them.
    last_root: Option<(glam::Vec3, glam::Vec3)>,
}

/// Runs one Session stream to its end.
/// `principal`: the bearer token the stream came with, whose own session quota applies too.
pub async fn run(
    shared: Arc<Shared>,
    mut inbound: impl Inbound,
    tx: Tx,
    principal: Option<super::auth::Principal>,
) {
    let mut driver = match open(&shared, &mut inbound, &tx, principal).await {
        Ok(Some(d)) => d,
        Ok(None) => return,
        Err(status) => return fail(&tx, status).await,
    };
    if let Err(status) = driver.drive(&mut inbound).await {
        fail(&tx, status).await;
    }
}

async fn fail(tx: &Tx, status: Status) {
    super::telemetry::error(&status);
    tracing::debug!(code = ?status.code(), reason = status.message(), "session ended");
    if tx.end(status) {
        tracing::info!("session cut: its client is not reading");
    }
}

/// Waits for the `open` message, checks it, takes a slot and answers `opened`.
async fn open(
    shared: &Arc<Shared>,
    inbound: &mut impl Inbound,
    tx: &Tx,
    principal: Option<super::auth::Principal>,
) -> Result<Option<Driver>, Status> {
    let limits = &shared.limits;
    let snap = shared.snapshot();
    let idle = Duration::from_secs_f64(limits.idle_timeout);
    let shutdown = shared.shutdown.clone();
    let first = tokio::select! {
        m = tokio::time::timeout(idle, message(inbound)) => m,
        _ = super::stopped(shutdown.clone()) => return Err(Status::unavailable("server shutting down")),
        _ = tx.closed() => return Ok(None),
    };
    let open = match first {
        Err(_) => {
            return Err(Status::deadline_exceeded(
                "no open message within the idle timeout",
            ));
        }
        // A message the transport could not decode is the client's fault; any other error
        // means it went away.
        Ok(Err(st)) => {
            return match st.code() {
                tonic::Code::InvalidArgument | tonic::Code::ResourceExhausted => Err(st),
                tonic::Code::OutOfRange => {
                    Err(Status::resource_exhausted(st.message().to_string()))
                }
                _ => Ok(None),
            };
        }
        Ok(Ok(None)) => return Ok(None),
        Ok(Ok(Some(pb::ClientMessage {
            msg: Some(In::Open(o)),
        }))) => o,
        Ok(Ok(Some(_))) => return Err(Status::invalid_argument("the first message must be open")),
    };
    let (mass, height) = convert::body(&open)?;
    let encoding = convert::pose_encoding(&open)?;
    let (topology, skel, client, height) = if open.skeleton.is_some() {
        // Mapping a new client skeleton solves its roles against every kind: off the reactor.
        let (sn, o) = (snap.clone(), open.clone());
        tokio::task::spawn_blocking(move || kind_of(&sn, &o, height))
            .await
            .map_err(|e| Status::internal(format!("skeleton mapping task failed: {e}")))??
    } else {
        kind_of(&snap, &open, height)?
    };
    let slot = shared.registry.acquire().ok_or_else(|| {
        Status::resource_exhausted(format!(
            "the server holds its maximum of {} sessions",
            limits.max_sessions
        ))
    })?;
    let token_slot = match &principal {
        None => None,
        Some(p) => Some(p.sessions.acquire().ok_or_else(|| {
            Status::resource_exhausted(format!(
                "token {:?} holds its maximum of {} sessions",
                p.name,
                p.sessions.max()
            ))
        })?),
    };
    let session = snap
        .engine
        .session(&topology, mass, height)
        .map_err(convert::engine_status)?;
    let opened = pb::Opened {
        session_id: format!("s{}", slot.id),
        joints: client.as_ref().map_or(skel.len(), |c| c.client.len()) as u32,
        max_poses_per_second: limits.max_poses_per_second as f32,
        max_events_per_second: limits.max_events_per_second as f32,
        idle_timeout: limits.idle_timeout as f32,
        mapping: client.as_ref().map(|c| c.mapping.clone()),
    };
    tracing::debug!(session = slot.id, %topology, mass, height, client_skeleton = client.is_some(), "session opened");
    tx.send(pb::ServerMessage {
        msg: Some(Out::Opened(opened)),
    })
    .map_err(|full| full.status())?;
    if tx.is_closed() {
        return Ok(None);
    }
    Ok(Some(Driver {
        shared: shared.clone(),
        snap,
        tx: tx.clone(),
        skel,
        client: client.map(|resolved| ClientSide {
            resolved,
            last: None,
            floor: None,
            last_root: None,
        }),
        topology,
        session: Arc::new(Mutex::new(session)),
        fast: open.pacing == pb::Pacing::AsFastAsPossible as i32,
        encoding,
        last_time: None,
        has_motion: false,
        backlog: Vec::new(),
        queued: VecDeque::new(),
        poses: Bucket::new(limits.max_poses_per_second),
        events: Bucket::new(limits.max_events_per_second),
        poses_total: metrics::counter!("recoil_poses_total"),
        poses_uncounted: 0,
        _slot: slot,
        _token_slot: token_slot,
    }))
}

/// The database kind a session works on: the named topology, or the kind a client skeleton
/// maps onto (then the body height defaults to what the client's legs imply).
#[allow(clippy::type_complexity)]
fn kind_of(
    snap: &Snapshot,
    open: &pb::Open,
    height: f32,
) -> Result<(String, Arc<Skeleton>, Option<Arc<Resolved>>, f32), Status> {
    let index = snap.index();
    match (&open.skeleton, open.topology.is_empty()) {
        (Some(_), false) => Err(Status::invalid_argument(
            "open: set either topology or skeleton, not both",
        )),
        (None, true) => Err(Status::invalid_argument(
            "open: topology (a skeleton kind) or skeleton (the client's own) is required",
        )),
        (Some(s), true) => {
            let r = snap.skeletons.resolve(s, &index)?;
            let skel = index.skeletons.get(&r.topology).cloned().ok_or_else(|| {
                Status::not_found(format!("skeleton kind {:?} is gone", r.topology))
            })?;
            let height = if open.height == 0.0 {
                snap.engine
                    .height_for_leg(&r.topology, r.leg)
                    .unwrap_or(height)
                    .clamp(0.5, 2.5)
            } else {
                height
            };
            Ok((r.topology.clone(), skel, Some(r), height))
        }
        (None, false) => {
            let skel = index
                .skeletons
                .get(&open.topology)
                .cloned()
                .ok_or_else(|| {
                    Status::not_found(format!(
                        "open.topology {:?} is not a skeleton kind of the database",
                        open.topology
                    ))
                })?;
            Ok((open.topology.clone(), skel, None, height))
        }
    }
}

/// Polls `fut` once, out of the task's budget (a poll with the budget spent returns at once and
/// registers nothing); true if it is already done.
async fn register<F: Future>(fut: std::pin::Pin<&mut F>) -> bool {
    futures::poll!(tokio::task::unconstrained(fut)).is_ready()
}

/// A wait that is polled only once `open` says its event may have come. The wait must have been
/// polled once before ([`register`]), so that its event wakes the task; until then the gate
/// answers `Pending` without touching it.
struct Gated<F, C> {
    fut: F,
    open: C,
}

impl<F, C> Gated<F, C> {
    fn new(fut: F, open: C) -> Self {
        Self { fut, open }
    }
}

impl<F: Future + Unpin, C: Fn() -> bool + Unpin> Future for Gated<F, C> {
    type Output = F::Output;

    fn poll(
        mut self: std::pin::Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
    ) -> std::task::Poll<F::Output> {
        let me = &mut *self;
        if (me.open)() {
            std::pin::Pin::new(&mut me.fut).poll(cx)
        } else {
            std::task::Poll::Pending
        }
    }
}

/// A timer's gate: open from a little before `deadline` (the timer wheel's millisecond ticks
/// may wake the task at the deadline's own tick), so its wake-up is never missed.
fn near(deadline: Instant) -> impl Fn() -> bool + Unpin {
    move || Instant::now() + Duration::from_millis(2) >= deadline
}

/// Resolves when the job finishes (`Err` with the reason if it panicked); never when there is
/// none.
async fn join(job: &mut Option<Job>) -> Result<Result<Reaction, EngineError>, String> {
    match job {
        Some(j) => (&mut j.handle)
            .await
            .unwrap_or_else(|_| Err("the engine dropped the push".into())),
        None => std::future::pending().await,
    }
}

impl Drop for Driver {
    fn drop(&mut self) {
        self.count_poses();
    }
}

impl Driver {
    async fn drive(&mut self, inbound: &mut impl Inbound) -> Result<(), Status> {
        let idle = Duration::from_secs_f64(self.shared.limits.idle_timeout);
        let mut job: Option<Job> = None;
        let mut out: Option<Outgoing> = None;
        let mut client_done = false;
        // Shutdown: the pushes already read are answered to their last frame (within the
        // server's grace period), nothing more is read, then the stream ends UNAVAILABLE, so a
        // client re-opening elsewhere has lost no reply.
        let mut stopping = false;
        // The futures that outlive one message are made once, not on every turn of the loop:
        // a session reads ~30 poses a second, and each new timer or waiter is a registration
        // (and a lock) in the runtime.
        //
        // Those three waits are each polled once to register the task's waker, then only
        // through a gate that lets a poll through once a cheap check says their event may have
        // come ([`Gated`]). Polling a waiting `Notified` takes its notifier's lock (and the
        // shutdown's notifier is one every session shares, so on every pose that lock went back
        // and forth between the cores), and polling a timer re-registers its waker.
        let shutdown = self.shared.shutdown.clone();
        let mut stop = std::pin::pin!(super::stopped(shutdown.clone()));
        let closing = self.tx.clone();
        let mut gone = std::pin::pin!(closing.closed());
        // The idle timer is armed for the latest possible deadline and, when it fires, moved
        // on to the last message's deadline if one came since (not re-armed per message).
        let mut last_activity = Instant::now();
        let mut idle_timer = std::pin::pin!(sleep_until(last_activity + idle));
        if register(stop.as_mut()).await {
            stopping = true;
        }
        if register(gone.as_mut()).await {
            return Ok(());
        }
        register(idle_timer.as_mut()).await;
        let mut stop = Gated::new(stop, || shutdown.has_changed().unwrap_or(true));
        let mut gone = Gated::new(gone, || closing.is_closed());
        let mut frame_timer = std::pin::pin!(sleep_until(last_activity));
        loop {
            let quiet = job.is_none() && out.is_none() && self.queued.is_empty();
            if quiet && client_done {
                return Ok(());
            }
            if quiet && stopping {
                return Err(Status::unavailable("server shutting down"));
            }
            if job.is_none() {
                job = self.start_next();
            }
            let due = out.as_ref().map(Outgoing::due);
            if let Some(d) = due
                && frame_timer.deadline() != d
            {
                frame_timer.as_mut().reset(d);
            }
            let reading = !client_done && !stopping;
            let idle_near = near(idle_timer.deadline());
            tokio::select! {
                biased;
                _ = &mut stop, if !stopping => stopping = true,
                _ = &mut gone => return Ok(()),
                r = join(&mut job) => {
                    let j = job.take().expect("a finished job");
                    let reaction = r.map_err(|e| Status::internal(format!("engine task failed: {e}")))?
                        .map_err(convert::engine_status)?;
                    self.flush_backlog()?;
                    if let Some(old) = out.take() {
                        self.cut_short(old)?;
                    }
                    out = Some(self.answer(j, reaction)?);
                    last_activity = Instant::now();
                }
                _ = &mut frame_timer, if due.is_some() => {
                    let o = out.as_mut().expect("outgoing frames");
                    if self.send_frames(o)? {
                        out = None;
                    }
                    last_activity = Instant::now();
                }
                m = message(inbound), if reading => match m {
                    Ok(Some(m)) => {
                        last_activity = Instant::now();
                        self.handle(m, job.is_some(), last_activity.into_std())?;
                    }
                    Ok(None) => client_done = true,
                    Err(_) if self.tx.is_closed() => return Ok(()),
                    Err(st) if st.code() == tonic::Code::OutOfRange => {
                        return Err(Status::resource_exhausted(st.message().to_string()));
                    }
                    Err(st) => return Err(st),
                },
                _ = Gated::new(idle_timer.as_mut(), idle_near), if reading => {
                    let deadline = last_activity + idle;
                    if deadline > Instant::now() {
                        idle_timer.as_mut().reset(deadline);
                        register(idle_timer.as_mut()).await;
                    } else {
                        return Err(Status::deadline_exceeded(format!("no message for {} s (idle timeout)", idle.as_secs_f64())));
                    }
                }
            }
        }
    }

    /// Applies one client message, received at `now`.
    fn handle(
        &mut self,
        m: pb::ClientMessage,
        busy: bool,
        now: std::time::Instant,
    ) -> Result<(), Status> {
        match m.msg {
            None => Err(Status::invalid_argument(
                "empty client message (no msg set)",
            )),
            Some(In::Open(_)) => Err(Status::invalid_argument("open sent twice")),
            Some(In::Pose(p)) => {
                if !self.poses.take(now) {
                    return Err(self.rate_error("poses", self.shared.limits.max_poses_per_second));
                }
                let joints = self
                    .client
                    .as_ref()
                    .map_or(self.skel.len(), |c| c.resolved.client.len());
                if busy || self.client.is_some() {
                    let mut pose = convert::pose(&p, joints, self.last_time)?;
                    self.pose_received(pose.time);
                    if let Some(c) = &mut self.client {
                        pose = c.pose_in(pose);
                    }
                    return self.apply(Motion::Pose(pose), busy);
                }
                // The common case, under one lock: decoded into the storage of the pose the
                // history lets go.
                let time = {
                    let mut s = self.session.lock().expect("session lock");
                    let buffer = s.take_rotation_buffer();
                    let pose = convert::pose_into(&p, joints, self.last_time, buffer)?;
                    let time = pose.time;
                    s.push_pose(pose).map_err(convert::engine_status)?;
                    time
                };
                self.has_motion = true;
                self.pose_received(time);
                Ok(())
            }
            Some(In::Playhead(_)) if self.client.is_some() => Err(Status::invalid_argument(
                "playhead: a session with a client skeleton streams poses (the database clips \
                 are another skeleton)",
            )),
            Some(In::Playhead(p)) => {
                if !self.poses.take(now) {
                    return Err(
                        self.rate_error("playheads", self.shared.limits.max_poses_per_second)
                    );
                }
                let pos = self.check_playhead(&p)?;
                let rate = (p.frame_rate != 0.0).then_some(p.frame_rate as f32);
                self.apply(Motion::Playhead(pos, p.time, rate), busy)
            }
            Some(In::Perturb(p)) => {
                self.count_poses();
                if !self.events.take(now) {
                    return Err(
                        self.rate_error("perturbations", self.shared.limits.max_events_per_second)
                    );
                }
                let pert = match &self.client {
                    Some(c) => convert::perturbation(&c.translate_joint(&p)?, &self.skel)?,
                    None => convert::perturbation(&p, &self.skel)?,
                };
                if !self.has_motion {
                    return Err(Status::invalid_argument(
                        "perturb sent before any pose or playhead",
                    ));
                }
                let permit = self
                    .shared
                    .pushes
                    .try_acquire()
                    .ok_or_else(|| self.shed())?;
                self.queued
                    .push_back((p.event_id, Instant::now(), pert, permit));
                Ok(())
            }
        }
    }

    /// Notes a pose decoded: its time (the next must be later) and the count.
    fn pose_received(&mut self, time: f64) {
        self.last_time = Some(time);
        self.poses_uncounted += 1;
        if self.poses_uncounted >= POSES_COUNTED_EVERY {
            self.count_poses();
        }
    }

    /// Adds the poses counted since the last time to `recoil_poses_total`.
    fn count_poses(&mut self) {
        if self.poses_uncounted > 0 {
            self.poses_total.increment(self.poses_uncounted);
            self.poses_uncounted = 0;
        }
    }

    /// The status of a push shed because the server has `limits.max_pushes_in_flight`.
    fn shed(&self) -> Status {
        metrics::counter!("recoil_pushes_shed_total").increment(1);
        let ms = self.shared.limits.shed_retry_ms;
        let mut md = tonic::metadata::MetadataMap::new();
        md.insert(RETRY_PUSHBACK, ms.into());
        Status::with_metadata(
            tonic::Code::ResourceExhausted,
            format!(
                "server overloaded: {} pushes in flight (limits.max_pushes_in_flight); push shed, \
                 retry in {ms} ms",
                self.shared.pushes.max()
            ),
            md,
        )
    }

    fn rate_error(&self, what: &str, rate: f64) -> Status {
        Status::resource_exhausted(format!(
            "more than {rate} {what} per second on this session"
        ))
    }

    /// Checks a playhead; the clip's position in the index.
    fn check_playhead(&self, p: &pb::Playhead) -> Result<usize, Status> {
        let index = self.snap.index();
        let (pos, clip) = index
            .clips
            .iter()
            .enumerate()
            .find(|(_, c)| c.id == p.clip_id)
            .ok_or_else(|| {
                Status::invalid_argument(format!(
                    "playhead.clip_id {} is not a clip of the database",
                    p.clip_id
                ))
            })?;
        if clip.topology != self.topology {
            return Err(Status::invalid_argument(format!(
                "playhead.clip_id {} has another skeleton kind",
                p.clip_id
            )));
        }
        let d = clip.clip.duration() as f64;
        if !(p.time.is_finite() && (0.0..=d).contains(&p.time)) {
            return Err(Status::invalid_argument(format!(
                "playhead.time {} is outside the clip's [0, {d}] s",
                p.time
            )));
        }
        let rates = &crate::engine::session::REPLY_RATES;
        let (lo, hi) = (*rates.start() as f64, *rates.end() as f64);
        if p.frame_rate != 0.0 && !(lo..=hi).contains(&p.frame_rate) {
            return Err(Status::invalid_argument(format!(
                "playhead.frame_rate {} must be 0 (the clip's own) or within [{lo}, {hi}] \
                 frames per second",
                p.frame_rate
            )));
        }
        Ok(pos)
    }

    fn apply(&mut self, m: Motion, busy: bool) -> Result<(), Status> {
        self.has_motion = true;
        if busy {
            self.backlog.push(m);
            return Ok(());
        }
        let mut s = self.session.lock().expect("session lock");
        match m {
            Motion::Pose(p) => s.push_pose(p).map_err(convert::engine_status),
            Motion::Playhead(c, t, rate) => {
                let clips = self.snap.index().clips.len();
                s.set_playhead_at_rate(c, t as f32, clips, rate)
                    .map_err(convert::engine_status)
            }
        }
    }

    fn flush_backlog(&mut self) -> Result<(), Status> {
        for m in std::mem::take(&mut self.backlog) {
            self.apply(m, false)?;
        }
        Ok(())
    }

    /// Starts the next queued perturbation on the engine's threads.
    fn start_next(&mut self) -> Option<Job> {
        let (event_id, received, pert, permit) = self.queued.pop_front()?;
        let engine = self.snap.engine.clone();
        let session = self.session.clone();
        // Under load the guessed future is matched to the nearest capture alone.
        let brownout = self.shared.limits.brownout_in_flight;
        let cheap = brownout > 0 && self.shared.pushes.in_flight() > brownout;
        if cheap {
            metrics::counter!("recoil_pushes_brownout_total").increment(1);
        }
        let handle = self.shared.engine_pool.run(move || {
            let s = session.lock().expect("session lock");
            let opts = crate::engine::react::Options {
                library_consensus: cheap.then_some(1),
                ..Default::default()
            };
            crate::engine::react::react(&engine, &s, &pert, &opts)
        });
        Some(Job {
            event_id,
            received,
            handle,
            _permit: permit,
        })
    }

    /// Sends predicted frames and the retrieval, and returns the continuation to pace.
    fn answer(&self, j: Job, r: Reaction) -> Result<Outgoing, Status> {
        let t = &r.timings;
        for (stage, us) in [
            ("motion", t.motion_us),
            ("classify", t.classify_us),
            ("predict", t.predict_us),
            ("locate", t.locate_us),
            ("retrieve", t.retrieve_us),
            ("blend", t.blend_us),
        ] {
            metrics::histogram!("recoil_stage_seconds", "stage" => stage).record(us as f64 * 1e-6);
        }
        let total = j.received.elapsed();
        metrics::histogram!("recoil_stage_seconds", "stage" => "engine")
            .record(total.as_secs_f64());
        metrics::counter!("recoil_events_total").increment(1);
        let predicted = pb::Predicted {
            event_id: j.event_id,
            frame_time: r.frame_time,
            poses: self.frames_out(&r.predicted),
        };
        let retrieval =
            convert::pb_retrieval(j.event_id, &r, total.as_micros() as u32, &self.snap.index());
        self.send(Out::Predicted(predicted))?;
        self.send(Out::Retrieval(retrieval))?;
        Ok(Outgoing {
            event_id: j.event_id,
            received: Some(j.received),
            frame_time: r.frame_time,
            poses: self.frames_out(&r.continuation),
            next: 0,
            started: Instant::now(),
            fast: self.fast,
        })
    }

    /// Queues a reply; a full queue (the client is not reading) ends the session.
    fn send(&self, m: Out) -> Result<(), Status> {
        self.tx
            .send(pb::ServerMessage { msg: Some(m) })
            .map_err(|full| full.status())
    }

    /// Reply frames in the client's skeleton (retargeted when it brought its own).
    fn frames_out(&self, poses: &[crate::engine::Pose]) -> Vec<pb::Pose> {
        match &self.client {
            None => poses
                .iter()
                .map(|p| convert::pb_pose(p, self.encoding))
                .collect(),
            Some(c) => c
                .resolved
                .frames_out(poses, c.last.as_deref(), c.floor)
                .iter()
                .map(|p| convert::pb_pose(p, self.encoding))
                .collect(),
        }
    }

    /// Sends the frames now due; true when the continuation is complete.
    fn send_frames(&self, o: &mut Outgoing) -> Result<bool, Status> {
        let end = if o.fast {
            o.poses.len()
        } else {
            (o.next + 1).min(o.poses.len())
        };
        let msg = pb::Continuation {
            event_id: o.event_id,
            frame_time: o.frame_time,
            offset: o.next as u32,
            total: o.poses.len() as u32,
            // Each frame is sent once: moved out, not copied.
            poses: o.poses[o.next..end]
                .iter_mut()
                .map(std::mem::take)
                .collect(),
            last: end == o.poses.len(),
        };
        o.next = end;
        self.send(Out::Continuation(msg))?;
        if let Some(r) = o.received.take() {
            metrics::histogram!("recoil_reaction_seconds").record(r.elapsed().as_secs_f64());
        }
        Ok(end == o.poses.len())
    }

    /// Ends a continuation a newer reaction replaces: an empty message with `last = true`.
    fn cut_short(&self, o: Outgoing) -> Result<(), Status> {
        let msg = pb::Continuation {
            event_id: o.event_id,
            frame_time: o.frame_time,
            offset: o.next as u32,
            total: o.poses.len() as u32,
            poses: vec![],
            last: true,
        };
        self.send(Out::Continuation(msg))
    }
}

impl ClientSide {
    /// A client pose as a pose of the database kind; remembers the client's rotations and the
    /// floor under its feet.
    fn pose_in(&mut self, pose: crate::engine::Pose) -> crate::engine::Pose {
        let r = &self.resolved;
        let mut g = vec![glam::Quat::IDENTITY; pose.rotations.len()];
        crate::mocap::kinematics::global_rotations_into(&r.client, &pose.rotations, &mut g);
        let lowest = r.lowest_foot(pose.root, &g);
        self.floor = Some(self.floor.map_or(lowest, |f| f.min(lowest)));
        let m = r.retarget.map_to_target_from(pose.root, &g);
        self.last = Some(pose.rotations);
        self.last_root = Some((pose.root, m.root));
        crate::engine::Pose {
            time: pose.time,
            root: m.root,
            rotations: m.local,
        }
    }

    /// The push in the database kind's terms: `perturb.joint` names a client joint (the
    /// database joint it is paired with), and an intended path's points move with the root as
    /// the poses do (their offsets from the client's last root, scaled by the retargeting's
    /// body ratio, from where that root was mapped to).
    fn translate_joint(&self, p: &pb::Perturb) -> Result<pb::Perturb, Status> {
        use pb::perturb::Target;
        let mut p = p.clone();
        if let Some((client, mapped)) = self.last_root {
            let scale = self.resolved.retarget.scale;
            for q in &mut p.intended_path {
                if let Some(v) = q.position.as_mut() {
                    let at = mapped + (glam::Vec3::new(v.x, v.y, v.z) - client) * scale;
                    *v = convert::pb_vec3(at);
                }
            }
        }
        if let Some(Target::Joint(name)) = &p.target {
            let db = self.resolved.database_joint(name).ok_or_else(|| {
                Status::invalid_argument(format!(
                    "perturb.joint {name:?} is not a joint of the client skeleton that maps \
                     onto the database"
                ))
            })?;
            p.target = Some(Target::Joint(db));
        }
        Ok(p)
    }
}
