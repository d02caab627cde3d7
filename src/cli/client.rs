//! `recoil client`: plays a stored clip, or a BVH file of the client's own skeleton, as a game
//! client would, pushes the character at a given time, and writes what it received as BVH (the
//! motion up to the push, then the continuation) and a JSON summary. `--sweep` pushes it from
//! the four directions at the three strengths instead and prints how each reaction went with its
//! force ([`super::sweep`]).

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};

use crate::mocap::bvh;
use crate::server::client::{self, SessionClient};
use crate::server::convert;
use crate::server::proto as pb;
use crate::server::proto::client_message::Msg as In;
use crate::server::proto::server_message::Msg as Out;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Server URL.
    #[arg(long, default_value = "http://127.0.0.1:50051")]
    pub addr: String,
    /// Clip to play: its name or database id (default: the first clip).
    #[arg(long, conflicts_with = "bvh")]
    pub clip: Option<String>,
    /// Stream this BVH file instead of a stored clip, on its own skeleton (any naming, up axis
    /// and unit: detected as the server reads its files; a leading rest pose is dropped): the
    /// session opens with `Open.skeleton` and the reply comes back on the file's joints.
    #[arg(long)]
    pub bvh: Option<PathBuf>,
    /// Body mass (kg) the session opens with (0 = the server's default, 70 kg).
    #[arg(long, default_value_t = 0.0)]
    pub mass: f32,
    /// Push from the front, back, left and right at strengths A, B and C (9, 20 and 40 N·s for
    /// 70 kg, scaled by --mass; lasting --duration; --force is not used), each push and the same
    /// push reversed on a session of their own, and print how far each reaction's centre of
    /// mass went with its force (against the clip's own future and against the reversed push).
    /// --summary gets the cases as JSON; no BVH is written.
    #[arg(long, conflicts_with = "playhead")]
    pub sweep: bool,
    /// Seconds into the clip when the push lands.
    #[arg(long, default_value_t = 1.0)]
    pub push_at: f64,
    /// Exertion point: back, waist, left_shoulder, right_shoulder.
    #[arg(long, default_value = "back")]
    pub exertion: String,
    /// Force in newtons, "x,y,z".
    #[arg(long, default_value = "0,0,-200", allow_hyphen_values = true)]
    pub force: String,
    /// Frame of the force: heading or world.
    #[arg(long, default_value = "heading")]
    pub frame: String,
    /// Seconds the force lasts.
    #[arg(long, default_value_t = 0.1)]
    pub duration: f32,
    /// Poses per second sent before the push.
    #[arg(long, default_value_t = 30.0)]
    pub rate: f64,
    /// Send poses as fast as possible instead of in real time (at most what the session's
    /// limit lets through at once: the last 90 % of a second's worth of `max_poses_per_second`).
    #[arg(long)]
    pub fast: bool,
    /// Seconds of poses sent before the push (0 = from the clip's start; the server keeps
    /// `engine.history_seconds`, 2 s by default).
    #[arg(long, default_value_t = 2.0)]
    pub history: f64,
    /// Use a playhead on the clip instead of streaming poses.
    #[arg(long, conflicts_with = "bvh")]
    pub playhead: bool,
    /// With --playhead: frames per second of the reply (10–125; 0 = the clip's own rate).
    /// Streamed poses get replies at the rate they are sent (--rate).
    #[arg(long, default_value_t = 0.0)]
    pub frame_rate: f64,
    /// BVH output (centimetres).
    #[arg(long, default_value = "reaction.bvh")]
    pub out: PathBuf,
    /// JSON summary output ("-" = stdout).
    #[arg(long, default_value = "-")]
    pub summary: String,
    /// Show how this BVH file's skeleton (any naming, up axis and unit: detected) maps onto the
    /// server's database (ResolveSkeleton), then stop.
    #[arg(long)]
    pub skeleton: Option<PathBuf>,
}

/// Prints the mapping the server gives a BVH file's skeleton.
async fn resolve(c: &mut client::RecoilClient, path: &std::path::Path) -> anyhow::Result<()> {
    let mut clip = bvh::read_file(path).map_err(|e| anyhow::anyhow!("{e}"))?;
    clip.apply(&crate::mocap::LoadOptions::default());
    let req = pb::ResolveSkeletonRequest {
        skeleton: Some(client::client_skeleton(&clip.skeleton)),
    };
    let m = c.resolve_skeleton(req).await?.into_inner();
    println!(
        "{}: maps onto kind {} (coverage {:.0} %, role confidence {:.2}, hash {})",
        path.display(),
        m.topology,
        m.coverage * 100.0,
        m.confidence,
        m.skeleton_hash
    );
    for r in &m.roles {
        let to = m
            .pairs
            .iter()
            .filter(|p| p.client_joint == r.joint)
            .map(|p| p.database_joint.as_str())
            .collect::<Vec<_>>()
            .join(", ");
        println!(
            "  {:<24} {}/{} -> {}",
            r.joint,
            r.role,
            r.side,
            if to.is_empty() { "-" } else { &to }
        );
    }
    for w in &m.warnings {
        println!("  warning: {w}");
    }
    Ok(())
}

fn parse_force(s: &str) -> anyhow::Result<[f32; 3]> {
    let v: Vec<f32> = s
        .split(',')
        .map(|x| x.trim().parse())
        .collect::<Result<_, _>>()
        .with_context(|| format!("--force {s:?}"))?;
    v.try_into()
        .map_err(|_| anyhow::anyhow!("--force needs three numbers x,y,z"))
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    rt.block_on(play(args))?;
    Ok(ExitCode::SUCCESS)
}

async fn play(args: Args) -> anyhow::Result<()> {
    let force = parse_force(&args.force)?;
    let exertion = crate::labels::Exertion::parse(&args.exertion)
        .with_context(|| format!("--exertion {:?}", args.exertion))?;
    let frame = match args.frame.as_str() {
        "heading" => pb::ForceFrame::Heading,
        "world" => pb::ForceFrame::World,
        f => bail!("--frame {f:?}: heading or world"),
    };
    let mut c = client::connect(&args.addr)
        .await
        .with_context(|| format!("connecting to {}", args.addr))?;
    if let Some(path) = &args.skeleton {
        return resolve(&mut c, path).await;
    }
    let src = match &args.bvh {
        Some(path) => Source::from_bvh(path, args.mass)?,
        None => Source::stored(&mut c, args.clip.as_deref(), args.mass).await?,
    };
    let info = &src.info;
    let frames = &src.frames;
    let push_frame =
        ((args.push_at / info.frame_time as f64) as usize).min(frames.len().saturating_sub(1));
    if args.sweep {
        let stream = super::sweep::Stream {
            skel: src.skel.clone(),
            frame_time: info.frame_time,
            frames: frames.clone(),
            sent: sent_frames(&args, info.frame_time, push_frame),
            open: src.open.clone(),
        };
        let cases = super::sweep::sweep(
            &c,
            &stream,
            pb::Exertion::from(exertion),
            (args.mass, args.duration),
            args.fast,
        )
        .await?;
        super::sweep::print(&info.name, &cases);
        let text = serde_json::to_string_pretty(&serde_json::json!({
            "clip": info.name, "push_at_s": args.push_at, "exertion": args.exertion,
            "duration_s": args.duration, "cases": cases,
        }))?;
        if args.summary != "-" {
            std::fs::write(&args.summary, text)
                .with_context(|| format!("writing {}", args.summary))?;
        }
        return Ok(());
    }
    let open = src.open.clone();
    let (mut session, opened) = SessionClient::open(&mut c, open).await?;
    eprintln!(
        "session {} on clip {} ({} frames); pushing at {:.2} s",
        opened.session_id,
        info.name,
        frames.len(),
        args.push_at
    );
    send_motion(&session, &opened, &args, info, frames, push_frame).await;
    let sent = Instant::now();
    session
        .send(client::perturb(
            1,
            pb::Exertion::from(exertion),
            force,
            frame,
            args.duration,
        ))
        .await;
    let (mut t_pred, mut t_cont) = (None, None);
    let mut reply = client::ReactionReply::default();
    loop {
        match session
            .next()
            .await?
            .context("stream ended before the reaction")?
        {
            Out::Predicted(p) => {
                t_pred = Some(sent.elapsed());
                reply.predicted = Some(p)
            }
            Out::Retrieval(r) => reply.retrieval = Some(r),
            Out::Continuation(m) => {
                t_cont.get_or_insert(sent.elapsed());
                reply.frame_time = m.frame_time;
                reply.continuation.extend(m.poses);
                if m.last {
                    break;
                }
            }
            Out::Opened(_) | Out::Error(_) => {}
        }
    }
    let mut all: Vec<pb::Pose> = frames[..=push_frame].to_vec();
    all.extend(resample(
        &reply.continuation,
        reply.frame_time,
        info.frame_time,
    ));
    let clip = client::to_clip(src.skel.clone(), info.frame_time, &all);
    std::fs::write(&args.out, bvh::to_string(&clip, 0.01))
        .with_context(|| format!("writing {}", args.out.display()))?;
    let summary = summary(
        info,
        &args,
        &reply,
        &frames[push_frame],
        t_pred,
        t_cont,
        all.len(),
    );
    let text = serde_json::to_string_pretty(&summary)?;
    if args.summary == "-" {
        println!("{text}")
    } else {
        std::fs::write(&args.summary, text).with_context(|| format!("writing {}", args.summary))?
    }
    eprintln!("wrote {} ({} frames)", args.out.display(), all.len());
    Ok(())
}

impl From<crate::labels::Exertion> for pb::Exertion {
    fn from(e: crate::labels::Exertion) -> Self {
        convert::pb_exertion(e)
    }
}

/// Sends the clip's frames up to the push as poses at `--rate` (or one playhead).
async fn send_motion(
    session: &SessionClient,
    opened: &pb::Opened,
    args: &Args,
    info: &pb::ClipInfo,
    frames: &[pb::Pose],
    push_frame: usize,
) {
    if args.playhead {
        session
            .send(In::Playhead(pb::Playhead {
                clip_id: info.id,
                time: push_frame as f64 * info.frame_time as f64,
                frame_rate: args.frame_rate,
            }))
            .await;
        return;
    }
    let sent = sent_frames(args, info.frame_time, push_frame);
    send_poses(session, opened, frames, &sent, info.frame_time, args.fast).await;
}

/// Sends frames `sent` of `frames` (`frame_time` s apart) as poses, in real time or `fast`
/// ([`burst`]); false when the session closed on the way.
pub(super) async fn send_poses(
    session: &SessionClient,
    opened: &pb::Opened,
    frames: &[pb::Pose],
    sent: &[usize],
    frame_time: f32,
    fast: bool,
) -> bool {
    let sent = burst(sent, opened, fast);
    let step = sent.get(1).map_or(1, |b| b - sent[0]);
    let mut tick = tokio::time::interval(Duration::from_secs_f64(step as f64 * frame_time as f64));
    for &f in sent {
        if !fast {
            tick.tick().await;
        }
        if !session.send(In::Pose(frames[f].clone())).await {
            return false;
        }
    }
    true
}

/// The last of `sent` that a session opened as `opened` takes at once, when sent `fast`: a
/// second's worth of its pose limit is its burst, of which 90 % are used.
pub(super) fn burst<'a>(sent: &'a [usize], opened: &pb::Opened, fast: bool) -> &'a [usize] {
    let cap = (opened.max_poses_per_second * 0.9).max(1.0) as usize;
    if fast && opened.max_poses_per_second > 0.0 && sent.len() > cap {
        &sent[sent.len() - cap..]
    } else {
        sent
    }
}

/// The frames sent before the push at `--rate`, ending at the push frame.
fn sent_frames(args: &Args, frame_time: f32, push_frame: usize) -> Vec<usize> {
    let step = ((1.0 / args.rate.max(1.0)) / frame_time as f64)
        .round()
        .max(1.0) as usize;
    let back = if args.history > 0.0 {
        (args.history / frame_time as f64) as usize
    } else {
        push_frame
    };
    let first = push_frame - push_frame.min(back) / step * step;
    (first..=push_frame).step_by(step).collect()
}

/// What the client plays: a stored clip (its frames streamed from the server) or a BVH file of
/// its own skeleton.
struct Source {
    info: pb::ClipInfo,
    skel: Arc<crate::mocap::Skeleton>,
    frames: Vec<pb::Pose>,
    open: pb::Open,
}

impl Source {
    async fn stored(
        c: &mut client::RecoilClient,
        clip: Option<&str>,
        mass: f32,
    ) -> anyhow::Result<Self> {
        let clips = c
            .list_clips(pb::ListClipsRequest::default())
            .await?
            .into_inner()
            .clips;
        let info = match clip {
            None => clips.first(),
            Some(k) => clips.iter().find(|c| c.name == k || c.id.to_string() == k),
        }
        .with_context(|| format!("no clip {clip:?} on the server"))?
        .clone();
        let skel = c
            .get_skeleton(pb::GetSkeletonRequest {
                topology: info.topology.clone(),
            })
            .await?
            .into_inner();
        let skel = Arc::new(convert::skeleton_from_pb(&skel).map_err(anyhow::Error::msg)?);
        let req = pb::StreamClipRequest {
            clip_id: info.id,
            pacing: pb::Pacing::AsFastAsPossible as i32,
            ..Default::default()
        };
        let mut stream = c.stream_clip(req).await?.into_inner();
        let mut frames = Vec::new();
        while let Some(m) = stream.message().await? {
            frames.extend(m.poses);
        }
        let open = pb::Open {
            topology: info.topology.clone(),
            mass,
            pacing: pb::Pacing::AsFastAsPossible as i32,
            skeleton: None,
            ..Default::default()
        };
        Ok(Self {
            info,
            skel,
            frames,
            open,
        })
    }

    /// A BVH file read as the server reads its own (`POST /api/v1/bvh` too): units and up axis
    /// detected, a leading rest pose dropped.
    fn from_bvh(path: &std::path::Path, mass: f32) -> anyhow::Result<Self> {
        let mut clip = bvh::read_file(path).map_err(|e| anyhow::anyhow!("{e}"))?;
        anyhow::ensure!(
            clip.frames() > 0,
            "{}: the file has no frames",
            path.display()
        );
        let skip_frames = usize::from(clip.starts_with_rest_pose());
        let scale = clip.apply(&crate::mocap::LoadOptions {
            skip_frames,
            ..Default::default()
        });
        eprintln!(
            "{}: {} joints, {} frames at {:.1} Hz, {:.4} m per file unit{}",
            path.display(),
            clip.joints(),
            clip.frames(),
            1.0 / clip.frame_time,
            scale,
            if skip_frames > 0 {
                ", the leading rest pose dropped"
            } else {
                ""
            }
        );
        let frames = (0..clip.frames())
            .map(|f| client::pose_of(&clip, f, f as f64 * clip.frame_time as f64))
            .collect();
        let name = path.file_name().map_or_else(
            || path.display().to_string(),
            |n| n.to_string_lossy().into(),
        );
        let open = pb::Open {
            mass,
            pacing: pb::Pacing::AsFastAsPossible as i32,
            skeleton: Some(client::client_skeleton(&clip.skeleton)),
            ..Default::default()
        };
        Ok(Self {
            info: pb::ClipInfo {
                name,
                frame_time: clip.frame_time,
                frames: clip.frames() as u32,
                ..Default::default()
            },
            skel: clip.skeleton.clone(),
            frames,
            open,
        })
    }
}

/// Nearest-frame resampling from one frame time to another.
fn resample(poses: &[pb::Pose], from: f32, to: f32) -> Vec<pb::Pose> {
    if poses.is_empty() || (from - to).abs() < 1e-6 || from <= 0.0 {
        return poses.to_vec();
    }
    let n = ((poses.len() as f32 - 1.0) * from / to) as usize + 1;
    (0..n)
        .map(|i| poses[((i as f32 * to / from).round() as usize).min(poses.len() - 1)].clone())
        .collect()
}

fn summary(
    info: &pb::ClipInfo,
    args: &Args,
    r: &client::ReactionReply,
    last: &pb::Pose,
    t_pred: Option<Duration>,
    t_cont: Option<Duration>,
    frames: usize,
) -> serde_json::Value {
    let q = r.retrieval.clone().unwrap_or_default();
    let jump = r.continuation.first().map(|p| {
        let (a, b) = (p.root.unwrap_or_default(), last.root.unwrap_or_default());
        glam::Vec3::new(a.x - b.x, a.y - b.y, a.z - b.z).length()
    });
    serde_json::json!({
        "clip": info.name, "push_at_s": args.push_at, "exertion": args.exertion, "force_n": args.force,
        "frame": args.frame, "duration_s": args.duration,
        "predicted_frames": r.predicted.as_ref().map_or(0, |p| p.poses.len()),
        "continuation_frames": r.continuation.len(), "reply_frame_time_s": r.frame_time,
        "retrieved": { "clip_id": q.clip_id, "clip": q.clip_name, "event_id": q.db_event_id, "score": q.score, "cost": q.cost,
            "fallback": q.fallback, "layered": q.layered, "subset": q.subset.map(key_json), "requested": q.requested.map(key_json),
            "timings_us": q.timings.map(|t| serde_json::json!({ "motion": t.motion_us, "classify": t.classify_us, "predict": t.predict_us, "locate": t.locate_us,
                "retrieve": t.retrieve_us, "blend": t.blend_us, "total": t.total_us })) },
        "latency_ms": { "predicted": t_pred.map(|d| d.as_secs_f64() * 1e3), "first_continuation": t_cont.map(|d| d.as_secs_f64() * 1e3) },
        "first_frame_offset_m": jump, "bvh": args.out, "bvh_frames": frames,
    })
}

/// A subset key's motion, exertion, strength and direction, as the CLI names them.
pub(super) fn key_names(k: pb::SubsetKey) -> [String; 4] {
    let name = |s: &str, prefix: &str| s.trim_start_matches(prefix).to_lowercase();
    [
        name(k.motion().as_str_name(), "MOTION_TYPE_"),
        name(k.exertion().as_str_name(), "EXERTION_"),
        name(k.strength().as_str_name(), "STRENGTH_"),
        name(k.direction().as_str_name(), "DIRECTION_"),
    ]
}

fn key_json(k: pb::SubsetKey) -> serde_json::Value {
    let [motion, exertion, strength, direction] = key_names(k);
    serde_json::json!({
        "motion": motion, "exertion": exertion, "strength": strength, "direction": direction,
    })
}
