//! Every shared capture loads and matches SOURCES.md; every file round-trips through the
//! writer; random byte edits never make the reader panic.

#[path = "foundation_common.rs"]
mod common;

use std::collections::BTreeMap;

use proptest::prelude::*;
use recoil::mocap::{bvh, kinematics::quat_angle};

/// (joints, frames) per file (path relative to the mocap folder), from the SOURCES.md tables:
/// the columns headed `frames (duration)` and `skeleton` (`43 joints / 132 ch`).
fn sources_tables() -> BTreeMap<String, (usize, usize)> {
    let mut out = BTreeMap::new();
    for folder in common::families() {
        let text =
            std::fs::read_to_string(common::mocap().join(&folder).join("SOURCES.md")).unwrap();
        let mut cols: Option<(usize, usize)> = None;
        for line in text.lines().filter(|l| l.starts_with('|')) {
            let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
            if cells.first() == Some(&"file") {
                let find = |h: &str| cells.iter().position(|c| c.starts_with(h)).unwrap();
                cols = Some((find("frames"), find("skeleton")));
                continue;
            }
            let (Some((fc, sc)), Some(file)) = (cols, cells.first()) else {
                continue;
            };
            let Some(file) = file.strip_prefix('`').and_then(|f| f.strip_suffix('`')) else {
                continue;
            };
            let num = |s: &str| {
                s.split_whitespace()
                    .next()
                    .unwrap()
                    .replace(',', "")
                    .parse::<usize>()
            };
            let (Ok(frames), Ok(joints)) = (num(cells[fc]), num(cells[sc])) else {
                continue;
            };
            out.insert(format!("{folder}/{file}"), (joints, frames));
        }
    }
    out
}

#[test]
fn every_file_loads_and_matches_sources_md() {
    let table = sources_tables();
    let files = common::all_bvh();
    assert!(files.len() >= 50, "only {} BVH files found", files.len());
    for rel in &files {
        let key = rel.to_string_lossy().to_string();
        let clip = bvh::read_file(common::mocap().join(rel)).unwrap_or_else(|e| panic!("{e}"));
        let &(joints, frames) = table
            .get(&key)
            .unwrap_or_else(|| panic!("{key} is not listed in SOURCES.md"));
        assert_eq!(clip.joints(), joints, "{key}: joints");
        assert_eq!(clip.frames(), frames, "{key}: frames");
    }
    eprintln!(
        "{} files load; joint and frame counts match SOURCES.md",
        files.len()
    );
}

#[test]
fn every_file_round_trips_through_the_writer() {
    for rel in common::all_bvh() {
        let a = bvh::read_file(common::mocap().join(&rel)).unwrap();
        let b = bvh::parse_str(&bvh::to_string(&a, 1.0)).unwrap();
        let name = rel.display();
        assert_eq!(a.skeleton.names, b.skeleton.names, "{name}");
        assert_eq!(a.skeleton.parents, b.skeleton.parents, "{name}");
        assert_eq!(a.skeleton.channels, b.skeleton.channels, "{name}");
        assert!((a.frame_time - b.frame_time).abs() < 1e-7, "{name}");
        for (x, y) in a.skeleton.offsets.iter().zip(&b.skeleton.offsets) {
            assert!((*x - *y).length() < 1e-4, "{name}: offset {x} vs {y}");
        }
        for (x, y) in a.root_translation.iter().zip(&b.root_translation) {
            assert!(
                (*x - *y).abs().max_element() < 1e-4 * x.abs().max_element().max(1.0),
                "{name}: root {x} vs {y}"
            );
        }
        let worst = a
            .rotations
            .iter()
            .zip(&b.rotations)
            .map(|(p, q)| quat_angle(*p, *q))
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-4, "{name}: rotations differ by {worst} rad");
    }
}

/// A small real file (LAFAN1, 111 frames, CRLF-free) for the byte-edit property test.
fn sample_bytes() -> &'static [u8] {
    static BYTES: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    BYTES.get_or_init(|| {
        std::fs::read(common::mocap().join("lafan1/segments/multipleActions1_subject1_run.bvh"))
            .unwrap()
    })
}

#[derive(Debug, Clone)]
enum Edit {
    Flip(usize, u8),
    Insert(usize, u8),
    Delete(usize),
    Truncate(usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    // Edits cluster in the header (first 3 kB), where the grammar is, and spread over the rest.
    let pos = prop_oneof![0usize..3000, 0usize..200_000];
    prop_oneof![
        (pos.clone(), any::<u8>()).prop_map(|(p, b)| Edit::Flip(p, b)),
        (pos.clone(), any::<u8>()).prop_map(|(p, b)| Edit::Insert(p, b)),
        pos.clone().prop_map(Edit::Delete),
        pos.prop_map(Edit::Truncate),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, failure_persistence: None, ..ProptestConfig::default() })]
    #[test]
    fn byte_edits_give_a_clip_or_an_error_never_a_panic(edits in prop::collection::vec(edit(), 1..6)) {
        let mut b = sample_bytes().to_vec();
        for e in edits {
            let n = b.len().max(1);
            match e {
                Edit::Flip(p, x) => { let i = p % n; if i < b.len() { b[i] = x; } }
                Edit::Insert(p, x) => b.insert(p % (b.len() + 1), x),
                Edit::Delete(p) => { if !b.is_empty() { b.remove(p % n); } }
                Edit::Truncate(p) => b.truncate(p % n),
            }
        }
        match bvh::parse(&b) {
            Ok(c) => prop_assert!(c.frames() > 0),
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }
}
