//! Types that cross the IPC boundary between `fingerd` and its clients.
//!
//! A skeleton until the daemon issue defines the payloads.

/// Version of the IPC protocol that this crate describes.
pub const PROTOCOL_VERSION: u16 = 1;
