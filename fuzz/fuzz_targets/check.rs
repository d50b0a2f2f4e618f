//! The check both fuzz targets make (and `tests/fuzz_corpus.rs` replays on stable Rust).

use wattcast::base::error::Error;

/// Any bytes through the loader `name`'s extension picks: a mesh, or a one-line input
/// error naming the file; never a panic, a hang or a huge allocation (libFuzzer's
/// -rss_limit_mb and -timeout catch those).
pub fn load(name: &str, data: &[u8]) {
    match wattcast::scene::load::load_bytes(name, data) {
        Ok(m) => assert!(!m.active.is_empty()),
        Err(Error::Input(msg)) => {
            assert!(
                !msg.contains('\n') && !msg.contains('\r'),
                "not one line: {msg:?}"
            );
            assert!(msg.starts_with(name), "does not name the file: {msg:?}");
        }
        Err(e) => panic!("not an input error: {e:?}"),
    }
}
