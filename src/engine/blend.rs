//! Blending: align the retrieved clip to the character, then a smooth transition onto it.
//!
//! Alignment rotates the retrieved clip about +Y so its heading at the push frame is the
//! character's, moves it so its root lands under the character's, and scales its root
//! translation by the ratio of leg lengths (the character's size over the capture subject's).
//!
//! Two transitions, compared by `recoil eval`:
//! - [`BlendMethod::Inertialize`] (default): the difference between the character's pose (and
//!   joint velocities) and the clip's first frame is carried as an offset that decays to zero
//!   with a critically damped spring of half-life [`BlendConfig::half_life`] (inertialization,
//!   Bollo, GDC 2018, in the spring form Holden describes).
//! - [`BlendMethod::Crossfade`]: a smoothstep-weighted slerp from the predicted frames to the
//!   clip over [`BlendConfig::crossfade`] seconds.

use glam::{Quat, Vec3};

use crate::mocap::kinematics::{self, Heading, HeadingRule};
use crate::mocap::{Clip, Skeleton};

/// Transition kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BlendMethod {
    Inertialize,
    Crossfade,
}

/// Blending parameters.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct BlendConfig {
    pub method: BlendMethod,
    /// Half-life (s) of the inertialization offset.
    pub half_life: f32,
    /// Length (s) of the cross-fade.
    pub crossfade: f32,
    /// Seconds of continuation returned after the push.
    pub duration: f32,
    /// When to layer the retrieved reaction onto the character's own motion ([`layer`])
    /// instead of replacing the motion by the retrieved clip (only events with an unperturbed
    /// twin, [`crate::engine::Index::twins`], can be layered).
    pub layer: Layering,
    /// Least and most gain of a layered reaction: its rotation and root offsets are scaled by
    /// how much more velocity this push gives its body than the retrieved one gave its own
    /// (J/m against J/m), clamped to this range (`[1, 1]`: the reaction as captured).
    pub reaction_gain: [f32; 2],
    /// How much of a layered reaction's leg offsets (thighs and everything below them) is
    /// layered, by how well the retrieved take steps with the character: the share of frames
    /// and feet where its unperturbed twin has a foot down or up as the nominal future does,
    /// over the continuation, at which the legs get none of the reaction and all of it (linear
    /// between; `[0, 0]`: always all). Legs that get none keep the nominal future's stride,
    /// their landings moved with the body by the steering and held there
    /// ([`Self::plant_feet`]); the trunk, arms, head and the root's rotation and path take the
    /// whole reaction whatever its rhythm.
    pub leg_agreement: [f32; 2],
    /// Hold the feet a layered continuation's nominal future plants, after the push has
    /// steered its body ([`crate::mocap::footlock::plant`]): the reaction's offsets and the
    /// steering would otherwise slide them.
    pub plant_feet: bool,
    /// Fastest turn (rad/s) of a leg joint's correction when planting the feet: a foot the leg
    /// cannot hold smoothly slides instead of the leg snapping.
    pub plant_turn_rate: f32,
}

/// When [`layer`] is used.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Layering {
    /// Always replace the motion (blend onto the retrieved clip).
    Never,
    /// When the character's nominal future is known: a playhead on a stored clip.
    Playhead,
    /// When the character's nominal future is captured motion: a playhead on a stored clip, or
    /// for streamed poses their own last cycle repeated ([`crate::engine::nominal`]) or the
    /// motion library's match ([`crate::engine::library`]).
    Known,
    /// Also on constant velocities (streamed poses with neither).
    Always,
}

impl Default for BlendConfig {
    fn default() -> Self {
        Self {
            method: BlendMethod::Inertialize,
            half_life: 0.12,
            crossfade: 0.3,
            duration: 2.0,
            layer: Layering::Known,
            reaction_gain: [0.33, 1.5],
            leg_agreement: [0.5, 1.0],
            plant_feet: true,
            plant_turn_rate: 4.0,
        }
    }
}

/// Leg length (m, hip to knee to ankle; see [`crate::mocap::roles::leg_length`]), a measure of
/// body size; a quarter of all bone lengths when no leg is found.
pub fn leg_length(skel: &Skeleton) -> f32 {
    crate::mocap::roles::leg_length(skel)
        .unwrap_or_else(|| skel.bone_lengths().iter().sum::<f32>() / 4.0)
}

/// `a.slerp(b, w)`, but where a sample falls on a frame (`w` within 1e-3 of 0 or 1) between
/// close rotations (|a·b| > 0.99) the normalized lerp, with no trigonometry: resampling at a
/// clip's own rate lands there (up to rounding) on every frame. The two differ by about
/// w(1 − w)·θ³/6 for a half-angle θ between `a` and `b`: under 5e-7 within those bounds.
#[inline]
pub fn slerp_near_frames(a: Quat, b: Quat, w: f32) -> Quat {
    if !(1e-3..=1.0 - 1e-3).contains(&w) && a.dot(b).abs() > 0.99 {
        a.lerp(b, w)
    } else {
        a.slerp(b, w)
    }
}

/// A sample this close to a frame (interpolation weight within it of 0 or 1) takes the frame's
/// rotations as they are: a rotation then moves by at most this fraction of one frame's step
/// (at 120 frames/s, 1e-5 of a few hundredths of a radian). Resampling at a divisor of a clip's
/// rate lands there on every frame, up to the rounding of the sample times.
const ON_FRAME: f32 = 1e-5;

/// Samples a clip at `n` times `t0 + k·dt` (s), slerping between frames; past the end the last
/// frame is held. Samples on a frame (within `ON_FRAME`) copy it.
pub fn resample_clip(clip: &Clip, t0: f32, dt: f32, n: usize) -> Clip {
    let j = clip.joints();
    let mut out = Clip {
        skeleton: clip.skeleton.clone(),
        frame_time: dt,
        root_translation: Vec::with_capacity(n),
        rotations: Vec::with_capacity(n * j),
        translations: None,
    };
    let mut scratch = Vec::new();
    for k in 0..n {
        let s = Sample::of(clip, t0 + k as f32 * dt);
        out.root_translation.push(s.root(clip));
        out.rotations
            .extend_from_slice(s.rotations(clip, &mut scratch));
    }
    out
}

/// Where [`resample_clip`] samples a clip at one time: between frames `f0` and `f1`, at weight
/// `w` from `f0`.
struct Sample {
    f0: usize,
    f1: usize,
    w: f32,
}

impl Sample {
    /// The sample at `t` seconds (clamped to the clip).
    #[inline]
    fn of(clip: &Clip, t: f32) -> Self {
        let last = clip.frames() - 1;
        let x = (t / clip.frame_time).clamp(0.0, last as f32);
        let (f0, w) = (x.floor() as usize, x.fract());
        Self {
            f0,
            f1: (f0 + 1).min(last),
            w,
        }
    }

    #[inline]
    fn root(&self, clip: &Clip) -> Vec3 {
        clip.root_translation[self.f0].lerp(clip.root_translation[self.f1], self.w)
    }

    /// The local rotations: a frame's own on a frame ([`ON_FRAME`]), else interpolated into
    /// `scratch`.
    #[inline]
    fn rotations<'a>(&self, clip: &'a Clip, scratch: &'a mut Vec<Quat>) -> &'a [Quat] {
        let (a, b) = (clip.frame_rotations(self.f0), clip.frame_rotations(self.f1));
        if self.w <= ON_FRAME {
            a
        } else if self.w >= 1.0 - ON_FRAME {
            b
        } else {
            scratch.clear();
            scratch.extend(
                a.iter()
                    .zip(b)
                    .map(|(a, b)| slerp_near_frames(*a, *b, self.w)),
            );
            scratch
        }
    }
}

/// Moves, turns and scales `target` so that its frame 0 stands where `character` (a pose's
/// heading) stands, facing the same way. `scale` multiplies the root's displacement and height.
pub fn align(target: &mut Clip, character: Heading, scale: f32) {
    align_with(
        &HeadingRule::for_skeleton(&target.skeleton),
        target,
        character,
        scale,
    )
}

/// [`align`] with the heading rule of `target`'s skeleton already solved.
pub fn align_with(rule: &HeadingRule, target: &mut Clip, character: Heading, scale: f32) {
    let (pos, rot) = kinematics::frame_pose(target, 0);
    let own = Heading::of(rule, &pos, &rot);
    let turn = Quat::from_rotation_y(character.yaw - own.yaw);
    for f in 0..target.frames() {
        let r = target.root_translation[f];
        let flat = Vec3::new(r.x, 0.0, r.z) - own.origin;
        target.root_translation[f] =
            character.origin + turn * (flat * scale) + Vec3::Y * (r.y * scale);
        let q = &mut target.rotations[f * target.skeleton.len()];
        *q = (turn * *q).normalize();
    }
}

/// An inertialization offset (and a repeated cycle's seam, [`super::nominal`]) below this
/// (rad, m) is not applied: 1e-4 rad is 0.006°, and at the root 0.1 mm, far below what a capture
/// itself resolves. (It was 1e-6: the spring then ran ~0.4 s longer for nothing to see, a quarter
/// of the inertialization's cost; seed 2's eval moved by under 0.001 cm.)
pub(crate) const NEGLIGIBLE_OFFSET: f32 = 1e-4;

/// The spring's rate (1/s) for a half-life (s).
fn decay_rate(half_life: f32) -> f32 {
    2.0 * std::f32::consts::LN_2 / half_life.max(1e-3)
}

/// Inertialization from the character's current pose (`cur`, with the pose one frame before,
/// `prev`, for velocities) onto `target` (already aligned, same frame time).
pub fn inertialize(
    prev: (&[Quat], Vec3),
    cur: (&[Quat], Vec3),
    target: &Clip,
    half_life: f32,
) -> Clip {
    inertialize_onto(prev, cur, target.clone(), half_life)
}

/// [`inertialize`] in place on an owned `target`.
pub fn inertialize_onto(
    prev: (&[Quat], Vec3),
    cur: (&[Quat], Vec3),
    target: Clip,
    half_life: f32,
) -> Clip {
    let dt = target.frame_time;
    let n = target.joints();
    let mut out = target;
    if out.frames() == 0 {
        return out;
    }
    // Read before `out` is changed below.
    let target = &out;
    let t1 = if target.frames() > 1 { 1 } else { 0 };
    let (tr0, tr1) = (
        target.frame_rotations(0).to_vec(),
        target.frame_rotations(t1).to_vec(),
    );
    let mut x0 = Vec::with_capacity(n + 1);
    let mut v0 = Vec::with_capacity(n + 1);
    for j in 0..n {
        // Offsets as rotation vectors: character ∘ target⁻¹.
        let off = |c: Quat, t: Quat| {
            let mut d = c * t.conjugate();
            if d.w < 0.0 {
                d = -d;
            }
            d.to_scaled_axis()
        };
        let o_now = off(cur.0[j], tr0[j]);
        // The target one frame before its start, extrapolated backwards.
        let before = ((tr0[j] * tr1[j].conjugate()) * tr0[j]).normalize();
        let o_prev = off(prev.0[j], before);
        x0.push(o_now);
        v0.push((o_now - o_prev) / dt);
    }
    let root_off = cur.1 - target.root_translation[0];
    let root_prev = prev.1 - (target.root_translation[0] * 2.0 - target.root_translation[t1]);
    x0.push(root_off);
    v0.push((root_off - root_prev) / dt);
    // Every offset x₀ (velocity v₀) decays as a critically damped spring (Holden's form):
    // x(t) = (x₀ + (v₀ + y·x₀)·t)·e^(−y·t); the exponential is the same for every joint.
    let y = decay_rate(half_life);
    let j1: Vec<Vec3> = x0.iter().zip(&v0).map(|(x, v)| *v + *x * y).collect();
    // No offset is larger than (max|x₀| + max|j₁|·t)·e^(−y·t): once that is below
    // [`NEGLIGIBLE_OFFSET`] the frames are the target's.
    // The same bound joint by joint: a joint whose own offset is below it keeps the target's
    // rotation (most of a large skeleton's joints settle well before the slowest one).
    let bounds: Vec<(f32, f32)> = x0
        .iter()
        .zip(&j1)
        .map(|(x, j)| (x.length(), j.length()))
        .collect();
    let (xm, jm) = bounds
        .iter()
        .fold((0.0f32, 0.0f32), |(a, b), (x, j)| (a.max(*x), b.max(*j)));
    for f in 0..out.frames() {
        let t = f as f32 * dt;
        let e = (-y * t).exp();
        if t > 0.0 && (xm + jm * t) * e < NEGLIGIBLE_OFFSET {
            break;
        }
        let at = |j: usize| (x0[j] + j1[j] * t) * e;
        let frame = &mut out.rotations[f * n..(f + 1) * n];
        for (j, q) in frame.iter_mut().enumerate() {
            let (xj, jj) = bounds[j];
            if t > 0.0 && (xj + jj * t) * e < NEGLIGIBLE_OFFSET {
                continue;
            }
            *q = (Quat::from_scaled_axis(at(j)) * *q).normalize();
        }
        out.root_translation[f] += at(n);
    }
    out
}

/// Cross-fade from `source` (the predicted frames) onto `target` over `seconds`.
pub fn crossfade(source: &Clip, target: &Clip, seconds: f32) -> Clip {
    let n = target.joints();
    let mut out = target.clone();
    for f in 0..out.frames().min(source.frames()) {
        let x = (f as f32 * target.frame_time / seconds.max(1e-3)).clamp(0.0, 1.0);
        let w = x * x * (3.0 - 2.0 * x);
        out.root_translation[f] = source.root_translation[f].lerp(target.root_translation[f], w);
        for j in 0..n {
            let k = f * n + j;
            out.rotations[k] = source.rotations[k]
                .slerp(target.rotations[k], w)
                .normalize();
        }
    }
    out
}

/// How much of a reaction [`layer`] puts on: `overall` scales the root's translation offset and
/// every rotation offset; the joints `legs` marks (by joint index; empty: none) get `leg_share`
/// of that ([`BlendConfig::leg_agreement`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gain<'a> {
    pub overall: f32,
    pub leg_share: f32,
    pub legs: &'a [bool],
}

impl Gain<'static> {
    /// The same gain on every joint.
    pub const fn uniform(overall: f32) -> Self {
        Self {
            overall,
            leg_share: 1.0,
            legs: &[],
        }
    }
}

impl Gain<'_> {
    /// The gain of joint `i`'s rotation offset.
    fn of(&self, i: usize) -> f32 {
        if self.legs.get(i).copied().unwrap_or(false) {
            self.overall * self.leg_share
        } else {
            self.overall
        }
    }
}

/// The reaction of a database event layered onto the character's own motion: `nominal` (the
/// character's frames from the push on) plus the difference between the event's clip `pushed`
/// and its unperturbed twin `twin` (both resampled from their push frames to the character's
/// frame time, same skeleton kind). Local rotations get `pushed · twin⁻¹` pre-multiplied; the
/// root's rotation and translation difference is turned from the event's heading into the
/// character's (`turn`) and the translation scaled by `scale`. Both differences are then
/// scaled by `gain` (rotations about their own axes: [`amplified`]). At the push the difference
/// is zero, so the layered motion starts exactly on the character's pose: no transition needed.
pub fn layer(
    nominal: &Clip,
    (pushed, twin): (&Clip, &Clip),
    turn: Quat,
    scale: f32,
    gain: Gain,
) -> Clip {
    layer_onto(nominal.clone(), (pushed, twin), turn, scale, gain)
}

/// A rotation offset scaled by `gain`, not normalized (the caller normalizes what it multiplies
/// it into): the normalized lerp from no rotation to `delta` (taken the shorter way round) at
/// `gain`. Its axis is `delta`'s and its angle `gain` times `delta`'s up to the nlerp's bend:
/// within 0.3 % at 15°, 1.1 % at 30° and 3.7 % at 57° for gains in [0.33, 1.5], short of it
/// above 1 (the unit test measures it). It costs four multiply-adds where the exact power (an
/// arc tangent and a sine) cost a layered 43-joint reaction at 120 Hz ~100 µs. `gain` 1
/// returns `delta` as it is.
pub fn amplified(delta: Quat, gain: f32) -> Quat {
    if gain == 1.0 {
        return delta;
    }
    let delta = if delta.w < 0.0 { -delta } else { delta };
    Quat::from_xyzw(
        gain * delta.x,
        gain * delta.y,
        gain * delta.z,
        1.0 - gain + gain * delta.w,
    )
}

/// [`layer`] of `pushed` and `twin` resampled ([`resample_clip`] at the character's frame time,
/// `n` frames from `t_pushed` and `t_twin` seconds) onto `nominal`'s frames from `p` on, read
/// in place: the same values, without making the three clips.
#[allow(clippy::too_many_arguments)]
pub fn layer_sampled(
    nominal: &Clip,
    p: usize,
    (pushed, t_pushed): (&Clip, f32),
    (twin, t_twin): (&Clip, f32),
    n: usize,
    turn: Quat,
    scale: f32,
    gain: Gain,
) -> Clip {
    let (j, dt) = (nominal.joints(), nominal.frame_time);
    let n = n.min(nominal.frames().saturating_sub(p));
    let mut out = Clip {
        skeleton: nominal.skeleton.clone(),
        frame_time: dt,
        root_translation: Vec::with_capacity(n),
        rotations: Vec::with_capacity(n * j),
        translations: nominal
            .translations
            .as_ref()
            .map(|t| t[p * j..(p + n) * j].to_vec()),
    };
    let (mut s_pushed, mut s_twin) = (Vec::new(), Vec::new());
    for k in 0..n {
        let at = k as f32 * dt;
        let (a, b) = (
            Sample::of(pushed, t_pushed + at),
            Sample::of(twin, t_twin + at),
        );
        let d = a.root(pushed) - b.root(twin);
        out.root_translation
            .push(nominal.root_translation[p + k] + turn * (d * (scale * gain.overall)));
        let (ra, rb) = (
            a.rotations(pushed, &mut s_pushed),
            b.rotations(twin, &mut s_twin),
        );
        let now = nominal.frame_rotations(p + k);
        out.rotations.extend((0..j).map(|i| {
            let delta = amplified(ra[i] * rb[i].inverse(), gain.of(i));
            let delta = if i == 0 {
                turn * delta * turn.inverse()
            } else {
                delta
            };
            (delta * now[i]).normalize()
        }));
    }
    out
}

/// [`layer`] in place on an owned `nominal`.
pub fn layer_onto(
    nominal: Clip,
    (pushed, twin): (&Clip, &Clip),
    turn: Quat,
    scale: f32,
    gain: Gain,
) -> Clip {
    let mut out = nominal;
    let j = out.joints();
    let n = out.frames().min(pushed.frames()).min(twin.frames());
    out.root_translation.truncate(n);
    out.rotations.truncate(n * j);
    for f in 0..n {
        let d = pushed.root_translation[f] - twin.root_translation[f];
        out.root_translation[f] += turn * (d * (scale * gain.overall));
        for k in 0..j {
            let i = f * j + k;
            let delta = amplified(
                pushed.rotations[i] * twin.rotations[i].inverse(),
                gain.of(k),
            );
            let delta = if k == 0 {
                turn * delta * turn.inverse()
            } else {
                delta
            };
            out.rotations[i] = (delta * out.rotations[i]).normalize();
        }
    }
    if let Some(t) = out.translations.as_mut() {
        t.truncate(n * j);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A two-joint clip of `frames` frames at `fps`, turning by `rate` (rad per frame).
    fn swinging(frames: usize, fps: f32, rate: f32) -> Clip {
        Clip {
            skeleton: std::sync::Arc::new(crate::mocap::Skeleton::hip_and_leg()),
            frame_time: 1.0 / fps,
            root_translation: (0..frames)
                .map(|f| Vec3::new(0.01 * f as f32, 1.0, 0.02 * f as f32))
                .collect(),
            rotations: (0..frames)
                .flat_map(|f| {
                    let a = rate * f as f32;
                    [
                        Quat::from_rotation_y(0.5 * a),
                        Quat::from_rotation_x((3.0 * a).sin()),
                    ]
                })
                .collect(),
            translations: None,
        }
    }

    #[test]
    fn layering_samples_in_place_as_the_resampled_clips_would() {
        // A 30 Hz character; the event at 120 Hz (on frames, and between them), past its end.
        let nominal = swinging(90, 30.0, 0.05);
        let (pushed, twin) = (swinging(200, 120.0, 0.013), swinging(240, 120.0, 0.011));
        let turn = Quat::from_rotation_y(0.7);
        let leg_less = Gain {
            overall: 0.5,
            leg_share: 0.25,
            legs: &[false, true],
        };
        for ((tp, tt), gain) in [(0.5, 0.75), (0.504, 0.7513), (1.2, 1.9)].into_iter().zip([
            Gain::uniform(1.0),
            leg_less,
            Gain::uniform(1.4),
        ]) {
            let (p, n) = (20, 61);
            let dt = nominal.frame_time;
            let expected = layer(
                &nominal.slice(p, p + n),
                (
                    &resample_clip(&pushed, tp, dt, n),
                    &resample_clip(&twin, tt, dt, n),
                ),
                turn,
                1.3,
                gain,
            );
            let got = layer_sampled(&nominal, p, (&pushed, tp), (&twin, tt), n, turn, 1.3, gain);
            assert_eq!(
                got.root_translation, expected.root_translation,
                "from {tp} s"
            );
            assert_eq!(got.rotations, expected.rotations, "from {tp} s");
            // Near the end of the character's own frames, fewer come back.
            let short = layer_sampled(&nominal, 60, (&pushed, tp), (&twin, tt), n, turn, 1.3, gain);
            assert_eq!(short.frames(), 30);
        }
    }

    #[test]
    fn an_amplified_offset_turns_about_its_axis_by_about_gain_times_its_angle() {
        let axis = Vec3::new(0.3, -0.8, 0.5).normalize();
        for (angle, within) in [(0.1f32, 0.001), (0.26, 0.003), (0.52, 0.011), (1.0, 0.038)] {
            let delta = Quat::from_axis_angle(axis, angle);
            // Either sign of the quaternion is the same offset.
            for d in [delta, -delta] {
                assert_eq!(amplified(d, 1.0), d, "gain 1 is the offset itself");
                for gain in [0.0f32, 0.33, 0.7, 1.2, 1.5] {
                    let a = amplified(d, gain).normalize();
                    let got = a.angle_between(Quat::IDENTITY);
                    let want = angle * gain;
                    assert!(
                        (got - want).abs() <= within * want + 1e-6,
                        "{angle} rad × {gain}: {got}"
                    );
                    if gain > 0.0 {
                        let (about, _) = a.to_axis_angle();
                        assert!(about.dot(axis) > 0.9999, "gain {gain}: axis {about}");
                    }
                }
            }
        }
        // Layered at gain 0, the character's motion is left as it is.
        let nominal = swinging(40, 30.0, 0.05);
        let (pushed, twin) = (swinging(40, 30.0, 0.02), swinging(40, 30.0, 0.01));
        let out = layer(
            &nominal,
            (&pushed, &twin),
            Quat::IDENTITY,
            1.0,
            Gain::uniform(0.0),
        );
        for (a, b) in out.rotations.iter().zip(&nominal.rotations) {
            assert!(a.angle_between(*b) < 1e-5);
        }
        assert_eq!(out.root_translation, nominal.root_translation);
        // With no share for the legs, the leg keeps the character's motion and the hip (and
        // the root's path) takes the whole reaction.
        let (j, whole) = (
            nominal.joints(),
            layer(
                &nominal,
                (&pushed, &twin),
                Quat::IDENTITY,
                1.0,
                Gain::uniform(1.0),
            ),
        );
        let legless = Gain {
            overall: 1.0,
            leg_share: 0.0,
            legs: &[false, true],
        };
        let out = layer(&nominal, (&pushed, &twin), Quat::IDENTITY, 1.0, legless);
        assert_eq!(out.root_translation, whole.root_translation);
        for f in 1..nominal.frames() {
            let i = f * j;
            assert_eq!(out.rotations[i], whole.rotations[i], "frame {f}: the hip");
            assert!(out.rotations[i + 1].angle_between(nominal.rotations[i + 1]) < 1e-5);
            assert!(whole.rotations[i + 1].angle_between(nominal.rotations[i + 1]) > 1e-3 || f < 3);
        }
    }

    #[test]
    fn next_to_a_frame_the_lerp_is_the_slerp_within_5e_7() {
        let mut worst = 0.0f32;
        for i in 0..200 {
            let axis = Vec3::new((i as f32).sin(), 1.0, (i as f32 * 0.7).cos()).normalize();
            let a = Quat::from_axis_angle(axis.cross(Vec3::X).normalize(), i as f32 * 0.05);
            // Up to 0.28 rad between them (|a·b| > 0.99), and the sign-flipped twin.
            let b = Quat::from_axis_angle(axis, 0.28 * (i % 20) as f32 / 19.0) * a;
            for b in [b, -b] {
                for w in [0.0, 1e-6, 3e-5, 2e-4, 9.9e-4, 0.9991, 0.99997, 1.0] {
                    let fast = slerp_near_frames(a, b, w);
                    let exact = a.slerp(b, w);
                    worst = worst.max((fast - exact).length());
                }
            }
        }
        assert!(worst < 5e-7, "worst difference {worst}");
        // Elsewhere it is the slerp itself.
        let (a, b) = (Quat::IDENTITY, Quat::from_rotation_y(0.3));
        assert_eq!(slerp_near_frames(a, b, 0.5), a.slerp(b, 0.5));
    }
}
