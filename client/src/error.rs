//! What a client call can fail with, and the iceoryx2 failures told apart: a limit of the daemon's
//! services reached, a permission refused, no daemon, or another failure with its port named.

use iceoryx2::node::NodeCreationFailure;
use iceoryx2::port::listener::ListenerCreateError;
use iceoryx2::port::notifier::NotifierCreateError;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::service::builder::event::EventOpenError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError;
use iceoryx2::service::builder::request_response::RequestResponseOpenError;
use iceoryx2::service::port_factory::client::ClientCreateError;
use softfinger_shared::limits::MAX_NODES;

/// Why a client call failed.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// No daemon serves that instance.
    #[error(
        "no fingerd is running on instance {instance:?} (start one with `fingerd run --instance {instance}`; {detail})"
    )]
    NoDaemon { instance: String, detail: String },
    /// A daemon is there, alive to the system, but publishes nothing: stopped (SIGSTOP) or hung.
    #[error(
        "fingerd on {instance:?} is not responding (its process is alive but publishes no status: stopped or hung?)"
    )]
    NotResponding { instance: String },
    /// The daemon refused a setpoint, with its reason.
    #[error("refused by fingerd (code {code}): {reason}")]
    Refused { code: u8, reason: String },
    /// The daemon restarted since this client connected: its commands are refused until it
    /// connects again.
    #[error("fingerd on {instance:?} restarted since this client connected: connect again")]
    DaemonRestarted { instance: String },
    /// The daemon this client was connected to has gone: its process ended (killed, crashed or
    /// stopped) and no daemon took its place.
    #[error("fingerd on {instance:?} has gone (its process ended) while this client was using it")]
    DaemonGone { instance: String },
    /// A limit of the daemon's services was reached: too many clients of one kind at once.
    #[error(
        "too many {what} on instance {instance:?}: fingerd allows {limit} at once (docs/ipc.md); end one and try again"
    )]
    Limit { what: &'static str, limit: usize, instance: String },
    /// /dev/shm has too little room for a client's segments.
    #[error("{0}")]
    NoSharedMemory(#[from] softfinger_shared::shared_memory::Lacking),
    /// The instance's files refuse this user.
    #[error("permission denied on the {what} of instance {instance:?} (its files are not open to this user)")]
    Permission { what: &'static str, instance: String },
    /// The gate's sockets refuse this user: it is in neither group.
    #[error(
        "permission denied on {socket}: this user may not reach instance {instance:?}; join group {command} to command it, or {watch} to watch it (`sudo usermod -aG {command} $USER`, then log in again)",
        socket = socket.display(),
        command = softfinger_shared::gate::COMMAND_GROUP,
        watch = softfinger_shared::gate::WATCH_GROUP
    )]
    NotAMember { instance: String, socket: std::path::PathBuf },
    /// The daemon closed a gate connection for a reason of the protocol.
    #[error("fingerd on {instance:?} closed the connection: {why}")]
    Gate { instance: String, why: String },
    /// No answer in time.
    #[error("timed out waiting for {0}")]
    Timeout(String),
    /// Bad input to the library (a finger name, an instance name).
    #[error("{0}")]
    Input(String),
    /// A file could not be written or read.
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The thread that renews a lease could not be started.
    #[error("starting the lease thread: {0}")]
    LeaseThread(#[source] std::io::Error),
    /// The thread that renews a lease ended before it started the stream.
    #[error("the lease thread died at start")]
    LeaseThreadDied,
    /// An iceoryx2 failure, with the port or service it happened on.
    #[error("iceoryx2 {what}: {source}")]
    Ipc {
        what: &'static str,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

impl ClientError {
    /// A failure writing or reading `path`.
    pub fn io(path: &std::path::Path) -> impl Fn(Box<dyn std::error::Error + Send + Sync>) -> Self + '_ {
        move |source| Self::Io { path: path.display().to_string(), source }
    }
}

/// An iceoryx2 failure on `what`.
pub fn ipc<E: std::error::Error + Send + Sync + 'static>(what: &'static str) -> impl Fn(E) -> ClientError {
    move |e| ClientError::Ipc { what, source: Box::new(e) }
}

/// An iceoryx2 failure that may be a limit of the daemon's services or a permission refused.
pub(crate) trait Failure: std::error::Error + Send + Sync + 'static {
    fn is_limit(&self) -> bool {
        false
    }
    fn is_permission(&self) -> bool {
        false
    }
}

impl Failure for NodeCreationFailure {
    fn is_permission(&self) -> bool {
        matches!(self, Self::InsufficientPermissions)
    }
}

macro_rules! open_failure {
    ($($error:ty),*) => {$(
        impl Failure for $error {
            fn is_limit(&self) -> bool {
                matches!(self, Self::ExceedsMaxNumberOfNodes)
            }
            fn is_permission(&self) -> bool {
                matches!(self, Self::InsufficientPermissions)
            }
        }
    )*};
}
open_failure!(PublishSubscribeOpenError, EventOpenError, RequestResponseOpenError);

macro_rules! port_failure {
    ($($error:ty => $limit:ident),*) => {$(
        impl Failure for $error {
            fn is_limit(&self) -> bool {
                matches!(self, Self::$limit)
            }
        }
    )*};
}
port_failure!(
    SubscriberCreateError => ExceedsMaxSupportedSubscribers,
    ListenerCreateError => ExceedsMaxSupportedListeners,
    NotifierCreateError => ExceedsMaxSupportedNotifiers,
    ClientCreateError => ExceedsMaxSupportedClients
);

/// A port of one of the daemon's services that could not be made: the limit of `limit` `what`
/// reached (a subscriber, a listener, a client), a permission refused, or an iceoryx2 failure.
pub(crate) fn port<'a, E: Failure>(
    what: &'static str,
    limit: usize,
    instance: &'a str,
) -> impl FnOnce(E) -> ClientError + 'a {
    move |e| {
        if e.is_limit() {
            ClientError::Limit { what, limit, instance: instance.to_owned() }
        } else if e.is_permission() {
            ClientError::Permission { what, instance: instance.to_owned() }
        } else {
            ClientError::Ipc { what, source: Box::new(e) }
        }
    }
}

/// A daemon's service that could not be opened: no daemon serves the instance, unless the service
/// is open to as many processes as it allows or refuses this user.
pub(crate) fn opening<'a, E: Failure>(instance: &'a str, service: &'static str) -> impl FnOnce(E) -> ClientError + 'a {
    move |e| {
        if e.is_limit() {
            ClientError::Limit { what: "processes on one service", limit: MAX_NODES, instance: instance.to_owned() }
        } else if e.is_permission() {
            ClientError::Permission { what: service, instance: instance.to_owned() }
        } else {
            ClientError::NoDaemon { instance: instance.to_owned(), detail: format!("{service}: {e}") }
        }
    }
}

/// The iceoryx2 node of a client: a refused permission named as such.
pub(crate) fn node(instance: &str) -> impl FnOnce(NodeCreationFailure) -> ClientError + '_ {
    move |e| {
        if e.is_permission() {
            ClientError::Permission { what: "iceoryx2 node", instance: instance.to_owned() }
        } else {
            ClientError::Ipc { what: "node", source: Box::new(e) }
        }
    }
}
