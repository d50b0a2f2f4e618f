//! Any bytes through the OBJ loader: a mesh, or a one-line input error; never a panic, a
//! hang or a huge allocation (libFuzzer's -rss_limit_mb and -timeout catch those).
#![no_main]

use libfuzzer_sys::fuzz_target;
use wattcast::base::error::Error;

fuzz_target!(|data: &[u8]| {
    match wattcast::scene::load::load_obj_bytes("fuzz.obj", data) {
        Ok(m) => assert!(!m.active.is_empty()),
        Err(Error::Input(msg)) => {
            assert!(
                !msg.contains('\n') && !msg.contains('\r'),
                "not one line: {msg:?}"
            );
            assert!(
                msg.starts_with("fuzz.obj"),
                "does not name the file: {msg:?}"
            );
        }
        Err(e) => panic!("not an input error: {e:?}"),
    }
});
