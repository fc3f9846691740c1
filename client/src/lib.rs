//! The client library of fingerd: hand-finger clients publish bending-angle setpoints, monitors read
//! telemetry. A skeleton until the daemon issue defines the IPC: it only names the protocol version
//! it will speak.

pub use softfinger_shared::PROTOCOL_VERSION;
