//! config/mocap-sample.toml against the files: every entry exists, every file has an entry,
//! the T-pose and frame-rate traps of SOURCES.md are handled, the scales agree with the estimate.

#[path = "foundation_common.rs"]
mod common;

use recoil::mocap::up::{UpAxis, detect_up, make_y_up};
use recoil::mocap::{bvh, clip::estimate_scale};

#[test]
fn manifest_covers_every_file() {
    // Every file has an entry; an entry may name a capture this copy of the folder lacks (a
    // partial copy still builds), but every family the manifest names is present.
    let m = common::manifest();
    let files = common::all_bvh();
    for f in &files {
        assert!(
            m.clips.iter().any(|c| &c.path == f),
            "{} has no entry",
            f.display()
        );
    }
    let families = common::families();
    for c in &m.clips {
        let family = c.path.iter().next().unwrap().to_string_lossy().to_string();
        assert!(
            families.contains(&family),
            "{}: no such family",
            c.path.display()
        );
    }
    let missing: Vec<_> = m
        .clips
        .iter()
        .filter(|c| !files.contains(&c.path))
        .collect();
    eprintln!(
        "{} entries, {} files; entries without a file here: {:?}",
        m.clips.len(),
        files.len(),
        missing
            .iter()
            .map(|c| c.path.display().to_string())
            .collect::<Vec<_>>()
    );
    assert!(
        missing.len() * 10 < m.clips.len(),
        "most entries must have their file"
    );
}

#[test]
fn rest_pose_detection_agrees_with_sources_md_and_the_manifest() {
    // SOURCES.md: every CMU file but 16_01/16_02 starts with an added T-pose; LAFAN1 none.
    let m = common::manifest();
    for e in m.clips.iter().filter(|e| m.resolve(e).is_file()) {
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
    for e in m.clips.iter().filter(|e| m.resolve(e).is_file()) {
        let mut raw = bvh::read_file(m.resolve(e)).unwrap();
        // The estimate reads a Y-up body; the manifest's up axis is applied first.
        make_y_up(&mut raw, e.up.unwrap_or_default());
        let est = estimate_scale(&raw);
        let scale = e.scale.unwrap();
        assert!(
            (est.factor / scale - 1.0).abs() < 0.02,
            "{}: estimate {est:?} vs {scale}",
            e.path.display()
        );
        let mut c = raw;
        let mut opts = m.load_options(e);
        opts.up = UpAxis::Y; // already turned
        c.apply(&opts);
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

#[test]
fn up_axis_detection_agrees_with_the_manifest() {
    // Only animdrawings is Z-up (its SOURCES.md); detection must find that from the rest pose
    // and the motion, and Y for every other file.
    let m = common::manifest();
    for e in m.clips.iter().filter(|e| m.resolve(e).is_file()) {
        let clip = bvh::read_file(m.resolve(e)).unwrap();
        let d = detect_up(&clip);
        let want = e.up.unwrap_or(UpAxis::Y);
        assert_eq!(d.up, want, "{}: {d:?}", e.path.display());
        assert!(d.confidence > 0.6, "{}: {d:?}", e.path.display());
    }
}
