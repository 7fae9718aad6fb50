//! iceoryx2 nodes: creation with dead-node clean-up and signal handling, listing, clean-up.
//!
//! Liveness is by file lock (iceoryx2 0.9.3): a process killed with SIGKILL leaves its node
//! files behind and the node is listed as dead until some process of the same domain removes
//! its stale resources. Every vcc process does that on start ([`create_node`]); a running
//! subscriber gets no notice that its publisher died, so freshness comes from `seq` and
//! timestamps ([`crate::validate`]).

use crate::error::{IpcError, Result};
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

/// Creates the process's node `name` in `domain` after removing the stale resources of dead
/// nodes. SIGINT and SIGTERM are caught (iceoryx2's handler is installed here, not lazily):
/// [`wait`] then returns [`IpcError::TerminationRequested`], and the caller exits normally, so
/// dropping its ports and node removes its resources.
pub fn create_node(domain: &Domain, name: &str) -> Result<(IpcNode, CleanupReport)> {
    let report = cleanup_dead_nodes(domain);
    let node_name = NodeName::new(name).map_err(IpcError::InvalidName)?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .config(domain.config())
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<ipc::Service>()
        .map_err(IpcError::NodeCreate)?;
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
