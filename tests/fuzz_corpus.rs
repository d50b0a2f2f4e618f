//! Replays the fuzzing corpus (`fuzz/corpus/{obj,ply}/`, see fuzz/README.md) through the
//! loaders on stable Rust: every file, the crashers that were fixed included, must load or
//! give a one-line input error naming the file, and never panic. The same checks as the
//! fuzz targets (`fuzz/fuzz_targets/check.rs`).

use std::path::{Path, PathBuf};
use wattcast::base::error::Error;
use wattcast::scene::load::{load_obj_bytes, load_ply_bytes};

fn corpus(kind: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz/corpus")
        .join(kind);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    files
}

/// A loader of a file held in memory.
type Loader = fn(&str, &[u8]) -> wattcast::base::error::Result<wattcast::scene::Mesh>;

/// Load every corpus file of `kind`; returns (loaded, refused).
fn replay(kind: &str, load: Loader) -> (usize, usize) {
    let files = corpus(kind);
    assert!(
        files.len() >= 10,
        "{kind}: only {} corpus files",
        files.len()
    );
    let name = format!("fuzz.{kind}");
    let (mut ok, mut refused) = (0, 0);
    for p in &files {
        let bytes = std::fs::read(p).unwrap();
        let r = std::panic::catch_unwind(|| load(&name, &bytes));
        match r {
            Err(_) => panic!("{}: the loader panicked", p.display()),
            Ok(Ok(m)) => {
                assert!(!m.active.is_empty(), "{}", p.display());
                ok += 1;
            }
            Ok(Err(Error::Input(msg))) => {
                assert!(
                    !msg.contains('\n') && !msg.contains('\r'),
                    "{}: not one line: {msg:?}",
                    p.display()
                );
                assert!(
                    msg.starts_with(&name),
                    "{}: {msg:?} does not name the file",
                    p.display()
                );
                refused += 1;
            }
            Ok(Err(e)) => panic!("{}: not an input error: {e:?}", p.display()),
        }
    }
    (ok, refused)
}

/// Every corpus file loads or is refused in one line; the seeds load, and most mutations
/// are refused.
#[test]
fn corpus_loads_or_refuses_in_one_line() {
    let loaders: [(&str, Loader); 2] = [("obj", load_obj_bytes), ("ply", load_ply_bytes)];
    for (kind, load) in loaders {
        let (ok, refused) = replay(kind, load);
        assert!(
            ok >= 3 && refused >= 3,
            "{kind}: {ok} loaded, {refused} refused"
        );
    }
}
