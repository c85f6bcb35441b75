//! The protocol of `yarp latency-test` (YARP 3.5's companion), both sides, so that
//! a mimic client can measure a real YARP server and the other way round.
//!
//! The client sends `start <payload size> <use reply>`, then per frame
//! `(counter time)`; the server answers each with the frame plus a string of
//! the requested size, the time it took to append it, and its own counter;
//! `stop` ends a test and `quit` the server. Latency is the round trip less
//! the server's copy time.

use std::time::{Duration, SystemTime, UNIX_EPOCH};

use crate::bottle::{Bottle, Limits, Value};
use crate::name::NameServer;
use crate::port::{Port, PortError, PortOptions, RpcClient};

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
}

/// Serves one test (one client's start to its stop) on [`SERVER`].
pub async fn serve_one(ns: &NameServer, opts: PortOptions, wait: Duration) -> Result<ServerEnd, PortError> {
    let (port, mut inbox) = Port::open(SERVER, ns.clone(), opts).await?;
    let limits = Limits::default();
    let mut payload: Option<Value> = None;
    let mut counter: i32 = 0;
    let end = loop {
        let Some(m) = inbox.recv().await else { break ServerEnd::Stopped };
        let mut b = m.bottle(&limits)?;
        let first = b.0.first().and_then(Value::as_str).map(str::to_string);
        match (first.as_deref(), payload.is_some()) {
            (Some("start"), false) => {
                let size = b.0.get(1).and_then(Value::as_i64).unwrap_or(0).clamp(1, 1 << 30) as usize;
                payload = Some(Value::String("p".repeat(size - 1)));
                if let Some(r) = m.reply {
                    let _ = r.send(Bottle::default());
                }
                continue;
            }
            (_, false) => return Err(PortError::Refused("Invalid command received from the client".into())),
            (Some("stop"), true) => break ServerEnd::Stopped,
            (Some("quit"), true) => break ServerEnd::Quit,
            _ => {}
        }
        let t1 = now();
        if let Some(p) = &payload {
            b.0.push(p.clone());
        }
        let t2 = now();
        b.0.push(Value::Float64(t2 - t1));
        b.0.push(Value::Int32(counter));
        counter = counter.wrapping_add(1);
        match m.reply {
            Some(r) => {
                let _ = r.send(b);
            }
            None => port.write(&b, None),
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

/// Runs one test of `frames` frames against [`SERVER`] with replies over `carrier`
/// (`tcp` or `fast_tcp`), as `yarp latency-test --client` does, and returns the samples.
pub async fn client(ns: &NameServer, carrier: &str, frames: usize, payload: usize, wait: Duration) -> Result<Vec<Sample>, PortError> {
    let target = format!("{carrier}:/{SERVER}");
    let mut rpc = loop {
        match RpcClient::connect(ns, CLIENT, &target).await {
            Ok(c) => break c,
            Err(_) => {
                eprintln!("Waiting for connection..");
                tokio::time::sleep(Duration::from_millis(500)).await;
            }
        }
    };
    // `start` goes as plain data, as YARP's client sends it: its server reads it without replying.
    let start = Bottle(vec![Value::String("start".into()), Value::Int32(payload as i32), Value::Int32(1)]);
    rpc.send_only(&start).await?;
    let mut samples = Vec::with_capacity(frames);
    for i in 0..frames {
        let sent = now();
        let reply = rpc.call(&Bottle(vec![Value::Int32(i as i32), Value::Float64(sent)])).await?;
        let done = now();
        let time = reply.0.get(1).and_then(Value::as_f64).unwrap_or(sent);
        let copy_time = reply.0.get(3).and_then(Value::as_f64).unwrap_or(0.0);
        samples.push(Sample { latency_ms: (done - time - copy_time) * 1000.0, copy_time });
        if !wait.is_zero() {
            tokio::time::sleep(wait).await;
        }
    }
    // YARP's server reads `stop` without replying; write it as data that wants no answer.
    rpc.send_only(&Bottle(vec![Value::String("stop".into())])).await?;
    rpc.close().await?;
    // The server closes its port and opens it again for the next test; give it the
    // half second YARP's client gives it, so that the next test finds the new one.
    tokio::time::sleep(Duration::from_millis(500)).await;
    Ok(samples)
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
