//! `recoil client --sweep`: one clip pushed from the four directions at the three strengths, each
//! push on a session of its own, and how far each reaction went with its force.
//!
//! A streamed character's future is unknown to the server, so the reply is judged two ways, over
//! [`ALONG_S`] after the push, on the centre of mass (COM) of the client's own skeleton:
//! - against the clip's own future (the capture goes on unperturbed after the push frame): what a
//!   user sees side by side, and what the server's guess of the future adds to the reaction;
//! - against the same push reversed on the same stream: half the difference of the two replies is
//!   what the force did, whatever the future.
//!
//! And the COM velocity along the force [`DV_S`] after the push, against the reversed push's,
//! over J/m (a push of impulse J changes a body of mass m by J/m).

use std::sync::Arc;

use glam::Vec3;

use crate::engine::response::com_path;
use crate::labels::{Direction, Strength};
use crate::mocap::Skeleton;
use crate::mocap::kinematics::{self, Heading, HeadingRule};
use crate::physics::body::{BodyModel, DEFAULT_MASS};
use crate::server::client::{self, ReactionReply, SessionClient};
use crate::server::proto as pb;

/// Seconds after the push at which the COM's displacement is compared.
pub const ALONG_S: f32 = 0.5;
/// Seconds after the push at which the COM's velocity is compared.
pub const DV_S: f32 = 0.2;
/// Sessions streamed and pushed at once.
const CONCURRENT: usize = 6;

/// What one session streams and how it is opened.
pub struct Stream {
    pub skel: Arc<Skeleton>,
    pub frame_time: f32,
    /// Every frame of the clip.
    pub frames: Vec<pb::Pose>,
    /// The frames sent before the push (indices into `frames`), the last one the push frame.
    pub sent: Vec<usize>,
    pub open: pb::Open,
}

/// One push of the sweep and what came back.
#[derive(Debug, serde::Serialize)]
pub struct Case {
    pub direction: &'static str,
    pub strength: &'static str,
    pub impulse_ns: f32,
    /// The subset the server located (motion type/exertion/strength/direction).
    pub located: String,
    pub retrieved: String,
    pub layered: bool,
    /// COM displacement along the force [`ALONG_S`] after the push against the clip's own
    /// future (m).
    pub along_own_m: f32,
    /// Half the COM difference from the reversed push along the force, [`ALONG_S`] after (m).
    pub along_reversed_m: f32,
    /// The server's guess of the future against the clip's own: the mean COM displacement of
    /// the push and its reversal [`ALONG_S`] after it, minus the clip's own (m, horizontal;
    /// along the force, and its length).
    pub future_along_m: f32,
    pub future_error_m: f32,
    /// Half the COM velocity difference from the reversed push along the force [`DV_S`] after
    /// the push, over J/m.
    pub dv_ratio: f32,
    /// First continuation frame's largest joint distance from the last pose sent (m).
    pub join_m: f32,
}

/// Streams `s` on a fresh session and pushes it once (heading-frame force, N).
async fn push_once(
    c: &mut client::RecoilClient,
    s: &Stream,
    exertion: pb::Exertion,
    force: Vec3,
    duration: f32,
    fast: bool,
) -> anyhow::Result<ReactionReply> {
    let (mut session, opened) = SessionClient::open(c, s.open.clone()).await?;
    anyhow::ensure!(
        super::client::send_poses(&session, &opened, &s.frames, &s.sent, s.frame_time, fast).await,
        "the session closed while poses were sent"
    );
    session
        .send(client::perturb(
            1,
            exertion,
            force.to_array(),
            pb::ForceFrame::Heading,
            duration,
        ))
        .await;
    Ok(session.reaction(1).await?)
}

/// The sweep: 4 directions × 3 strengths, each with its reversed push, all sessions at once
/// (in real time unless `fast`).
pub async fn sweep(
    c: &client::RecoilClient,
    s: &Stream,
    exertion: pb::Exertion,
    (mass, duration): (f32, f32),
    fast: bool,
) -> anyhow::Result<Vec<Case>> {
    let mass = if mass > 0.0 { mass } else { DEFAULT_MASS };
    let body = BodyModel::default_for(&s.skel);
    let push_frame = *s
        .sent
        .last()
        .ok_or_else(|| anyhow::anyhow!("no poses to send before the push"))?;
    let as_clip = |poses: &[pb::Pose], dt: f32| client::to_clip(s.skel.clone(), dt, poses);
    let source = as_clip(&s.frames, s.frame_time);
    let (lp, lg) = kinematics::frame_pose(&source, push_frame);
    let h = Heading::of(&HeadingRule::for_skeleton(&s.skel), &lp, &lg);
    let mut specs = Vec::new();
    for d in Direction::ALL {
        for st in Strength::ALL {
            specs.push((*d, *st));
        }
    }
    // A few sessions at a time: more pushes in flight than `limits.brownout_in_flight` would be
    // answered with the server's cheaper search, which is not what a single push gets.
    use futures::{StreamExt as _, TryStreamExt as _};
    let replies: Vec<ReactionReply> = futures::stream::iter(specs.iter().flat_map(|&(d, st)| {
        let impulse = st.nominal_impulse() * mass / DEFAULT_MASS;
        let f = d.unit_force() * impulse / duration;
        [f, -f].map(|f| {
            let mut c = c.clone();
            async move { push_once(&mut c, s, exertion, f, duration, fast).await }
        })
    }))
    .buffered(CONCURRENT)
    .try_collect()
    .await?;
    let own = com_path(&body, &source);
    let mut cases = Vec::new();
    for ((d, st), pair) in specs.iter().zip(replies.chunks(2)) {
        let (plus, minus) = (&pair[0], &pair[1]);
        anyhow::ensure!(
            !plus.continuation.is_empty() && !minus.continuation.is_empty(),
            "a reply without continuation frames"
        );
        let dt = plus.frame_time.max(1e-3);
        let dir = h
            .to_world_dir(d.unit_force())
            .with_y(0.0)
            .normalize_or_zero();
        let plus_clip = as_clip(&plus.continuation, dt);
        let (cp, cm) = (
            com_path(&body, &plus_clip),
            com_path(&body, &as_clip(&minus.continuation, dt)),
        );
        let at = |path: &[Vec3], t: f32| path[((t / dt).round() as usize).min(path.len() - 1)];
        let own_at =
            |t: f32| own[(push_frame + (t / s.frame_time).round() as usize).min(own.len() - 1)];
        let moved = |path: &[Vec3]| at(path, ALONG_S) - path[0];
        let along_own = (moved(&cp) - (own_at(ALONG_S) - own_at(0.0))).dot(dir);
        let along_reversed = (moved(&cp) - moved(&cm)).dot(dir) / 2.0;
        let future =
            ((moved(&cp) + moved(&cm)) / 2.0 - (own_at(ALONG_S) - own_at(0.0))).with_y(0.0);
        let vel = |path: &[Vec3]| (at(path, DV_S + dt) - at(path, DV_S - dt)) / (2.0 * dt);
        let impulse = st.nominal_impulse() * mass / DEFAULT_MASS;
        let dv = (vel(&cp) - vel(&cm)).dot(dir) / 2.0;
        let q = plus.retrieval.clone().unwrap_or_default();
        let located = q.subset.map_or_else(
            || "-".to_string(),
            |k| super::client::key_names(k).join("/"),
        );
        let join = kinematics::frame_pose(&plus_clip, 0)
            .0
            .iter()
            .zip(&lp)
            .map(|(a, b)| (*a - *b).length())
            .fold(0.0, f32::max);
        cases.push(Case {
            direction: d.as_str(),
            strength: st.as_str(),
            impulse_ns: impulse,
            located,
            retrieved: q.clip_name,
            layered: q.layered,
            along_own_m: along_own,
            along_reversed_m: along_reversed,
            future_along_m: future.dot(dir),
            future_error_m: future.length(),
            dv_ratio: dv / (impulse / mass),
            join_m: join,
        });
    }
    Ok(cases)
}

/// The sweep as a table, and its totals.
pub fn print(name: &str, cases: &[Case]) {
    println!(
        "{name}: {} pushes, each against its own future and against the same push reversed ({ALONG_S} s after; Δv at {DV_S} s)",
        cases.len()
    );
    println!(
        "  {:<6} {:<8} {:>6}  {:<22} {:>9} {:>11} {:>9} {:>10}  retrieved",
        "from", "strength", "N·s", "located", "vs own cm", "vs reversed", "Δv/(J/m)", "future cm"
    );
    for c in cases {
        println!(
            "  {:<6} {:<8} {:>6.1}  {:<22} {:>+9.1} {:>+11.1} {:>9.2} {:>10.1}  {}{}",
            c.direction,
            c.strength,
            c.impulse_ns,
            c.located,
            c.along_own_m * 100.0,
            c.along_reversed_m * 100.0,
            c.dv_ratio,
            c.future_error_m * 100.0,
            c.retrieved,
            if c.layered { " (layered)" } else { "" }
        );
    }
    let n = cases.len();
    let count = |f: &dyn Fn(&Case) -> bool| cases.iter().filter(|c| f(c)).count();
    println!(
        "  with the force: {} of {n} against its own future, {} of {n} against the reversed push; Δv within 30 % of J/m: {} of {n}",
        count(&|c| c.along_own_m > 0.0),
        count(&|c| c.along_reversed_m > 0.0),
        count(&|c| (c.dv_ratio - 1.0).abs() <= 0.3),
    );
}
