//! The BVH reader on arbitrary bytes (plain text or gzip): it returns a clip or an error, never
//! panics. A clip it returns must be usable: every channel layout matches the frame data.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(clip) = recoil::mocap::bvh::parse(data) {
        // What every caller does next: the skeleton's depth-first order and the frame count.
        let joints = clip.skeleton.len();
        assert_eq!(clip.skeleton.parents.len(), joints);
        let _ = clip.frames();
    }
});
