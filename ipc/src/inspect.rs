//! What is on the host's iceoryx2 system: services, their ports, dead nodes.

use iceoryx2::node::NodeCleanupFailure;
use iceoryx2::prelude::*;
use iceoryx2::service::static_config::messaging_pattern::MessagingPattern as Pattern;

use crate::IpcError;

/// Removes what nodes of crashed processes left behind (their ports' slots and
/// memory); returns how many such nodes were cleaned up.
pub fn remove_dead_nodes() -> usize {
    // iceoryx2's own log: errors only, unless IOX2_LOG_LEVEL says otherwise.
    set_log_level_from_env_or(LogLevel::Error);
    let mut removed = 0;
    let listed = Node::<ipc::Service>::list(Config::global_config(), |state| {
        if let NodeState::Dead(view) = state {
            match view.try_remove_stale_resources() {
                Ok(_) => removed += 1,
                // another process (a camera starting beside a subscriber) is at it already
                Err(NodeCleanupFailure::AnotherInstanceIsCleaningUpTheNode) => {}
                Err(e) => tracing::warn!("cannot clean up after a dead iceoryx2 node: {e:?}"),
            }
        }
        CallbackProgression::Continue
    });
    if let Err(e) = listed {
        tracing::warn!("cannot list iceoryx2 nodes: {e:?}");
    }
    if removed > 0 {
        tracing::info!("cleaned up after {removed} dead iceoryx2 node(s)");
    }
    removed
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
    let mut out = Vec::new();
    let mut node = None;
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
        if node.is_none() {
            node = Some(crate::frames::node()?);
        }
        let Some(node) = &node else { continue };
        let Ok((frames, events)) = crate::frames::open_services(node, &s.name[crate::PREFIX.len()..]) else { continue };
        let counts = match s.pattern {
            "publish_subscribe" => (frames.dynamic_config().number_of_publishers(), frames.dynamic_config().number_of_subscribers()),
            _ => (events.dynamic_config().number_of_notifiers(), events.dynamic_config().number_of_listeners()),
        };
        (s.senders, s.receivers) = (Some(counts.0), Some(counts.1));
    }
    out.sort_by(|a, b| (&a.name, a.pattern).cmp(&(&b.name, b.pattern)));
    Ok(out)
}
