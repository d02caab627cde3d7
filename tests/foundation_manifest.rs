//! config/mocap-sample.toml against the files: every entry exists, every file has an entry,
//! the T-pose and frame-rate traps of SOURCES.md are handled, the scales agree with the estimate.

#[path = "foundation_common.rs"]
mod common;

use recoil::mocap::{bvh, clip::estimate_scale};

#[test]
fn manifest_covers_every_file() {
    let m = common::manifest();
    let files = common::all_bvh();
    assert_eq!(m.clips.len(), files.len());
    for f in &files {
        assert!(
            m.clips.iter().any(|c| &c.path == f),
            "{} has no entry",
            f.display()
        );
    }
}

#[test]
fn rest_pose_detection_agrees_with_sources_md_and_the_manifest() {
    // SOURCES.md: every CMU file but 16_01/16_02 starts with an added T-pose; LAFAN1 none.
    let m = common::manifest();
    for e in &m.clips {
        let clip = bvh::read_file(m.resolve(e)).unwrap();
        let name = e.path.to_string_lossy();
        let tpose = name.starts_with("cmu/") && !name.contains("16_0");
        assert_eq!(clip.starts_with_rest_pose(), tpose, "{name}");
        let skip = m.load_options(e).skip_frames;
        assert_eq!(skip >= 1, tpose, "{name}: skip_frames {skip}");
        let fps = m.load_options(e).fps;
        assert_eq!(
            fps == Some(120.0),
            name.contains("16_0"),
            "{name}: fps {fps:?}"
        );
    }
}

#[test]
fn loaded_clips_have_no_root_jumps_and_scales_match_the_estimate() {
    // After the manifest's options, no frame moves the root faster than a sprinter (12 m/s):
    // this is what caught CMU 07_12's second junk frame.
    let m = common::manifest();
    for e in &m.clips {
        let raw = bvh::read_file(m.resolve(e)).unwrap();
        let est = estimate_scale(&raw);
        let scale = e.scale.unwrap();
        assert!(
            (est.factor / scale - 1.0).abs() < 0.02,
            "{}: estimate {est:?} vs {scale}",
            e.path.display()
        );
        let mut c = raw;
        c.apply(&m.load_options(e));
        let worst = c
            .root_translation
            .windows(2)
            .map(|w| (w[1] - w[0]).length() / c.frame_time)
            .fold(0.0f32, f32::max);
        assert!(
            worst < 12.0,
            "{}: root moves at {worst} m/s",
            e.path.display()
        );
    }
}
