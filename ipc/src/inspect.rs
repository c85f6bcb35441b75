//! What is on the host's iceoryx2 system: services, their ports, dead nodes.

use iceoryx2::prelude::*;
use iceoryx2::service::static_config::messaging_pattern::MessagingPattern as Pattern;

use crate::IpcError;

/// Removes what nodes of crashed processes left behind (their ports' slots and
/// memory); returns how many such nodes were cleaned up.
pub fn remove_dead_nodes() -> usize {
    let mut removed = 0;
    let listed = Node::<ipc::Service>::list(Config::global_config(), |state| {
        if let NodeState::Dead(view) = state {
            match view.try_remove_stale_resources() {
                Ok(_) => removed += 1,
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
    /// For publish-subscribe services: publishers and subscribers; for events:
    /// notifiers and listeners.
    pub senders: usize,
    pub receivers: usize,
}

/// Every iceoryx2 service on this host.
pub fn services() -> Result<Vec<ServiceInfo>, IpcError> {
    let mut out = Vec::new();
    ipc::Service::list(Config::global_config(), |s| {
        let (pattern, senders, receivers) = match s.static_details.messaging_pattern() {
            Pattern::PublishSubscribe(c) => ("publish_subscribe", c.max_publishers(), c.max_subscribers()),
            Pattern::Event(c) => ("event", c.max_notifiers(), c.max_listeners()),
            Pattern::RequestResponse(_) => ("request_response", 0, 0),
            _ => ("other", 0, 0),
        };
        let nodes = s.dynamic_details.as_ref().map(|d| d.nodes.as_slice()).unwrap_or_default();
        let dead = nodes.iter().filter(|n| matches!(n, NodeState::Dead(_))).count();
        out.push(ServiceInfo {
            name: s.static_details.name().to_string(),
            pattern,
            nodes: nodes.len(),
            dead_nodes: dead,
            senders,
            receivers,
        });
        CallbackProgression::Continue
    })
    .map_err(|e| IpcError::new(format!("cannot list iceoryx2 services: {e:?}")))?;
    out.sort_by(|a, b| (&a.name, a.pattern).cmp(&(&b.name, b.pattern)));
    Ok(out)
}
