//! `recoil render` on a real capture: a contact sheet PNG of the size its panels make, different
//! for different motions, and an animated GIF with one frame per 1/15 s.

use std::path::Path;
use std::process::Command;

fn render(bvh: &Path, out: &Path, extra: &[&str]) {
    let o = Command::new(env!("CARGO_BIN_EXE_recoil"))
        .arg("render")
        .arg(bvh)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Width and height from a PNG's IHDR chunk.
fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "not a PNG");
    let be = |i: usize| u32::from_be_bytes(bytes[i..i + 4].try_into().unwrap());
    (be(16), be(20))
}

#[test]
fn contact_sheets_and_gifs_of_real_captures() {
    let mocap = recoil::mocap::data_dir().expect("shared mocap (set RECOIL_MOCAP_DIR)");
    let dir = tempfile::tempdir().unwrap();
    let (walk, jump) = (dir.path().join("walk.png"), dir.path().join("jump.png"));
    render(&mocap.join("cmu/walk/02_01.bvh"), &walk, &["--panels", "6"]);
    render(&mocap.join("cmu/jump/02_04.bvh"), &jump, &["--panels", "6"]);
    let (a, b) = (std::fs::read(&walk).unwrap(), std::fs::read(&jump).unwrap());
    assert_eq!(png_size(&a), (6 * 220, 300 + 220));
    assert_ne!(a, b, "a walk and a jump draw the same picture");
    let gif = dir.path().join("walk.gif");
    render(&mocap.join("cmu/walk/02_01.bvh"), &gif, &["--gif"]);
    let g = std::fs::read(&gif).unwrap();
    assert_eq!(&g[..6], b"GIF89a");
    // One graphic control block (the frame delay) per frame: 2.9 s at 15 per second.
    let frames = g.windows(3).filter(|w| w == &[0x21, 0xf9, 0x04]).count();
    assert!((35..=50).contains(&frames), "{frames} GIF frames");
    // Bad input: a clear error, no file.
    let o = Command::new(env!("CARGO_BIN_EXE_recoil"))
        .args(["render", "no-such.bvh", "--out"])
        .arg(dir.path().join("x.png"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("no-such.bvh"));
}
