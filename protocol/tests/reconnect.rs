//! A reader that restarts under the same name: the writer connects to the new one,
//! even before it has seen the old one go.

mod support;

use std::time::Duration;

use mimic_protocol::bottle::{Bottle, Limits, Value};
use mimic_protocol::port::{Port, PortOptions};

#[test]
fn connecting_again_to_a_name_a_new_reader_took_reaches_the_new_reader() {
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().expect("runtime");
    let ns = support::name_server();
    let opts = PortOptions { ip: Some([127, 0, 0, 1].into()), ..PortOptions::default() };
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
