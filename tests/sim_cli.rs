//! `recoil simulate-pushes` end to end on a few pushes: BVH windows that read back, one manifest
//! whose labels match the files, side-by-side captures and plots.

use std::process::Command;

use recoil::mocap::bvh;
use recoil::mocap::manifest::Manifest;

#[test]
fn writes_windows_and_one_manifest() {
    let data = recoil::mocap::data_dir().expect("shared mocap data");
    let out = tempfile::tempdir().unwrap();
    let status = Command::new(env!("CARGO_BIN_EXE_recoil"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["simulate-pushes", "--input"])
        .arg(&data)
        .arg("--out")
        .arg(out.path())
        .args(["--preset", "sample", "--seed", "3", "--limit", "4"])
        .args(["--side-by-side", "--plot", "--physical"])
        .status()
        .unwrap();
    assert!(status.success());
    let m = Manifest::load(&out.path().join("manifest.toml")).unwrap();
    assert_eq!(m.clips.len(), 4);
    for entry in &m.clips {
        let label = &entry.perturbations[0];
        let mut clip = bvh::read_file(m.resolve(entry)).unwrap();
        clip.apply(&m.load_options(entry));
        // History before the push and at least 1.5 s after it.
        assert!(label.frame > 0);
        assert!((clip.frames() - label.frame) as f32 * clip.frame_time >= 1.5);
        assert!(entry.source.is_some() && entry.motion.is_some());
        // Every pushed window is labelled with what the push did, and the label reads back.
        assert!(
            entry.outcome.is_some(),
            "{}: no outcome",
            entry.path.display()
        );
        let f = glam::Vec3::from(label.force);
        assert!((f.length() * label.duration - label.impulse).abs() < 1e-3 * label.impulse);
        assert_eq!(recoil::labels::Direction::of_force(f), label.direction);
        let capture = m.resolve(entry).with_file_name(format!(
            "{}_capture.bvh",
            entry.path.file_stem().unwrap().to_string_lossy()
        ));
        assert!(capture.exists(), "{}", capture.display());
    }
    assert!(out.path().join("detector.md").exists());
    // The plots carry their text: a title across the top strip, labels beside the axes.
    let pngs: Vec<_> = walk(out.path())
        .into_iter()
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    assert!(!pngs.is_empty(), "no plot written");
    for png in &pngs {
        let img = image::open(png).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (900, 1100), "{}", png.display());
        let dark = |x0: u32, x1: u32, y0: u32, y1: u32| {
            (y0..y1)
                .flat_map(|y| (x0..x1).map(move |x| (x, y)))
                .filter(|&(x, y)| img.get_pixel(x, y).0.iter().all(|&c| c < 100))
                .count()
        };
        // The title (the figure has no line or marker up there).
        assert!(dark(0, 900, 0, 24) > 300, "{}: no title", png.display());
        // The top panel's y axis: its unit and tick values, left of the axis line (x = 68).
        assert!(
            dark(0, 60, 40, 270) > 50,
            "{}: no axis labels",
            png.display()
        );
    }
    // The outcome summary counts every window once.
    let summary = std::fs::read_to_string(out.path().join("outcomes.md")).unwrap();
    let counted: usize = summary
        .lines()
        .filter(|l| l.starts_with("| strength "))
        .map(|l| {
            l.split('|')
                .nth(2)
                .unwrap()
                .trim()
                .parse::<usize>()
                .unwrap()
        })
        .sum();
    assert_eq!(counted, 4, "{summary}");
    // The manifest's outcomes survive a write and a read.
    let text = std::fs::read_to_string(out.path().join("manifest.toml")).unwrap();
    assert!(text.contains("outcome = "), "no outcome in the manifest");
    let again = Manifest::from_toml(&Manifest::from_toml(&text).unwrap().to_toml()).unwrap();
    let outcomes = |m: &Manifest| m.clips.iter().map(|c| c.outcome).collect::<Vec<_>>();
    assert_eq!(outcomes(&again), outcomes(&m));
}

#[test]
fn a_missing_manifest_is_named_once_with_its_reason() {
    let out = tempfile::tempdir().unwrap();
    let missing = out.path().join("no-such-manifest.toml");
    let run = Command::new(env!("CARGO_BIN_EXE_recoil"))
        .args(["simulate-pushes", "--input"])
        .arg(out.path())
        .arg("--out")
        .arg(out.path().join("out"))
        .arg("--manifest")
        .arg(&missing)
        .output()
        .unwrap();
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    let line = err
        .lines()
        .find(|l| l.starts_with("error: "))
        .expect("an error line");
    assert!(line.contains(&*missing.to_string_lossy()), "{err}");
    // The reason once (the message already ends with its source; the chain adds nothing).
    let reason = std::io::Error::from(std::io::ErrorKind::NotFound).to_string();
    assert_eq!(
        line.matches("No such file or directory").count(),
        1,
        "{err} ({reason})"
    );
    assert!(!out.path().join("out").join("manifest.toml").exists());
}

/// Every file under `dir`.
fn walk(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}
