//! The arm client: the client side of the iCub Cartesian controller, as
//! icub-main's ClientCartesianController opens it. It opens
//! `<local>/{command:o,state:i,events:i,rpc:o}`, asks `get info` (a
//! `server_version` other than "2.0" is refused), connects the three streams
//! (`command:o` over fast_tcp, so that a slow reader never holds the writer),
//! and asks `get ison`, which must be `[ack] [true]`. It then stores the
//! controller's context and sets its in-target tolerance to [`IN_TARGET_TOL`],
//! restoring the context when it closes; a [`Lease`] file keeps the context's id
//! meanwhile, so that a daemon killed before it closes leaves the next one the
//! context to restore. Streaming is fire-and-forget, as on the robot; `stop`
//! goes over RPC and waits for its ack.
//!
//! The first `state:i` message after opening is not trusted (the controller may
//! send a stale pose first); poses come with the time they arrived, so that a
//! watchdog can tell a silent controller. A task takes every state message as
//! it comes, so the pose read is the newest whenever the caller looks.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use mimic_protocol::admin::add_request;
use mimic_protocol::bottle::{Bottle, Limits, Value};
use mimic_protocol::cartesian::{self, Pose, Stream};
use mimic_protocol::name::NameServer;
use mimic_protocol::port::{Incoming, Port, PortError, PortOptions, RpcClient};

use super::lease::{Hold, Lease, LeaseError, Left};

#[derive(Debug, thiserror::Error)]
pub enum ArmError {
    #[error("{port}: {source}")]
    Port { port: String, source: PortError },
    #[error("{remote}: {detail}")]
    Refused { remote: String, detail: String },
    #[error("{remote}: no answer within {0:?}", TIMEOUT)]
    Timeout { remote: String },
}

/// The in-target tolerance (m) set while mimic drives the arm. The controller
/// stops the arm once it is this close to its target and starts it from rest at
/// the next: at the default 1 cm a stream slow enough to be followed within 1 cm
/// goes stop and start, each start catching up the distance left at a speed
/// over the stream's own.
pub const IN_TARGET_TOL: f64 = 0.001;

/// How long an RPC to the controller may take.
pub const TIMEOUT: Duration = Duration::from_secs(5);

/// The hand's pose as `state:i` last said, and when it arrived.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmState {
    pub pose: Pose,
    pub at: Instant,
}

/// What the listening tasks keep for the caller.
#[derive(Debug, Default)]
struct Heard {
    /// Whether the first state message, not trusted, has been dropped.
    primed: bool,
    latest: Option<ArmState>,
    /// State messages that were not 7 finite numbers.
    malformed: u64,
    /// Events not yet taken, the oldest dropped past [`MAX_EVENTS`].
    events: VecDeque<(String, f64)>,
}

/// Events kept for a caller that does not take them.
const MAX_EVENTS: usize = 256;

pub struct Arm {
    pub remote: String,
    command: Port,
    state_port: Port,
    events_port: Port,
    rpc: tokio::sync::Mutex<RpcClient>,
    heard: Arc<Mutex<Heard>>,
    /// The controller's context as it was before mimic set its tolerance.
    context: Option<i32>,
    /// The lease naming that context, locked while the arm is open.
    hold: Option<Hold>,
}

impl Arm {
    /// Opens the client ports under `local` (e.g. /mimic/arm) and connects them
    /// to the controller at `remote` (e.g. /icub/cartesianController/left_arm).
    /// With a `lease`, the context mimic stores is named in it until the arm closes.
    pub async fn open(ns: &NameServer, local: &str, remote: &str, opts: PortOptions, lease: Option<Lease>) -> Result<Arm, ArmError> {
        let refused = |detail: String| ArmError::Refused { remote: remote.to_string(), detail };
        // the lease first: an arm another mimic drives is not touched at all
        let lease = match lease.as_ref().map(Lease::take) {
            None => None,
            Some(Ok(taken)) => Some(taken),
            Some(Err(e @ LeaseError::Held { .. })) => return Err(refused(e.to_string())),
            Some(Err(e)) => {
                tracing::warn!("arm: {e}: unlocked, nothing keeps a second mimic off this arm, and if mimic is killed the controller keeps mimic's tolerance until it restarts");
                None
            }
        };
        let port = |name: String| {
            let (ns, opts) = (ns.clone(), opts.clone());
            async move { Port::open(&name, ns, opts).await.map_err(|source| ArmError::Port { port: name, source }) }
        };
        let mut rpc = RpcClient::connect(ns, &format!("{local}/rpc:o"), &format!("{remote}/rpc:i"))
            .await
            .map_err(|source| ArmError::Port { port: format!("{remote}/rpc:i"), source })?;
        let info = call(&mut rpc, remote, &Bottle(vec![vocab("get"), vocab("info")])).await?;
        check_info(&info).map_err(refused)?;
        let (command, _) = port(format!("{local}/command:o")).await?;
        let (state_port, state) = port(format!("{local}/state:i")).await?;
        let (events_port, events) = port(format!("{local}/events:i")).await?;
        command.connect(&format!("fast_tcp:/{remote}/command:i")).await.map_err(|source| ArmError::Port { port: format!("{remote}/command:i"), source })?;
        for (from, to) in [("state:o", "state:i"), ("events:o", "events:i")] {
            let src = format!("{remote}/{from}");
            let mut admin = RpcClient::connect(ns, &format!("{local}/admin"), &src).await.map_err(|source| ArmError::Port { port: src.clone(), source })?;
            let said = tokio::time::timeout(TIMEOUT, admin.admin(&add_request(&format!("{local}/{to}"))))
                .await
                .map_err(|_| ArmError::Timeout { remote: src.clone() })?
                .map_err(|source| ArmError::Port { port: src.clone(), source })?;
            let _ = admin.close().await;
            if said.0.first().and_then(Value::as_i64) != Some(0) {
                return Err(refused(format!("{src} would not connect to {local}/{to}: {}", mimic_protocol::text::to_text(&said))));
            }
        }
        let ison = call(&mut rpc, remote, &Bottle(vec![vocab("get"), vocab("ison")])).await?;
        if ison.0 != [vocab("ack"), vocab("true")] {
            return Err(refused(format!("get ison answered {}: the controller is not connected to its solver", mimic_protocol::text::to_text(&ison))));
        }
        let (context, hold) = settle_tolerance(&mut rpc, remote, lease).await?;
        tracing::info!("arm: connected to {remote}");
        let heard = Arc::new(Mutex::new(Heard::default()));
        tokio::spawn(listen_state(state, heard.clone()));
        tokio::spawn(listen_events(events, heard.clone()));
        Ok(Arm { remote: remote.to_string(), command, state_port, events_port, rpc: tokio::sync::Mutex::new(rpc), heard, context, hold })
    }

    /// Streams a position target: `[go] [xyz] t (x y z)`, not waiting for anything.
    /// Only finite targets are sent.
    pub fn go(&self, xyz: [f64; 3], time: f64) -> bool {
        if !xyz.iter().all(|v| v.is_finite()) || !time.is_finite() {
            return false;
        }
        self.command.write(&Stream::Position { time, xyz }.to_bottle(), None);
        true
    }

    /// Streams a full pose target: `[go] [full] t (x y z ax ay az theta)`. Only finite targets are sent.
    pub fn go_full(&self, xyz: [f64; 3], orientation: [f64; 4], time: f64) -> bool {
        let pose = [xyz[0], xyz[1], xyz[2], orientation[0], orientation[1], orientation[2], orientation[3]];
        if !pose.iter().all(|v| v.is_finite()) || !time.is_finite() {
            return false;
        }
        self.command.write(&Stream::Full { time, pose }.to_bottle(), None);
        true
    }

    /// Stops the arm where it is, and waits for the controller's ack.
    pub async fn stop(&self) -> Result<(), ArmError> {
        let reply = call(&mut *self.rpc.lock().await, &self.remote, &Bottle(vec![vocab("stop")])).await?;
        if reply.0.first() != Some(&vocab("ack")) {
            return Err(ArmError::Refused { remote: self.remote.clone(), detail: format!("stop answered {}", mimic_protocol::text::to_text(&reply)) });
        }
        Ok(())
    }

    /// Any other request, for what the daemon asks rarely (`get done`, `set time`).
    pub async fn call(&self, request: &Bottle) -> Result<Bottle, ArmError> {
        call(&mut *self.rpc.lock().await, &self.remote, request).await
    }

    /// The newest trusted pose, and when it arrived.
    pub fn state(&self) -> Option<ArmState> {
        self.heard.lock().ok().and_then(|h| h.latest)
    }

    /// Peers the arm's ports dropped (malformed, over budget, refused) and panics caught.
    pub fn port_faults(&self) -> u64 {
        [&self.command, &self.state_port, &self.events_port].iter().map(|p| faults(p.stats())).sum()
    }

    /// State messages that were not a pose.
    pub fn malformed(&self) -> u64 {
        self.heard.lock().map(|h| h.malformed).unwrap_or(0)
    }

    /// The events that arrived since the last call: (`motion-onset`, time), ...
    pub fn events(&self) -> Vec<(String, f64)> {
        self.heard.lock().map(|mut h| h.events.drain(..).collect()).unwrap_or_default()
    }

    /// Closes the ports, unregistering them (the controller's connections end with them).
    pub async fn close(self) {
        let mut rpc = self.rpc.into_inner();
        let mut hold = self.hold;
        if let Some(id) = self.context {
            match restore(&mut rpc, &self.remote, id).await {
                // answered, restored or not (a controller that no longer knows the id
                // restarted, and has its own settings): nothing is left to restore
                Ok(restored) => {
                    if restored {
                        tracing::info!("arm: the controller's context {id} restored");
                    }
                    if let Some(Err(e)) = hold.as_mut().map(Hold::clear) {
                        tracing::warn!("arm: could not clear the context lease: {e}");
                    }
                }
                Err(e) if hold.is_some() => tracing::warn!("arm: could not restore the controller's context {id} ({e}): its lease is kept for the next daemon"),
                Err(e) => tracing::warn!("arm: could not restore the controller's context {id}: {e}"),
            }
        }
        drop(hold);
        let _ = rpc.close().await;
        for p in [self.command, self.state_port, self.events_port] {
            let _ = p.close().await;
        }
    }
}

/// Closes `arm` once no one else holds it (a stop in flight may, for up to its
/// [`TIMEOUT`]): its context given back and its lease let go before the next
/// arm opens. Given up after that, the arm is dropped as it is.
pub async fn close_shared(mut arm: Arc<Arm>) {
    let until = Instant::now() + TIMEOUT + Duration::from_secs(1);
    loop {
        match Arc::try_unwrap(arm) {
            Ok(a) => return a.close().await,
            Err(still) if Instant::now() < until => {
                arm = still;
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
            Err(still) => return tracing::warn!("arm: {} still in use after {:?}: dropped without closing", still.remote, TIMEOUT),
        }
    }
}

async fn listen_state(mut state: tokio::sync::mpsc::Receiver<Incoming>, heard: Arc<Mutex<Heard>>) {
    while let Some(m) = state.recv().await {
        let pose = m.bottle(&Limits::default()).ok().as_ref().and_then(cartesian::parse_state);
        let Ok(mut h) = heard.lock() else { return };
        match pose {
            Some(_) if !h.primed => h.primed = true,
            Some(pose) => h.latest = Some(ArmState { pose, at: Instant::now() }),
            None => h.malformed += 1,
        }
    }
}

async fn listen_events(mut events: tokio::sync::mpsc::Receiver<Incoming>, heard: Arc<Mutex<Heard>>) {
    while let Some(m) = events.recv().await {
        let Ok(b) = m.bottle(&Limits::default()) else { continue };
        if let (Some(kind), Some(t)) = (b.0.first().and_then(Value::as_str), b.0.get(1).and_then(Value::as_f64)) {
            let Ok(mut h) = heard.lock() else { return };
            if h.events.len() == MAX_EVENTS {
                h.events.pop_front();
            }
            h.events.push_back((kind.to_string(), t));
        }
    }
}

/// What a port dropped because a peer misbehaved.
pub fn faults(s: &mimic_protocol::port::Stats) -> u64 {
    use std::sync::atomic::Ordering::Relaxed;
    s.bad_peers.load(Relaxed) + s.crowded_out.load(Relaxed) + s.over_budget.load(Relaxed) + s.panics.load(Relaxed)
}

fn vocab(s: &str) -> Value {
    Value::Vocab(mimic_protocol::bottle::vocab(s))
}

/// Stores the controller's context (`[stor]`, its id kept to restore at close,
/// and in the lease held) and sets the in-target tolerance to [`IN_TARGET_TOL`].
/// A context a killed mimic left in the lease is restored first. A controller
/// that refuses either is driven as it is, and the log says what that means.
async fn settle_tolerance(rpc: &mut RpcClient, remote: &str, lease: Option<(Hold, Option<Left>)>) -> Result<(Option<i32>, Option<Hold>), ArmError> {
    let mut hold = match lease {
        Some((mut hold, Some(left))) => {
            take_back(rpc, remote, left, &mut hold).await?;
            Some(hold)
        }
        Some((hold, None)) => Some(hold),
        None => None,
    };
    let stored = call(rpc, remote, &Bottle(vec![vocab("stor")])).await?;
    let context = match stored.0.as_slice() {
        [ack, id] if *ack == vocab("ack") => id.as_i64().and_then(|id| i32::try_from(id).ok()),
        _ => None,
    };
    match (context, hold.as_mut()) {
        (None, _) => tracing::warn!("arm: {remote} stored no context ({}): its settings are left as mimic sets them", mimic_protocol::text::to_text(&stored)),
        (Some(id), Some(hold)) => {
            if let Err(e) = hold.record(id) {
                tracing::warn!("arm: the context lease: {e}: if mimic is killed, the controller keeps mimic's tolerance until it restarts");
            }
        }
        (Some(_), None) => {}
    }
    let set = call(rpc, remote, &Bottle(vec![vocab("set"), vocab("tol"), Value::Float64(IN_TARGET_TOL)])).await?;
    if set.0.first() == Some(&vocab("ack")) {
        tracing::info!("arm: in-target tolerance {} mm while mimic drives the arm", IN_TARGET_TOL * 1000.0);
    } else {
        tracing::warn!(
            "arm: {remote} refused set tol {IN_TARGET_TOL} ({}): at its own tolerance, slow streamed moves may stop and start",
            mimic_protocol::text::to_text(&set)
        );
    }
    Ok((context, hold))
}

/// The context a mimic that did not close `left`, given back to the controller
/// if it still has mimic's tolerance (one that restarted, or was set since, has
/// its own again, and an old id may be another's now). The lease is cleared once
/// the controller has answered; a controller that does not answer leaves it as it
/// was, for the next try.
async fn take_back(rpc: &mut RpcClient, remote: &str, left: Left, hold: &mut Hold) -> Result<(), ArmError> {
    let id = left.context;
    let tol = call(rpc, remote, &Bottle(vec![vocab("get"), vocab("tol")])).await?;
    if tol.0 != [vocab("ack"), Value::Float64(IN_TARGET_TOL)] {
        tracing::info!(
            "arm: a mimic that did not close (pid {}) left context {id}, but {remote} has its own tolerance again ({}): nothing to restore",
            left.pid,
            mimic_protocol::text::to_text(&tol)
        );
        // its stored context is of no more use
        call(rpc, remote, &delete(id)).await?;
    } else if restore(rpc, remote, id).await? {
        tracing::warn!("arm: a mimic that did not close (pid {}) left the controller at its tolerance: context {id} restored first", left.pid);
    }
    if let Err(e) = hold.clear() {
        tracing::warn!("arm: could not clear the context lease: {e}");
    }
    Ok(())
}

/// `[rest] id`, then `[del] (id)`: whether the controller took the context back.
async fn restore(rpc: &mut RpcClient, remote: &str, id: i32) -> Result<bool, ArmError> {
    let r = call(rpc, remote, &Bottle(vec![vocab("rest"), Value::Int32(id)])).await?;
    if r.0.first() != Some(&vocab("ack")) {
        tracing::warn!("arm: restoring the controller's context {id} answered {}", mimic_protocol::text::to_text(&r));
        return Ok(false);
    }
    // the stored context is no longer needed (the real client deletes its own too)
    call(rpc, remote, &delete(id)).await?;
    Ok(true)
}

fn delete(id: i32) -> Bottle {
    Bottle(vec![vocab("del"), Value::List(vec![Value::Int32(id)])])
}

async fn call(rpc: &mut RpcClient, remote: &str, request: &Bottle) -> Result<Bottle, ArmError> {
    tokio::time::timeout(TIMEOUT, rpc.call(request))
        .await
        .map_err(|_| ArmError::Timeout { remote: remote.to_string() })?
        .map_err(|source| ArmError::Port { port: format!("{remote}/rpc:i"), source })
}

/// `get info`'s reply as the real client reads it: a `server_version` other than
/// "2.0" is refused; no version, a `[nack]` or no list only warn.
pub fn check_info(info: &Bottle) -> Result<(), String> {
    let pairs = match (info.0.first(), info.0.get(1).and_then(Value::as_list)) {
        (Some(v), Some(pairs)) if *v == vocab("ack") => pairs,
        _ => {
            tracing::warn!("arm: get info gave {}: going on without a version check", mimic_protocol::text::to_text(info));
            return Ok(());
        }
    };
    let version = pairs.iter().filter_map(Value::as_list).find(|p| p.first().and_then(Value::as_str) == Some("server_version")).and_then(|p| p.get(1));
    match version {
        Some(Value::String(v)) if v == "2.0" => Ok(()),
        Some(v) => Err(format!("server_version {v:?}: this client speaks the controller of icub-main 2.x (\"2.0\")")),
        None => {
            tracing::warn!("arm: get info has no server_version: going on");
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mimic_protocol::text::from_text;

    #[test]
    fn info_is_checked_as_the_real_client_checks_it() {
        assert_eq!(check_info(&cartesian::info("arm", "left_v2.5")), Ok(()));
        assert!(check_info(&from_text("[ack] ((server_version 1.1))").unwrap()).is_err(), "a pre-2.0 server");
        assert!(check_info(&from_text("[ack] ((server_version \"3.0\"))").unwrap()).is_err());
        assert_eq!(check_info(&from_text("[nack]").unwrap()), Ok(()));
        assert_eq!(check_info(&from_text("[ack] ((arm_type left))").unwrap()), Ok(()));
    }
}
