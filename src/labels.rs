//! The label vocabulary shared by the analysis, the push simulation, the store, the engine and
//! the server: motion types, exertion joints, strength levels and direction bins.
//!
//! Subsets of the database are keyed by (motion type, exertion, strength, direction), the
//! paper's two-level organisation (section VI.A).

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::mocap::Skeleton;
use crate::mocap::names::{self, Role, Side};

macro_rules! label_enum {
    ($(#[$m:meta])* $name:ident { $($(#[$vm:meta])* $v:ident = $s:literal),+ $(,)? }) => {
        $(#[$m])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
        #[serde(rename_all = "snake_case")]
        pub enum $name { $($(#[$vm])* $v),+ }
        impl $name {
            /// Every value, in order.
            pub const ALL: &'static [$name] = &[$($name::$v),+];
            /// The stable lower-case name used in files, the database and the API.
            pub fn as_str(self) -> &'static str { match self { $($name::$v => $s),+ } }
            /// Parses [`Self::as_str`] (case-insensitive).
            pub fn parse(s: &str) -> Option<Self> {
                let s = s.trim().to_ascii_lowercase();
                match s.as_str() { $($s => Some($name::$v),)+ _ => None }
            }
            /// Position in [`Self::ALL`].
            pub fn index(self) -> usize { self as usize }
        }
        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result { f.write_str(self.as_str()) }
        }
    };
}

label_enum!(
    /// The first level of the database: the kind of locomotion.
    MotionType { Walk = "walk", Run = "run", Jump = "jump" }
);

label_enum!(
    /// Where the force acts (the paper's f_e).
    Exertion {
        /// Upper spine / chest, from behind or in front.
        Back = "back",
        /// The pelvis (root).
        Waist = "waist",
        LeftShoulder = "left_shoulder",
        RightShoulder = "right_shoulder",
    }
);

label_enum!(
    /// Strength level (the paper's f_s): impulse bands, see [`Strength::band`].
    Strength { A = "a", B = "b", C = "c" }
);

label_enum!(
    /// Direction bin (the paper's f_d): where the force comes from, in the heading frame.
    Direction {
        /// The force comes from in front, pushing the body backwards (−Z in the heading frame).
        Front = "front",
        /// From behind, pushing forwards (+Z).
        Back = "back",
        /// From the body's left, pushing it to its right (−X; the heading frame's +X is left).
        Left = "left",
        /// From the right, pushing to the left (+X).
        Right = "right",
    }
);

label_enum!(
    /// What a simulated push did to the body (the physical reaction's outcome).
    Outcome {
        /// Balance kept with ankle and hip torques: no step away from the captured footsteps.
        Sway = "sway",
        /// One or two recovery steps placed from the momentum, then back on the capture.
        Step = "step",
        /// More than two recovery steps, a large trunk tilt, or no recovery within the window,
        /// without falling.
        Stumble = "stumble",
        /// The pelvis dropped or the trunk tipped over: the body is on the ground.
        Fall = "fall",
    }
);

/// Impulse (N·s) below which a push is not a perturbation worth a reaction.
pub const MIN_IMPULSE: f32 = 3.0;
/// Impulse (N·s) above which a request is rejected as absurd: ~5 m/s of velocity change for
/// 70 kg, far beyond a push a person survives standing.
pub const MAX_IMPULSE: f32 = 400.0;

impl Strength {
    /// Impulse band [lo, hi) in N·s for a 70 kg person. A is a nudge (Δv ≈ 0.07–0.2 m/s),
    /// B a firm push (0.2–0.4 m/s), C a hard shove (> 0.4 m/s; the top band is open).
    pub fn band(self) -> (f32, f32) {
        match self {
            Strength::A => (5.0, 14.0),
            Strength::B => (14.0, 28.0),
            Strength::C => (28.0, f32::INFINITY),
        }
    }

    /// The impulse (N·s) used when a level is simulated: the middle of the band
    /// (C: 40 N·s, Δv ≈ 0.57 m/s for 70 kg).
    pub fn nominal_impulse(self) -> f32 {
        match self {
            Strength::A => 9.0,
            Strength::B => 20.0,
            Strength::C => 40.0,
        }
    }

    /// The level of an impulse magnitude (N·s), scaled to a body mass (kg) so a push means the
    /// same velocity change for any body. Anything under band A's floor is still A.
    pub fn of_impulse(impulse: f32, body_mass: f32) -> Strength {
        let j = impulse * 70.0 / body_mass.max(1.0);
        if j >= Strength::C.band().0 {
            Strength::C
        } else if j >= Strength::B.band().0 {
            Strength::B
        } else {
            Strength::A
        }
    }
}

impl Direction {
    /// The bin of a force direction given in the heading frame (+Z forward, +X left, Y up);
    /// the vertical part is ignored.
    pub fn of_force(force_heading: Vec3) -> Direction {
        let (x, z) = (force_heading.x, force_heading.z);
        if z.abs() >= x.abs() {
            if z >= 0.0 {
                Direction::Back
            } else {
                Direction::Front
            }
        } else if x >= 0.0 {
            Direction::Right
        } else {
            Direction::Left
        }
    }

    /// Unit force direction (heading frame) at the centre of the bin.
    pub fn unit_force(self) -> Vec3 {
        match self {
            Direction::Front => Vec3::NEG_Z,
            Direction::Back => Vec3::Z,
            Direction::Left => Vec3::NEG_X,
            Direction::Right => Vec3::X,
        }
    }
}

impl Exertion {
    /// The skeleton joint this exertion point maps to: the upper spine's last joint for the back,
    /// the root for the waist, the upper-arm joint (the shoulder's pivot) for a shoulder.
    pub fn joint(self, skel: &Skeleton) -> Option<usize> {
        let roles = names::roles(skel);
        match self {
            Exertion::Waist => Some(0),
            Exertion::Back => (0..skel.len())
                .rfind(|&j| roles[j].0 == Role::UpperSpine)
                .or_else(|| (0..skel.len()).rfind(|&j| roles[j].0 == Role::LowerSpine)),
            Exertion::LeftShoulder => names::find(skel, Role::UpperArm, Side::Left),
            Exertion::RightShoulder => names::find(skel, Role::UpperArm, Side::Right),
        }
    }
}

/// A subset key: the paper's two-level organisation flattened.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct SubsetKey {
    pub motion: MotionType,
    pub exertion: Exertion,
    pub strength: Strength,
    pub direction: Direction,
}

impl std::fmt::Display for SubsetKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}/{}/{}/{}",
            self.motion, self.exertion, self.strength, self.direction
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for m in MotionType::ALL {
            assert_eq!(MotionType::parse(m.as_str()), Some(*m));
        }
        for e in Exertion::ALL {
            assert_eq!(Exertion::parse(&e.as_str().to_uppercase()), Some(*e));
        }
        assert_eq!(Strength::parse("x"), None);
    }

    #[test]
    fn strength_bands_are_ordered_and_scale_with_mass() {
        assert_eq!(Strength::of_impulse(9.0, 70.0), Strength::A);
        assert_eq!(Strength::of_impulse(20.0, 70.0), Strength::B);
        assert_eq!(Strength::of_impulse(40.0, 70.0), Strength::C);
        // The same impulse on a body twice as heavy is a weaker push.
        assert_eq!(Strength::of_impulse(40.0, 140.0), Strength::B);
        for s in Strength::ALL {
            assert_eq!(Strength::of_impulse(s.nominal_impulse(), 70.0), *s);
        }
    }

    #[test]
    fn direction_bins_follow_the_heading_frame() {
        for d in Direction::ALL {
            assert_eq!(Direction::of_force(d.unit_force()), *d);
        }
        assert_eq!(
            Direction::of_force(Vec3::new(0.3, 5.0, -1.0)),
            Direction::Front
        );
    }
}
