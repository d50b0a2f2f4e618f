//! The lock of a run directory, held while a process writes the run.
//!
//! `RUN/lock` names its holder (pid, host, start time, as JSON) and carries an advisory
//! `flock` for as long as the holder lives. A second writer finds the `flock` taken and stops
//! with the holder's name (an input error, exit status 2). A lock whose holder died without
//! releasing it (killed, or a second Ctrl-C) lost its `flock` with the process: the next
//! writer takes it over with a warning naming the dead holder. On a file system without
//! `flock` the pid decides: a lock naming a pid of this host that no longer exists is stale.

use super::results::now;
use crate::base::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::{Read, Seek, Write};
use std::os::fd::AsRawFd;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

/// The lock's file name in a run directory.
pub const FILE: &str = "lock";

/// Who holds (or held) a lock.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Holder {
    pub pid: u32,
    pub host: String,
    /// UTC time the lock was taken.
    pub started: String,
}

impl Holder {
    /// This process, now.
    pub fn this_process() -> Holder {
        Holder {
            pid: std::process::id(),
            host: host_name(),
            started: now(),
        }
    }

    /// Whether the holder may still run: false only for a pid of this host that is gone.
    pub fn may_be_running(&self) -> bool {
        self.host != host_name() || pid_alive(self.pid)
    }
}

impl std::fmt::Display for Holder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "pid {} on host {} since {}",
            self.pid, self.host, self.started
        )
    }
}

/// Whether a process with this pid exists (signal 0 checks without sending anything).
fn pid_alive(pid: u32) -> bool {
    let Ok(p) = libc::pid_t::try_from(pid) else {
        return false;
    };
    if p <= 0 {
        return false;
    }
    // SAFETY: kill with signal 0 delivers nothing; it only asks whether `p` exists.
    let r = unsafe { libc::kill(p, 0) };
    r == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
}

/// This machine's host name (`unknown` where it cannot be read).
pub fn host_name() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: the buffer is valid for writes of its whole length.
    let r = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) };
    if r != 0 {
        return "unknown".into();
    }
    let n = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    String::from_utf8_lossy(&buf[..n]).into_owned()
}

/// A held lock of a run directory; dropping it releases the lock and removes the file.
#[derive(Debug)]
pub struct Lock {
    path: PathBuf,
    file: File,
    /// The dead holder this lock was taken over from, if any.
    pub taken_over: Option<Holder>,
}

/// What trying the `flock` of an open lock file said.
enum Try {
    Got,
    Held,
    /// The file system has no `flock`: the pid in the file decides.
    Unsupported,
}

fn try_flock(f: &File) -> Try {
    // SAFETY: the descriptor is open for the life of `f`.
    if unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } == 0 {
        return Try::Got;
    }
    match std::io::Error::last_os_error().raw_os_error() {
        Some(libc::EWOULDBLOCK) => Try::Held,
        _ => Try::Unsupported,
    }
}

/// The holder the lock file names: `None` for an empty file, `Err` for an unreadable one.
fn read_holder(f: &mut File) -> Option<std::result::Result<Holder, String>> {
    let mut s = String::new();
    if let Err(e) = f.rewind().and_then(|_| f.read_to_string(&mut s)) {
        return Some(Err(e.to_string()));
    }
    if s.trim().is_empty() {
        return None;
    }
    Some(serde_json::from_str(&s).map_err(|e| e.to_string()))
}

/// Whether `f` is still the file at `path` (a releasing holder removes it).
fn is_at(f: &File, path: &Path) -> bool {
    match (f.metadata(), std::fs::metadata(path)) {
        (Ok(a), Ok(b)) => (a.dev(), a.ino()) == (b.dev(), b.ino()),
        _ => false,
    }
}

fn held_error(dir: &Path, holder: Option<std::result::Result<Holder, String>>) -> Error {
    let who = match holder {
        Some(Ok(h)) => format!("wattcast {h}"),
        Some(Err(e)) => format!("a process whose lock file cannot be read ({e})"),
        None => "a process that is just starting".into(),
    };
    Error::input(format!(
        "{}: another process is writing this run: {who} (lock {}); wait for it to end or stop it",
        dir.display(),
        dir.join(FILE).display()
    ))
}

impl Lock {
    /// Lock the run directory `dir` for this process, or say who holds it (exit status 2).
    pub fn acquire(dir: &Path) -> Result<Lock> {
        let path = dir.join(FILE);
        let cannot =
            |e: std::io::Error| Error::other(format!("{}: cannot lock: {e}", path.display()));
        // A holder that releases between our open and our flock removes the file we opened:
        // then lock the new one.
        for _ in 0..8 {
            let mut file = File::options()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&path)
                .map_err(cannot)?;
            let before = read_holder(&mut file);
            match try_flock(&file) {
                Try::Got => {}
                Try::Held => return Err(held_error(dir, before)),
                Try::Unsupported => {
                    if matches!(&before, Some(Ok(h)) if h.may_be_running()) {
                        return Err(held_error(dir, before));
                    }
                }
            }
            if !is_at(&file, &path) {
                continue;
            }
            let taken_over = match read_holder(&mut file) {
                Some(Ok(h)) => Some(h),
                _ => None,
            };
            if let Some(h) = &taken_over {
                let _ = writeln!(
                    std::io::stderr(),
                    "wattcast: warning: {}: taking over the lock of wattcast {h}, which is no longer running",
                    dir.display()
                );
            }
            let me = serde_json::to_string(&Holder::this_process())
                .map_err(|e| Error::other(format!("{}: {e}", path.display())))?;
            file.set_len(0)
                .and_then(|_| file.rewind())
                .and_then(|_| file.write_all(format!("{me}\n").as_bytes()))
                .and_then(|_| file.sync_all())
                .map_err(cannot)?;
            return Ok(Lock {
                path,
                file,
                taken_over,
            });
        }
        Err(Error::other(format!(
            "{}: cannot lock: the lock file keeps changing",
            path.display()
        )))
    }
}

impl Drop for Lock {
    fn drop(&mut self) {
        // Removed while still locked, so no one locks a file that is gone; the flock goes
        // with the descriptor.
        if is_at(&self.file, &self.path) {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_writer_is_told_who_holds_the_lock() {
        let t = tempfile::tempdir().unwrap();
        let held = Lock::acquire(t.path()).unwrap();
        assert!(held.taken_over.is_none());
        let text = std::fs::read_to_string(t.path().join(FILE)).unwrap();
        let h: Holder = serde_json::from_str(&text).unwrap();
        assert_eq!((h.pid, h.host.clone()), (std::process::id(), host_name()));

        let e = Lock::acquire(t.path()).unwrap_err();
        assert_eq!(e.exit_code(), 2);
        let msg = e.to_string();
        assert!(
            msg.contains(&format!("pid {}", std::process::id())),
            "{msg}"
        );
        assert!(msg.contains(&h.host) && !msg.contains('\n'), "{msg}");

        drop(held);
        assert!(!t.path().join(FILE).exists(), "released");
        let again = Lock::acquire(t.path()).unwrap();
        assert!(again.taken_over.is_none());
    }

    #[test]
    fn a_dead_holders_lock_is_taken_over() {
        let t = tempfile::tempdir().unwrap();
        // Above any pid_max: no such process.
        let dead = Holder {
            pid: 99_999_999,
            ..Holder::this_process()
        };
        assert!(!dead.may_be_running());
        std::fs::write(t.path().join(FILE), serde_json::to_string(&dead).unwrap()).unwrap();
        let l = Lock::acquire(t.path()).unwrap();
        assert_eq!(l.taken_over.as_ref(), Some(&dead));
        let text = std::fs::read_to_string(t.path().join(FILE)).unwrap();
        let now: Holder = serde_json::from_str(&text).unwrap();
        assert_eq!(now.pid, std::process::id());
    }

    #[test]
    fn liveness() {
        assert!(Holder::this_process().may_be_running());
        let elsewhere = Holder {
            pid: 99_999_999,
            host: format!("not-{}", host_name()),
            started: String::new(),
        };
        assert!(
            elsewhere.may_be_running(),
            "another host's pid is not ours to judge"
        );
    }
}
