//! The role solver on rigs the shared captures do not have: the joint layouts and namings that
//! studios' exporters write (Mixamo with fingers, the Unreal mannequin with twist and IK bones
//! and a root at the floor, SMPL, a `_L`/`_R` game rig, Blender's `.L`/`.R` with a numbered
//! spine), in T-pose and A-pose. Every body joint must get its role and side, every helper must be
//! an extra — from the structure, so the same holds with the names replaced by j0…jN.

#[path = "foundation_common.rs"]
mod common;

use glam::Vec3;
use recoil::mocap::names::{Role, Side};
use recoil::mocap::retarget::Retarget;
use recoil::mocap::{Channel, Skeleton, kinematics, roles};

/// What a joint of a generated rig is.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Part {
    Pelvis,
    Spine,
    Neck,
    Head,
    Clavicle,
    UpperArm,
    Forearm,
    Hand,
    Finger,
    Thigh,
    Shin,
    Foot,
    Toe,
    /// Twist bones, IK targets, props, a root placeholder: drives no segment.
    Helper,
}

impl Part {
    /// The roles this part may come out as.
    fn accepts(self, r: Role) -> bool {
        match self {
            Part::Pelvis => r == Role::Pelvis,
            Part::Spine => matches!(r, Role::LowerSpine | Role::UpperSpine),
            Part::Neck => r == Role::Neck,
            Part::Head => r == Role::Head,
            Part::Clavicle => r == Role::Clavicle,
            Part::UpperArm => r == Role::UpperArm,
            Part::Forearm => r == Role::Forearm,
            Part::Hand => r == Role::Hand,
            Part::Finger => r == Role::Finger,
            Part::Thigh => r == Role::Thigh,
            Part::Shin => r == Role::Shin,
            Part::Foot => r == Role::Foot,
            Part::Toe => r == Role::Toe,
            Part::Helper => r == Role::Extra,
        }
    }
}

/// How a studio lays out and names its rig.
struct Style {
    name: &'static str,
    /// A root joint at the floor above the pelvis (Unreal's `root`).
    floor_root: Option<&'static str>,
    spine: usize,
    clavicles: bool,
    /// Joints per finger (0: no fingers; 1: one knuckle joint as SMPL's `L_Hand`).
    finger_joints: usize,
    fingers: usize,
    toes: bool,
    twist: bool,
    ik: bool,
    /// Arms this many degrees below the horizontal in the rest pose (0 = T-pose).
    arm_drop_deg: f32,
    /// Joint name for a part, its side ("L"/"R" or "" for the centre) and its index in a chain.
    naming: fn(Part, &str, usize) -> String,
}

struct Rig {
    skel: Skeleton,
    parts: Vec<(Part, Side)>,
}

fn build(s: &Style) -> Rig {
    let mut names = Vec::new();
    let mut parents = Vec::new();
    let mut offsets = Vec::new();
    let mut parts = Vec::new();
    let mut end_sites = Vec::new();
    let mut add = |name: String, parent: Option<usize>, off: Vec3, part: (Part, Side)| {
        names.push(name);
        parents.push(parent);
        offsets.push(off);
        parts.push(part);
        names.len() - 1
    };
    let c = Side::Center;
    let root = s
        .floor_root
        .map(|n| add(n.to_string(), None, Vec3::ZERO, (Part::Helper, c)));
    let pelvis = add(
        (s.naming)(Part::Pelvis, "", 0),
        root,
        if root.is_some() {
            Vec3::new(0.0, 0.95, 0.0)
        } else {
            Vec3::ZERO
        },
        (Part::Pelvis, c),
    );
    let mut legs = Vec::new();
    for (tag, side, x) in [("L", Side::Left, 1.0f32), ("R", Side::Right, -1.0)] {
        let thigh = add(
            (s.naming)(Part::Thigh, tag, 0),
            Some(pelvis),
            Vec3::new(0.09 * x, -0.06, 0.0),
            (Part::Thigh, side),
        );
        let shin = add(
            (s.naming)(Part::Shin, tag, 0),
            Some(thigh),
            Vec3::new(0.0, -0.43, 0.0),
            (Part::Shin, side),
        );
        let foot = add(
            (s.naming)(Part::Foot, tag, 0),
            Some(shin),
            Vec3::new(0.0, -0.42, 0.0),
            (Part::Foot, side),
        );
        if s.toes {
            let toe = add(
                (s.naming)(Part::Toe, tag, 0),
                Some(foot),
                Vec3::new(0.0, -0.07, 0.13),
                (Part::Toe, side),
            );
            end_sites.push((toe, Vec3::new(0.0, 0.0, 0.06)));
        } else {
            end_sites.push((foot, Vec3::new(0.0, -0.07, 0.17)));
        }
        if s.twist {
            add(
                (s.naming)(Part::Helper, &format!("thigh_twist_{tag}"), 0),
                Some(thigh),
                Vec3::new(0.0, -0.2, 0.0),
                (Part::Helper, side),
            );
        }
        legs.push(foot);
    }
    let mut top = pelvis;
    for i in 0..s.spine {
        top = add(
            (s.naming)(Part::Spine, "", i),
            Some(top),
            Vec3::new(0.0, 0.45 / s.spine as f32, 0.0),
            (Part::Spine, c),
        );
    }
    let neck = add(
        (s.naming)(Part::Neck, "", 0),
        Some(top),
        Vec3::new(0.0, 0.12, 0.0),
        (Part::Neck, c),
    );
    let head = add(
        (s.naming)(Part::Head, "", 0),
        Some(neck),
        Vec3::new(0.0, 0.1, 0.02),
        (Part::Head, c),
    );
    end_sites.push((head, Vec3::new(0.0, 0.16, 0.0)));
    let drop = s.arm_drop_deg.to_radians();
    for (tag, side, x) in [("L", Side::Left, 1.0f32), ("R", Side::Right, -1.0)] {
        let dir = Vec3::new(x * drop.cos(), -drop.sin(), 0.0);
        let mut parent = top;
        if s.clavicles {
            parent = add(
                (s.naming)(Part::Clavicle, tag, 0),
                Some(top),
                Vec3::new(0.03 * x, -0.02, 0.0),
                (Part::Clavicle, side),
            );
        }
        let upper = add(
            (s.naming)(Part::UpperArm, tag, 0),
            Some(parent),
            Vec3::new(0.16 * x, -0.02, 0.0),
            (Part::UpperArm, side),
        );
        let fore = add(
            (s.naming)(Part::Forearm, tag, 0),
            Some(upper),
            dir * 0.28,
            (Part::Forearm, side),
        );
        let hand = add(
            (s.naming)(Part::Hand, tag, 0),
            Some(fore),
            dir * 0.26,
            (Part::Hand, side),
        );
        if s.twist {
            add(
                (s.naming)(Part::Helper, &format!("upperarm_twist_{tag}"), 0),
                Some(upper),
                dir * 0.14,
                (Part::Helper, side),
            );
            add(
                (s.naming)(Part::Helper, &format!("lowerarm_twist_{tag}"), 0),
                Some(fore),
                dir * 0.13,
                (Part::Helper, side),
            );
        }
        for f in 0..s.fingers {
            let spread = (f as f32 - 1.5) * 0.02;
            let mut p = hand;
            for k in 0..s.finger_joints {
                let off = if k == 0 {
                    dir * 0.08 + Vec3::new(0.0, 0.0, spread)
                } else {
                    dir * 0.03
                };
                p = add(
                    (s.naming)(Part::Finger, tag, f * 10 + k),
                    Some(p),
                    off,
                    (Part::Finger, side),
                );
            }
            if s.finger_joints > 0 {
                end_sites.push((p, dir * 0.02));
            }
        }
        if s.fingers == 0 {
            end_sites.push((hand, dir * 0.1));
        }
    }
    if s.ik
        && let Some(root) = root
    {
        // Unreal's IK targets: children of the floor root, placed where the feet and hands are.
        let feet_root = add(
            "ik_foot_root".into(),
            Some(root),
            Vec3::ZERO,
            (Part::Helper, c),
        );
        for (tag, side, x) in [("l", Side::Left, 1.0f32), ("r", Side::Right, -1.0)] {
            let i = add(
                format!("ik_foot_{tag}"),
                Some(feet_root),
                Vec3::new(0.09 * x, 0.07, 0.0),
                (Part::Helper, side),
            );
            end_sites.push((i, Vec3::new(0.0, 0.0, 0.05)));
        }
        let hands_root = add(
            "ik_hand_root".into(),
            Some(root),
            Vec3::ZERO,
            (Part::Helper, c),
        );
        let gun = add(
            "ik_hand_gun".into(),
            Some(hands_root),
            Vec3::new(-0.7, 1.35, 0.0),
            (Part::Helper, c),
        );
        for (tag, side, x) in [("l", Side::Left, 1.0f32), ("r", Side::Right, -1.0)] {
            let i = add(
                format!("ik_hand_{tag}"),
                Some(gun),
                Vec3::new(0.7 + 0.7 * x, 0.0, 0.0),
                (Part::Helper, side),
            );
            end_sites.push((i, Vec3::new(0.0, 0.0, 0.05)));
        }
        let _ = legs;
    }
    let n = names.len();
    let mut channels = vec![vec![Channel::Zrotation, Channel::Xrotation, Channel::Yrotation]; n];
    channels[0].splice(
        0..0,
        [Channel::Xposition, Channel::Yposition, Channel::Zposition],
    );
    Rig {
        skel: Skeleton {
            names,
            parents,
            offsets,
            end_sites,
            channels,
            reference: None,
        },
        parts,
    }
}

fn mixamo(p: Part, side: &str, i: usize) -> String {
    let s = if side == "L" { "Left" } else { "Right" };
    let fingers = ["Thumb", "Index", "Middle", "Ring", "Pinky"];
    let n = match p {
        Part::Pelvis => "Hips".into(),
        Part::Spine => {
            if i == 0 {
                "Spine".into()
            } else {
                format!("Spine{i}")
            }
        }
        Part::Neck => "Neck".into(),
        Part::Head => "Head".into(),
        Part::Clavicle => format!("{s}Shoulder"),
        Part::UpperArm => format!("{s}Arm"),
        Part::Forearm => format!("{s}ForeArm"),
        Part::Hand => format!("{s}Hand"),
        Part::Finger => format!("{s}Hand{}{}", fingers[i / 10], i % 10 + 1),
        Part::Thigh => format!("{s}UpLeg"),
        Part::Shin => format!("{s}Leg"),
        Part::Foot => format!("{s}Foot"),
        Part::Toe => format!("{s}ToeBase"),
        Part::Helper => side.to_string(),
    };
    format!("mixamorig:{n}")
}

fn unreal(p: Part, side: &str, i: usize) -> String {
    let s = side.to_lowercase();
    let fingers = ["thumb", "index", "middle", "ring", "pinky"];
    match p {
        Part::Pelvis => "pelvis".into(),
        Part::Spine => format!("spine_0{}", i + 1),
        Part::Neck => "neck_01".into(),
        Part::Head => "head".into(),
        Part::Clavicle => format!("clavicle_{s}"),
        Part::UpperArm => format!("upperarm_{s}"),
        Part::Forearm => format!("lowerarm_{s}"),
        Part::Hand => format!("hand_{s}"),
        Part::Finger => format!("{}_0{}_{s}", fingers[i / 10], i % 10 + 1),
        Part::Thigh => format!("thigh_{s}"),
        Part::Shin => format!("calf_{s}"),
        Part::Foot => format!("foot_{s}"),
        Part::Toe => format!("ball_{s}"),
        // "thigh_twist_L" -> "thigh_twist_01_l"
        Part::Helper => {
            let (base, tag) = side.rsplit_once('_').unwrap_or((side, ""));
            format!("{base}_01_{}", tag.to_lowercase())
        }
    }
}

fn smpl(p: Part, side: &str, i: usize) -> String {
    match p {
        Part::Pelvis => "Pelvis".into(),
        Part::Spine => format!("Spine{}", i + 1),
        Part::Neck => "Neck".into(),
        Part::Head => "Head".into(),
        Part::Clavicle => format!("{side}_Collar"),
        Part::UpperArm => format!("{side}_Shoulder"),
        Part::Forearm => format!("{side}_Elbow"),
        Part::Hand => format!("{side}_Wrist"),
        Part::Finger => format!("{side}_Hand"),
        Part::Thigh => format!("{side}_Hip"),
        Part::Shin => format!("{side}_Knee"),
        Part::Foot => format!("{side}_Ankle"),
        Part::Toe => format!("{side}_Foot"),
        Part::Helper => format!("{side}_helper"),
    }
}

fn game(p: Part, side: &str, i: usize) -> String {
    match p {
        Part::Pelvis => "Hips".into(),
        Part::Spine => ["Spine", "Chest", "UpperChest"][i].into(),
        Part::Neck => "Neck".into(),
        Part::Head => "Head".into(),
        Part::Clavicle => format!("Shoulder_{side}"),
        Part::UpperArm => format!("UpperArm_{side}"),
        Part::Forearm => format!("LowerArm_{side}"),
        Part::Hand => format!("Hand_{side}"),
        Part::Finger => format!("Finger{i}_{side}"),
        Part::Thigh => format!("UpperLeg_{side}"),
        Part::Shin => format!("LowerLeg_{side}"),
        Part::Foot => format!("Foot_{side}"),
        Part::Toe => format!("Toes_{side}"),
        Part::Helper => format!("Helper_{side}"),
    }
}

fn blender(p: Part, side: &str, i: usize) -> String {
    match p {
        // Rigify numbers the whole trunk: spine, spine.001, …, the neck and head included.
        Part::Pelvis => "spine".into(),
        Part::Spine => format!("spine.00{}", i + 1),
        Part::Neck => "spine.004".into(),
        Part::Head => "spine.005".into(),
        Part::Clavicle => format!("shoulder.{side}"),
        Part::UpperArm => format!("upper_arm.{side}"),
        Part::Forearm => format!("forearm.{side}"),
        Part::Hand => format!("hand.{side}"),
        Part::Finger => format!("f_{i:02}.{side}"),
        Part::Thigh => format!("thigh.{side}"),
        Part::Shin => format!("shin.{side}"),
        Part::Foot => format!("foot.{side}"),
        Part::Toe => format!("toe.{side}"),
        Part::Helper => format!("helper.{side}"),
    }
}

fn styles() -> Vec<Style> {
    let base = |name, naming| Style {
        name,
        floor_root: None,
        spine: 3,
        clavicles: true,
        finger_joints: 0,
        fingers: 0,
        toes: true,
        twist: false,
        ik: false,
        arm_drop_deg: 0.0,
        naming,
    };
    vec![
        Style {
            finger_joints: 4,
            fingers: 5,
            ..base("Mixamo, T-pose, fingers", mixamo)
        },
        Style {
            floor_root: Some("root"),
            finger_joints: 3,
            fingers: 5,
            twist: true,
            ik: true,
            arm_drop_deg: 45.0,
            ..base("Unreal mannequin, A-pose, twist and IK bones", unreal)
        },
        Style {
            finger_joints: 1,
            fingers: 1,
            ..base("SMPL", smpl)
        },
        Style {
            spine: 2,
            toes: false,
            arm_drop_deg: 30.0,
            ..base("game rig _L/_R, no toes", game)
        },
        Style {
            clavicles: true,
            ..base("Blender .L/.R, numbered trunk", blender)
        },
        Style {
            clavicles: false,
            spine: 1,
            arm_drop_deg: 80.0,
            ..base("no clavicles, arms down", game)
        },
    ]
}

/// Joints whose solved role is not what the rig says, as "name: got (role, side), want part/side".
fn mismatches(rig: &Rig, skel: &Skeleton) -> Vec<String> {
    let map = roles::solve(skel);
    rig.parts
        .iter()
        .zip(&map.roles)
        .enumerate()
        .filter(|(_, ((part, side), (role, got)))| {
            let side_ok = *part == Part::Helper || got == side;
            !(part.accepts(*role) && side_ok)
        })
        .map(|(j, ((part, side), got))| {
            format!("{}: got {got:?}, want {part:?}/{side:?}", rig.skel.names[j])
        })
        .collect()
}

#[test]
fn studio_rigs_map_by_structure_with_any_names() {
    let mut failures = Vec::new();
    for style in styles() {
        let rig = build(&style);
        let named = mismatches(&rig, &rig.skel);
        let mut bare = rig.skel.clone();
        bare.names = (0..bare.len()).map(|j| format!("j{j}")).collect();
        let unnamed = mismatches(&rig, &bare);
        eprintln!(
            "{:48} {:3} joints: named {} wrong, j0…jN {} wrong",
            style.name,
            rig.skel.len(),
            named.len(),
            unnamed.len()
        );
        for (how, m) in [("named", &named), ("j0…jN", &unnamed)] {
            for x in m.iter() {
                failures.push(format!("{} ({how}): {x}", style.name));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn studio_rigs_carry_a_captured_walk_there_and_back() {
    // A CMU walk onto each rig (as a session's reply goes out) and back onto CMU (as the next
    // streamed pose comes in): the paired joints come back where they were.
    let m = common::manifest();
    let walk = common::load(&m, "cmu/walk/07_01.bvh");
    let kind = walk.skeleton.clone();
    for style in styles() {
        let rig = std::sync::Arc::new(build(&style).skel);
        let r = Retarget::new(rig.clone(), kind.clone());
        // The CMU kind has clavicles and hip joints; a rig without clavicles leaves them out.
        assert!(
            r.coverage >= 0.75,
            "{}: coverage {}",
            style.name,
            r.coverage
        );
        let (rig_map, kind_map) = (roles::solve(&rig), roles::solve(&kind));
        let mut worst = 0.0f32;
        let mut worst_deg = 0.0f32;
        for f in (0..walk.frames()).step_by(20) {
            let (root, local) = (walk.root_translation[f], walk.frame_rotations(f));
            let (rr, rl) = r.to_source(root, local, None);
            let (br, bl) = r.to_target(rr, &rl);
            let (a, _) = kinematics::global_pose(&kind, root, local);
            let (b, _) = kinematics::global_pose(&kind, br, &bl);
            for j in 0..kind.len() {
                if matches!(
                    kind_map.roles[j].0,
                    Role::Pelvis | Role::Hand | Role::Foot | Role::Head
                ) {
                    worst = worst.max((a[j] - b[j]).length());
                }
            }
            // On the rig, whatever its rest pose, forearms and shins point where the capture's do.
            let (p, _) = kinematics::global_pose(&rig, rr, &rl);
            for (from, to) in [(Role::Forearm, Role::Hand), (Role::Shin, Role::Foot)] {
                for side in [Side::Left, Side::Right] {
                    let bone = |m: &roles::RoleMap, pos: &[Vec3]| {
                        let (i, j) = (m.find(from, side).unwrap(), m.find(to, side).unwrap());
                        (pos[j] - pos[i]).normalize()
                    };
                    let d = bone(&rig_map, &p).dot(bone(&kind_map, &a)).clamp(-1.0, 1.0);
                    worst_deg = worst_deg.max(d.acos().to_degrees());
                }
            }
        }
        eprintln!(
            "{:48} coverage {:.2}, back on CMU worst {:.2} cm, rig's bones off {:.1}°",
            style.name,
            r.coverage,
            worst * 100.0,
            worst_deg
        );
        // A rig lacking joints the kind has (clavicles) cannot carry their motion back.
        let limit = if r.coverage >= 0.9 { 0.005 } else { 0.05 };
        assert!(worst < limit, "{}: {worst} m", style.name);
        assert!(worst_deg < 3.0, "{}: bones {worst_deg}° off", style.name);
    }
}
