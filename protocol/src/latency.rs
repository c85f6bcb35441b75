//! The protocol of `yarp latency-test` (YARP 3.5's companion), both sides, so that
//! a mimic client can measure a real YARP server and the other way round.
//!
//! The client sends `start <payload size> <use reply>`, then per frame
//! `(counter time)`; the server answers each with the frame plus a string of
//! the requested size, the time it took to append it, and its own counter;
//! `stop` ends a test and `quit` the server. Latency is the round trip less
//! the server's copy time.

use std::time::{Duration, SystemTime, UNIX_EPOCH};

use bytes::{Bytes, BytesMut};

use tokio::sync::mpsc;

use crate::admin::add_request;
use crate::bottle::{encode_item, encode_mixed_head, skim, Bottle, Limits, Value};
use crate::name::NameServer;
use crate::port::{Answer, Incoming, Port, PortError, PortOptions, RpcClient};

pub const SERVER: &str = "/latencyTest/server";
pub const CLIENT: &str = "/latencyTest/client";

/// Seconds since the epoch, as YARP's clock gives them.
pub fn now() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_secs_f64()).unwrap_or(0.0)
}

/// How one test ended on the server.
#[derive(Debug, PartialEq, Eq)]
pub enum ServerEnd {
    Stopped,
    Quit,
    /// `stop` completed (Ctrl-C): the port is closed and unregistered.
    Interrupted,
    /// The client asked for something the server will not do; the test is over.
    Refused(String),
}

/// Bytes of reply the server adds to each frame, at most: what fits in a message.
pub fn max_payload(opts: &PortOptions) -> usize {
    opts.max_message.saturating_sub(1024)
}

/// Serves one test (one client's start to its stop) on [`SERVER`], or until `stop` completes.
pub async fn serve_one<S>(ns: &NameServer, opts: PortOptions, wait: Duration, stop: &mut S) -> Result<ServerEnd, PortError>
where
    S: std::future::Future<Output = ()> + Unpin,
{
    let most = max_payload(&opts);
    let (port, mut inbox) = Port::open(SERVER, ns.clone(), opts).await?;
    let limits = Limits::default();
    // The payload string, encoded once as a list item: each reply refers to it, uncopied.
    let mut payload: Option<Bytes> = None;
    let mut counter: i32 = 0;
    let end = loop {
        let m = tokio::select! {
            m = inbox.recv() => m,
            _ = &mut *stop => break ServerEnd::Interrupted,
        };
        let Some(m) = m else { break ServerEnd::Stopped };
        let b = match m.bottle(&limits) {
            Ok(b) => b,
            Err(e) => break ServerEnd::Refused(format!("{} sent a message that is not a Bottle: {e}", m.from)),
        };
        match (b.0.first().and_then(Value::as_str), payload.is_some()) {
            (Some("start"), false) => {
                let asked = b.0.get(1).and_then(Value::as_i64).unwrap_or(0);
                if asked > most as i64 {
                    break ServerEnd::Refused(format!("{} asked for a payload of {asked} bytes; the most a reply can carry is {most}", m.from));
                }
                let size = asked.max(1) as usize;
                let mut item = BytesMut::new();
                encode_item(&Value::String("p".repeat(size - 1)), &mut item);
                payload = Some(item.freeze());
                if let Some(r) = m.reply {
                    let _ = r.send(Answer::default());
                }
                continue;
            }
            (_, false) => break ServerEnd::Refused(format!("invalid command from {}: a test begins with start", m.from)),
            (Some("stop"), true) => break ServerEnd::Stopped,
            (Some("quit"), true) => break ServerEnd::Quit,
            _ => {}
        }
        // The frame, the payload, the time taken to add it and the counter.
        let t1 = now();
        let body = payload.clone().unwrap_or_default();
        let t2 = now();
        let mut head = BytesMut::new();
        encode_mixed_head(b.0.len() + 3, &mut head);
        b.0.iter().for_each(|v| encode_item(v, &mut head));
        let mut tail = BytesMut::new();
        encode_item(&Value::Float64(t2 - t1), &mut tail);
        encode_item(&Value::Int32(counter), &mut tail);
        counter = counter.wrapping_add(1);
        let answer = Answer(vec![head.freeze(), body, tail.freeze()]);
        match m.reply {
            Some(r) => {
                let _ = r.send(answer);
            }
            None => port.write_bytes(answer.0.concat().into(), None),
        }
        if !wait.is_zero() {
            tokio::time::sleep(wait).await;
        }
    };
    port.close().await?;
    Ok(end)
}

/// One frame's measurement, in milliseconds and seconds as YARP logs them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    pub latency_ms: f64,
    pub copy_time: f64,
}

/// Runs one test of `frames` frames against [`SERVER`] over `carrier` (`tcp` or
/// `fast_tcp`), as `yarp latency-test --client` does, and returns the samples.
/// With `reply` the server answers on the same connection; without (`--no-reply`)
/// the client opens [`CLIENT`] and the server writes back on a connection of its own.
pub async fn client(ns: &NameServer, carrier: &str, frames: usize, payload: usize, wait: Duration, reply: bool) -> Result<Vec<Sample>, PortError> {
    let limits = Limits::default();
    let frame = |i: usize| {
        let sent = now();
        (sent, Bottle(vec![Value::Int32(i as i32), Value::Float64(sent)]))
    };
    let sample = |sent: f64, answer: &[u8]| -> Result<Sample, PortError> {
        let done = now();
        // Only the numbers are read: the payload string is checked, not copied.
        let (items, _) = skim(answer, &limits)?;
        let number = |i: usize| items.get(i).and_then(|item| item.value(&limits).ok()).and_then(|v| v.as_f64());
        let time = number(1).unwrap_or(sent);
        let copy_time = number(3).unwrap_or(0.0);
        Ok(Sample { latency_ms: (done - time - copy_time) * 1000.0, copy_time })
    };
    // Connect, start and take the first frame until that works: the server may still
    // be closing the port of the previous test, which takes `start` and never answers.
    let (mut link, first) = loop {
        let attempt = async {
            let mut link = Link::open(ns, carrier, reply).await?;
            // `start` goes as plain data, as YARP's client sends it: its server reads it without replying.
            link.send(&Bottle(vec![Value::String("start".into()), Value::Int32(payload as i32), Value::Int32(reply.into())])).await?;
            let (sent, b) = frame(0);
            let answer = link.round_trip(&b).await?;
            Ok::<_, PortError>((link, sample(sent, &answer)?))
        };
        match attempt.await {
            Ok(ok) => break ok,
            Err(e) => {
                eprintln!("Waiting for connection.. ({e})");
                tokio::time::sleep(Duration::from_millis(500)).await;
            }
        }
    };
    let mut samples = Vec::with_capacity(frames);
    samples.push(first);
    for i in 1..frames {
        if !wait.is_zero() {
            tokio::time::sleep(wait).await;
        }
        let (sent, b) = frame(i);
        let answer = link.round_trip(&b).await?;
        samples.push(sample(sent, &answer)?);
    }
    link.send(&Bottle(vec![Value::String("stop".into())])).await?;
    link.close().await?;
    // The server closes its port and opens it again for the next test; give it the
    // half second YARP's client gives it.
    tokio::time::sleep(Duration::from_millis(500)).await;
    Ok(samples)
}

/// How long the client waits for the server's answer to one frame.
const ANSWER_TIMEOUT: Duration = Duration::from_secs(10);

/// The client's way to the server: one RPC connection, or two ports connected both ways.
enum Link {
    Reply(RpcClient),
    Ports(Port, mpsc::Receiver<Incoming>),
}

impl Link {
    async fn open(ns: &NameServer, carrier: &str, reply: bool) -> Result<Link, PortError> {
        if reply {
            return Ok(Link::Reply(RpcClient::connect(ns, CLIENT, &format!("{carrier}:/{SERVER}")).await?));
        }
        let (port, inbox) = Port::open(CLIENT, ns.clone(), PortOptions::default()).await?;
        let connected = async {
            port.connect(&format!("{carrier}:/{SERVER}")).await?;
            let mut admin = RpcClient::connect(ns, "admin", SERVER).await?;
            let answer = admin.admin(&add_request(&format!("{carrier}:/{CLIENT}"))).await;
            admin.close().await?;
            match answer?.0.first().and_then(Value::as_i64) {
                Some(0) => Ok(()),
                _ => Err(PortError::Refused(format!("{SERVER} did not connect back to {CLIENT}"))),
            }
        };
        match connected.await {
            Ok(()) => Ok(Link::Ports(port, inbox)),
            Err(e) => {
                port.close().await?;
                Err(e)
            }
        }
    }

    /// Sends data that wants no answer.
    async fn send(&mut self, b: &Bottle) -> Result<(), PortError> {
        match self {
            Link::Reply(rpc) => rpc.send_only(b).await,
            Link::Ports(port, _) => {
                port.write_waiting(b).await;
                Ok(())
            }
        }
    }

    /// Sends a frame and returns the server's answer, undecoded.
    async fn round_trip(&mut self, b: &Bottle) -> Result<Bytes, PortError> {
        let answer = async {
            match self {
                Link::Reply(rpc) => rpc.call_raw(b).await,
                Link::Ports(port, inbox) => {
                    port.write_waiting(b).await;
                    inbox.recv().await.map(|m| m.payload).ok_or_else(|| PortError::Refused(format!("{CLIENT} closed")))
                }
            }
        };
        tokio::time::timeout(ANSWER_TIMEOUT, answer).await.map_err(|_| PortError::Refused(format!("no answer from {SERVER} within {ANSWER_TIMEOUT:?}")))?
    }

    async fn close(self) -> Result<(), PortError> {
        match self {
            Link::Reply(rpc) => rpc.close().await,
            Link::Ports(port, _) => port.close().await,
        }
    }
}

/// The payload sizes of `--multitest (min max)`: 1 2 4 8 10 20 40 80 100 ... within the bounds.
pub fn multitest_sizes(min: f64, max: f64) -> Vec<usize> {
    let mut sizes = Vec::new();
    let mut val: i64 = 1;
    for pot in 1..10u32 {
        for _ in 0..4 {
            if val as f64 >= min && val as f64 <= max {
                sizes.push(val as usize);
            }
            val *= 2;
        }
        val -= val % 10i64.pow(pot);
    }
    sizes
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn multitest_sizes_follow_yarps_sequence() {
        assert_eq!(&multitest_sizes(1.0, 1000.0)[..], &[1, 2, 4, 8, 10, 20, 40, 80, 100, 200, 400, 800, 1000]);
    }
}
