//! `recoil loadgen`: N concurrent sessions streaming poses at R Hz and pushing every S seconds,
//! bounded in time and count, against a server on the loopback interface only. Prints
//! throughput and HDR latency percentiles: perturbation sent → predicted frames received, and →
//! first continuation frame received.
//!
//! `--soak` is the long run: up to 24 h, with a report line every `--report-every` seconds
//! (default 60): server RSS (`--server-pid`), sessions open, pushes answered and the p50/p99 of
//! push → first continuation frame over that interval, errors in it and in all. `--ca`,
//! `--cert`/`--key` and `--token` reach a server with TLS, mutual TLS and bearer tokens.

use std::collections::HashMap;
use std::net::IpAddr;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use hdrhistogram::Histogram;
use tokio::sync::Mutex;

use crate::server::client::{self, RecoilClient};
use crate::server::proto as pb;
use crate::server::proto::client_message::Msg as In;
use reply::{Kind, LoadSession};
use tonic::transport::Channel;

mod reply;

#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Server URL; its host must be a loopback address (127.0.0.0/8 or ::1).
    #[arg(long, default_value = "http://127.0.0.1:50051")]
    pub addr: String,
    /// Concurrent sessions.
    #[arg(long, default_value_t = 100)]
    pub sessions: usize,
    /// Poses per second per session.
    #[arg(long, default_value_t = 30.0)]
    pub rate: f64,
    /// Seconds between perturbations of one session.
    #[arg(long, default_value_t = 2.0)]
    pub perturb_every: f64,
    /// Seconds of load after the ramp (at most 600).
    #[arg(long, default_value_t = 10.0)]
    pub duration: f64,
    /// Seconds over which sessions are opened.
    #[arg(long, default_value_t = 2.0)]
    pub ramp: f64,
    /// HTTP/2 connections to spread sessions over (0 = one per 100 sessions).
    #[arg(long, default_value_t = 0)]
    pub connections: usize,
    /// Clip whose frames the sessions stream (name; default: the longest clip).
    #[arg(long)]
    pub clip: Option<String>,
    /// Server process id, to report its resident memory per session (from /proc).
    #[arg(long)]
    pub server_pid: Option<u32>,
    /// Stream this BVH file's own frames on its own skeleton (any naming, up axis and unit:
    /// detected), opened with `Open.skeleton`, so the server maps and retargets every session
    /// (mapped once per skeleton hash, then cached) instead of streaming a stored clip.
    #[arg(long, conflicts_with = "clip")]
    pub skeleton: Option<std::path::PathBuf>,
    /// Then run the same load against the plain server of the same proto with canned replies
    /// (`recoil baseline-server`, started here on 127.0.0.1:0) and print both side by side:
    /// latency, and server CPU when `--server-pid` names recoil's process.
    #[arg(long)]
    pub versus_baseline: bool,
    /// A long run (up to 24 h): a report every `--report-every` seconds (server RSS, sessions
    /// open, p50/p99 of push -> first continuation over the interval, errors), then the totals.
    #[arg(long, conflicts_with = "versus_baseline")]
    pub soak: bool,
    /// Seconds between soak reports.
    #[arg(long, default_value_t = 60.0, requires = "soak")]
    pub report_every: f64,
    /// PEM CA certificate(s) to trust for the server's TLS certificate (use an https:// --addr).
    #[arg(long)]
    pub ca: Option<std::path::PathBuf>,
    /// Name the server's certificate is checked against (default: the --addr host).
    #[arg(long)]
    pub domain: Option<String>,
    /// PEM client certificate for mutual TLS (with --key).
    #[arg(long, requires = "key")]
    pub cert: Option<std::path::PathBuf>,
    /// PEM private key of --cert.
    #[arg(long, requires = "cert")]
    pub key: Option<std::path::PathBuf>,
    /// Bearer token sent with every call (auth.tokens_file on the server).
    #[arg(long, env = "RECOIL_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// Re-open a session that ends with a status a client should retry (UNAVAILABLE,
    /// CANCELLED, RESOURCE_EXHAUSTED with a retry hint, a proxy's h2 protocol error): after a
    /// backoff of 50 ms doubling up to 2 s with ±50 % jitter (at least the server's retry hint),
    /// re-sending the last second of poses first. Re-opened sessions are reported apart, not
    /// as errors.
    #[arg(long)]
    pub reconnect: bool,
    /// How poses carry their rotations, both ways (`Open.pose_encoding`): `packed` (one
    /// packed float field a pose, the cheaper form) or `messages` (one Quat message a joint).
    #[arg(long, value_enum, default_value_t = Encoding::Packed)]
    pub pose_encoding: Encoding,
}

/// `--pose-encoding`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Encoding {
    Messages,
    Packed,
}

impl Encoding {
    fn wire(self) -> client::PoseEncoding {
        match self {
            Encoding::Messages => client::PoseEncoding::Messages,
            Encoding::Packed => client::PoseEncoding::Packed,
        }
    }
}

impl Args {
    /// TLS client settings, when the URL is https or any TLS flag is given.
    fn tls(&self) -> Option<client::TlsOptions> {
        let any = self.ca.is_some() || self.cert.is_some() || self.domain.is_some();
        (any || self.addr.starts_with("https://")).then(|| client::TlsOptions {
            ca: self.ca.clone(),
            domain: self.domain.clone(),
            identity: self.cert.clone().zip(self.key.clone()),
        })
    }
}

/// What one run measured, for the side-by-side comparison.
struct Figures {
    first_p99_ms: f64,
    predicted_p99_ms: f64,
    /// Server CPU seconds (user + system) over the run, when its pid was given.
    cpu_s: Option<f64>,
    elapsed_s: f64,
    errors: u64,
}

/// What every session streams: how it opens, its frames and their spacing.
struct Source {
    open: pb::Open,
    frame_time: f32,
    frames: Vec<pb::Pose>,
    name: String,
}

/// Shared counters and histograms (µs).
struct Stats {
    poses: AtomicU64,
    events: AtomicU64,
    replies: AtomicU64,
    frames: AtomicU64,
    predicted: Mutex<Histogram<u64>>,
    first: Mutex<Histogram<u64>>,
    /// First continuation since the last soak report.
    window: Mutex<Histogram<u64>>,
    errors: Mutex<HashMap<String, u64>>,
    /// Sessions open now (opened and not ended).
    open: AtomicU64,
    error_count: AtomicU64,
    /// Sessions re-opened (`--reconnect`), the statuses that ended them, and how long each was
    /// out (lost to re-opened).
    reconnects: AtomicU64,
    retried: Mutex<HashMap<String, u64>>,
    outage: Mutex<Histogram<u64>>,
}

/// Refuses any address that is not loopback.
pub fn check_loopback(url: &str) -> anyhow::Result<()> {
    let uri: axum::http::Uri = url
        .parse()
        .with_context(|| format!("--addr {url:?} is not a URL"))?;
    let host = uri.host().context("--addr has no host")?;
    let host = host.trim_start_matches('[').trim_end_matches(']');
    let ok = host == "localhost" || host.parse::<IpAddr>().is_ok_and(|ip| ip.is_loopback());
    if !ok {
        bail!(
            "loadgen only targets the loopback interface (127.0.0.1, ::1, localhost), not {host}"
        );
    }
    Ok(())
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    check_loopback(&args.addr)?;
    let max = if args.soak { 86_400.0 } else { 600.0 };
    if !(args.duration > 0.0 && args.duration <= max) {
        bail!("--duration must be in (0, {max}] s (86400 with --soak)");
    }
    if args.soak && (args.report_every.is_nan() || args.report_every < 0.1) {
        bail!("--report-every must be at least 0.1 s");
    }
    if args.tls().is_some() && !args.addr.starts_with("https://") {
        bail!("--ca, --cert, --key and --domain need an https:// --addr");
    }
    if !(args.rate > 0.0 && args.rate <= 1000.0 && args.perturb_every > 0.0) {
        bail!("--rate must be in (0, 1000] and --perturb-every > 0");
    }
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    let (ours, source) = rt.block_on(load(args.clone(), None))?;
    if !args.versus_baseline {
        return Ok(exit(ours.errors));
    }
    let joints = source
        .frames
        .first()
        .map_or(22, |p| client::rotations(p).len());
    let (mut child, addr) = start_baseline(joints)?;
    println!("\n--- the same load against the plain baseline server ({addr}) ---");
    // The baseline is sent the very poses recoil was (its own canned clip has identity
    // rotations, whose zero fields protobuf leaves out: a quarter of the bytes to decode).
    let base = rt.block_on(load(
        Args {
            addr: format!("http://{addr}"),
            server_pid: Some(child.id()),
            clip: None,
            // The baseline is plaintext and open.
            ca: None,
            domain: None,
            cert: None,
            key: None,
            token: None,
            ..args.clone()
        },
        Some(source),
    ));
    let _ = child.kill();
    let _ = child.wait();
    let (base, _) = base?;
    compare(&ours, &base);
    Ok(exit(ours.errors + base.errors))
}

/// Success when no session failed.
fn exit(errors: u64) -> ExitCode {
    if errors == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}

/// Starts `recoil baseline-server` on 127.0.0.1:0 with the poses' joint count; its address.
fn start_baseline(joints: usize) -> anyhow::Result<(std::process::Child, String)> {
    use std::io::BufRead as _;
    let mut child = std::process::Command::new(std::env::current_exe()?)
        .args(["baseline-server", "--listen", "127.0.0.1:0", "--joints"])
        .arg(joints.to_string())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .context("starting recoil baseline-server")?;
    let mut line = String::new();
    std::io::BufReader::new(child.stdout.take().context("baseline stdout")?)
        .read_line(&mut line)?;
    let addr = line
        .trim()
        .rsplit(' ')
        .next()
        .filter(|a| a.parse::<std::net::SocketAddr>().is_ok())
        .with_context(|| format!("baseline-server printed {line:?}, not its address"))?
        .to_string();
    Ok((child, addr))
}

/// Prints recoil and the baseline side by side.
fn compare(ours: &Figures, base: &Figures) {
    println!("\n| | recoil | plain baseline | ratio |\n|---|---|---|---|");
    let row = |name: &str, a: f64, b: f64, unit: &str| {
        println!(
            "| {name} | {a:.2} {unit} | {b:.2} {unit} | {:.2}x |",
            a / b.max(1e-9)
        );
    };
    row(
        "push -> predicted p99",
        ours.predicted_p99_ms,
        base.predicted_p99_ms,
        "ms",
    );
    row(
        "push -> first continuation p99",
        ours.first_p99_ms,
        base.first_p99_ms,
        "ms",
    );
    match (ours.cpu_s, base.cpu_s) {
        (Some(a), Some(b)) => row(
            "server CPU per second of load",
            a / ours.elapsed_s,
            b / base.elapsed_s,
            "s",
        ),
        _ => println!("| server CPU | (pass --server-pid for recoil's) | | |"),
    }
}

/// Runs the load; `source` streams given frames instead of a clip picked on the server. Returns
/// the figures and the frames streamed.
async fn load(args: Args, source: Option<Arc<Source>>) -> anyhow::Result<(Figures, Arc<Source>)> {
    let conns = if args.connections == 0 {
        args.sessions.div_ceil(100).max(1)
    } else {
        args.connections
    };
    let mut clients = Vec::with_capacity(conns);
    let tls = args.tls();
    for _ in 0..conns {
        clients.push(
            client::channel_with(&args.addr, tls.as_ref())
                .await
                .with_context(|| format!("connecting to {}", args.addr))?,
        );
    }
    let source = match source {
        Some(s) => s,
        None => Arc::new(match &args.skeleton {
            Some(path) => own_skeleton(path, args.pose_encoding)?,
            None => {
                let mut c = client::client_on(clients[0].clone());
                pick_clip(
                    &mut c,
                    args.clip.as_deref(),
                    args.token.as_deref(),
                    args.pose_encoding,
                )
                .await?
            }
        }),
    };
    let hist = || Histogram::<u64>::new_with_bounds(1, 60_000_000, 3).expect("histogram bounds");
    let stats = Arc::new(Stats {
        poses: AtomicU64::new(0),
        events: AtomicU64::new(0),
        replies: AtomicU64::new(0),
        frames: AtomicU64::new(0),
        predicted: Mutex::new(hist()),
        first: Mutex::new(hist()),
        window: Mutex::new(hist()),
        errors: Mutex::new(HashMap::new()),
        open: AtomicU64::new(0),
        error_count: AtomicU64::new(0),
        reconnects: AtomicU64::new(0),
        retried: Mutex::new(HashMap::new()),
        outage: Mutex::new(hist()),
    });
    let rss0 = args.server_pid.and_then(rss_kib);
    let cpu0 = args.server_pid.and_then(cpu_seconds);
    let start = Instant::now();
    let end = start + Duration::from_secs_f64(args.ramp + args.duration);
    let mut tasks = Vec::with_capacity(args.sessions);
    for i in 0..args.sessions {
        let at = start + Duration::from_secs_f64(args.ramp * i as f64 / args.sessions as f64);
        let c = clients[i % conns].clone();
        let (source, stats, args) = (source.clone(), stats.clone(), args.clone());
        tasks.push(tokio::spawn(async move {
            tokio::time::sleep_until(at.into()).await;
            if let Err(st) = one_session(c, &source, &stats, &args, i, end).await {
                stats.error_count.fetch_add(1, Ordering::Relaxed);
                *stats
                    .errors
                    .lock()
                    .await
                    .entry(format!("{:?}: {}", st.code(), st.message()))
                    .or_default() += 1;
            }
        }));
    }
    let mut peak_rss = rss0;
    let sampler = async {
        loop {
            tokio::time::sleep(Duration::from_millis(500)).await;
            if let Some(r) = args.server_pid.and_then(rss_kib) {
                peak_rss = Some(peak_rss.map_or(r, |p: u64| p.max(r)));
            }
        }
    };
    let soak = async {
        if args.soak {
            soak_reports(&args, &stats, start).await
        } else {
            std::future::pending().await
        }
    };
    tokio::select! {
        _ = futures::future::join_all(tasks) => {},
        _ = sampler => {},
        _ = soak => {},
    }
    let elapsed = start.elapsed().as_secs_f64();
    let cpu = args
        .server_pid
        .and_then(cpu_seconds)
        .zip(cpu0)
        .map(|(b, a)| b - a);
    let figures = report(&args, &source.name, &stats, elapsed, (rss0, peak_rss), cpu).await?;
    Ok((figures, source))
}

/// User + system CPU seconds of a process so far (from /proc; clock ticks of 1/100 s).
fn cpu_seconds(pid: u32) -> Option<f64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command name (which may hold spaces) in parentheses.
    let rest = s.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let (utime, stime): (f64, f64) = (f.get(11)?.parse().ok()?, f.get(12)?.parse().ok()?);
    Some((utime + stime) / 100.0)
}

/// A BVH file's frames on its own skeleton, as a client with a skeleton of its own streams them.
fn own_skeleton(path: &std::path::Path, encoding: Encoding) -> anyhow::Result<Source> {
    let mut clip = crate::mocap::bvh::read_file(path).map_err(|e| anyhow::anyhow!("{e}"))?;
    clip.apply(&crate::mocap::LoadOptions::default());
    if clip.frames() == 0 {
        bail!("{} has no frames", path.display());
    }
    Ok(Source {
        open: pb::Open {
            pacing: pb::Pacing::AsFastAsPossible as i32,
            skeleton: Some(client::client_skeleton(&clip.skeleton)),
            pose_encoding: encoding.wire().proto(),
            ..Default::default()
        },
        frame_time: clip.frame_time,
        frames: (0..clip.frames())
            .map(|f| client::pose_encoded(&clip, f, 0.0, encoding.wire()))
            .collect(),
        name: format!("{} (its own skeleton)", path.display()),
    })
}

/// Prints a soak report every `--report-every` seconds (never returns).
async fn soak_reports(args: &Args, stats: &Stats, start: Instant) {
    let every = Duration::from_secs_f64(args.report_every);
    println!(
        "| report | at s | server RSS MiB | sessions open | pushes answered | p50 first continuation ms | p99 first continuation ms | errors | errors total |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    let (mut n, mut errors_before, mut answered_before) = (0u64, 0u64, 0u64);
    let mut next = tokio::time::Instant::from_std(start) + every;
    loop {
        tokio::time::sleep_until(next).await;
        next += every;
        n += 1;
        let (p50, p99) = {
            let mut w = stats.window.lock().await;
            let q = |q: f64| w.value_at_quantile(q) as f64 / 1000.0;
            let r = if w.is_empty() {
                (f64::NAN, f64::NAN)
            } else {
                (q(0.5), q(0.99))
            };
            w.reset();
            r
        };
        let rss = args
            .server_pid
            .and_then(rss_kib)
            .map_or("-".to_string(), |k| format!("{:.1}", k as f64 / 1024.0));
        let errors = stats.error_count.load(Ordering::Relaxed);
        let answered = stats.replies.load(Ordering::Relaxed);
        println!(
            "| {n} | {:.0} | {rss} | {} | {} | {p50:.2} | {p99:.2} | {} | {errors} |",
            start.elapsed().as_secs_f64(),
            stats.open.load(Ordering::Relaxed),
            answered - answered_before,
            errors - errors_before,
        );
        (errors_before, answered_before) = (errors, answered);
    }
}

async fn pick_clip(
    c: &mut RecoilClient,
    name: Option<&str>,
    token: Option<&str>,
    encoding: Encoding,
) -> anyhow::Result<Source> {
    let clips = c
        .list_clips(client::authorized(pb::ListClipsRequest::default(), token)?)
        .await?
        .into_inner()
        .clips;
    let info = match name {
        Some(n) => clips
            .into_iter()
            .find(|c| c.name == n)
            .with_context(|| format!("no clip {n:?} on the server"))?,
        None => clips
            .into_iter()
            .max_by_key(|c| c.frames)
            .context("the server has no clips")?,
    };
    let req = pb::StreamClipRequest {
        clip_id: info.id,
        pacing: pb::Pacing::AsFastAsPossible as i32,
        pose_encoding: encoding.wire().proto(),
        ..Default::default()
    };
    let mut s = c
        .stream_clip(client::authorized(req, token)?)
        .await?
        .into_inner();
    let mut frames = Vec::new();
    while let Some(m) = s.message().await? {
        frames.extend(m.poses);
    }
    Ok(Source {
        open: pb::Open {
            topology: info.topology.clone(),
            pacing: pb::Pacing::AsFastAsPossible as i32,
            pose_encoding: encoding.wire().proto(),
            ..Default::default()
        },
        frame_time: info.frame_time,
        frames,
        name: info.name,
    })
}

/// One session until `end`: a writer loop of poses and pushes, and a reader loop of replies.
async fn one_session(
    c: Channel,
    source: &Source,
    stats: &Stats,
    args: &Args,
    i: usize,
    end: Instant,
) -> Result<(), tonic::Status> {
    // Poses sent so far, kept across re-opens; when the session was lost and at which attempt.
    let mut n = 0u64;
    let mut lost: Option<Instant> = None;
    let mut attempt = 0u32;
    loop {
        let retry = |st: &tonic::Status| {
            args.reconnect && client::retryable(st) && Instant::now() + backoff(st, 0) < end
        };
        let mut s = match LoadSession::open(&c, source.open.clone(), args.token.as_deref()).await {
            Ok(s) => s,
            Err(st) if retry(&st) => {
                lost.get_or_insert_with(Instant::now);
                tokio::time::sleep(backoff(&st, attempt)).await;
                attempt += 1;
                continue;
            }
            Err(st) => return Err(st),
        };
        if let Some(t) = lost.take() {
            stats.reconnects.fetch_add(1, Ordering::Relaxed);
            let _ = stats
                .outage
                .lock()
                .await
                .record(t.elapsed().as_micros() as u64);
        }
        attempt = 0;
        stats.open.fetch_add(1, Ordering::Relaxed);
        let r = stream(&mut s, source, stats, args, i, end, &mut n).await;
        stats.open.fetch_sub(1, Ordering::Relaxed);
        match r {
            Err(st) if retry(&st) => {
                *stats
                    .retried
                    .lock()
                    .await
                    .entry(format!("{:?}: {}", st.code(), st.message()))
                    .or_default() += 1;
                lost = Some(Instant::now());
                tokio::time::sleep(backoff(&st, attempt)).await;
                attempt += 1;
            }
            r => return r,
        }
    }
}

/// How long to wait before re-opening after `st` at retry `attempt` (0 first): 50 ms doubling up
/// to 2 s, ±50 % jitter, and never less than the server's retry hint.
fn backoff(st: &tonic::Status, attempt: u32) -> Duration {
    let base = (0.05 * 2f64.powi(attempt.min(6) as i32)).min(2.0);
    let jittered = base * (0.5 + rand::random::<f64>());
    let hint = st
        .metadata()
        .get("grpc-retry-pushback-ms")
        .and_then(|v| v.to_str().ok()?.parse::<u64>().ok())
        .map_or(0.0, |ms| ms as f64 / 1000.0);
    Duration::from_secs_f64(jittered.max(hint))
}

/// The writer and reader loops of one open session.
/// `n` counts the poses sent, across re-opens: a re-opened session first gets the last second
/// of them again, so the server has a history to push from.
async fn stream(
    s: &mut LoadSession,
    source: &Source,
    stats: &Stats,
    args: &Args,
    i: usize,
    end: Instant,
    n: &mut u64,
) -> Result<(), tonic::Status> {
    let frames = &source.frames;
    let period = Duration::from_secs_f64(1.0 / args.rate);
    let step = ((1.0 / args.rate) / source.frame_time as f64).max(1.0) as usize;
    let every = (args.perturb_every * args.rate).round().max(1.0) as u64;
    let phase = (i as u64 * 7919) % every;
    let mut tick = tokio::time::interval(period);
    let mut sent: HashMap<u64, Instant> = HashMap::new();
    let mut got_first: HashMap<u64, bool> = HashMap::new();
    let pose = |k: u64| {
        let mut p = frames[(k as usize * step) % frames.len()].clone();
        p.time = k as f64 / args.rate;
        p
    };
    for k in n.saturating_sub(args.rate.ceil() as u64)..*n {
        s.send(In::Pose(pose(k))).await;
    }
    let mut event = 0u64;
    loop {
        let n_now = *n;
        tokio::select! {
            _ = tick.tick() => {
                if Instant::now() >= end { break; }
                s.send(In::Pose(pose(n_now))).await;
                stats.poses.fetch_add(1, Ordering::Relaxed);
                if n_now % every == phase && n_now > 0 {
                    event += 1;
                    sent.insert(event, Instant::now());
                    s.send(client::perturb(event, pb::Exertion::Back, [0.0, 0.0, -200.0], pb::ForceFrame::Heading, 0.1)).await;
                    stats.events.fetch_add(1, Ordering::Relaxed);
                }
                *n += 1;
            }
            m = s.next() => match m? {
                None => return Ok(()),
                Some(p) if p.kind == Kind::Predicted => if let Some(t) = sent.get(&p.event_id) {
                    let _ = stats.predicted.lock().await.record(t.elapsed().as_micros() as u64);
                },
                Some(m) if m.kind == Kind::Continuation => {
                    stats.frames.fetch_add(m.poses as u64, Ordering::Relaxed);
                    if !got_first.contains_key(&m.event_id) && let Some(t) = sent.get(&m.event_id) {
                        got_first.insert(m.event_id, true);
                        let us = t.elapsed().as_micros() as u64;
                        let _ = stats.first.lock().await.record(us);
                        let _ = stats.window.lock().await.record(us);
                        stats.replies.fetch_add(1, Ordering::Relaxed);
                    }
                }
                Some(_) => {}
            }
        }
    }
    Ok(())
}

fn rss_kib(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = s.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

async fn report(
    args: &Args,
    source: &str,
    s: &Stats,
    elapsed: f64,
    (rss0, peak): (Option<u64>, Option<u64>),
    cpu: Option<f64>,
) -> anyhow::Result<Figures> {
    let ms = |h: &Histogram<u64>, q: f64| h.value_at_quantile(q) as f64 / 1000.0;
    let pred = s.predicted.lock().await;
    let first = s.first.lock().await;
    let errors = s.errors.lock().await;
    let (poses, events, replies) = (
        s.poses.load(Ordering::Relaxed),
        s.events.load(Ordering::Relaxed),
        s.replies.load(Ordering::Relaxed),
    );
    println!(
        "loadgen: {} sessions x {} poses/s, a push every {} s, {:.1} s (ramp {} s) against {}, clip {}, poses {:?}",
        args.sessions,
        args.rate,
        args.perturb_every,
        elapsed,
        args.ramp,
        args.addr,
        source,
        args.pose_encoding
    );
    println!(
        "sent: {poses} poses ({:.0}/s), {events} perturbations ({:.1}/s); answered: {replies}; continuation frames received: {}",
        poses as f64 / elapsed,
        events as f64 / elapsed,
        s.frames.load(Ordering::Relaxed)
    );
    for (name, h) in [
        ("push -> predicted frames", &*pred),
        ("push -> first continuation frame", &*first),
    ] {
        println!(
            "{name:34} n={:6} p50={:7.2} ms p90={:7.2} ms p99={:7.2} ms p99.9={:7.2} ms max={:7.2} ms",
            h.len(),
            ms(h, 0.5),
            ms(h, 0.9),
            ms(h, 0.99),
            ms(h, 0.999),
            h.max() as f64 / 1000.0
        );
    }
    if let (Some(a), Some(b)) = (rss0, peak) {
        println!(
            "server RSS: {:.1} MiB before, {:.1} MiB peak: {:.1} KiB per session",
            a as f64 / 1024.0,
            b as f64 / 1024.0,
            (b.saturating_sub(a)) as f64 / args.sessions.max(1) as f64
        );
    }
    if let Some(c) = cpu {
        println!(
            "server CPU: {c:.1} s over {elapsed:.1} s of load ({:.2} cores)",
            c / elapsed
        );
    }
    if args.reconnect {
        let out = s.outage.lock().await;
        println!(
            "re-opened: {} sessions; out for p50={:.1} ms p99={:.1} ms max={:.1} ms (lost to open again)",
            s.reconnects.load(Ordering::Relaxed),
            ms(&out, 0.5),
            ms(&out, 0.99),
            out.max() as f64 / 1000.0
        );
        for (e, n) in s.retried.lock().await.iter() {
            println!("  {n} x {e}");
        }
    }
    let total_errors: u64 = errors.values().sum();
    println!("errors: {total_errors}");
    for (e, n) in errors.iter() {
        println!("  {n} x {e}");
    }
    Ok(Figures {
        first_p99_ms: ms(&first, 0.99),
        predicted_p99_ms: ms(&pred, 0.99),
        cpu_s: cpu,
        elapsed_s: elapsed,
        errors: total_errors,
    })
}
