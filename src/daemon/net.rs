//! The daemon's side of the network: RPC messages into the control loop,
//! signals, and the connections it keeps trying until they are made (the arm,
//! a YARP camera source). Bridges into the loop never wait on it.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Weak};
use std::time::Duration;

use crossbeam_channel::Sender;
use mimic_protocol::bottle::{Limits as WireLimits, Value};
use mimic_protocol::name::NameServer;
use mimic_protocol::port::{Answer, Port, PortOptions};

use super::arm::Arm;
use super::event::{Event, ReplyId};
use super::lease::Lease;
use super::rpc::{self, fail};
use super::run::{Input, Replies};

/// RPC messages to requests; what does not parse is answered here at once.
pub async fn serve_rpc(mut inbox: tokio::sync::mpsc::Receiver<mimic_protocol::port::Incoming>, ctl: Sender<Input>, replies: Replies) {
    let mut next: ReplyId = 1;
    while let Some(m) = inbox.recv().await {
        let request = m.bottle(&WireLimits::default()).map_err(|e| format!("not a Bottle: {e}")).and_then(|b| rpc::parse(&b));
        let Some(reply) = m.reply else {
            // a plain write (yarp write): carried out, nobody to answer
            if let Ok(request) = request {
                next += 1;
                let _ = ctl.send(Input::Event(Event::Rpc { id: next, request, peer: m.peer }));
            }
            continue;
        };
        match request {
            Ok(request) => {
                next += 1;
                if let Ok(mut r) = replies.lock() {
                    r.insert(next, reply);
                }
                let _ = ctl.send(Input::Event(Event::Rpc { id: next, request, peer: m.peer }));
            }
            Err(e) => {
                let _ = reply.send(Answer::from(&fail(e)));
            }
        }
    }
}

pub async fn signals(ctl: Sender<Input>) {
    let why = mimic_protocol::signal::ctrl_c_or_term().await;
    let _ = ctl.send(Input::Quit(why));
}

/// Tries to open the arm every 2 s until it opens or the daemon quits.
pub async fn open_arm(ns: NameServer, local: String, remote: String, opts: PortOptions, lease: Lease, ctl: Sender<Input>, quit: Arc<AtomicBool>) {
    let mut said = false;
    while !quit.load(Ordering::Relaxed) {
        match Arm::open(&ns, &local, &remote, opts.clone(), Some(lease.clone())).await {
            Ok(arm) => {
                let _ = ctl.send(Input::Arm(Arc::new(arm)));
                return;
            }
            Err(e) if !said => {
                tracing::warn!("arm: {e}; trying again every 2 s");
                said = true;
            }
            Err(e) => tracing::debug!("arm: {e}"),
        }
        tokio::time::sleep(Duration::from_secs(2)).await;
    }
}

/// Keeps a YARP image source sending to our input port `to`: asks it to, and
/// asks again every 2 s while no connection from it is in (a camera that
/// restarts comes back), until the daemon quits or the port closes.
pub async fn connect_source(ns: NameServer, from: String, to: Weak<Port>, quit: Arc<AtomicBool>) {
    let source = mimic_protocol::admin::split_target(&from).1;
    let (mut connected, mut said) = (false, false);
    while !quit.load(Ordering::Relaxed) {
        let Some(port) = to.upgrade() else { return };
        let (name, sending) = (port.name().to_string(), port.inputs().contains(&source));
        drop(port);
        if sending != connected {
            connected = sending;
            if sending {
                tracing::info!("camera: {from} -> {name} connected");
            } else {
                tracing::warn!("camera: {from} no longer sends to {name}; asking it again every 2 s");
            }
        }
        if !sending {
            match ask_to_send(&ns, &from, &name).await {
                Ok(true) => {}
                Ok(false) => tracing::debug!("camera: {from} refused to send to {name}"),
                Err(e) if !said => {
                    tracing::warn!("camera: cannot reach {from} ({e}); trying again every 2 s");
                    said = true;
                }
                Err(e) => tracing::debug!("camera: {from}: {e}"),
            }
        }
        tokio::time::sleep(Duration::from_secs(2)).await;
    }
}

/// Asks `from` (an admin message, bounded in time) to connect its output to `to`.
async fn ask_to_send(ns: &NameServer, from: &str, to: &str) -> Result<bool, mimic_protocol::port::PortError> {
    let mut admin = mimic_protocol::port::RpcClient::connect(ns, &format!("{to}/admin"), from).await?;
    let reply = admin.admin(&mimic_protocol::admin::add_request(to)).await?;
    let _ = admin.close().await;
    Ok(reply.0.first().and_then(Value::as_i64) == Some(0))
}
