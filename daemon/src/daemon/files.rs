//! The instance's iceoryx2 files. A daemon refuses to start on one that another user made (it
//! could not trust what it holds), and root removes those before it starts (`fingerd clean`); it
//! keeps to its user the one file iceoryx2 makes for everyone (the node counter, mode 0666: anyone
//! could write it and lock the instance), and removes that file when it stops and no process of
//! the instance is left.

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};

use iceoryx2::prelude::{CallbackProgression, Node, NodeState, ipc};

/// A file of the instance that is not the daemon's user's.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "{path}: belongs to uid {owner}, not to this daemon's user (uid {me}): remove it as root, or run fingerd as its owner"
)]
pub struct NotOwned {
    pub path: PathBuf,
    pub owner: u32,
    pub me: u32,
}

/// The instance's files in /dev/shm and its iceoryx2 folder that are not this user's.
pub fn check_owned(config: &iceoryx2::config::Config) -> Result<(), NotOwned> {
    let me = nix::unistd::geteuid().as_raw();
    let root = PathBuf::from(config.global.root_path().to_string().trim_end_matches('/'));
    let owned = |path: PathBuf, meta: std::fs::Metadata| {
        if meta.uid() == me { Ok(()) } else { Err(NotOwned { path, owner: meta.uid(), me }) }
    };
    if let Ok(meta) = std::fs::symlink_metadata(&root) {
        owned(root, meta)?;
    }
    for (path, meta) in shared_memory_files(config) {
        owned(path, meta)?;
    }
    Ok(())
}

/// Removes the instance's files in /dev/shm that `owner` does not own (root's work, before the
/// daemon of `owner` starts); returns them, each with its owner. A file that cannot be removed
/// (a caller who is not root) fails with its path.
pub fn remove_foreign(config: &iceoryx2::config::Config, owner: u32) -> Result<Vec<NotOwned>, RemoveError> {
    let mut removed = Vec::new();
    for (path, meta) in shared_memory_files(config) {
        if meta.uid() != owner {
            std::fs::remove_file(&path).map_err(|source| RemoveError { path: path.clone(), source })?;
            removed.push(NotOwned { path, owner: meta.uid(), me: owner });
        }
    }
    Ok(removed)
}

/// A file that could not be removed.
#[derive(Debug, thiserror::Error)]
#[error("{path}: cannot be removed ({source}): run this as root")]
pub struct RemoveError {
    pub path: PathBuf,
    #[source]
    pub source: std::io::Error,
}

/// Takes from group and others every right on the instance's node counter, which iceoryx2 makes
/// readable and writable by all.
pub fn keep_to_user(config: &iceoryx2::config::Config) -> std::io::Result<()> {
    let me = nix::unistd::geteuid().as_raw();
    for (path, meta) in shared_memory_files(config) {
        if is_node_counter(config, &path) && meta.uid() == me && meta.mode() & 0o077 != 0 {
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(meta.mode() & 0o700))?;
        }
    }
    Ok(())
}

/// Removes the instance's node counter if no process of the instance lives (iceoryx2 leaves it
/// for ever otherwise, one for every instance ever used).
pub fn remove_node_counter(config: &iceoryx2::config::Config) {
    softfinger_shared::remove_dead_nodes(config);
    let mut alive = 0;
    let _ = Node::<ipc::Service>::list(config, |state| {
        if matches!(state, NodeState::Alive(_)) {
            alive += 1;
        }
        CallbackProgression::Continue
    });
    if alive > 0 {
        return;
    }
    for (path, _) in shared_memory_files(config) {
        if is_node_counter(config, &path) {
            let _ = std::fs::remove_file(path);
        }
    }
}

/// The files of /dev/shm whose names start with the instance's prefix.
fn shared_memory_files(config: &iceoryx2::config::Config) -> Vec<(PathBuf, std::fs::Metadata)> {
    let prefix = config.global.prefix.to_string();
    let Ok(entries) = std::fs::read_dir(softfinger_shared::shared_memory::PATH) else { return Vec::new() };
    entries
        .flatten()
        .filter(|entry| entry.file_name().to_string_lossy().starts_with(&prefix))
        .filter_map(|entry| Some((entry.path(), entry.metadata().ok()?)))
        .collect()
}

/// Whether `path` is the instance's node counter: `<prefix><type hash>_node.<version>.global_mgmt`.
fn is_node_counter(config: &iceoryx2::config::Config, path: &Path) -> bool {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let prefix = config.global.prefix.to_string();
    let suffix = config.global.node.global_mgmt_suffix.to_string();
    let Some((hash, rest)) = name.strip_prefix(&prefix).and_then(|rest| rest.split_once("_node.")) else {
        return false;
    };
    let version = rest.strip_suffix(&suffix).unwrap_or_default();
    !hash.is_empty()
        && hash.bytes().all(|b| b.is_ascii_hexdigit())
        && !version.is_empty()
        && version.bytes().all(|b| b.is_ascii_digit() || b == b'_')
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_node_counter_is_told_from_the_files_of_an_instance_with_a_longer_name() {
        let config = softfinger_shared::iceoryx_config("a").unwrap();
        let hash = "9204dd183d1c4d8e1ff592a30766ffa6765aa8b5";
        assert!(is_node_counter(&config, Path::new(&format!("/dev/shm/sf_a_{hash}_node.0_10_0.global_mgmt"))));
        assert!(!is_node_counter(&config, Path::new(&format!("/dev/shm/sf_a_node_{hash}_node.0_10_0.global_mgmt"))));
        assert!(!is_node_counter(&config, Path::new(&format!("/dev/shm/sf_a_{hash}_node.0_10_0.global_mgmt.x"))));
        assert!(!is_node_counter(&config, Path::new(&format!("/dev/shm/sf_a_{hash}_status.dynamic"))));
    }
}
