//! The iceoryx2 files of a domain, checked before a process relies on them.
//!
//! iceoryx2 (0.9.3) keeps its state in files with predictable names: shared-memory segments in
//! `/dev/shm` (`<prefix><hash>_node.0_9_3.global_mgmt`, `*.dynamic`, `*.data`, `*.connection`)
//! and, below its root path (`/tmp/iceoryx2/`), the static service configurations
//! (`services/<prefix><hash>.service`) and the node directories. Some broken files make it wait
//! forever or for a long time instead of failing:
//! * an **empty** shared-memory segment: opening it fails with "mapping size is zero", which
//!   iceoryx2 retries without a time limit (`posix_shared_memory::open_impl`). An empty file
//!   under the management-segment name (anyone can create one: `/dev/shm` is world-writable
//!   and the name does not depend on anything secret) hangs every node creation of the domain;
//! * a segment without owner read permission, or a static service configuration whose mode is
//!   not the final `0400`: iceoryx2 takes it for one being created and waits
//!   `global.creation_timeout` (500 ms) on every open attempt;
//! * a file **owned by another user**: a process that may open it (root, or a file made
//!   world-accessible) would share memory with that user, who can then read and write it.
//!
//! [`check_domain_files`] lists every file of the domain's prefix and reports the first one that
//! is empty (where iceoryx2's files never are), not in its final mode, a symbolic link or device,
//! or owned by another user, as [`IpcError::UnusableFile`] naming the file. A file in a
//! transitional state (a peer creating it at this moment) gets [`GRACE`] to settle first; a
//! foreign owner is reported at once. Node creation and service opening run it
//! ([`crate::node::create_node`], [`crate::ports::Topic::open`]).
//!
//! Legitimately empty files (node monitors, lock files and tags below the root path's `nodes/`)
//! are not reported as empty.

use crate::error::{FileProblem, IpcError, Result};
use crate::services::Domain;
use std::os::unix::fs::{FileTypeExt, MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Where POSIX shared memory lives on Linux (iceoryx2's `shm_open` segments).
pub const SHM_DIR: &str = "/dev/shm";

/// How long a file in a transitional state (empty, or not yet in its final mode) may stay so
/// before it is reported: longer than iceoryx2's default `creation_timeout` (500 ms).
pub const GRACE: Duration = Duration::from_millis(700);

/// Where a file of the domain lives, which decides what is normal for it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Place {
    /// A shared-memory segment: never empty, mode `0700` once initialised.
    Shm,
    /// A static service configuration: never empty, mode `0400` once written.
    Service,
    /// Anything else below the root path (node directories: monitors, locks, tags, details):
    /// only the owner is checked.
    Other,
}

/// One file of a domain with what is wrong with it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FileFinding {
    /// The file.
    pub path: PathBuf,
    /// What is wrong.
    pub problem: FileProblem,
}

fn effective_uid() -> u32 {
    // SAFETY: geteuid(2) has no preconditions and cannot fail.
    #[allow(unsafe_code)]
    unsafe {
        libc::geteuid()
    }
}

/// The problem of one file, if any (`None` also when it vanished meanwhile).
fn inspect(path: &Path, place: Place, uid: u32) -> Option<FileProblem> {
    let meta = std::fs::symlink_metadata(path).ok()?;
    let t = meta.file_type();
    // A link could point anywhere; a device is never iceoryx2's. (Sockets are: event services.)
    if t.is_symlink() || t.is_block_device() || t.is_char_device() {
        return Some(FileProblem::NotARegularFile);
    }
    if meta.uid() != uid {
        return Some(FileProblem::ForeignOwner {
            owner: meta.uid(),
            user: uid,
        });
    }
    let mode = meta.permissions().mode() & 0o777;
    if !t.is_file() {
        return None;
    }
    match place {
        Place::Shm | Place::Service if meta.len() == 0 => Some(FileProblem::Empty),
        Place::Shm if mode & 0o600 != 0o600 => Some(FileProblem::NotInitialised { mode }),
        Place::Service if mode & 0o400 == 0 || mode & 0o200 != 0 => {
            Some(FileProblem::NotInitialised { mode })
        }
        _ => None,
    }
}

/// Files of `prefix` in `dir` (and, with `depth > 0`, its subdirectories), with their place.
fn collect(dir: &Path, prefix: &str, depth: u32, place: Place, out: &mut Vec<(PathBuf, Place)>) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.flatten() {
        let path = e.path();
        let is_dir = e.file_type().is_ok_and(|t| t.is_dir());
        if is_dir {
            if depth > 0 {
                let sub = if place == Place::Other && e.file_name() == "services" {
                    Place::Service
                } else {
                    place
                };
                collect(&path, prefix, depth - 1, sub, out);
            }
        } else if e.file_name().to_string_lossy().starts_with(prefix) {
            let p = if place == Place::Service
                && !e.file_name().to_string_lossy().ends_with(".service")
            {
                Place::Other
            } else {
                place
            };
            out.push((path, p));
        }
    }
}

/// The iceoryx2 file prefix of a domain and the two places its files live in.
fn locations(domain: &Domain) -> (String, PathBuf) {
    let g = &domain.config().global;
    (
        g.prefix.to_string(),
        PathBuf::from(g.root_path().to_string()),
    )
}

/// Every file of the domain's prefix that is wrong now (transitional states included), in
/// `/dev/shm` and below the iceoryx2 root path.
pub fn scan_domain_files(domain: &Domain) -> Vec<FileFinding> {
    let (prefix, root) = locations(domain);
    scan(&prefix, Path::new(SHM_DIR), &root)
}

fn scan(prefix: &str, shm: &Path, root: &Path) -> Vec<FileFinding> {
    let uid = effective_uid();
    let mut files = Vec::new();
    collect(shm, prefix, 0, Place::Shm, &mut files);
    collect(root, prefix, 2, Place::Other, &mut files);
    files
        .into_iter()
        .filter_map(|(path, place)| {
            inspect(&path, place, uid).map(|problem| FileFinding { path, problem })
        })
        .collect()
}

/// Checks the domain's files (module docs): `Ok` if none is wrong, else
/// [`IpcError::UnusableFile`] naming the first that stayed wrong for [`GRACE`] (a foreign
/// owner or a non-regular file at once).
pub fn check_domain_files(domain: &Domain) -> Result<()> {
    let (prefix, root) = locations(domain);
    check(&prefix, Path::new(SHM_DIR), &root, GRACE)
}

fn check(prefix: &str, shm: &Path, root: &Path, grace: Duration) -> Result<()> {
    let t0 = Instant::now();
    loop {
        let found = scan(prefix, shm, root);
        let Some(first) = found.first() else {
            return Ok(());
        };
        let lasting = found.iter().find(|f| !f.problem.may_be_transient());
        if let Some(f) = lasting.or_else(|| (t0.elapsed() >= grace).then_some(first)) {
            return Err(IpcError::UnusableFile {
                path: crate::error::intern(&f.path.to_string_lossy()),
                problem: f.problem,
            });
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs;

    fn dirs(tag: &str) -> (PathBuf, PathBuf) {
        let base = std::env::temp_dir().join(format!("vcc-ipc-files-{tag}-{}", std::process::id()));
        let shm = base.join("shm");
        let root = base.join("root");
        fs::create_dir_all(&shm).unwrap();
        fs::create_dir_all(root.join("services")).unwrap();
        fs::create_dir_all(root.join("nodes").join("123")).unwrap();
        (shm, root)
    }

    fn write(path: &Path, bytes: &[u8], mode: u32) {
        fs::write(path, bytes).unwrap();
        fs::set_permissions(path, fs::Permissions::from_mode(mode)).unwrap();
    }

    #[test]
    fn healthy_files_pass_and_empty_node_files_are_normal() {
        let (shm, root) = dirs("ok");
        write(&shm.join("p_x_node.0_9_3.global_mgmt"), &[1; 16], 0o700);
        write(&root.join("services").join("p_abc.service"), b"cfg", 0o400);
        write(&root.join("nodes").join("p_1.node_monitor"), b"", 0o700);
        write(
            &root.join("nodes").join("123").join("p_2.port_tag"),
            b"",
            0o400,
        );
        // Another prefix's broken file is not this domain's business.
        write(&shm.join("q_x_node.0_9_3.global_mgmt"), b"", 0o700);
        assert_eq!(scan("p_", &shm, &root), vec![]);
        assert_eq!(check("p_", &shm, &root, Duration::ZERO), Ok(()));
        let _ = fs::remove_dir_all(shm.parent().unwrap());
    }

    #[test]
    fn an_empty_segment_is_reported_by_name_after_the_grace() {
        let (shm, root) = dirs("empty");
        let f = shm.join("p_9204_node.0_9_3.global_mgmt");
        write(&f, b"", 0o700);
        let t0 = Instant::now();
        let e = check("p_", &shm, &root, Duration::from_millis(50)).unwrap_err();
        assert!(t0.elapsed() >= Duration::from_millis(50));
        assert_eq!(
            e,
            IpcError::UnusableFile {
                path: crate::error::intern(&f.to_string_lossy()),
                problem: FileProblem::Empty
            }
        );
        assert!(e.to_string().contains(&*f.to_string_lossy()), "{e}");
        let _ = fs::remove_dir_all(shm.parent().unwrap());
    }

    #[test]
    fn a_file_that_settles_within_the_grace_passes() {
        let (shm, root) = dirs("settle");
        let f = shm.join("p_a.dynamic");
        write(&f, b"", 0o200);
        let f2 = f.clone();
        let h = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(30));
            write(&f2, &[7; 64], 0o700);
        });
        assert_eq!(check("p_", &shm, &root, Duration::from_secs(5)), Ok(()));
        h.join().unwrap();
        let _ = fs::remove_dir_all(shm.parent().unwrap());
    }

    #[test]
    fn unfinished_service_configurations_and_segments_are_reported() {
        let (shm, root) = dirs("mode");
        let s = root.join("services").join("p_abc.service");
        write(&s, b"cfg", 0o644);
        assert_eq!(
            scan("p_", &shm, &root),
            vec![FileFinding {
                path: s.clone(),
                problem: FileProblem::NotInitialised { mode: 0o644 }
            }]
        );
        fs::remove_file(&s).unwrap();
        let d = shm.join("p_a.dynamic");
        write(&d, &[1; 8], 0o200);
        assert_eq!(
            scan("p_", &shm, &root)[0].problem,
            FileProblem::NotInitialised { mode: 0o200 }
        );
        fs::remove_file(&d).unwrap();
        std::os::unix::fs::symlink("/etc/hostname", shm.join("p_link")).unwrap();
        assert_eq!(
            scan("p_", &shm, &root)[0].problem,
            FileProblem::NotARegularFile
        );
        let _ = fs::remove_dir_all(shm.parent().unwrap());
    }

    #[test]
    fn a_foreign_owner_is_reported_at_once() {
        if effective_uid() != 0 {
            return; // only root can give a file away
        }
        let (shm, root) = dirs("foreign");
        let f = shm.join("p_x.dynamic");
        write(&f, &[1; 8], 0o777);
        std::os::unix::fs::chown(&f, Some(65534), None).unwrap();
        let t0 = Instant::now();
        let e = check("p_", &shm, &root, Duration::from_secs(10)).unwrap_err();
        assert!(t0.elapsed() < Duration::from_secs(10));
        assert!(
            matches!(
                e,
                IpcError::UnusableFile {
                    problem: FileProblem::ForeignOwner {
                        owner: 65534,
                        user: 0
                    },
                    ..
                }
            ),
            "{e:?}"
        );
        let _ = fs::remove_dir_all(shm.parent().unwrap());
    }
}
