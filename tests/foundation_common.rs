//! Shared helpers of the foundation tests (included with `#[path]`, not a test of its own).
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use recoil::mocap::manifest::Manifest;
use recoil::mocap::{Clip, bvh};

/// The shared mocap folder; the tests need it.
pub fn mocap() -> PathBuf {
    recoil::mocap::data_dir().expect("shared mocap folder (set RECOIL_MOCAP_DIR)")
}

/// config/mocap-sample.toml with its root set to the mocap folder.
pub fn manifest() -> Manifest {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/mocap-sample.toml");
    let mut m = Manifest::load(&p).expect("manifest loads");
    m.root = Some(mocap());
    m
}

/// The capture families: every folder of the mocap folder that has a SOURCES.md, sorted.
pub fn families() -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(mocap())
        .unwrap()
        .filter_map(|e| {
            let p = e.unwrap().path();
            p.join("SOURCES.md")
                .is_file()
                .then(|| p.file_name().unwrap().to_string_lossy().into_owned())
        })
        .collect();
    v.sort();
    v
}

/// Every BVH file under the mocap folder, sorted, as paths relative to it.
pub fn all_bvh() -> Vec<PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "bvh") {
                out.push(p);
            }
        }
    }
    let root = mocap();
    let mut v = Vec::new();
    walk(&root, &mut v);
    let mut v: Vec<PathBuf> = v
        .into_iter()
        .map(|p| p.strip_prefix(&root).unwrap().to_path_buf())
        .collect();
    v.sort();
    v
}

/// Loads a manifest clip by its relative path, with its load options (metres).
pub fn load(m: &Manifest, rel: &str) -> Clip {
    let e = m
        .clips
        .iter()
        .find(|c| c.path == Path::new(rel))
        .unwrap_or_else(|| panic!("{rel} not in the manifest"));
    let mut c = bvh::read_file(m.resolve(e)).unwrap();
    c.apply(&m.load_options(e));
    c
}
