//! A domain of its own per test, whose leftover files are removed on drop.
#![allow(dead_code)]

use vcc_ipc::Domain;

/// A test domain `ut-<tag>-<pid>`; on drop, the files with its iceoryx2 prefix left in
/// /dev/shm (iceoryx2 keeps a 16-byte management segment per prefix) are removed.
pub struct Scratch {
    /// The domain.
    pub domain: Domain,
}

impl Scratch {
    /// A fresh domain for the test `tag`.
    pub fn new(tag: &str) -> Self {
        Self {
            domain: Domain::new(&format!("ut-{tag}-{}", std::process::id())).expect("domain"),
        }
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let Some(prefix) = Domain::file_prefix_of(self.domain.name()) else {
            return;
        };
        if let Ok(rd) = std::fs::read_dir("/dev/shm") {
            for e in rd.flatten() {
                if e.file_name().to_string_lossy().starts_with(&prefix) {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
    }
}
