//! A name server just good enough for tests of ports on loopback: it records
//! `register` and answers `query` in yarpserver's words, and ends every other
//! reply at once.

use std::collections::HashMap;
use std::io::{BufRead, BufReader, Write};
use std::net::TcpListener;
use std::sync::{Arc, Mutex};

use mimic_protocol::name::NameServer;

pub fn name_server() -> NameServer {
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind the test name server");
    let addr = listener.local_addr().expect("addr");
    let names: Arc<Mutex<HashMap<String, String>>> = Arc::default();
    std::thread::spawn(move || {
        for stream in listener.incoming().flatten() {
            let names = names.clone();
            std::thread::spawn(move || {
                let mut line = String::new();
                let mut reader = BufReader::new(&stream);
                if reader.read_line(&mut line).is_err() {
                    return;
                }
                let words: Vec<&str> = line.split_whitespace().collect();
                let mut reply = String::new();
                let mut names = names.lock().expect("names");
                match words.get(1..) {
                    Some(["register", name, carrier, host, port, ..]) => {
                        let entry = format!("registration name {name} ip {host} port {port} type {carrier}\n");
                        names.insert(name.to_string(), entry.clone());
                        reply.push_str(&entry);
                    }
                    Some(["query", name, ..]) => reply.push_str(names.get(*name).map_or("", String::as_str)),
                    Some(["unregister", name, ..]) => {
                        names.remove(*name);
                    }
                    _ => {}
                }
                reply.push_str("*** end of message\n");
                let _ = (&stream).write_all(reply.as_bytes());
            });
        }
    });
    NameServer::at(addr)
}
