//! Clients that speak the wire directly, as a client of another language or an old one would: a
//! request-response client of `command` that never notifies `command_ready`, and a protocol-1
//! publisher of `setpoint` with its reply subscriber.

use std::time::{Duration, Instant};

use iceoryx2::port::client::Client;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use softfinger_shared::{LegacySetpoint, Setpoint, SetpointReply, service};

/// How long a raw client waits for a reply.
const REPLY_WITHIN: Duration = Duration::from_secs(10);

fn node(instance: &str) -> Node<ipc::Service> {
    let config = softfinger_shared::iceoryx_config(instance).expect("a valid instance name");
    NodeBuilder::new().config(&config).create::<ipc::Service>().expect("an iceoryx2 node")
}

/// A request-response client of the daemon's `command` service that never notifies.
pub struct RawCommandClient {
    _node: Node<ipc::Service>,
    client: Client<ipc::Service, Setpoint, (), SetpointReply, ()>,
}

impl RawCommandClient {
    pub fn open(instance: &str) -> Self {
        let node = node(instance);
        let client = node
            .service_builder(&ServiceName::new(service::COMMAND).unwrap())
            .request_response::<Setpoint, SetpointReply>()
            .open()
            .expect("the daemon's command service")
            .client_builder()
            .create()
            .expect("a command client");
        Self { _node: node, client }
    }

    /// Sends `setpoint` and waits for its reply (the daemon answers un-notified requests on its
    /// interval); fails the test after 10 s.
    pub fn send(&self, setpoint: &Setpoint) -> SetpointReply {
        let pending = self.client.send_copy(*setpoint).expect("the request sent");
        let deadline = Instant::now() + REPLY_WITHIN;
        loop {
            assert!(Instant::now() < deadline, "no reply to {setpoint:?}");
            if let Some(reply) = pending.receive().expect("a reply") {
                return *reply;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}

/// A protocol-1 client: it publishes setpoints on the retired `setpoint` service and reads
/// `setpoint_reply`.
pub struct LegacyClient {
    _node: Node<ipc::Service>,
    publisher: Publisher<ipc::Service, LegacySetpoint, ()>,
    replies: Subscriber<ipc::Service, SetpointReply, ()>,
}

impl LegacyClient {
    pub fn open(instance: &str) -> Self {
        let node = node(instance);
        let publisher = node
            .service_builder(&ServiceName::new(service::SETPOINT).unwrap())
            .publish_subscribe::<LegacySetpoint>()
            .open()
            .expect("the retired setpoint service")
            .publisher_builder()
            .create()
            .expect("a protocol-1 publisher");
        let replies = node
            .service_builder(&ServiceName::new(service::SETPOINT_REPLY).unwrap())
            .publish_subscribe::<SetpointReply>()
            .open()
            .expect("the retired reply service")
            .subscriber_builder()
            .create()
            .expect("a reply subscriber");
        Self { _node: node, publisher, replies }
    }

    /// Publishes `setpoint` and waits for the reply; fails the test after 10 s.
    pub fn send(&self, setpoint: &LegacySetpoint) -> SetpointReply {
        self.publisher.send_copy(*setpoint).expect("the protocol-1 setpoint sent");
        let deadline = Instant::now() + REPLY_WITHIN;
        loop {
            assert!(Instant::now() < deadline, "no reply to a protocol-1 setpoint");
            if let Some(reply) = self.replies.receive().expect("a reply") {
                return *reply;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}
