//! The continuation of a push: the retrieved reaction put onto the character's motion, then its
//! centre of mass sent where the push sends it ([`super::response`]).
//!
//! The pose comes from the retrieved event: layered onto the character's own motion when the
//! event has an unperturbed twin and layering applies ([`blend::layer`]), else its clip aligned
//! and blended from the current pose ([`blend::align`], [`blend::inertialize`] or
//! [`blend::crossfade`]). Where the body goes comes from the push: the continuation's COM is
//! the nominal future's plus the impulse's displacement, plus, when the twin is known and
//! [`response::ResponseConfig::twin_deviation`] asks for it (not by default), the retrieved
//! reaction's own deviation across its push ([`response::across_deviation`]).
//!
//! Layering applies by default ([`blend::Layering::Known`]) when the nominal future is motion
//! that was captured: a playhead's frames, or for streamed poses the character's own last cycle
//! repeated ([`super::nominal`]) or the motion library's match ([`super::library`]). Streamed
//! poses whose future is constant velocities (no cycle and no match: a skeleton kind with no
//! unperturbed capture) get the replaced motion.
//!
//! A layered reaction is scaled to its push ([`reaction_gain`]: this push's J/m over the
//! retrieved one's, clamped); its legs take it as far as the retrieved take steps with the
//! character ([`leg_share`]: how often its twin's feet are down or up when the nominal future's
//! are), else they keep the nominal future's stride; and after the steering the feet the
//! nominal future plants are held there ([`plant_feet`]): the reaction's leg offsets and the
//! steering (the whole body moved) would otherwise slide them. A foot is held at its ankle, or at
//! its toe while the heel is lifted, and goes no lower than the nominal future's at that frame
//! (a reaction that lowers the body bends the knees). With a client's intended path the
//! contacts are read where the guessed future stood its feet ([`Current::path_shift`]).
//!
//! The cost: when the pose is blended onto a retrieved clip (no twin, or no layering), its legs
//! step at the retrieved clip's pace while the root goes
//! where the character and the push go, so the feet can slide until a contact fix pins them
//! (on the held-out LAFAN1 streams of `tests/engine_force.rs`, 2.5 m of foot travel in contact
//! over 1.5 s against 0.95 m before; layered continuations stay at the capture's own level).

use glam::{Quat, Vec3};

use super::blend::{self, BlendMethod};
use super::index::{ClipRecord, EventRecord, Index};
use super::predict::{Prediction, Push};
use super::react::{Current, Future};
use super::response;
use super::rig::Rig;
use super::session::Session;
use super::{Engine, heading_with};
use crate::mocap::footlock::Pivot;
use crate::mocap::kinematics::Heading;
use crate::mocap::{Clip, footlock};

/// Whether the reaction is layered onto the character's motion (events with a twin only).
pub(crate) fn layering(engine: &Engine, cur: &Current) -> bool {
    match engine.config.blend.layer {
        blend::Layering::Never => false,
        blend::Layering::Playhead => cur.known_type.is_some(),
        blend::Layering::Known => matches!(
            cur.future,
            Future::Played | Future::Library | Future::Periodic
        ),
        blend::Layering::Always => true,
    }
}

/// The retrieved event as the continuation uses it.
struct Retrieved<'a> {
    rec: &'a ClipRecord,
    ev: &'a EventRecord,
    /// Seconds into its clip where its push lands.
    t_event: f32,
    /// Its unperturbed twin (clip position, frame), when known.
    twin: Option<(usize, usize)>,
    /// Turn from its heading into the character's, and the ratio of body sizes.
    turn: Quat,
    scale: f32,
    /// Its heading at the push.
    heading: Heading,
}

/// The continuation onto event `event` of the index, from the push on, at the character's
/// frame time. With `push` given (world force) and [`response::ResponseConfig::enabled`], its
/// COM is steered by the push; without, the retrieved clip's own path is kept (the paper's
/// blending, and baselines that know no force).
#[allow(clippy::too_many_arguments)]
pub(crate) fn continue_from(
    engine: &Engine,
    index: &Index,
    session: &Session,
    cur: &Current,
    prediction: &Prediction,
    event: usize,
    method: BlendMethod,
    push: Option<&Push>,
) -> Clip {
    let (ev, dt) = (&index.events[event], cur.motion.frame_time);
    let rec = &index.clips[ev.clip];
    let n = (engine.config.blend.duration / dt).ceil() as usize + 1;
    let rig = &index.rigs[ev.clip];
    let heading = heading_with(&rig.heading, &rec.clip, ev.frame);
    let r = Retrieved {
        rec,
        ev,
        t_event: ev.frame as f32 * rec.clip.frame_time,
        twin: index.twins[event],
        turn: Quat::from_rotation_y(
            heading_with(&cur.rig.heading, &cur.motion, cur.p).yaw - heading.yaw,
        ),
        scale: session.rig.leg_length / rig.leg_length.max(1e-3),
        heading,
    };
    // A clip of another skeleton kind (pooled retrieval) is carried onto the session's.
    let retarget = index.pooled_retarget(&rec.topology, &session.topology);
    let onto_session = |c: Clip| match retarget {
        Some(m) => m.clip_to_target(&c),
        None => c,
    };
    let layered = r.twin.is_some() && layering(engine, cur);
    // The nominal future's foot contacts from the push on: what the feet are planted by and
    // what the retrieved take's stepping is compared with.
    let nominal = layered.then(|| nominal_contacts(cur, n)).flatten();
    let planted = nominal.as_ref().map(|f| &f.planted);
    let gain = blend::Gain {
        overall: push.map_or(1.0, |push| {
            reaction_gain(
                engine,
                session.body.total_mass,
                index.rigs[ev.clip].mass,
                ev,
                push,
            )
        }),
        leg_share: match (planted, r.twin) {
            (Some(planted), Some((tc, tf))) => leg_share(
                engine.config.blend.leg_agreement,
                planted,
                dt,
                &index.twin_contacts[tc],
                tf,
                index.clips[tc].clip.frame_time,
            ),
            _ => 1.0,
        },
        legs: &cur.rig.leg_joints,
    };
    let mut out = match r.twin {
        Some((tc, tf)) if layered && retarget.is_none() => {
            let twin = &index.clips[tc].clip;
            blend::layer_sampled(
                &cur.motion,
                cur.p,
                (&rec.clip, r.t_event),
                (twin, tf as f32 * twin.frame_time),
                n,
                r.turn,
                r.scale,
                gain,
            )
        }
        // Another skeleton kind's event: its clips carried onto the session's first.
        Some((tc, tf)) if layered => {
            let twin = &index.clips[tc].clip;
            let pushed = onto_session(blend::resample_clip(&rec.clip, r.t_event, dt, n));
            let twin = onto_session(blend::resample_clip(
                twin,
                tf as f32 * twin.frame_time,
                dt,
                n,
            ));
            let nominal = cur.motion.slice(cur.p, cur.p + n);
            blend::layer_onto(nominal, (&pushed, &twin), r.turn, r.scale, gain)
        }
        _ => {
            let target = onto_session(blend::resample_clip(&rec.clip, r.t_event, dt, n));
            blended(engine, cur, prediction, target, r.scale, n, method)
        }
    };
    if let Some(push) = push.filter(|_| engine.config.response.enabled) {
        // COM as the client sees it: the session's skeleton and body.
        out.skeleton = session.skeleton.clone();
        let target = com_target(engine, index, session, cur, &r, push, n);
        response::steer(&mut out, &session.body, &target);
    }
    if let Some(feet) = nominal.filter(|_| engine.config.blend.plant_feet) {
        plant_feet(engine, cur, &feet, &mut out);
    }
    out
}

/// The feet's contacts of `clip` over `frames` (low and nearly still, [`footlock::contacts`],
/// without flicker), or `None` when the rig has no legs.
fn contacts_over(clip: &Clip, rig: &Rig, frames: std::ops::Range<usize>) -> Option<Vec<[bool; 2]>> {
    let (legs, posed) = rig.legs.as_ref()?;
    let dt = clip.frame_time;
    let ankles = footlock::ankle_path(clip, *legs, posed, frames);
    Some(planted_by(&ankles, dt, rig))
}

/// The contacts of ankles at `ankles` (frames `dt` s apart), without flicker.
fn planted_by(ankles: &[[Vec3; 2]], dt: f32, rig: &Rig) -> Vec<[bool; 2]> {
    footlock::debounced(
        &footlock::contacts(ankles, dt, rig.leg_length),
        dt,
        footlock::MIN_SWING,
        footlock::MIN_STANCE,
    )
}

/// The feet's contacts of a whole clip, frame by frame ([`Index::twin_contacts`]); empty when
/// the rig has no legs.
pub(crate) fn contacts_of(clip: &Clip, rig: &Rig) -> Vec<[bool; 2]> {
    contacts_over(clip, rig, 0..clip.frames()).unwrap_or_default()
}

/// The nominal future's feet over the frames from the push ([`nominal_contacts`]).
struct NominalFeet {
    /// The ankles' contacts, as [`contacts_of`] reads a twin's.
    planted: Vec<[bool; 2]>,
    /// What each foot stands on ([`footlock::stances`]): what planting holds.
    stance: Vec<[Option<Pivot>; 2]>,
    /// Each foot's lowest point (ankle or toe, m): how low planting lets it go.
    floor: Vec<[f32; 2]>,
}

/// The nominal future's feet over the `n` frames from the push.
fn nominal_contacts(cur: &Current, n: usize) -> Option<NominalFeet> {
    let n = n.min(cur.motion.frames() - cur.p);
    let (clip, rig) = (&cur.motion, &cur.rig);
    let (legs, posed) = rig.legs.as_ref()?;
    let dt = clip.frame_time;
    let frames = cur.p..cur.p + n;
    let (ankles, toes): (Vec<[Vec3; 2]>, Option<Vec<[Vec3; 2]>>) = match rig.toes {
        Some(t) => {
            let paths =
                footlock::joint_paths(clip, [legs[0][2], legs[1][2], t[0], t[1]], posed, frames);
            (
                paths.iter().map(|p| [p[0], p[1]]).collect(),
                Some(paths.iter().map(|p| [p[2], p[3]]).collect()),
            )
        }
        None => (footlock::ankle_path(clip, *legs, posed, frames), None),
    };
    // Where the guessed future put the feet, before the intended path moved them.
    let unshift = |mut path: Vec<[Vec3; 2]>| {
        for (at, shift) in path.iter_mut().zip(&cur.path_shift) {
            *at = at.map(|a| a - *shift);
        }
        path
    };
    let (ankles, toes) = (unshift(ankles), toes.map(unshift));
    let planted = planted_by(&ankles, dt, rig);
    let stance = footlock::stances(&ankles, toes.as_deref(), dt, rig.leg_length);
    let floor: Vec<[f32; 2]> = match &toes {
        Some(t) => ankles
            .iter()
            .zip(t)
            .map(|(a, t)| [0, 1].map(|s| a[s].y.min(t[s].y)))
            .collect(),
        None => ankles.iter().map(|a| a.map(|a| a.y)).collect(),
    };
    Some(NominalFeet {
        planted,
        stance,
        floor,
    })
}

/// The share of the retrieved reaction's leg offsets to layer ([`blend::Gain::leg_share`]):
/// how often the retrieved take's unperturbed twin has each foot down or up when the nominal
/// future does (`planted`, frames of `dt` s from the push), over the continuation, mapped
/// linearly from `[lo, hi]` ([`blend::BlendConfig::leg_agreement`]) onto [0, 1]. `twin` holds
/// the twin clip's contacts (frames of `twin_dt` s), its push at frame `from`. A take stepping
/// on the character's rhythm lends its legs' reaction; one stepping on another rhythm would
/// move the legs against the character's stride, so they keep the nominal future's.
fn leg_share(
    [lo, hi]: [f32; 2],
    planted: &[[bool; 2]],
    dt: f32,
    twin: &[[bool; 2]],
    from: usize,
    twin_dt: f32,
) -> f32 {
    let mut same = 0usize;
    let mut total = 0usize;
    for (k, feet) in planted.iter().enumerate() {
        let Some(theirs) = twin.get(from + (k as f32 * dt / twin_dt).round() as usize) else {
            break;
        };
        total += 2;
        same += (feet[0] == theirs[0]) as usize + (feet[1] == theirs[1]) as usize;
    }
    if total == 0 {
        return 1.0; // nothing to compare: the reaction as retrieved
    }
    let agreement = same as f32 / total as f32;
    if hi > lo {
        ((agreement - lo) / (hi - lo)).clamp(0.0, 1.0)
    } else if agreement >= hi {
        1.0
    } else {
        0.0
    }
}

/// Holds the feet of a layered continuation `out` (the character's frames from the push on)
/// where its nominal future plants them, and no lower than its feet go ([`footlock::plant`]).
fn plant_feet(engine: &Engine, cur: &Current, feet: &NominalFeet, out: &mut Clip) {
    let Some((legs, posed)) = &cur.rig.legs else {
        return;
    };
    if out.joints() != cur.motion.joints() {
        return; // not the nominal future's skeleton: nothing to read its contacts onto
    }
    let dt = out.frame_time;
    let tail = (PLANT_TAIL / dt).round() as usize;
    let max_turn = engine.config.blend.plant_turn_rate * dt;
    footlock::plant(
        out,
        *legs,
        cur.rig.toes,
        posed,
        &feet.stance,
        Some(&feet.floor),
        tail,
        max_turn,
    );
}

/// Seconds over which a hold with no contact after it is let go.
const PLANT_TAIL: f32 = 0.2;

/// How much of the retrieved reaction this push calls for: the velocity change it gives the
/// character's body (J/m, `mass` kg) over the one the retrieved event's push gave its own
/// (`event_mass` kg), within [`blend::BlendConfig::reaction_gain`]. A sway grows with the push;
/// the neighbouring strengths retrieval also searches are pushes up to a level weaker or
/// stronger, whose reactions would otherwise play at their own size.
fn reaction_gain(
    engine: &Engine,
    mass: f32,
    event_mass: f32,
    ev: &EventRecord,
    push: &Push,
) -> f32 {
    let [lo, hi] = engine.config.blend.reaction_gain;
    let ratio = ((push.force * push.duration).length() / mass) / (ev.impulse / event_mass);
    if ratio.is_finite() {
        ratio.max(lo).min(hi)
    } else {
        1.0
    }
}

/// Where the push sends the COM (world, m), frame by frame from the push: the nominal future's
/// COM, plus the impulse's displacement, plus the retrieved reaction's sideways deviation from
/// its twin when known and configured.
fn com_target(
    engine: &Engine,
    index: &Index,
    session: &Session,
    cur: &Current,
    r: &Retrieved,
    push: &Push,
    n: usize,
) -> Vec<Vec3> {
    let cfg = &engine.config.response;
    let dt = cur.motion.frame_time;
    let impulse = push.force * push.duration;
    // The nominal future's frames on the session's skeleton, read in place.
    let step = response::sample_step(dt);
    let mut target = response::com_path_window(
        &session.body,
        &session.skeleton,
        &cur.motion,
        cur.p,
        n,
        step,
    );
    let offsets = cfg.offsets(
        impulse,
        session.body.total_mass,
        push.duration,
        dt,
        target.len(),
    );
    for (t, o) in target.iter_mut().zip(&offsets) {
        *t += *o;
    }
    if let Some((tc, tf)) = r.twin.filter(|_| cfg.twin_deviation) {
        let twin = &index.clips[tc].clip;
        let pushed = response::resample_root(&r.rec.clip, r.t_event, dt, n);
        let twin = response::resample_root(twin, tf as f32 * twin.frame_time, dt, n);
        let event_dir = r.heading.to_world_dir(r.ev.force_heading);
        let dev = response::across_deviation(&pushed, &twin, event_dir, impulse, r.scale);
        for (t, d) in target.iter_mut().zip(&dev) {
            *t += *d;
        }
    }
    target
}

/// The retrieved clip from its push frame, aligned onto the character and blended from its
/// current pose.
/// `target` is the retrieved clip from its push frame, `n` frames at the character's rate, on
/// the character's skeleton kind; `scale` the ratio of body sizes.
fn blended(
    engine: &Engine,
    cur: &Current,
    prediction: &Prediction,
    mut target: Clip,
    scale: f32,
    n: usize,
    method: BlendMethod,
) -> Clip {
    debug_assert_eq!(target.frames(), n);
    target.skeleton = cur.motion.skeleton.clone();
    let character = heading_with(&cur.rig.heading, &cur.motion, cur.p);
    blend::align_with(&cur.rig.heading, &mut target, character, scale);
    match method {
        BlendMethod::Inertialize => {
            let pf = cur.p.saturating_sub(1);
            let prev = (
                cur.motion.frame_rotations(pf),
                cur.motion.root_translation[pf],
            );
            let now = (
                cur.motion.frame_rotations(cur.p),
                cur.motion.root_translation[cur.p],
            );
            blend::inertialize_onto(prev, now, target, engine.config.blend.half_life)
        }
        BlendMethod::Crossfade => {
            blend::crossfade(&prediction.frames, &target, engine.config.blend.crossfade)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Contacts of a walk with a stride of `period` frames, the feet half a stride apart and
    /// each down for 60 % of it, starting `phase` frames into the stride.
    fn stepping(frames: usize, period: usize, phase: usize) -> Vec<[bool; 2]> {
        (0..frames)
            .map(|f| {
                let at = |shift: usize| ((f + phase + shift) % period) * 10 < period * 6;
                [at(0), at(period / 2)]
            })
            .collect()
    }

    #[test]
    fn a_take_stepping_with_the_character_lends_its_legs_and_one_out_of_step_does_not() {
        let dt = 1.0 / 30.0;
        // The character: 45 frames at 30 Hz from the push, a 1.1 s stride.
        let planted = stepping(45, 33, 0);
        let range = [0.5, 1.0];
        // A twin at 120 Hz on the same stride and phase, its push at frame 40.
        let in_step: Vec<[bool; 2]> = vec![[true; 2]; 40]
            .into_iter()
            .chain(stepping(200, 132, 0))
            .collect();
        let share = leg_share(range, &planted, dt, &in_step, 40, 1.0 / 120.0);
        assert!(share > 0.9, "in step: {share}");
        // Half a stride out (left and right swapped): nearly every frame disagrees.
        let out_of_step: Vec<[bool; 2]> = vec![[true; 2]; 40]
            .into_iter()
            .chain(stepping(200, 132, 66))
            .collect();
        let share = leg_share(range, &planted, dt, &out_of_step, 40, 1.0 / 120.0);
        assert_eq!(share, 0.0);
        // A quarter stride out sits between.
        let quarter: Vec<[bool; 2]> = vec![[true; 2]; 40]
            .into_iter()
            .chain(stepping(200, 132, 33))
            .collect();
        let share = leg_share(range, &planted, dt, &quarter, 40, 1.0 / 120.0);
        assert!(share > 0.0 && share < 0.9, "a quarter out: {share}");
        // [0, 0] always layers the legs; nothing to compare leaves them layered too.
        assert_eq!(
            leg_share([0.0, 0.0], &planted, dt, &out_of_step, 40, 1.0 / 120.0),
            1.0
        );
        assert_eq!(leg_share(range, &planted, dt, &[], 0, 1.0 / 120.0), 1.0);
        // A twin ending early is compared over the frames it has.
        let share = leg_share(range, &planted, dt, &in_step[..100], 40, 1.0 / 120.0);
        assert!(share > 0.9, "short twin: {share}");
    }

    #[test]
    fn feet_moved_by_an_intended_path_are_read_where_the_guess_stood_them() {
        let dir = crate::mocap::data_dir().expect("shared mocap (set RECOIL_MOCAP_DIR)");
        let mut clip =
            crate::mocap::bvh::read_file(dir.join("lafan1/segments/walk1_subject1_walk2.bvh"))
                .unwrap();
        clip.apply(&crate::mocap::LoadOptions::default());
        let clip = clip.slice(30, 120);
        let rig = std::sync::Arc::new(Rig::of(&clip.skeleton));
        let p = 10;
        let current = |motion: Clip, path_shift: Vec<Vec3>| Current {
            end: motion.frames(),
            motion: std::borrow::Cow::Owned(motion),
            start: 0,
            p,
            known_type: None,
            rig: rig.clone(),
            future: Future::Library,
            path_shift,
        };
        let n = 60;
        let guessed = nominal_contacts(&current(clip.clone(), Vec::new()), n)
            .unwrap()
            .stance;
        let down = |s: &[[Option<Pivot>; 2]]| s.iter().flatten().filter(|x| x.is_some()).count();
        assert!(
            down(&guessed) > 30,
            "{} foot-frames down in 2 s of walk",
            down(&guessed)
        );
        // The client's plan: the other way at 1.5 m/s. The feet slide with the root.
        let mut steered = clip.clone();
        let path: Vec<_> = (1..=20)
            .map(|k| super::super::nominal::PathPoint {
                time: k as f32 * 0.1,
                position: clip.root_translation[p] + Vec3::new(-1.5, 0.0, 0.0) * k as f32 * 0.1,
            })
            .collect();
        super::super::nominal::follow_path(&mut steered, p, &path);
        let shift: Vec<Vec3> = (p..steered.frames())
            .map(|f| (steered.root_translation[f] - clip.root_translation[f]).with_y(0.0))
            .collect();
        let slid = nominal_contacts(&current(steered.clone(), Vec::new()), n)
            .unwrap()
            .stance;
        let read = nominal_contacts(&current(steered, shift), n)
            .unwrap()
            .stance;
        assert!(
            down(&slid) < down(&guessed) / 2,
            "sliding feet read as down: {}",
            down(&slid)
        );
        assert_eq!(read, guessed);
    }
}
