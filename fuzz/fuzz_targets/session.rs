//! The session state machine on arbitrary message sequences: the input is a run of
//! length-delimited `ClientMessage`s (protobuf, as they arrive on the wire), decoded and applied
//! the way `src/server/session.rs` applies them — `open` first (body, kind), then poses and
//! playheads through `convert` into the engine's `Session`, perturbations checked and answered
//! by the engine over a small index of real clips (CMU 02_01/03/04 from RECOIL_MOCAP_DIR).
//! In-process, no server: every message is either applied or refused with a status naming
//! the client's mistake; nothing panics, and a status is never INTERNAL or UNKNOWN.
//!
//! The harness's one convenience: an `open.topology` of "@" names the index's skeleton kind
//! (a 64-hex-digit hash the fuzzer would never guess), and a playhead's clip id N is taken
//! modulo 8 so ids of real clips come up. `RECOIL_FUZZ_SEEDS=DIR` writes seed inputs made
//! from the real clips into DIR on the first run.
#![no_main]

use std::sync::{Arc, OnceLock};

use libfuzzer_sys::fuzz_target;
use prost::Message as _;
use recoil::engine::Engine;
use recoil::engine::index::{Index, IndexHandle};
use recoil::server::convert;
use recoil::server::proto as pb;
use recoil::server::proto::client_message::Msg as In;
use tonic::{Code, Status};

/// Most messages applied per input, and most pushes answered (a push costs ~1 ms).
const MAX_MESSAGES: usize = 256;
const MAX_REACTIONS: usize = 2;

struct World {
    engine: Engine,
    resolver: recoil::server::skeletons::Resolver,
    topology: String,
    clip_ids: Vec<i64>,
}

fn world() -> &'static World {
    static W: OnceLock<World> = OnceLock::new();
    W.get_or_init(|| {
        let index: Index = recoil::server::testing::small_index_no_db()
            .expect("the small index (set RECOIL_MOCAP_DIR)");
        let topology = index.clips[0].topology.clone();
        let clip_ids = index.clips.iter().map(|c| c.id).collect();
        let w = World {
            engine: Engine::new(Arc::new(IndexHandle::new(index)), Default::default()),
            resolver: Default::default(),
            topology,
            clip_ids,
        };
        if let Some(dir) = std::env::var_os("RECOIL_FUZZ_SEEDS") {
            write_seeds(&w, std::path::Path::new(&dir));
        }
        w
    })
}

/// The state a session is in.
enum State {
    Unopened,
    Open {
        session: recoil::engine::session::Session,
        joints: usize,
        last_time: Option<f64>,
        has_motion: bool,
        reactions: usize,
    },
}

fn apply(w: &World, st: &mut State, m: pb::ClientMessage) -> Result<(), Status> {
    let index = w.engine.index.load();
    match (st, m.msg) {
        (_, None) => Err(Status::invalid_argument("empty client message")),
        (st @ State::Unopened, Some(In::Open(mut o))) => {
            if o.topology == "@" {
                o.topology = w.topology.clone();
            }
            let (mass, height) = convert::body(&o)?;
            if let Some(s) = &o.skeleton {
                // A client skeleton of its own: checked and mapped onto the database's kinds
                // (what `open` does); the session then goes on with the named kind.
                w.resolver.resolve(s, &index)?;
            }
            let session = w
                .engine
                .session(&o.topology, mass, height)
                .map_err(convert::engine_status)?;
            let joints = session.skeleton.len();
            *st = State::Open {
                session,
                joints,
                last_time: None,
                has_motion: false,
                reactions: 0,
            };
            Ok(())
        }
        (State::Unopened, Some(_)) => {
            Err(Status::invalid_argument("the first message must be open"))
        }
        (State::Open { .. }, Some(In::Open(_))) => Err(Status::invalid_argument("open sent twice")),
        (
            State::Open {
                session,
                joints,
                last_time,
                has_motion,
                ..
            },
            Some(In::Pose(p)),
        ) => {
            let pose = convert::pose(&p, *joints, *last_time)?;
            *last_time = Some(pose.time);
            *has_motion = true;
            session.push_pose(pose).map_err(convert::engine_status)
        }
        (
            State::Open {
                session,
                has_motion,
                ..
            },
            Some(In::Playhead(p)),
        ) => {
            let id = w.clip_ids[(p.clip_id.rem_euclid(8) as usize) % w.clip_ids.len().max(1)];
            let id = if p.clip_id < 8 { id } else { p.clip_id };
            let Some(pos) = index.clips.iter().position(|c| c.id == id) else {
                return Err(Status::invalid_argument("playhead.clip_id is not a clip"));
            };
            let d = index.clips[pos].clip.duration() as f64;
            if !(p.time.is_finite() && (0.0..=d).contains(&p.time)) {
                return Err(Status::invalid_argument("playhead.time outside the clip"));
            }
            *has_motion = true;
            session
                .set_playhead(pos, p.time as f32, index.clips.len())
                .map_err(convert::engine_status)
        }
        (
            State::Open {
                session,
                has_motion,
                reactions,
                ..
            },
            Some(In::Perturb(p)),
        ) => {
            let pert = convert::perturbation(&p, &session.skeleton)?;
            if !*has_motion {
                return Err(Status::invalid_argument(
                    "perturb sent before any pose or playhead",
                ));
            }
            recoil::engine::validate_perturbation(&pert, session.body.total_mass)
                .map_err(convert::engine_status)?;
            if *reactions >= MAX_REACTIONS {
                return Ok(());
            }
            *reactions += 1;
            let r = w
                .engine
                .react(session, &pert)
                .map_err(convert::engine_status)?;
            // What the server streams back: every frame finite.
            for f in &r.continuation {
                assert!(f.root.is_finite(), "a continuation root is not finite");
                assert!(
                    f.rotations.iter().all(|q| q.is_finite()),
                    "a rotation is not finite"
                );
            }
            Ok(())
        }
    }
}

fuzz_target!(|data: &[u8]| {
    let w = world();
    let mut buf = data;
    let mut st = State::Unopened;
    for _ in 0..MAX_MESSAGES {
        if buf.is_empty() {
            break;
        }
        let Ok(m) = pb::ClientMessage::decode_length_delimited(&mut buf) else {
            break;
        };
        if let Err(s) = apply(w, &mut st, m) {
            assert!(
                !matches!(s.code(), Code::Internal | Code::Unknown),
                "a message was refused with {s:?}"
            );
            break;
        }
    }
});

/// Seed inputs from the real clips: a session streaming a clip's poses and pushing it, one
/// playing a clip and pushing it, and one pushing before any pose.
fn write_seeds(w: &World, dir: &std::path::Path) {
    std::fs::create_dir_all(dir).expect("seed folder");
    let index = w.engine.index.load();
    let open = |height: f32| pb::ClientMessage {
        msg: Some(In::Open(pb::Open {
            topology: "@".into(),
            mass: 70.0,
            height,
            pacing: pb::Pacing::AsFastAsPossible as i32,
            skeleton: None,
        })),
    };
    let push = |id: u64, e: pb::Exertion, z: f32| pb::ClientMessage {
        msg: Some(In::Perturb(pb::Perturb {
            event_id: id,
            target: Some(pb::perturb::Target::Exertion(e as i32)),
            force: Some(pb::Vec3 { x: 0.0, y: 0.0, z }),
            frame: pb::ForceFrame::Heading as i32,
            duration: 0.1,
            intended_path: Vec::new(),
        })),
    };
    let mut seeds: Vec<(String, Vec<pb::ClientMessage>)> = Vec::new();
    for (n, rec) in index.clips.iter().enumerate() {
        let mut msgs = vec![open(1.75)];
        let dt = rec.clip.frame_time as f64;
        for f in (1..rec.clip.frames()).step_by(4).take(40) {
            msgs.push(pb::ClientMessage {
                msg: Some(In::Pose(convert::pb_clip_pose(&rec.clip, f, f as f64 * dt))),
            });
        }
        msgs.push(push(1, pb::Exertion::Back, 150.0));
        seeds.push((format!("poses-{n}"), msgs));
        seeds.push((
            format!("playhead-{n}"),
            vec![
                open(1.7),
                pb::ClientMessage {
                    msg: Some(In::Playhead(pb::Playhead {
                        clip_id: n as i64,
                        time: 1.0,
                        frame_rate: 0.0,
                    })),
                },
                push(2, pb::Exertion::LeftShoulder, -120.0),
            ],
        ));
    }
    seeds.push((
        "early-push".into(),
        vec![open(1.8), push(3, pb::Exertion::Waist, 90.0)],
    ));
    for (name, msgs) in seeds {
        let mut bytes = Vec::new();
        for m in msgs {
            m.encode_length_delimited(&mut bytes).expect("encoding");
        }
        std::fs::write(dir.join(name), bytes).expect("seed file");
    }
    eprintln!("seeds written to {}", dir.display());
}
