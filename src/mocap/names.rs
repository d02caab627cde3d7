//! Body roles of joints, and the hints their names give.
//!
//! Three naming schemes occur in the shared captures: CMU's Daz-style BVH (`hip, abdomen, chest,
//! rShldr, lThigh…`), CMU's ASF-style BVH (`lhipjoint, lfemur, ltibia, lhumerus…`) and LAFAN1
//! (`Hips, LeftUpLeg, LeftArm…`, where `LeftShoulder` is the clavicle). A joint's role names the
//! segment it drives: the bone from the joint to its child.

use super::skeleton::Skeleton;

/// The body segment a joint drives.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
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
    /// A joint that drives no body segment of its own: a placeholder root above the pelvis,
    /// twist bones, props and helpers.
    Extra,
    /// A name no rule knows (name hints only; the role solver never leaves a joint so).
    Unknown,
}

/// Body side.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
pub enum Side {
    Left,
    Right,
    Center,
}

/// Role and side of every joint of a skeleton, solved from its structure with the names as
/// hints ([`super::roles::solve`]).
pub fn roles(skel: &Skeleton) -> Vec<(Role, Side)> {
    super::roles::solve(skel).roles
}

/// Role and side one joint name suggests (a hint for the role solver). Knows the CMU (Daz and
/// ASF), LAFAN1/Mixamo (`mixamorig:LeftUpLeg`), Biovision (`LeftHip`), Unreal (`thigh_l`),
/// SMPL (`L_Hip`) and Xsens (`RightUpperLeg`) conventions, and `_L`/`.R`/` Left` suffixes.
pub fn classify(name: &str) -> (Role, Side) {
    // Namespaces (`mixamorig:`, `Armature|`) carry no role.
    let lower = name
        .rsplit([':', '|'])
        .next()
        .unwrap_or(name)
        .to_ascii_lowercase();
    if [
        "twist", "roll", "helper", "prop", "weapon", "ik_", "_ik", "null",
    ]
    .iter()
    .any(|k| lower.contains(k))
    {
        return (Role::Extra, Side::Center);
    }
    for (prefix, side) in [("left", Side::Left), ("right", Side::Right)] {
        if let Some(rest) = lower.strip_prefix(prefix) {
            let role = role_of(rest.trim_start_matches(['_', ' ', '.']), true, true);
            if role != Role::Unknown {
                return (role, side);
            }
        }
    }
    let suffixes = [
        ("_left", Side::Left),
        ("_right", Side::Right),
        ("_l", Side::Left),
        ("_r", Side::Right),
        (".l", Side::Left),
        (".r", Side::Right),
        (" l", Side::Left),
        (" r", Side::Right),
    ];
    for (suffix, side) in suffixes {
        let stem = lower.trim_end_matches(|c: char| c.is_ascii_digit() || c == '_');
        let stem = if stem.ends_with(suffix) { stem } else { &lower };
        if let Some(rest) = stem.strip_suffix(suffix) {
            let role = role_of(rest, false, true);
            if role != Role::Unknown {
                return (role, side);
            }
        }
    }
    for (prefix, side) in [('l', Side::Left), ('r', Side::Right)] {
        if let Some(rest) = lower.strip_prefix(prefix) {
            let role = role_of(rest.trim_start_matches(['_', ' ', '.']), false, true);
            if role != Role::Unknown {
                return (role, side);
            }
        }
    }
    (role_of(&lower, false, false), Side::Center)
}

/// Role of a side-less (lower-case) name. `long_prefix` tells the name was written `Left…`,
/// the LAFAN1/Mixamo convention where `Shoulder` is the clavicle and `Arm` the upper arm;
/// `sided` that a side was read off the name (a sided `Hip` is a thigh, as in Biovision and
/// SMPL, while a plain `Hip` is the pelvis).
fn role_of(rest: &str, long_prefix: bool, sided: bool) -> Role {
    let base = rest.trim_end_matches(|c: char| c.is_ascii_digit() || c == '_');
    let has = |k: &str| base.contains(k);
    if base == "spine" && rest != "spine" {
        // LAFAN1 Spine1/Spine2 are the upper spine; plain Spine the lower one.
        return Role::UpperSpine;
    }
    match base {
        "hip" | "upperleg" | "upleg" if sided => return Role::Thigh,
        "hip" | "hips" | "pelvis" | "root" => return Role::Pelvis,
        "abdomen" | "spine" | "lowerback" | "waist" => return Role::LowerSpine,
        "chest" | "upperback" | "thorax" | "upperchest" => return Role::UpperSpine,
        "arm" | "upperarm" | "humerus" | "shldr" => return Role::UpperArm,
        "leg" | "shin" | "tibia" | "lowerleg" | "calf" | "knee" => return Role::Shin,
        "wrist" | "hand" => return Role::Hand,
        "ball" => return Role::Toe,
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
            ("mixamorig:LeftUpLeg", Role::Thigh, Side::Left),
            ("mixamorig:RightForeArm", Role::Forearm, Side::Right),
            ("thigh_l", Role::Thigh, Side::Left),
            ("calf_r", Role::Shin, Side::Right),
            ("upperarm_l", Role::UpperArm, Side::Left),
            ("lowerarm_r", Role::Forearm, Side::Right),
            ("clavicle_l", Role::Clavicle, Side::Left),
            ("ball_r", Role::Toe, Side::Right),
            ("upperarm_twist_01_l", Role::Extra, Side::Center),
            ("LeftHip", Role::Thigh, Side::Left),
            ("LeftKnee", Role::Shin, Side::Left),
            ("LeftAnkle", Role::Foot, Side::Left),
            ("L_Hip", Role::Thigh, Side::Left),
            ("R_Knee", Role::Shin, Side::Right),
            ("L_Elbow", Role::Forearm, Side::Left),
            ("RightUpperLeg", Role::Thigh, Side::Right),
            ("RightLowerLeg", Role::Shin, Side::Right),
            ("LeftUpperArm", Role::UpperArm, Side::Left),
            ("Thigh.L", Role::Thigh, Side::Left),
            ("Shin_R", Role::Shin, Side::Right),
        ];
        for (name, role, side) in cases {
            assert_eq!(classify(name), (role, side), "{name}");
        }
    }
}
