//! What is on the host's iceoryx2 system: services, their ports, dead nodes.

use std::path::{Path, PathBuf};

use iceoryx2::identifiers::UniqueNodeId;
use iceoryx2::node::{NodeCleanupFailure, NodeView};
use iceoryx2::prelude::*;
use iceoryx2::service::static_config::messaging_pattern::MessagingPattern as Pattern;

use crate::leftovers::{remove_spent_tags, remove_unsized_shared_memory, TagNames, ABANDONED_AFTER, SHARED_MEMORY};
use crate::IpcError;

/// Removes what nodes of crashed processes left behind (their ports' slots and
/// memory), and logs how many nodes it cleaned up after. An error when an empty
/// shared memory object (see [`remove_unsized_shared_memory`]) cannot be
/// removed: iceoryx2 would hang on it.
pub fn remove_dead_nodes() -> Result<(), IpcError> {
    // iceoryx2's own log: errors only, unless IOX2_LOG_LEVEL says otherwise.
    set_log_level_from_env_or(LogLevel::Error);
    let config = Config::global_config();
    let prefix = config.global.prefix.to_string();
    // first, or the cleanup below would wait on them for ever
    remove_unsized_shared_memory(Path::new(SHARED_MEMORY), &prefix, ABANDONED_AFTER)?;
    let (mut removed, mut failed) = clean_up_dead_nodes(config);
    // a second try for the nodes whose only leftovers were spent tags
    if !failed.is_empty() && remove_tags_left(config, &failed) > 0 {
        let (again, still) = clean_up_dead_nodes(config);
        removed += again;
        failed = still;
    }
    for (dir, id, e) in failed {
        tracing::warn!("cannot clean up after the dead iceoryx2 node of process {} ({}): {e:?}", id.pid().value(), dir.display());
    }
    if removed > 0 {
        tracing::info!("cleaned up after {removed} dead iceoryx2 node(s)");
    }
    Ok(())
}

/// Removes the spent tags (see [`remove_spent_tags`]) of the `failed` nodes that
/// no service lists; returns of how many nodes. A node a service still lists, or
/// every node when the services cannot be listed, keeps its tags.
fn remove_tags_left(config: &Config, failed: &[(PathBuf, UniqueNodeId, NodeCleanupFailure)]) -> usize {
    let root = PathBuf::from(config.global.root_path().to_string());
    let places = [Path::new(SHARED_MEMORY), root.as_path()];
    let (prefix, port, service) =
        (config.global.prefix.to_string(), config.global.node.port_tag_suffix.to_string(), config.global.node.service_tag_suffix.to_string());
    let names = TagNames { prefix: &prefix, port: &port, service: &service };
    let Some(listed) = nodes_listed_by_services(config) else { return 0 };
    failed.iter().filter(|(dir, id, _)| !listed.contains(id) && remove_spent_tags(dir, &places, &names)).count()
}

/// One pass of iceoryx2's own cleanup: how many dead nodes it removed, and the
/// directory, id and failure of each it could not.
fn clean_up_dead_nodes(config: &Config) -> (usize, Vec<(PathBuf, UniqueNodeId, NodeCleanupFailure)>) {
    let nodes = PathBuf::from(config.global.node_dir().to_string());
    let (mut removed, mut failed) = (0, Vec::new());
    let listed = Node::<ipc::Service>::list(config, |state| {
        if let NodeState::Dead(view) = state {
            let (dir, id) = (nodes.join(view.id().value().to_string()), *view.id());
            match view.try_remove_stale_resources() {
                Ok(_) => removed += 1,
                // another process (a camera starting beside a subscriber) is at it already
                Err(NodeCleanupFailure::AnotherInstanceIsCleaningUpTheNode) => {}
                Err(e) => failed.push((dir, id, e)),
            }
        }
        CallbackProgression::Continue
    });
    if let Err(e) = listed {
        tracing::warn!("cannot list iceoryx2 nodes: {e:?}");
    }
    (removed, failed)
}

/// Every node some service on the host lists, alive or dead; `None` when the
/// services, or one service's nodes, cannot be read.
fn nodes_listed_by_services(config: &Config) -> Option<Vec<UniqueNodeId>> {
    let (mut ids, mut unread) = (Vec::new(), false);
    let listed = ipc::Service::list(config, |s| {
        match &s.dynamic_details {
            Some(d) => ids.extend(d.nodes.iter().map(|n| match n {
                NodeState::Alive(v) => *v.id(),
                NodeState::Dead(v) => *v.id(),
                NodeState::Inaccessible(id) | NodeState::Undefined(id) => *id,
            })),
            None => unread = true,
        }
        CallbackProgression::Continue
    });
    listed.ok().filter(|()| !unread).map(|()| ids)
}

/// One service as `mimic frames list` shows it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ServiceInfo {
    pub name: String,
    /// publish_subscribe, event, request_response, blackboard
    pub pattern: &'static str,
    /// Nodes attached, alive and dead.
    pub nodes: usize,
    pub dead_nodes: usize,
    /// Ports now attached, for mimic's frame services: publishers and subscribers,
    /// or notifiers and listeners. `None` for services of other programs, whose
    /// types this program cannot open.
    pub senders: Option<usize>,
    pub receivers: Option<usize>,
}

/// Every iceoryx2 service on this host.
pub fn services() -> Result<Vec<ServiceInfo>, IpcError> {
    // made first: it cleans up after dead nodes, so that the list is of what is there
    let node = crate::frames::node()?;
    let mut out = Vec::new();
    ipc::Service::list(Config::global_config(), |s| {
        let pattern = match s.static_details.messaging_pattern() {
            Pattern::PublishSubscribe(_) => "publish_subscribe",
            Pattern::Event(_) => "event",
            Pattern::RequestResponse(_) => "request_response",
            _ => "other",
        };
        let nodes = s.dynamic_details.as_ref().map(|d| d.nodes.as_slice()).unwrap_or_default();
        let dead = nodes.iter().filter(|n| matches!(n, NodeState::Dead(_))).count();
        out.push(ServiceInfo { name: s.static_details.name().to_string(), pattern, nodes: nodes.len(), dead_nodes: dead, senders: None, receivers: None });
        CallbackProgression::Continue
    })
    .map_err(|e| IpcError::new(format!("cannot list iceoryx2 services: {e:?}")))?;
    for s in out.iter_mut().filter(|s| s.name.starts_with(crate::PREFIX)) {
        let Ok((frames, events)) = crate::frames::open_services(&node, &s.name[crate::PREFIX.len()..]) else { continue };
        let counts = match s.pattern {
            "publish_subscribe" => (frames.dynamic_config().number_of_publishers(), frames.dynamic_config().number_of_subscribers()),
            _ => (events.dynamic_config().number_of_notifiers(), events.dynamic_config().number_of_listeners()),
        };
        (s.senders, s.receivers) = (Some(counts.0), Some(counts.1));
    }
    out.sort_by(|a, b| (&a.name, a.pattern).cmp(&(&b.name, b.pattern)));
    Ok(out)
}
