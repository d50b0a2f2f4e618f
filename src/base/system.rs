//! What the machine allows: its memory, its cores and the thread cap derived from them, the
//! process's peak memory, and the checks every command makes on the files it reads and
//! writes before any work starts (only regular files are read; an output must be writable).

use crate::base::error::{Error, Result};
use std::path::Path;

/// Threads per core a pool may have at most: beyond this a frame only pays for switching.
pub const THREADS_PER_CORE: usize = 4;

/// The logical cores this process may run on (1 when unknown).
pub fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// The most threads a pool may have: [`THREADS_PER_CORE`] x [`cores`].
pub fn thread_cap() -> usize {
    THREADS_PER_CORE * cores()
}

/// Check a thread count against [`thread_cap`].
pub fn check_threads(n: usize) -> std::result::Result<usize, String> {
    let cap = thread_cap();
    if n == 0 {
        return Err("a thread pool needs at least 1 thread".into());
    }
    if n > cap {
        return Err(format!(
            "{n} threads is more than {cap} ({THREADS_PER_CORE} per core, {} cores)",
            cores()
        ));
    }
    Ok(n)
}

/// A field of `/proc/meminfo` or `/proc/self/status` (`name: N kB`), in bytes.
fn kb_field(text: &str, name: &str) -> Option<u64> {
    let line = text.lines().find(|l| l.starts_with(name))?;
    let rest = line[name.len()..].trim_start_matches(':').trim();
    let kb: u64 = rest.trim_end_matches("kB").trim().parse().ok()?;
    kb.checked_mul(1024)
}

/// The machine's physical memory (`MemTotal`), when the system says.
pub fn physical_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    kb_field(&text, "MemTotal")
}

/// The most memory this process has held at once so far (`VmHWM`), when the system says.
pub fn peak_rss() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/self/status").ok()?;
    kb_field(&text, "VmHWM")
}

/// A byte count for people: `812 MB`, `5.4 GB` (decimal units).
pub fn bytes_text(b: u64) -> String {
    let b = b as f64;
    match b {
        b if b >= 1e12 => format!("{:.1} TB", b / 1e12),
        b if b >= 1e9 => format!("{:.1} GB", b / 1e9),
        b if b >= 1e6 => format!("{:.1} MB", b / 1e6),
        b if b >= 1e3 => format!("{:.0} kB", b / 1e3),
        b => format!("{b:.0} B"),
    }
}

/// `--max-memory`: bytes, or a number with a unit `k`, `M`, `G`, `T` (decimal) or `KiB`,
/// `MiB`, `GiB`, `TiB` (binary); at least 1 MB.
pub fn parse_bytes(s: &str) -> std::result::Result<u64, String> {
    let t = s.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let bad = || format!("'{s}' is not a size such as 8G, 512M or 2GiB");
    let x: f64 = num.parse().map_err(|_| bad())?;
    let scale = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 1.0,
        "k" | "kb" => 1e3,
        "m" | "mb" => 1e6,
        "g" | "gb" => 1e9,
        "t" | "tb" => 1e12,
        "kib" => 1024.0,
        "mib" => 1024.0 * 1024.0,
        "gib" => 1024.0 * 1024.0 * 1024.0,
        "tib" => 1024.0 * 1024.0 * 1024.0 * 1024.0,
        _ => return Err(bad()),
    };
    let bytes = x * scale;
    if !(1e6..=1e18).contains(&bytes) {
        return Err(format!("'{s}' is outside 1 MB to 1 EB"));
    }
    Ok(bytes as u64)
}

/// The memory a command may plan for: `limit` (`--max-memory`) where given, else the
/// machine's physical memory, never more than the latter; `None` when neither is known.
pub fn memory_budget(limit: Option<u64>) -> Option<u64> {
    match (limit, physical_memory()) {
        (Some(l), Some(p)) => Some(l.min(p)),
        (l, p) => l.or(p),
    }
}

/// Where a budget comes from, for messages: "--max-memory" or the machine's memory.
pub fn budget_source(limit: Option<u64>) -> &'static str {
    match (limit, physical_memory()) {
        (Some(l), Some(p)) if p < l => "the machine's memory, below --max-memory",
        (Some(_), _) => "--max-memory",
        _ => "the machine's memory; --max-memory sets less",
    }
}

/// Check that `path` can be read as a file: it exists and is a regular file (not a FIFO, a
/// device or a directory, which would hang or mean nothing), and returns its size.
pub fn regular_file(path: &Path) -> Result<u64> {
    let meta = std::fs::metadata(path)
        .map_err(|e| Error::input(format!("{}: cannot read: {e}", path.display())))?;
    if !meta.is_file() {
        return Err(Error::input(format!(
            "{}: not a regular file ({}); wattcast reads files only",
            path.display(),
            file_kind(&meta)
        )));
    }
    Ok(meta.len())
}

fn file_kind(meta: &std::fs::Metadata) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    let t = meta.file_type();
    match () {
        _ if t.is_dir() => "a directory",
        _ if t.is_fifo() => "a FIFO",
        _ if t.is_char_device() || t.is_block_device() => "a device",
        _ if t.is_socket() => "a socket",
        _ => "not a plain file",
    }
}

/// Check, before any work, that a file can be written at `path`: not a directory, its
/// folder exists and this process may write there (or to the file, if it exists). The
/// error is an input error naming `option` and the path.
pub fn writable(option: &str, path: &Path) -> Result<()> {
    let bad = |why: String| Error::input(format!("{option} {}: {why}", path.display()));
    if let Ok(meta) = std::fs::metadata(path) {
        if meta.is_dir() {
            return Err(bad("is a directory".into()));
        }
        return access_w(path).map_err(|e| bad(format!("cannot be written: {e}")));
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    match std::fs::metadata(dir) {
        Ok(m) if m.is_dir() => {
            access_w(dir).map_err(|e| bad(format!("its folder cannot be written: {e}")))
        }
        Ok(_) => Err(bad(format!("{} is not a folder", dir.display()))),
        Err(e) => Err(bad(format!("its folder {}: {e}", dir.display()))),
    }
}

/// `access(path, W_OK)`: whether this process may write `path`.
fn access_w(path: &Path) -> std::io::Result<()> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(path.as_os_str().as_bytes())
        .map_err(|_| std::io::Error::other("the path holds a NUL byte"))?;
    // SAFETY: `c` is a valid NUL-terminated path for the duration of the call.
    if unsafe { libc::access(c.as_ptr(), libc::W_OK) } == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_with_units() {
        assert_eq!(parse_bytes("8G"), Ok(8_000_000_000));
        assert_eq!(parse_bytes("2GiB"), Ok(2 << 30));
        assert_eq!(parse_bytes("512 MB"), Ok(512_000_000));
        assert_eq!(parse_bytes("1.5g"), Ok(1_500_000_000));
        assert!(parse_bytes("12").is_err(), "below 1 MB");
        assert!(parse_bytes("8X").is_err());
        assert!(parse_bytes("-1G").is_err());
        assert!(parse_bytes("1e400").is_err());
    }

    #[test]
    fn proc_fields_read_in_bytes() {
        let text = "MemTotal:       24576000 kB\nMemFree: 12 kB\n";
        assert_eq!(kb_field(text, "MemTotal"), Some(24_576_000 * 1024));
        assert_eq!(kb_field(text, "VmHWM"), None);
        assert!(physical_memory().is_some_and(|m| m > 1 << 20));
        assert!(peak_rss().is_some_and(|m| m > 0));
    }

    #[test]
    fn threads_are_capped() {
        assert_eq!(check_threads(1), Ok(1));
        assert_eq!(check_threads(thread_cap()), Ok(thread_cap()));
        assert!(check_threads(thread_cap() + 1).is_err());
        assert!(check_threads(0).is_err());
    }

    #[test]
    fn only_regular_files_are_read_and_outputs_checked() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("a.obj");
        std::fs::write(&f, "v 0 0 0\n").unwrap();
        assert_eq!(regular_file(&f).unwrap(), 8);
        let e = regular_file(dir.path()).unwrap_err().to_string();
        assert!(e.contains("a directory"), "{e}");
        let e = regular_file(Path::new("/dev/null"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("a device"), "{e}");
        assert!(writable("-o", &dir.path().join("new.png")).is_ok());
        assert!(writable("-o", &f).is_ok());
        let e = writable("-o", dir.path()).unwrap_err().to_string();
        assert!(e.starts_with("-o ") && e.contains("is a directory"), "{e}");
        let e = writable("--prim-out", &dir.path().join("no/such/p.npy"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("--prim-out") && e.contains("no/such"), "{e}");
    }
}
