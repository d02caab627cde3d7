//! The manifest reader on arbitrary bytes: TOML parsing, then (for text that parses) the whole
//! `Manifest::load` path with its checks, from a file as the CLI reads it. Never panics.
#![no_main]

use std::io::Write as _;
use std::path::PathBuf;
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use recoil::mocap::manifest::Manifest;

fn scratch() -> &'static PathBuf {
    static P: OnceLock<PathBuf> = OnceLock::new();
    P.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("recoil-fuzz-manifest-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join("manifest.toml")
    })
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if Manifest::from_toml(text).is_err() {
        return;
    }
    let path = scratch();
    std::fs::File::create(path)
        .and_then(|mut f| f.write_all(data))
        .expect("scratch file");
    if let Ok(m) = Manifest::load(path) {
        // What ingest does with every entry: resolve its path and its load options.
        for e in &m.clips {
            let _ = m.resolve(e);
            let _ = m.load_options(e);
            let _ = m.subject(e);
        }
        let _ = m.to_toml();
    }
});
