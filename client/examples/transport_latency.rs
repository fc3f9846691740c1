//! Which iceoryx2 transport carries a streamed setpoint to the daemon faster: publish-subscribe
//! with a notifier, or request-response with the same notifier. A "daemon" thread sleeps in a
//! WaitSet on the notifier's event, as fingerd's comms thread does, and takes each setpoint from
//! the transport under test; a "client" thread sends one every 2 ms (a 500 Hz stream), stamped,
//! and notifies; both clients then sleep until the next setpoint (the request-response client
//! reads its reply after that sleep). Printed: the one-way latency, send → the daemon thread holds
//! it, per transport.
//!
//! `cargo run --release -p softfinger-client --features figures --example transport_latency -- [SETPOINTS]`

use std::time::Duration;

use iceoryx2::prelude::*;
use softfinger_client::{Setpoint, SetpointReply, monotonic_ns};
use softfinger_shared::FingerName;

/// Nanoseconds with 3 significant digits.
fn histogram() -> hdrhistogram::Histogram<u64> {
    hdrhistogram::Histogram::new_with_bounds(1, 60_000_000_000, 3).expect("valid bounds")
}

fn line(name: &str, h: &hdrhistogram::Histogram<u64>) {
    let us = |q: f64| h.value_at_quantile(q) as f64 / 1e3;
    println!("{name}: p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs ({} setpoints)", us(0.5), us(0.99), us(1.0), h.len());
}

fn setpoint(sequence: u64) -> Setpoint {
    Setpoint {
        version: softfinger_client::PROTOCOL_VERSION,
        kind: 0,
        priority: 1,
        lease_ms: 250,
        finger: FingerName::new("index").expect("a valid name"),
        client_id: 1,
        sequence,
        timestamp_ns: monotonic_ns(),
        angle_deg: 30.0,
        pressure_kpa: 0.0,
        epoch: 1,
        _reserved: 0,
    }
}

#[derive(Clone, Copy, PartialEq)]
enum Transport {
    PublishSubscribe,
    RequestResponse,
}

fn node(prefix: &str) -> Node<ipc::Service> {
    let mut config = iceoryx2::config::Config::default();
    config.global.prefix = FileName::new(prefix.as_bytes()).expect("a valid prefix");
    NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .config(&config)
        .create::<ipc::Service>()
        .expect("a node")
}

/// The daemon side: waits on the event, takes every setpoint, records send → here.
fn daemon(
    prefix: String,
    transport: Transport,
    count: u64,
    ready: std::sync::mpsc::Sender<()>,
) -> hdrhistogram::Histogram<u64> {
    let node = node(&prefix);
    let listener = node
        .service_builder(&ServiceName::new("ready").unwrap())
        .event()
        .open_or_create()
        .unwrap()
        .listener_builder()
        .create()
        .unwrap();
    let subscriber = node
        .service_builder(&ServiceName::new("pubsub").unwrap())
        .publish_subscribe::<Setpoint>()
        .subscriber_max_buffer_size(64)
        .open_or_create()
        .unwrap()
        .subscriber_builder()
        .create()
        .unwrap();
    let server = node
        .service_builder(&ServiceName::new("reqresp").unwrap())
        .request_response::<Setpoint, SetpointReply>()
        .open_or_create()
        .unwrap()
        .server_builder()
        .create()
        .unwrap();
    let waitset = WaitSetBuilder::new().create::<ipc::Service>().unwrap();
    let guard = waitset.attach_notification(&listener).unwrap();
    let _ = ready.send(());
    let mut one_way = histogram();
    let mut last_ns = monotonic_ns();
    while one_way.len() < count && monotonic_ns() - last_ns < 1_000_000_000 {
        let _ = waitset.wait_and_process_once_with_timeout(
            |id| {
                if id.has_event_from(&guard) {
                    let _ = listener.try_wait(|_| {});
                }
                CallbackProgression::Continue
            },
            Duration::from_millis(100),
        );
        match transport {
            Transport::PublishSubscribe => {
                while let Some(sample) = subscriber.receive().unwrap() {
                    last_ns = monotonic_ns();
                    one_way.saturating_record(monotonic_ns().saturating_sub(sample.timestamp_ns).max(1));
                }
            }
            Transport::RequestResponse => {
                while let Some(request) = server.receive().unwrap() {
                    last_ns = monotonic_ns();
                    one_way.saturating_record(monotonic_ns().saturating_sub(request.timestamp_ns).max(1));
                    let reply = SetpointReply {
                        version: request.version,
                        accepted: 1,
                        reason_code: 0,
                        epoch: 1,
                        client_id: request.client_id,
                        sequence: request.sequence,
                        finger: request.finger,
                        reason: [0; softfinger_shared::REASON_LEN],
                    };
                    request.send_copy(reply).unwrap();
                }
            }
        }
    }
    one_way
}

/// Streams `count` setpoints over `transport`; returns how many replies request-response missed.
fn client(prefix: &str, transport: Transport, count: u64) -> u64 {
    let node = node(prefix);
    let notifier = node
        .service_builder(&ServiceName::new("ready").unwrap())
        .event()
        .open_or_create()
        .unwrap()
        .notifier_builder()
        .create()
        .unwrap();
    let publisher = node
        .service_builder(&ServiceName::new("pubsub").unwrap())
        .publish_subscribe::<Setpoint>()
        .subscriber_max_buffer_size(64)
        .open_or_create()
        .unwrap()
        .publisher_builder()
        .create()
        .unwrap();
    let client = node
        .service_builder(&ServiceName::new("reqresp").unwrap())
        .request_response::<Setpoint, SetpointReply>()
        .open_or_create()
        .unwrap()
        .client_builder()
        .create()
        .unwrap();
    let mut missed = 0;
    for sequence in 1..=count {
        let sent = setpoint(sequence);
        match transport {
            Transport::PublishSubscribe => {
                publisher.send_copy(sent).unwrap();
                notifier.notify().unwrap();
                std::thread::sleep(Duration::from_millis(2));
            }
            Transport::RequestResponse => {
                let pending = client.send_copy(sent).unwrap();
                notifier.notify().unwrap();
                std::thread::sleep(Duration::from_millis(2));
                missed += u64::from(pending.receive().unwrap().is_none());
            }
        }
    }
    missed
}

fn main() {
    let count: u64 = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(5000);
    for (transport, name) in [
        (Transport::PublishSubscribe, "pub-sub + notifier"),
        (Transport::RequestResponse, "request-response + notifier"),
    ] {
        let prefix = format!("tl{}_{}_", std::process::id(), transport as u8);
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let daemon_prefix = prefix.clone();
        let daemon = std::thread::spawn(move || daemon(daemon_prefix, transport, count, ready_tx));
        ready_rx.recv().expect("the daemon thread starts");
        let missed = client(&prefix, transport, count);
        let one_way = daemon.join().expect("the daemon thread");
        line(&format!("{name}, one way"), &one_way);
        if transport == Transport::RequestResponse {
            println!("  replies not there 2 ms after their request: {missed}");
        }
    }
}
