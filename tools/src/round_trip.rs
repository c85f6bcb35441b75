//! The floor under a YARP tcp round trip: two processes on one blocking loopback
//! TCP connection (Nagle off), the client sending 16 bytes (a size and a counter)
//! and the server answering with that many bytes, as `yarp latency-test` asks a
//! frame and gets it back with its payload. No encoding, no port, no runtime:
//! what no YARP implementation between two processes can beat. The same again on
//! one-thread tokio runtimes (the async runtime mimic's ports run on) is the floor
//! under any port built on that runtime: the difference is the runtime's own.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::process::{Command, Stdio};
use std::time::Instant;

use tokio::io::{AsyncReadExt, AsyncWriteExt};

/// The most the floor will answer with: YARP's own latency test goes to 1 MB frames.
pub const MAX_SIZE: usize = 16 << 20;

/// How both processes wait on their socket.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Wait {
    /// Blocking reads and writes: the bare floor.
    Blocking,
    /// The same awaited on one-thread tokio runtimes (epoll and a task's wake-up).
    Tokio,
}

impl Wait {
    pub fn name(self) -> &'static str {
        match self {
            Wait::Blocking => "blocking",
            Wait::Tokio => "tokio",
        }
    }
}

/// A request: the size to answer with, and a counter.
fn ask(size: usize, n: u64) -> [u8; 16] {
    let mut ask = [0u8; 16];
    ask[..8].copy_from_slice(&(size as u64).to_le_bytes());
    ask[8..].copy_from_slice(&n.to_le_bytes());
    ask
}

/// The size a request asks for, if within [`MAX_SIZE`]: past it nothing is
/// allocated, and the connection ends.
fn asked(ask: &[u8; 16]) -> Option<usize> {
    let size = u64::from_le_bytes(ask[..8].try_into().unwrap_or_default());
    usize::try_from(size).ok().filter(|&n| n <= MAX_SIZE)
}

fn one_thread() -> Result<tokio::runtime::Runtime, String> {
    tokio::runtime::Builder::new_current_thread().enable_io().build().map_err(|e| format!("cannot start a runtime: {e}"))
}

/// Round trips, in nanoseconds, of `frames` requests answered with `size` bytes each,
/// one list a size, against a server in a child process started as `server` (which
/// waits as `wait` says, as this side does).
pub fn measure(server: &mut Command, sizes: &[usize], frames: usize, wait: Wait) -> Result<Vec<Vec<u64>>, String> {
    if let Some(s) = sizes.iter().find(|&&s| s == 0 || s > MAX_SIZE) {
        return Err(format!("size {s}: give 1 to {MAX_SIZE} bytes"));
    }
    let mut child = server.stdout(Stdio::piped()).spawn().map_err(|e| format!("cannot start the echo server: {e}"))?;
    let result = (|| {
        let mut line = String::new();
        let out = child.stdout.take().ok_or("the echo server has no stdout")?;
        BufReader::new(out).read_line(&mut line).map_err(|e| format!("the echo server: {e}"))?;
        let addr = line.trim();
        if addr.is_empty() {
            return Err("the echo server ended before it listened (its error is above)".to_string());
        }
        let s = TcpStream::connect(addr).map_err(|e| format!("the echo server at {addr:?}: {e}"))?;
        s.set_nodelay(true).map_err(|e| e.to_string())?;
        let mut buf = vec![0u8; sizes.iter().copied().max().unwrap_or(0)];
        let mut all = Vec::with_capacity(sizes.len());
        let answer = |e: std::io::Error| format!("the echo server's answer: {e}");
        match wait {
            Wait::Blocking => {
                let mut s = s;
                for &size in sizes {
                    let mut times = Vec::with_capacity(frames);
                    for n in 0..frames as u64 {
                        let t = Instant::now();
                        s.write_all(&ask(size, n)).map_err(|e| e.to_string())?;
                        s.read_exact(&mut buf[..size]).map_err(answer)?;
                        times.push(t.elapsed().as_nanos() as u64);
                    }
                    all.push(times);
                }
            }
            Wait::Tokio => one_thread()?.block_on(async {
                s.set_nonblocking(true).map_err(|e| e.to_string())?;
                let mut s = tokio::net::TcpStream::from_std(s).map_err(|e| e.to_string())?;
                for &size in sizes {
                    let mut times = Vec::with_capacity(frames);
                    for n in 0..frames as u64 {
                        let t = Instant::now();
                        s.write_all(&ask(size, n)).await.map_err(|e| e.to_string())?;
                        s.read_exact(&mut buf[..size]).await.map_err(answer)?;
                        times.push(t.elapsed().as_nanos() as u64);
                    }
                    all.push(times);
                }
                Ok::<_, String>(())
            })?,
        }
        Ok(all)
    })();
    let _ = child.kill();
    let _ = child.wait();
    result
}

/// Holds this process's thread, and the threads it starts after, to one CPU.
pub fn pin_to(cpu: usize) -> Result<(), String> {
    if cpu >= libc::CPU_SETSIZE as usize {
        return Err(format!("CPU {cpu}: past the {} CPUs a CPU set holds", libc::CPU_SETSIZE));
    }
    // SAFETY: a zeroed cpu_set_t is the empty set, and CPU_SET and
    // sched_setaffinity read and write only that set, whose size is given.
    let pinned = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if pinned != 0 {
        return Err(format!("cannot hold this process to CPU {cpu}: {}", std::io::Error::last_os_error()));
    }
    Ok(())
}

/// The server: prints the address it listens on, then answers one client until it
/// goes, waiting as `wait` says.
pub fn serve(wait: Wait) -> Result<(), String> {
    let listener = TcpListener::bind("127.0.0.1:0").map_err(|e| format!("cannot listen on loopback: {e}"))?;
    println!("{}", listener.local_addr().map_err(|e| e.to_string())?);
    std::io::stdout().flush().map_err(|e| e.to_string())?;
    let (s, _) = listener.accept().map_err(|e| e.to_string())?;
    s.set_nodelay(true).map_err(|e| e.to_string())?;
    let mut answer = Vec::new();
    let mut request = [0u8; 16];
    match wait {
        Wait::Blocking => {
            let mut s = s;
            while s.read_exact(&mut request).is_ok() {
                let Some(size) = asked(&request) else { break };
                answer.resize(size, 0x70);
                if s.write_all(&answer).is_err() {
                    break;
                }
            }
        }
        Wait::Tokio => one_thread()?.block_on(async {
            s.set_nonblocking(true).map_err(|e| e.to_string())?;
            let mut s = tokio::net::TcpStream::from_std(s).map_err(|e| e.to_string())?;
            while s.read_exact(&mut request).await.is_ok() {
                let Some(size) = asked(&request) else { break };
                answer.resize(size, 0x70);
                if s.write_all(&answer).await.is_err() {
                    break;
                }
            }
            Ok::<_, String>(())
        })?,
    }
    Ok(())
}
