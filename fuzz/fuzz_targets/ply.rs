//! Any bytes through the PLY loader: a mesh, or a one-line input error; never a panic, a
//! hang or a huge allocation (libFuzzer's -rss_limit_mb and -timeout catch those).
#![no_main]

use libfuzzer_sys::fuzz_target;
use wattcast::base::error::Error;

fuzz_target!(|data: &[u8]| {
    match wattcast::scene::load::load_ply_bytes("fuzz.ply", data) {
        Ok(m) => assert!(!m.active.is_empty()),
        Err(Error::Input(msg)) => {
            assert!(
                !msg.contains('\n') && !msg.contains('\r'),
                "not one line: {msg:?}"
            );
            assert!(
                msg.starts_with("fuzz.ply"),
                "does not name the file: {msg:?}"
            );
        }
        Err(e) => panic!("not an input error: {e:?}"),
    }
});
