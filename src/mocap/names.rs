//! Body roles of joints, read from their names.
//!
//! Three naming schemes occur in the shared captures: CMU's Daz-style BVH (`hip, abdomen, chest,
//! rShldr, lThigh…`), CMU's ASF-style BVH (`lhipjoint, lfemur, ltibia, lhumerus…`) and LAFAN1
//! (`Hips, LeftUpLeg, LeftArm…`, where `LeftShoulder` is the clavicle). A joint's role names the
//! segment it drives: the bone from the joint to its child.

use super::skeleton::Skeleton;

/// The body segment a joint drives.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Role {
    Pelvis,
    /// Short bone from the pelvis centre to a hip (ASF `lhipjoint`, Daz `lButtock`).
    HipJoint,
    LowerSpine,
    UpperSpine,
    Neck,
    Head,
    Clavicle,
    UpperArm,
    Forearm,
    Hand,
    Finger,
    Eye,
    Thigh,
    Shin,
    Foot,
    Toe,
    /// A name no rule knows.
    Unknown,
}

/// Body side.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Side {
    Left,
    Right,
    Center,
}

/// Role and side of every joint of a skeleton. The root is always the pelvis.
pub fn roles(skel: &Skeleton) -> Vec<(Role, Side)> {
    skel.names
        .iter()
        .enumerate()
        .map(|(i, n)| {
            if i == 0 {
                (Role::Pelvis, Side::Center)
            } else {
                classify(n)
            }
        })
        .collect()
}

/// Role and side of one joint name.
pub fn classify(name: &str) -> (Role, Side) {
    let lower = name.to_ascii_lowercase();
    for (prefix, side) in [("left", Side::Left), ("right", Side::Right)] {
        if let Some(rest) = lower.strip_prefix(prefix) {
            let role = role_of(rest.trim_start_matches(['_', ' ', '.']), true);
            if role != Role::Unknown {
                return (role, side);
            }
        }
    }
    for (prefix, side) in [('l', Side::Left), ('r', Side::Right)] {
        if let Some(rest) = lower.strip_prefix(prefix) {
            let role = role_of(rest.trim_start_matches(['_', ' ', '.']), false);
            if role != Role::Unknown {
                return (role, side);
            }
        }
    }
    (role_of(&lower, false), Side::Center)
}

/// Role of a side-less (lower-case) name. `long_prefix` tells the name was written `Left…`,
/// the LAFAN1/Mixamo convention where `Shoulder` is the clavicle and `Arm` the upper arm.
fn role_of(rest: &str, long_prefix: bool) -> Role {
    let base = rest.trim_end_matches(|c: char| c.is_ascii_digit() || c == '_');
    let has = |k: &str| base.contains(k);
    if base == "spine" && rest != "spine" {
        // LAFAN1 Spine1/Spine2 are the upper spine; plain Spine the lower one.
        return Role::UpperSpine;
    }
    match base {
        "hip" | "hips" | "pelvis" | "root" => return Role::Pelvis,
        "abdomen" | "spine" | "lowerback" | "waist" => return Role::LowerSpine,
        "chest" | "upperback" | "thorax" | "upperchest" => return Role::UpperSpine,
        "arm" | "upperarm" | "humerus" | "shldr" => return Role::UpperArm,
        "leg" | "shin" | "tibia" | "lowerleg" | "calf" | "knee" => return Role::Shin,
        "wrist" | "hand" => return Role::Hand,
        _ => {}
    }
    if has("hipjoint") || has("buttock") {
        Role::HipJoint
    } else if has("neck") {
        Role::Neck
    } else if has("head") {
        Role::Head
    } else if has("eye") {
        Role::Eye
    } else if has("collar") || has("clavicle") || (has("shoulder") && long_prefix) {
        Role::Clavicle
    } else if has("shoulder") {
        Role::UpperArm
    } else if has("forearm") || has("radius") || has("lowerarm") || has("elbow") {
        Role::Forearm
    } else if ["finger", "thumb", "index", "mid", "ring", "pinky", "carpal"]
        .iter()
        .any(|k| has(k))
    {
        Role::Finger
    } else if has("thigh") || has("upleg") || has("femur") || has("upperleg") {
        Role::Thigh
    } else if has("toe") {
        Role::Toe
    } else if has("foot") || has("ankle") {
        Role::Foot
    } else {
        Role::Unknown
    }
}

/// The first joint with this role and side.
pub fn find(skel: &Skeleton, role: Role, side: Side) -> Option<usize> {
    roles(skel).iter().position(|&r| r == (role, side))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn three_naming_schemes() {
        let cases = [
            ("rShldr", Role::UpperArm, Side::Right),
            ("lCollar", Role::Clavicle, Side::Left),
            ("lThigh", Role::Thigh, Side::Left),
            ("rShin", Role::Shin, Side::Right),
            ("rButtock", Role::HipJoint, Side::Right),
            ("rIndex2", Role::Finger, Side::Right),
            ("leftEye", Role::Eye, Side::Left),
            ("abdomen", Role::LowerSpine, Side::Center),
            ("lhipjoint", Role::HipJoint, Side::Left),
            ("lfemur", Role::Thigh, Side::Left),
            ("rtibia", Role::Shin, Side::Right),
            ("lowerback", Role::LowerSpine, Side::Center),
            ("thorax", Role::UpperSpine, Side::Center),
            ("lhumerus", Role::UpperArm, Side::Left),
            ("rradius", Role::Forearm, Side::Right),
            ("lthumb", Role::Finger, Side::Left),
            ("rtoes", Role::Toe, Side::Right),
            ("upperneck", Role::Neck, Side::Center),
            ("LeftUpLeg", Role::Thigh, Side::Left),
            ("RightLeg", Role::Shin, Side::Right),
            ("LeftShoulder", Role::Clavicle, Side::Left),
            ("RightArm", Role::UpperArm, Side::Right),
            ("LeftForeArm", Role::Forearm, Side::Left),
            ("Spine", Role::LowerSpine, Side::Center),
            ("Spine2", Role::UpperSpine, Side::Center),
            ("RightToe", Role::Toe, Side::Right),
            ("Head", Role::Head, Side::Center),
        ];
        for (name, role, side) in cases {
            assert_eq!(classify(name), (role, side), "{name}");
        }
    }
}
