//! `mimic yarp ...`: look at and drive a YARP network without YARP installed,
//! with text in and out like the YARP companion's.

use clap::{Args, Subcommand};
use mimic_protocol::admin;
use mimic_protocol::bottle::{Bottle, Limits, Value};
use mimic_protocol::name::NameServer;
use mimic_protocol::port::{Port, PortError, PortOptions, RpcClient};
use mimic_protocol::text::{from_text, to_text};
use tokio::io::AsyncBufReadExt;

/// Talk to a YARP network: read, write, rpc, name server, connections.
#[derive(Debug, Args)]
pub struct YarpArgs {
    /// The name server to use, instead of the one YARP's configuration names; the host
    /// may be a name (icubsrv:10000).
    #[arg(long, value_name = "HOST:PORT", global = true)]
    pub name_server: Option<String>,
    /// The YARP namespace whose name server to use, as `yarp namespace` sets it: its file
    /// is yarp.conf for /root, _icub.conf for /icub, in $YARP_CONFIG_HOME (else
    /// ~/.config/yarp). Default: $YARP_NAMESPACE, else yarp_namespace.conf, else /root.
    #[arg(long, value_name = "NS", global = true)]
    pub namespace: Option<String>,
    #[command(subcommand)]
    pub command: YarpCommand,
}

#[derive(Debug, Subcommand)]
pub enum YarpCommand {
    /// Open PORT and print every Bottle that arrives, one a line (like `yarp read`).
    Read {
        /// The name of the port to open, e.g. /mimic/read.
        port: String,
        /// A port whose output to connect to PORT first, e.g. /icub/cam/left.
        src: Option<String>,
        /// Print each message's envelope (e.g. sequence number and time) on a line before it.
        #[arg(long)]
        envelope: bool,
    },
    /// Open PORT and send every line of standard input as a Bottle (like `yarp write`).
    Write {
        /// The name of the port to open, e.g. /mimic/write.
        port: String,
        /// Ports to connect it to first.
        dest: Vec<String>,
    },
    /// Send every line of standard input to the RPC port PORT and print the replies (like `yarp rpc`).
    /// A server that closes the connection before it answers is connected to again and asked
    /// again, up to 3 times, as `yarp rpc` does: a port crowded with connections makes room by
    /// closing the one silent longest.
    Rpc {
        /// The RPC port, e.g. /icub/cartesianController/left_arm/rpc:i.
        port: String,
    },
    /// Ask the name server.
    Name {
        #[command(subcommand)]
        command: NameCommand,
    },
    /// Make SRC send its output to DEST (like `yarp connect`), optionally with a carrier.
    Connect {
        /// The port that sends.
        src: String,
        /// The port that receives.
        dest: String,
        /// The carrier SRC is to use (YARP's own ports take the others too; mimic's ports
        /// send tcp and fast_tcp). Default: what DEST registered, usually tcp.
        #[arg(value_parser = ["tcp", "fast_tcp", "udp", "mcast", "text", "text_ack", "shmem", "unix_stream"])]
        carrier: Option<String>,
    },
    /// Stop SRC sending to DEST (like `yarp disconnect`).
    Disconnect {
        /// The port that sends.
        src: String,
        /// The port that receives.
        dest: String,
    },
    /// Round-trip latency, speaking `yarp latency-test`'s protocol and taking its options,
    /// so that either side can be real YARP. The client prints YARP's summary line plus
    /// the median and 99th percentile, and writes `<logfile><size>.txt` (latency ms, copy s).
    #[command(name = "latency-test")]
    LatencyTest(LatencyArgs),
    /// Run a name server in place of yarpserver: real YARP 3 programs and mimic's ports
    /// register, query, list and unregister their names with it, and `yarp clean`
    /// removes the names nothing answers at any more. A name registered
    /// again replaces the old entry (a program restarted after a crash), as yarpserver
    /// does; a name whose address refuses connections when it is asked for (its
    /// program killed) is forgotten rather than handed out. Runs until Ctrl-C or SIGTERM.
    Server {
        /// The address to listen on and to give out as /root's; another host reaches
        /// the server only on an address of an interface it can route to.
        #[arg(long, default_value = "127.0.0.1")]
        ip: std::net::IpAddr,
        /// The port to listen on.
        #[arg(long, default_value_t = 10000)]
        socket: u16,
        /// Write the server's address to the configuration file of the namespace
        /// (yarp.conf, or _icub.conf for /icub) in $YARP_CONFIG_HOME, as
        /// `yarpserver --write` does, so that programs on this host find it.
        #[arg(long)]
        write: bool,
    },
}

#[derive(Debug, Args)]
pub struct LatencyArgs {
    /// Run the server (/latencyTest/server), test after test, until a client sends quit.
    #[arg(long)]
    pub server: bool,
    /// Run the client (/latencyTest/client).
    #[arg(long)]
    pub client: bool,
    /// Frames a test (required with --client).
    #[arg(long)]
    pub nframes: Option<usize>,
    /// Bytes of payload the server adds to each frame (the client gives this, --multitest
    /// or --customtest).
    #[arg(long = "payload_size")]
    pub payload_size: Option<usize>,
    /// Run the sizes 1 2 4 8 10 20 ... between min and max, e.g. "(1000 1000000)"
    /// (alone: from 1 to 800 MB).
    #[arg(long, num_args = 0..=1, default_missing_value = "()")]
    pub multitest: Option<String>,
    /// Run these sizes, e.g. "(1000 230400 921600)".
    #[arg(long)]
    pub customtest: Option<String>,
    /// Seconds the client pauses between frames.
    #[arg(long = "client_wait", default_value_t = 0.0)]
    pub client_wait: f64,
    /// Seconds the server pauses after each frame.
    #[arg(long = "server_wait", default_value_t = 0.0)]
    pub server_wait: f64,
    /// Prefix of the log files.
    #[arg(long, default_value = "log_")]
    pub logfile: String,
    /// The carrier of the client's connection.
    #[arg(long, default_value = "tcp", value_parser = ["tcp", "fast_tcp"])]
    pub protocol: String,
    /// Have the server answer on a connection of its own (server -> client) instead of
    /// replying on the client's connection.
    #[arg(long = "no-reply")]
    pub no_reply: bool,
}

#[derive(Debug, Subcommand)]
pub enum NameCommand {
    /// Every registered port.
    List,
    /// Where one port is.
    Query {
        /// The port's name, e.g. /icub/cam/left.
        port: String,
    },
}

pub fn run(args: YarpArgs) -> Result<(), String> {
    let runtime =
        tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().map_err(|e| format!("cannot start the network runtime: {e}"))?;
    // On a worker, not the calling thread: a message then goes from socket to
    // owner and back without waking another thread.
    let job = runtime.spawn(async move {
        if let YarpCommand::Server { ip, socket, write } = args.command {
            // a server is its own name server: one named would be a mistake taken silently
            if let Some(ns) = &args.name_server {
                return Err(format!("yarp server: --name-server {ns} is for the other commands; the server listens where --ip and --socket say"));
            }
            return server(ip, socket, write, args.namespace.as_deref()).await;
        }
        let ns = NameServer::locate(args.name_server.as_deref(), args.namespace.as_deref()).map_err(|e| e.to_string())?;
        match args.command {
            YarpCommand::Read { port, src, envelope } => read(&ns, &port, src.as_deref(), envelope).await,
            YarpCommand::Write { port, dest } => write(&ns, &port, &dest).await,
            YarpCommand::Rpc { port } => rpc(&ns, &port).await,
            YarpCommand::Name { command: NameCommand::List } => {
                for c in ns.list().await.map_err(|e| e.to_string())? {
                    println!("registration name {} ip {} port {} type {}", c.name, c.host, c.port, c.carrier);
                }
                Ok(())
            }
            YarpCommand::Name { command: NameCommand::Query { port } } => {
                let c = ns.query(&port).await.map_err(|e| e.to_string())?;
                println!("registration name {} ip {} port {} type {}", c.name, c.host, c.port, c.carrier);
                Ok(())
            }
            YarpCommand::Connect { src, dest, carrier } => {
                let target = match carrier {
                    Some(c) => format!("{c}:/{}", admin::split_target(&dest).1),
                    None => dest,
                };
                admin_command(&ns, &src, admin::add_request(&target)).await
            }
            YarpCommand::LatencyTest(args) => latency_test(&ns, args).await,
            YarpCommand::Disconnect { src, dest } => admin_command(&ns, &src, admin::del_request(&dest)).await,
            YarpCommand::Server { .. } => Ok(()),
        }
    });
    runtime.block_on(job).map_err(|e| format!("the network runtime stopped: {e}"))?
}

/// Sends one admin Bottle to `port` and reports YARP's `0 "message"` / `-1 "message"` reply.
async fn admin_command(ns: &NameServer, port: &str, cmd: Bottle) -> Result<(), String> {
    let message = admin(ns, port, cmd).await?;
    println!("Success: {message}");
    Ok(())
}

/// One admin Bottle to `port`: YARP's message on success, `Failure: ...` else.
pub(super) async fn admin(ns: &NameServer, port: &str, cmd: Bottle) -> Result<String, String> {
    let mut client = RpcClient::connect(ns, "admin", port).await.map_err(|e| e.to_string())?;
    let reply = client.admin(&cmd).await.map_err(|e| format!("{port}: {e}"))?;
    let ok = reply.0.first().and_then(Value::as_i64) == Some(0);
    // YARP's messages end in \r\n and may hold several lines: one line for the terminal.
    let message = reply.0.get(1).and_then(Value::as_str).unwrap_or("").lines().map(str::trim).filter(|l| !l.is_empty()).collect::<Vec<_>>().join("; ");
    if ok {
        Ok(message)
    } else {
        Err(format!("Failure: {}", if message.is_empty() { to_text(&reply) } else { message }))
    }
}

async fn read(ns: &NameServer, name: &str, src: Option<&str>, envelope: bool) -> Result<(), String> {
    let (port, mut inbox) = Port::open(name, ns.clone(), PortOptions::default()).await.map_err(|e| e.to_string())?;
    if let Some(src) = src {
        // a port that fails to connect closes, unregistering its name, as yarp read's does
        if let Err(e) = admin_command(ns, src, admin::add_request(name)).await {
            let _ = port.close().await;
            return Err(e);
        }
    }
    let limits = Limits::default();
    loop {
        tokio::select! {
            m = inbox.recv() => {
                let Some(m) = m else { break };
                if envelope {
                    if let Some(e) = &m.envelope {
                        println!("{} ", to_text(&from_text(e).unwrap_or_default()));
                    }
                }
                match m.bottle(&limits) {
                    // `yarp write ... verbatim` sends (code text); code 1 ends the stream.
                    Ok(Bottle(items)) if items.len() == 2 && matches!(items[0], Value::Int32(_)) && items[1].as_str().is_some() => {
                        if items[0].as_i64() == Some(1) {
                            break;
                        }
                        println!("{}", items[1].as_str().unwrap_or_default());
                    }
                    Ok(b) => println!("{}", to_text(&b)),
                    Err(e) => eprintln!("mimic yarp read: {name}: a message from {} is not a Bottle: {e}", m.from),
                }
            }
            _ = stop() => break,
        }
    }
    port.close().await.map_err(|e| e.to_string())
}

/// `mimic yarp server`: serves until Ctrl-C or SIGTERM.
async fn server(ip: std::net::IpAddr, socket: u16, write: bool, namespace: Option<&str>) -> Result<(), String> {
    use mimic_protocol::name;
    let task = mimic_protocol::name_server::NameServerTask::start(std::net::SocketAddr::new(ip, socket)).await.map_err(|e| {
        let hint = match e.kind() {
            std::io::ErrorKind::AddrInUse => "is another name server there? choose another with --socket",
            std::io::ErrorKind::AddrNotAvailable => "no interface of this host has that address: give --ip one that `ip addr` lists",
            std::io::ErrorKind::PermissionDenied => "a port under 1024 needs privileges: choose another with --socket",
            _ => "check --ip and --socket",
        };
        format!("cannot listen on {ip}:{socket}: {e} ({hint})")
    })?;
    let addr = task.addr;
    if write {
        let dir = name::config_home().ok_or("--write: neither YARP_CONFIG_HOME nor HOME is set")?;
        let file = dir.join(name::config_file_name(&name::namespace(namespace)));
        std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        super::write_atomic(&file, &format!("{} {} yarp\n", addr.ip(), addr.port()))?;
        eprintln!("mimic yarp server: wrote {}", file.display());
    }
    eprintln!("mimic yarp server: name server at {addr}");
    stop().await;
    let stats = &task.stats;
    let n = |c: &std::sync::atomic::AtomicU64| c.load(std::sync::atomic::Ordering::Relaxed);
    eprintln!("mimic yarp server: stopped after {} commands ({} bad peers)", n(&stats.commands), n(&stats.bad_peers));
    task.stop();
    Ok(())
}

/// Ctrl-C or SIGTERM: either ends a command cleanly, unregistering its port.
async fn stop() {
    mimic_protocol::signal::ctrl_c_or_term().await;
}

async fn write(ns: &NameServer, name: &str, dests: &[String]) -> Result<(), String> {
    let (port, _inbox) = Port::open(name, ns.clone(), PortOptions::default()).await.map_err(|e| e.to_string())?;
    for d in dests {
        match port.connect(d).await {
            Ok(msg) => eprintln!("mimic yarp write: {msg}"),
            Err(e) => {
                let _ = port.close().await;
                return Err(format!("{name} -> {d}: {e}"));
            }
        }
    }
    let mut lines = tokio::io::BufReader::new(tokio::io::stdin()).lines();
    loop {
        tokio::select! {
            line = lines.next_line() => {
                let Some(line) = line.map_err(|e| format!("standard input: {e}"))? else { break };
                match from_text(&line) {
                    Ok(b) => port.write_waiting(&b).await,
                    Err(e) => eprintln!("mimic yarp write: not sent: {e}"),
                }
            }
            _ = stop() => break,
        }
    }
    port.close().await.map_err(|e| e.to_string())
}

/// How many times `mimic yarp rpc` connects again to a server that closed the connection.
const RPC_RETRIES: usize = 3;

async fn rpc(ns: &NameServer, target: &str) -> Result<(), String> {
    let mut client = RpcClient::connect(ns, "anon_rpc", target).await.map_err(|e| e.to_string())?;
    let mut lines = tokio::io::BufReader::new(tokio::io::stdin()).lines();
    while let Some(line) = lines.next_line().await.map_err(|e| format!("standard input: {e}"))? {
        let cmd = from_text(&line).map_err(|e| e.to_string())?;
        let mut reply = client.call(&cmd).await;
        // a server that closed the connection (restarted, or making room in a crowd of
        // connections) is connected again and asked again, as `yarp rpc` does
        for _ in 0..RPC_RETRIES {
            match &reply {
                Err(PortError::Io(_) | PortError::Closed) => {}
                _ => break,
            }
            eprintln!("Target disappeared, reconnecting...");
            tokio::time::sleep(std::time::Duration::from_millis(50)).await;
            client = match RpcClient::connect(ns, "anon_rpc", target).await {
                Ok(c) => c,
                Err(e) => {
                    reply = Err(e);
                    continue;
                }
            };
            reply = client.call(&cmd).await;
        }
        let reply = reply.map_err(|e| format!("{target}: {e}"))?;
        let mut shown = String::new();
        if reply.0.first().is_some_and(|v| v.is_vocab("many")) {
            shown.push_str("Responses:\n");
            for v in &reply.0[1..] {
                match v.as_str() {
                    Some(s) => shown.push_str(&format!("  {s}\n")),
                    None => shown.push_str(&format!("  {}\n", to_text(&Bottle(vec![v.clone()])))),
                }
            }
        } else {
            shown.push_str(&format!("Response: {}\n", to_text(&reply)));
        }
        // a reader that went (`| head`) ends the session, as it ends `yarp rpc`
        let mut out = std::io::stdout().lock();
        if std::io::Write::write_all(&mut out, shown.as_bytes()).and_then(|_| std::io::Write::flush(&mut out)).is_err() {
            break;
        }
    }
    let _ = client.close().await;
    Ok(())
}

async fn latency_test(ns: &NameServer, args: LatencyArgs) -> Result<(), String> {
    use mimic_protocol::latency;
    let pause = |s: f64| std::time::Duration::from_secs_f64(s.max(0.0));
    if args.server == args.client {
        return Err("latency-test: give exactly one of --server and --client".into());
    }
    if args.server {
        let opts = PortOptions::default();
        let mut stop = std::pin::pin!(stop());
        for n in 0.. {
            let end = latency::serve_one(ns, opts.clone(), pause(args.server_wait), &mut stop).await.map_err(|e| format!("latency-test server: {e}"))?;
            match end {
                latency::ServerEnd::Stopped => println!("Test {n} complete"),
                latency::ServerEnd::Quit => {
                    println!("Test {n} complete, quitting");
                    break;
                }
                latency::ServerEnd::Interrupted => break,
                latency::ServerEnd::Refused(why) => eprintln!("Test {n} refused: {why}"),
            }
        }
        return Ok(());
    }
    if !matches!(args.protocol.as_str(), "tcp" | "fast_tcp") {
        return Err(format!("latency-test: --protocol {}: this client speaks tcp and fast_tcp", args.protocol));
    }
    let frames = args.nframes.ok_or("latency-test: --nframes is required with --client")?;
    let list = |s: &str| -> Result<Vec<f64>, String> {
        let b = from_text(s).map_err(|e| e.to_string())?;
        let items = b.0.first().and_then(Value::as_list).map(|l| l.to_vec()).unwrap_or(b.0);
        items.iter().map(|v| v.as_f64().ok_or_else(|| format!("latency-test: {s:?}: not a list of numbers"))).collect()
    };
    let sizes: Vec<usize> = match (args.payload_size, &args.multitest, &args.customtest) {
        (Some(n), None, None) => vec![n],
        (None, Some(m), None) => {
            let v = list(m)?;
            let (lo, hi) = if v.len() == 2 { (v[0], v[1]) } else { (1.0, 8e8) };
            latency::multitest_sizes(lo, hi)
        }
        (None, None, Some(c)) => list(c)?.into_iter().map(|v| v as usize).collect(),
        _ => return Err("latency-test: give one of --payload_size, --multitest and --customtest".into()),
    };
    for size in sizes {
        let samples = latency::client(ns, &args.protocol, frames, size, pause(args.client_wait), !args.no_reply)
            .await
            .map_err(|e| format!("latency-test client: {e}"))?;
        let ms: Vec<f64> = samples.iter().map(|s| s.latency_ms).collect();
        let n = ms.len().max(1) as f64;
        let mean = ms.iter().sum::<f64>() / n;
        let stdev = (ms.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
        let mut sorted = ms.clone();
        sorted.sort_by(f64::total_cmp);
        let pct = |p: f64| sorted.get(((p * sorted.len() as f64).ceil() as usize).saturating_sub(1)).copied().unwrap_or(0.0);
        println!(
            "Processed {} frames of {size} bytes, average latency {mean:.3}[ms], max {:.3}[ms], min {:.3}[ms], stdev {stdev:.3}[ms], p50 {:.3}[ms], p99 {:.3}[ms]",
            ms.len(),
            sorted.last().copied().unwrap_or(0.0),
            sorted.first().copied().unwrap_or(0.0),
            pct(0.5),
            pct(0.99),
        );
        let file = format!("{}{size}.txt", args.logfile);
        let log: String = samples.iter().map(|s| format!("{} {}\n", s.latency_ms, s.copy_time)).collect();
        std::fs::write(&file, log).map_err(|e| format!("{file}: {e}"))?;
        println!("Test complete. Data saved to file: {file}");
    }
    Ok(())
}
