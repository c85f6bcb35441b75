//! A reader that restarts under the same name: the writer connects to the new one,
//! even before it has seen the old one go.

mod support;

use std::time::Duration;

use mimic_protocol::bottle::{Bottle, Limits, Value};
use mimic_protocol::port::{Port, PortOptions};

/// A runtime, a name server and options for ports on loopback.
fn setup() -> (tokio::runtime::Runtime, mimic_protocol::name::NameServer, PortOptions) {
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().expect("runtime");
    (rt, support::name_server(), PortOptions { ip: Some([127, 0, 0, 1].into()), ..PortOptions::default() })
}

#[test]
fn connecting_again_to_a_name_a_new_reader_took_reaches_the_new_reader() {
    let (rt, ns, opts) = setup();
    rt.block_on(async {
        let (writer, _) = Port::open("/src", ns.clone(), opts.clone()).await.expect("writer");
        let (first, mut first_in) = Port::open("/rec", ns.clone(), opts.clone()).await.expect("first reader");
        writer.connect("/rec").await.expect("connect");
        let hello = Bottle(vec![Value::String("one".into())]);
        writer.write(&hello, None);
        let got = tokio::time::timeout(Duration::from_secs(5), first_in.recv()).await.expect("first message").expect("inbox");
        assert_eq!(got.bottle(&Limits::default()).expect("bottle"), hello);
        // the reader goes, and another takes its name at once; nothing was written in between
        first.close().await.expect("close");
        let (_second, mut second_in) = Port::open("/rec", ns.clone(), opts.clone()).await.expect("second reader");
        let said = writer.connect("/rec").await.expect("connect again");
        assert!(!said.contains("already present"), "{said}");
        let again = Bottle(vec![Value::String("two".into())]);
        writer.write(&again, None);
        let got = tokio::time::timeout(Duration::from_secs(5), second_in.recv()).await.expect("the new reader gets the next message").expect("inbox");
        assert_eq!(got.bottle(&Limits::default()).expect("bottle"), again);
        // and the old connection, ending late, does not take the new one with it
        tokio::time::sleep(Duration::from_millis(300)).await;
        writer.write(&again, None);
        assert!(tokio::time::timeout(Duration::from_secs(5), second_in.recv()).await.is_ok(), "the new connection was removed with the old");
        assert_eq!(writer.output_count(), 1);
    });
}

#[test]
fn a_name_a_live_port_holds_is_refused_and_one_taken_over_is_left_to_its_new_holder() {
    let (rt, ns, opts) = setup();
    rt.block_on(async {
        let (first, _) = Port::open("/held", ns.clone(), opts.clone()).await.expect("first");
        match Port::open("/held", ns.clone(), opts.clone()).await {
            Err(e) => assert!(e.to_string().contains("/held is open already"), "{e}"),
            Ok(_) => panic!("a second port took the live one's name"),
        }
        assert_eq!(ns.query("/held").await.expect("registered").socket_addr(), Some(first.addr()), "the first keeps its entry");
        // another program registers the name elsewhere (as a real YARP port would):
        // the first, closing, leaves that entry alone
        let other = std::net::TcpListener::bind("127.0.0.1:0").expect("listener");
        let at = other.local_addr().expect("addr");
        ns.register("/held", "tcp", "127.0.0.1", at.port()).await.expect("register");
        first.close().await.expect("close");
        assert_eq!(ns.query("/held").await.expect("still registered").socket_addr(), Some(at));
    });
}
