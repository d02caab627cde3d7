//! The per-frame series the detector thresholds (see the parent module's step 1).

use glam::Vec3;

use super::{DetectorConfig, Statistic, interior};
use crate::analysis::cyclic;
use crate::analysis::signal::{derivative, forward_mean, horizontal, smooth};
use crate::analysis::support::unexplained_acceleration;
use crate::mocap::Clip;
use crate::mocap::kinematics::{self, GlobalPoses, Heading};
use crate::mocap::names::Role;
use crate::mocap::roles::{self, RoleMap};
use crate::physics::{body::BodyModel, momentum};

/// Standard gravity (m/s²), the unit of the leg-length time scale √(leg/g).
const G: f32 = 9.81;

/// The per-frame signals the detector works on.
pub(super) struct Signals {
    pub(super) poses: GlobalPoses,
    pub(super) roles: RoleMap,
    pub(super) headings: Vec<Heading>,
    pub(super) velocity: Vec<Vec3>,
    /// |a_xz| of the smoothed COM (m/s²).
    pub(super) com_accel: Vec<f32>,
    /// The thresholded statistic (m/s²).
    pub(super) accel: Vec<f32>,
    /// The stride period (s) used by [`Statistic::Cyclic`].
    pub(super) period: Option<f32>,
}

/// Leg length (m) of a clip's skeleton from its roles; the adult figure of the shared captures
/// when no leg is found.
fn leg_of(clip: &Clip, roles: &RoleMap) -> f32 {
    roles.leg_length(&clip.skeleton).unwrap_or(0.85)
}

/// The feet's heights per frame (one series per foot joint of the roles).
fn foot_heights(clip: &Clip, poses: &GlobalPoses, roles: &RoleMap) -> Vec<Vec<f32>> {
    (0..clip.skeleton.len())
        .filter(|&j| roles.roles[j].0 == Role::Foot)
        .map(|j| {
            (0..poses.frames())
                .map(|f| poses.position(f, j).y)
                .collect()
        })
        .collect()
}

/// Stride periods (s) searched, from the leg length.
fn stride_lags(clip: &Clip, roles: &RoleMap, cfg: &DetectorConfig) -> (f32, f32) {
    let unit = (leg_of(clip, roles) / G).sqrt();
    (cfg.stride_range.0 * unit, cfg.stride_range.1 * unit)
}

/// The stride period (s) per frame: local estimates ([`cyclic::local_periods`]), and where
/// there is none, `fallback` (a longer stretch's figure) or the whole clip's.
fn periods_of(
    clip: &Clip,
    poses: &GlobalPoses,
    roles: &RoleMap,
    cfg: &DetectorConfig,
    fallback: Option<f32>,
) -> (Vec<Option<f32>>, Option<f32>) {
    let feet = foot_heights(clip, poses, roles);
    let lags = stride_lags(clip, roles, cfg);
    let whole = cyclic::stride_period(&feet, clip.frame_time, lags);
    let local = cyclic::local_periods(&feet, clip.frame_time, lags, cfg.period_span);
    let fill = whole.or(fallback);
    let per: Vec<Option<f32>> = local.into_iter().map(|p| p.or(fill)).collect();
    let per = if per.len() == poses.frames() {
        per
    } else {
        vec![fill; poses.frames()]
    };
    (per, whole)
}

pub(super) fn signals(
    clip: &Clip,
    body: &BodyModel,
    cfg: &DetectorConfig,
    period: Option<f32>,
) -> Signals {
    let dt = clip.frame_time;
    let poses = kinematics::forward_kinematics(clip);
    let roles = roles::solve(&clip.skeleton);
    let headings = kinematics::headings(&clip.skeleton, &poses);
    let com = smooth(
        &momentum::whole_body(body, &poses, dt).com,
        dt,
        cfg.smoothing,
    );
    let velocity = derivative(&com, dt);
    let acc3 = derivative(&velocity, dt);
    let com_accel: Vec<f32> = acc3.iter().map(|a| horizontal(*a).length()).collect();
    let mut used_period = None;
    let accel = match cfg.statistic {
        Statistic::ComAcceleration => com_accel.clone(),
        Statistic::Unexplained => unexplained_acceleration(clip, &poses, &com, &acc3),
        stat => {
            let (per, whole) = periods_of(clip, &poses, &roles, cfg, period);
            used_period = whole;
            let local: Vec<Vec3> = acc3
                .iter()
                .zip(&headings)
                .map(|(a, h)| h.to_local_dir(*a))
                .collect();
            let w = (cfg.jump_window / dt).round() as usize;
            let valid = interior(local.len(), dt, cfg);
            // A series (heading frame) against the same phase of its neighbouring cycles.
            let residual = |x: &[Vec3]| {
                cyclic::residual(x, dt, &per, (cfg.cycle_shift, cfg.cycle_copies), valid)
            };
            let cyc = || residual(&local);
            let jump = || residual(&crate::analysis::jump::jumps(&local, w));
            match stat {
                Statistic::Cyclic => cyc(),
                Statistic::Impulse => {
                    let m = ((cfg.push_window / dt).round() as usize).max(1);
                    residual(&forward_mean(&local, m))
                }
                Statistic::Jump => jump(),
                _ => {
                    let c = cyc();
                    let ahead = |t: usize| {
                        c[t..(t + w + 1).min(c.len())]
                            .iter()
                            .copied()
                            .fold(0.0, f32::max)
                    };
                    jump()
                        .iter()
                        .enumerate()
                        .map(|(t, j)| j.min(ahead(t)))
                        .collect()
                }
            }
        }
    };
    Signals {
        poses,
        roles,
        headings,
        velocity,
        com_accel,
        accel,
        period: used_period,
    }
}
