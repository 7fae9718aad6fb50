//! iceoryx2 nodes: creation with dead-node clean-up and signal handling, listing, clean-up.
//!
//! Liveness is by file lock (iceoryx2 0.9.3): a process killed with SIGKILL leaves its node
//! files behind and the node is listed as dead until some process of the same domain removes
//! its stale resources. Every vcc process does that on start ([`create_node`]); a running
//! subscriber gets no notice that its publisher died, so freshness comes from `seq` and
//! timestamps ([`crate::validate`]).
//!
//! Node creation is bounded in time and refuses broken or foreign files of the domain
//! ([`create_node`], [`crate::files`]).

use crate::error::{IpcError, Result, StartupStep};
use crate::services::Domain;
use iceoryx2::node::NodeView;
use iceoryx2::prelude::{
    CallbackProgression, Node, NodeBuilder, NodeName, NodeState, SignalHandlingMode, ipc,
};
use std::time::Duration;

/// The iceoryx2 node type of every vcc process (inter-process, single-threaded ports).
pub type IpcNode = Node<ipc::Service>;

/// What the start-up clean-up of dead nodes did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CleanupReport {
    /// Dead nodes whose stale resources were removed.
    pub removed: u64,
    /// Dead nodes that could not be removed (permissions, another process cleaning).
    pub failed: u64,
}

/// Removes the stale resources of every dead node of the domain.
pub fn cleanup_dead_nodes(domain: &Domain) -> CleanupReport {
    let s = IpcNode::try_cleanup_dead_nodes(domain.config());
    CleanupReport {
        removed: s.cleanups,
        failed: s.failed_cleanups,
    }
}

/// The time limit of the dead-node clean-up plus node creation in [`create_node`]: normally a
/// few ms; generous for a loaded machine.
pub const NODE_TIMEOUT: Duration = Duration::from_secs(5);

fn create_node_now(domain: &Domain, name: &str) -> Result<(IpcNode, CleanupReport)> {
    let report = cleanup_dead_nodes(domain);
    let node_name = NodeName::new(name).map_err(IpcError::InvalidName)?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .config(domain.config())
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<ipc::Service>()
        .map_err(IpcError::NodeCreate)?;
    Ok((node, report))
}

/// Creates the process's node `name` in `domain` after removing the stale resources of dead
/// nodes. SIGINT and SIGTERM are caught (iceoryx2's handler is installed here, not lazily):
/// [`wait`] then returns [`IpcError::TerminationRequested`], and the caller exits normally, so
/// dropping its ports and node removes its resources.
///
/// **Bounded in time.** The domain's files are checked first
/// ([`crate::files::check_domain_files`]: an empty, half-created or foreign file is reported by
/// name as [`IpcError::UnusableFile`]; iceoryx2 would wait on some of them forever). The
/// clean-up and the creation then run on a helper thread; if they take longer than
/// [`NODE_TIMEOUT`], the files are checked again (a file that broke meanwhile is named) or
/// [`IpcError::StartupTimeout`] is returned. The helper thread of a timed-out creation stays
/// blocked in iceoryx2; the caller is expected to exit.
pub fn create_node(domain: &Domain, name: &str) -> Result<(IpcNode, CleanupReport)> {
    crate::files::check_domain_files(domain)?;
    let (tx, rx) = std::sync::mpsc::channel();
    let (d, n) = (domain.clone(), name.to_owned());
    let spawned = std::thread::Builder::new()
        .name("vcc-ipc-node".into())
        .spawn(move || {
            let _ = tx.send(create_node_now(&d, &n));
        });
    let (node, report) = match spawned {
        Ok(_) => match rx.recv_timeout(NODE_TIMEOUT) {
            Ok(r) => r?,
            Err(_) => {
                crate::files::check_domain_files(domain)?;
                return Err(IpcError::StartupTimeout {
                    step: StartupStep::NodeCreation,
                    timeout_ms: NODE_TIMEOUT.as_millis() as u64,
                });
            }
        },
        // No thread to spare: create it here (the file check above still ran).
        Err(_) => create_node_now(domain, name)?,
    };
    // The first query installs iceoryx2's SIGINT/SIGTERM handler.
    wait(&node, Duration::ZERO)?;
    Ok((node, report))
}

/// Sleeps for `d` (0 = only check) and reports a pending SIGINT/SIGTERM as
/// [`IpcError::TerminationRequested`]. A signal cuts the sleep short.
pub fn wait(node: &IpcNode, d: Duration) -> Result<()> {
    node.wait(d).map_err(IpcError::TerminationRequested)
}

/// Liveness of a listed node.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Liveness {
    /// Its process is alive.
    Alive,
    /// Its process died without removing its resources.
    Dead,
    /// This process may not inspect it.
    Inaccessible,
    /// Its files are inconsistent.
    Undefined,
}

/// One node of a domain, as [`list_nodes`] reports it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeInfo {
    /// The node's name (empty if its details are unreadable).
    pub name: String,
    /// Its unique id.
    pub id: u128,
    /// The process id of its creator.
    pub pid: i32,
    /// Alive, dead, ...
    pub liveness: Liveness,
}

/// Lists the nodes of a domain.
pub fn list_nodes(domain: &Domain) -> Result<Vec<NodeInfo>> {
    let mut out = Vec::new();
    IpcNode::list(domain.config(), |state| {
        let (liveness, id, name) = match &state {
            NodeState::Alive(v) => (Liveness::Alive, *v.id(), details_name(v.details())),
            NodeState::Dead(v) => (Liveness::Dead, *v.id(), details_name(v.details())),
            NodeState::Inaccessible(id) => (Liveness::Inaccessible, *id, String::new()),
            NodeState::Undefined(id) => (Liveness::Undefined, *id, String::new()),
        };
        out.push(NodeInfo {
            name,
            id: id.value(),
            pid: id.pid().value(),
            liveness,
        });
        CallbackProgression::Continue
    })
    .map_err(IpcError::NodeList)?;
    Ok(out)
}

fn details_name(d: &Option<iceoryx2::node::NodeDetails>) -> String {
    d.as_ref()
        .map(|d| d.name().as_str().to_owned())
        .unwrap_or_default()
}

/// Removes the stale resources of the dead nodes named `name`; returns how many were removed.
/// Live nodes are left alone.
pub fn remove_dead_nodes_named(domain: &Domain, name: &str) -> Result<usize> {
    let mut removed = 0;
    let mut failure = None;
    IpcNode::list(domain.config(), |state| {
        if let NodeState::Dead(v) = state
            && details_name(v.details()) == name
        {
            match v.try_remove_stale_resources() {
                Ok(()) => removed += 1,
                Err(e) => failure = Some(e),
            }
        }
        CallbackProgression::Continue
    })
    .map_err(IpcError::NodeList)?;
    match failure {
        Some(e) => Err(IpcError::NodeCleanup(e)),
        None => Ok(removed),
    }
}
