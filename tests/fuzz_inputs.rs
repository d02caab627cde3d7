//! Bounded fuzzing on stable Rust (proptest): arbitrary manifests, and arbitrary message
//! sequences — raw bytes decoded as `ClientMessage`s and structured messages with hostile values
//! — through a real server's `Session` stream. Nothing panics: every session ends with OK or a
//! status naming the client's mistake (never INTERNAL or UNKNOWN), and the server keeps
//! serving. (The BVH reader's byte-edit property lives in tests/foundation_load.rs.)

use std::sync::OnceLock;
use std::time::Duration;

use proptest::prelude::*;
use prost::Message as _;
use recoil::mocap::manifest::Manifest;
use recoil::server::client::{self, SessionClient};
use recoil::server::config::Config;
use recoil::server::proto as pb;
use recoil::server::proto::client_message::Msg as In;
use recoil::server::testing::{TestServer, small_index};
use tonic::Code;

const SAMPLE_MANIFEST: &str = include_str!("../config/mocap-sample.toml");

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]
    #[test]
    fn manifests_parse_or_fail_never_panic(cut in 0usize..4000, junk in ".{0,40}", at in 0usize..4000) {
        let mut s: String = SAMPLE_MANIFEST.chars().take(cut).collect();
        let at = s.char_indices().map(|(i, _)| i).nth(at % (s.chars().count() + 1)).unwrap_or(s.len());
        s.insert_str(at, &junk);
        let _ = Manifest::from_toml(&s);
    }
}

struct Fixture {
    rt: tokio::runtime::Runtime,
    server: TestServer,
    topology: String,
    clip_id: i64,
    joints: usize,
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .unwrap();
        let server = rt.block_on(async {
            let mut c = Config::default();
            c.limits.idle_timeout = 2.0;
            c.limits.max_message_bytes = 64 * 1024;
            TestServer::start(small_index().await.unwrap(), c)
                .await
                .unwrap()
        });
        let index = server.index.load();
        let (topology, clip_id, joints) = (
            index.clips[0].topology.clone(),
            index.clips[0].id,
            index.clips[0].clip.skeleton.len(),
        );
        Fixture {
            rt,
            server,
            topology,
            clip_id,
            joints,
        }
    })
}

fn float() -> impl Strategy<Value = f32> {
    prop_oneof![
        -1e3f32..1e3,
        Just(f32::NAN),
        Just(f32::INFINITY),
        Just(0.0),
        Just(1e30),
    ]
}

/// Mostly a plausible value, sometimes a hostile one.
fn mostly(range: std::ops::Range<f32>) -> impl Strategy<Value = f32> {
    prop_oneof![4 => range, 1 => float()]
}

/// A unit quaternion (a valid joint rotation).
fn unit_quat() -> impl Strategy<Value = pb::Quat> {
    (-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0, 0.1f32..1.0).prop_map(|(x, y, z, w)| {
        let n = (x * x + y * y + z * z + w * w).sqrt();
        pb::Quat {
            x: x / n,
            y: y / n,
            z: z / n,
            w: w / n,
        }
    })
}

fn quat() -> impl Strategy<Value = pb::Quat> {
    (float(), float(), float(), float()).prop_map(|(x, y, z, w)| pb::Quat { x, y, z, w })
}

/// One structured client message with values from sensible to hostile.
fn message(f: &'static Fixture) -> impl Strategy<Value = pb::ClientMessage> {
    // Reply encodings: unset, both kinds, and a value the enum does not have.
    let encoding = prop_oneof![Just(0), Just(1), Just(2), Just(7)];
    let open = (any::<bool>(), float(), float(), encoding).prop_map(
        move |(named, mass, height, pose_encoding)| {
            In::Open(pb::Open {
                topology: if named {
                    f.topology.clone()
                } else {
                    "nope".into()
                },
                mass,
                height,
                pacing: pb::Pacing::AsFastAsPossible as i32,
                skeleton: None,
                pose_encoding,
            })
        },
    );
    let rotations = prop_oneof![
        4 => prop::collection::vec(unit_quat(), f.joints),
        1 => prop::collection::vec(quat(), 0..f.joints + 3),
    ];
    // The rotations as Quat messages, packed, or both (refused).
    let form = prop_oneof![Just((true, false)), Just((false, true)), Just((true, true))];
    let pose = (rotations, mostly(0.8..1.1), -1.0f64..100.0, form).prop_map(
        |(rotations, y, time, (messages, packed))| {
            let xyzw = rotations
                .iter()
                .flat_map(|q| [q.x, q.y, q.z, q.w])
                .collect();
            In::Pose(pb::Pose {
                time,
                root: Some(pb::Vec3 { x: 0.0, y, z: 0.0 }),
                rotations: if messages { rotations } else { Vec::new() },
                rotation_xyzw: if packed { xyzw } else { Vec::new() },
            })
        },
    );
    // Reply rates: the clip's own (0), valid ones, and out of range.
    let rate = prop_oneof![Just(0.0f64), 5.0f64..200.0];
    let playhead =
        (any::<bool>(), -1.0f64..10.0, rate).prop_map(move |(ours, time, frame_rate)| {
            In::Playhead(pb::Playhead {
                clip_id: if ours { f.clip_id } else { 9_999 },
                time,
                frame_rate,
            })
        });
    let perturb = (
        any::<u64>(),
        0i32..6,
        mostly(-300.0..300.0),
        mostly(-300.0..300.0),
        mostly(0.05..0.3),
        0i32..3,
    )
        .prop_map(|(event_id, e, fx, fz, duration, frame)| {
            In::Perturb(pb::Perturb {
                event_id,
                target: Some(pb::perturb::Target::Exertion(e)),
                force: Some(pb::Vec3 {
                    x: fx,
                    y: 0.0,
                    z: fz,
                }),
                frame,
                duration,
                intended_path: Vec::new(),
            })
        });
    prop_oneof![1 => open, 2 => pose, 1 => playhead, 2 => perturb]
        .prop_map(|m| pb::ClientMessage { msg: Some(m) })
}

/// Sends `msgs` on one session, half-closes, and returns how it ended (bounded in time).
fn run_session(f: &'static Fixture, msgs: Vec<pb::ClientMessage>) -> Result<(), tonic::Status> {
    f.rt.block_on(async {
        let mut c = client::connect(&f.server.url()).await.unwrap();
        let s = SessionClient::start(&mut c).await?;
        for m in msgs {
            if !s.send_raw(m).await {
                break;
            }
        }
        let mut rx = s.close();
        tokio::time::timeout(Duration::from_secs(20), async {
            loop {
                match rx.message().await {
                    Ok(Some(_)) => continue,
                    Ok(None) => return Ok(()),
                    Err(st) => return Err(st),
                }
            }
        })
        .await
        .expect("the session ended within 20 s")
    })
}

fn assert_clean_end(r: Result<(), tonic::Status>) -> Result<(), TestCaseError> {
    if let Err(st) = r {
        prop_assert!(
            !matches!(st.code(), Code::Internal | Code::Unknown),
            "a session ended with {st:?}"
        );
    }
    Ok(())
}

fn still_serving(f: &'static Fixture) {
    f.rt.block_on(async {
        let mut c = client::connect(&f.server.url()).await.unwrap();
        c.list_skeleton_kinds(pb::ListSkeletonKindsRequest::default())
            .await
            .expect("the server still serves");
    });
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, failure_persistence: None, ..ProptestConfig::default() })]
    #[test]
    fn structured_message_sequences_end_cleanly(valid_open in any::<bool>(), seq in prop::collection::vec(message(fixture()), 1..12)) {
        let f = fixture();
        // Half the sequences start with a valid open, so they reach the session's later states.
        let mut msgs = Vec::new();
        if valid_open {
            msgs.push(pb::ClientMessage { msg: Some(In::Open(pb::Open {
                topology: f.topology.clone(),
                mass: 70.0,
                height: 1.75,
                pacing: pb::Pacing::AsFastAsPossible as i32,
                ..Default::default()
            })) });
        }
        msgs.extend(seq);
        assert_clean_end(run_session(f, msgs))?;
        still_serving(f);
    }

    #[test]
    fn raw_bytes_as_messages_end_cleanly(blobs in prop::collection::vec(prop::collection::vec(any::<u8>(), 0..64), 1..8)) {
        let f = fixture();
        let mut msgs = vec![pb::ClientMessage { msg: Some(In::Open(pb::Open {
            topology: f.topology.clone(),
            mass: 70.0,
            height: 1.75,
            pacing: pb::Pacing::AsFastAsPossible as i32,
            ..Default::default()
        })) }];
        msgs.extend(blobs.iter().filter_map(|b| pb::ClientMessage::decode(b.as_slice()).ok()));
        assert_clean_end(run_session(f, msgs))?;
        still_serving(f);
    }
}
