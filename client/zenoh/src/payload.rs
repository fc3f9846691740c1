//! How the bridge's messages are written on the wire: JSON text, or the same JSON inside a ROS 2
//! `std_msgs/msg/String` serialised as CDR, which zenoh-bridge-ros2dds passes to ROS 2 as it is
//! (the key `softfinger/a/status` is the ROS 2 topic `/softfinger/a/status`). Setpoints are read
//! in either form, whatever the bridge writes.

use serde::{Deserialize, Serialize};

/// The form of the messages the bridge publishes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum MessageFormat {
    /// JSON text (Zenoh encoding `application/json`).
    Json,
    /// JSON inside a CDR-serialised ROS 2 `std_msgs/msg/String`, little-endian (`application/cdr`).
    Ros2String,
}

impl MessageFormat {
    pub fn encoding(self) -> zenoh::bytes::Encoding {
        match self {
            Self::Json => zenoh::bytes::Encoding::APPLICATION_JSON,
            Self::Ros2String => zenoh::bytes::Encoding::APPLICATION_CDR,
        }
    }

    /// The message's bytes in this form.
    pub fn encode(self, json: Vec<u8>) -> Vec<u8> {
        match self {
            Self::Json => json,
            Self::Ros2String => {
                let length = u32::try_from(json.len() + 1).expect("a message is far below 4 GiB");
                let mut cdr = Vec::with_capacity(json.len() + 9);
                cdr.extend_from_slice(&CDR_LE);
                cdr.extend_from_slice(&length.to_le_bytes());
                cdr.extend_from_slice(&json);
                cdr.push(0);
                cdr
            }
        }
    }
}

/// The CDR encapsulation headers: big-endian and little-endian plain CDR.
const CDR_BE: [u8; 4] = [0, 0, 0, 0];
const CDR_LE: [u8; 4] = [0, 1, 0, 0];

/// A payload that is neither JSON text nor a CDR `std_msgs/msg/String`.
#[derive(Debug, PartialEq, thiserror::Error)]
#[error("the payload is neither UTF-8 JSON nor a CDR std_msgs/msg/String: {0}")]
pub struct PayloadError(&'static str);

/// The JSON text of a payload in either form.
pub fn decode(payload: &[u8]) -> Result<&str, PayloadError> {
    let text = match payload.get(..4) {
        Some(header) if header[..2] == CDR_BE[..2] || header[..2] == CDR_LE[..2] => {
            let length = payload.get(4..8).ok_or(PayloadError("a CDR header without a string"))?;
            let length: [u8; 4] = length.try_into().expect("four bytes");
            let length = if header[1] == 1 { u32::from_le_bytes(length) } else { u32::from_be_bytes(length) } as usize;
            let string = payload.get(8..8 + length).ok_or(PayloadError("a CDR string longer than the payload"))?;
            match string.split_last() {
                Some((0, text)) => text,
                _ => return Err(PayloadError("a CDR string without its NUL")),
            }
        }
        _ => payload,
    };
    std::str::from_utf8(text).map_err(|_| PayloadError("not UTF-8"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ros2_string_is_cdr_with_its_length_and_nul() {
        let cdr = MessageFormat::Ros2String.encode(b"{}".to_vec());
        assert_eq!(cdr, [0, 1, 0, 0, 3, 0, 0, 0, b'{', b'}', 0]);
        assert_eq!(decode(&cdr), Ok("{}"));
        assert_eq!(decode(&[0, 0, 0, 0, 0, 0, 0, 3, b'{', b'}', 0]), Ok("{}"), "big-endian");
        assert_eq!(decode(br#"{"a": 1}"#), Ok(r#"{"a": 1}"#));
    }

    #[test]
    fn a_broken_payload_is_named() {
        for (payload, problem) in [
            (&[0u8, 1, 0, 0, 9][..], "a CDR header without a string"),
            (&[0, 1, 0, 0, 9, 0, 0, 0, b'x'][..], "a CDR string longer than the payload"),
            (&[0, 1, 0, 0, 1, 0, 0, 0, b'x'][..], "a CDR string without its NUL"),
            (&[b'{', 0xff][..], "not UTF-8"),
        ] {
            assert_eq!(decode(payload), Err(PayloadError(problem)));
        }
    }
}
