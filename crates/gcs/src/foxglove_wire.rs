//! The Foxglove WebSocket protocol (ws-protocol v1, subprotocol `foxglove.websocket.v1`), the
//! part a read-only live stream needs: the server's `serverInfo`, `advertise` and `status`
//! (JSON text frames), its binary Message Data frames, and the client's `subscribe` and
//! `unsubscribe`. Every other client operation is recognised by its `op` and answered with a
//! status (this server declares no capability that would allow it).
use serde::{Deserialize, Serialize};

/// The subprotocols this server speaks, in order of preference: the ws-protocol v1 name, and
/// the Foxglove SDK's name for the same v1 messages (inline schemas in `advertise`).
pub const SUBPROTOCOLS: [&str; 2] = ["foxglove.websocket.v1", "foxglove.sdk.v1"];

/// Opcode of a binary Message Data frame (server → client).
pub const OP_MESSAGE_DATA: u8 = 0x01;

/// Bytes before the payload of a Message Data frame: opcode, subscription id, log time.
pub const MESSAGE_DATA_HEADER: usize = 1 + 4 + 8;

/// One advertised channel.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ChannelAd {
    pub id: u32,
    pub topic: String,
    /// Message encoding (`json`).
    pub encoding: String,
    #[serde(rename = "schemaName")]
    pub schema_name: String,
    /// The schema text (a JSON schema for `json`).
    pub schema: String,
    /// The schema's encoding (`jsonschema`).
    #[serde(rename = "schemaEncoding", skip_serializing_if = "Option::is_none")]
    pub schema_encoding: Option<String>,
}

/// Status levels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StatusLevel {
    Info = 0,
    Warning = 1,
    Error = 2,
}

/// Text frames the server sends.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "op")]
pub enum ServerMessage<'a> {
    #[serde(rename = "serverInfo")]
    ServerInfo {
        name: &'a str,
        capabilities: Vec<&'a str>,
        #[serde(rename = "sessionId")]
        session_id: &'a str,
    },
    #[serde(rename = "advertise")]
    Advertise { channels: &'a [ChannelAd] },
    #[serde(rename = "status")]
    Status { level: u8, message: String },
}

impl ServerMessage<'_> {
    pub fn status(level: StatusLevel, message: impl Into<String>) -> ServerMessage<'static> {
        ServerMessage::Status {
            level: level as u8,
            message: message.into(),
        }
    }

    pub fn to_text(&self) -> String {
        // plain data with string keys: serialising cannot fail
        serde_json::to_string(self).unwrap_or_default()
    }
}

/// One requested subscription.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Subscription {
    /// Chosen by the client; unique among its active subscriptions.
    pub id: u32,
    #[serde(rename = "channelId")]
    pub channel_id: u32,
}

/// What a client's text frame asks for.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ClientMessage {
    Subscribe(Vec<Subscription>),
    Unsubscribe(Vec<u32>),
    /// A valid operation of the protocol that this server does not offer (client publishing,
    /// parameters, services, …): answered with a warning status.
    Unsupported(String),
}

/// Why a client's frame was not understood.
#[derive(Debug, thiserror::Error)]
pub enum WireError {
    #[error("not a JSON object with a string \"op\"")]
    NoOp(#[source] serde_json::Error),
    #[error("malformed {op}")]
    Malformed {
        op: &'static str,
        #[source]
        source: serde_json::Error,
    },
    #[error("unknown op {0:?}")]
    UnknownOp(String),
}

/// The client operations of ws-protocol v1 this server answers with "not supported".
const OTHER_CLIENT_OPS: [&str; 11] = [
    "advertise",
    "unadvertise",
    "getParameters",
    "setParameters",
    "subscribeParameterUpdates",
    "unsubscribeParameterUpdates",
    "subscribeConnectionGraph",
    "unsubscribeConnectionGraph",
    "fetchAsset",
    "serviceCallRequest",
    "callService",
];

#[derive(Deserialize)]
struct OpOnly {
    op: String,
}

#[derive(Deserialize)]
struct SubscribeMsg {
    subscriptions: Vec<Subscription>,
}

#[derive(Deserialize)]
struct UnsubscribeMsg {
    #[serde(rename = "subscriptionIds")]
    subscription_ids: Vec<u32>,
}

/// Parses a client's text frame.
pub fn parse_client(text: &str) -> Result<ClientMessage, WireError> {
    let op: OpOnly = serde_json::from_str(text).map_err(WireError::NoOp)?;
    match op.op.as_str() {
        "subscribe" => serde_json::from_str::<SubscribeMsg>(text)
            .map(|m| ClientMessage::Subscribe(m.subscriptions))
            .map_err(|source| WireError::Malformed {
                op: "subscribe",
                source,
            }),
        "unsubscribe" => serde_json::from_str::<UnsubscribeMsg>(text)
            .map(|m| ClientMessage::Unsubscribe(m.subscription_ids))
            .map_err(|source| WireError::Malformed {
                op: "unsubscribe",
                source,
            }),
        o if OTHER_CLIENT_OPS.contains(&o) => Ok(ClientMessage::Unsupported(op.op)),
        _ => Err(WireError::UnknownOp(op.op)),
    }
}

/// A Message Data frame: `0x01`, subscription id (u32 LE), log time in ns (u64 LE), payload.
pub fn message_data(subscription_id: u32, log_time_ns: u64, payload: &[u8]) -> Vec<u8> {
    let mut b = Vec::with_capacity(MESSAGE_DATA_HEADER + payload.len());
    b.push(OP_MESSAGE_DATA);
    b.extend_from_slice(&subscription_id.to_le_bytes());
    b.extend_from_slice(&log_time_ns.to_le_bytes());
    b.extend_from_slice(payload);
    b
}

/// Reads a Message Data frame back: (subscription id, log time ns, payload); `None` if it is
/// not one (another opcode, or shorter than its header).
pub fn parse_message_data(frame: &[u8]) -> Option<(u32, u64, &[u8])> {
    if frame.len() < MESSAGE_DATA_HEADER || frame[0] != OP_MESSAGE_DATA {
        return None;
    }
    let id = u32::from_le_bytes(frame[1..5].try_into().ok()?);
    let t = u64::from_le_bytes(frame[5..13].try_into().ok()?);
    Some((id, t, &frame[MESSAGE_DATA_HEADER..]))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn server_messages_have_the_spec_field_names() {
        let ch = [ChannelAd {
            id: 1,
            topic: "/a".into(),
            encoding: "json".into(),
            schema_name: "foxglove.PoseInFrame".into(),
            schema: "{}".into(),
            schema_encoding: Some("jsonschema".into()),
        }];
        let v: serde_json::Value =
            serde_json::from_str(&ServerMessage::Advertise { channels: &ch }.to_text()).unwrap();
        assert_eq!(
            v,
            serde_json::json!({"op": "advertise", "channels": [{"id": 1, "topic": "/a",
                "encoding": "json", "schemaName": "foxglove.PoseInFrame", "schema": "{}",
                "schemaEncoding": "jsonschema"}]})
        );
        let v: serde_json::Value = serde_json::from_str(
            &ServerMessage::ServerInfo {
                name: "x",
                capabilities: vec![],
                session_id: "7",
            }
            .to_text(),
        )
        .unwrap();
        assert_eq!(
            v,
            serde_json::json!({"op": "serverInfo", "name": "x", "capabilities": [], "sessionId": "7"})
        );
        let v: serde_json::Value =
            serde_json::from_str(&ServerMessage::status(StatusLevel::Warning, "w").to_text())
                .unwrap();
        assert_eq!(
            v,
            serde_json::json!({"op": "status", "level": 1, "message": "w"})
        );
    }

    #[test]
    fn client_messages_parse() {
        assert_eq!(
            parse_client(
                r#"{"op":"subscribe","subscriptions":[{"id":0,"channelId":3},{"id":1,"channelId":5}]}"#
            )
            .unwrap(),
            ClientMessage::Subscribe(vec![
                Subscription {
                    id: 0,
                    channel_id: 3
                },
                Subscription {
                    id: 1,
                    channel_id: 5
                }
            ])
        );
        assert_eq!(
            parse_client(r#"{"op":"unsubscribe","subscriptionIds":[0,1]}"#).unwrap(),
            ClientMessage::Unsubscribe(vec![0, 1])
        );
        assert_eq!(
            parse_client(r#"{"op":"getParameters","parameterNames":[]}"#).unwrap(),
            ClientMessage::Unsupported("getParameters".into())
        );
        for bad in [
            "",
            "[]",
            r#"{"op": 3}"#,
            r#"{"op":"subscribe"}"#,
            r#"{"op":"subscribe","subscriptions":[{"id":-1,"channelId":1}]}"#,
            r#"{"op":"subscribe","subscriptions":[{"id":1}]}"#,
            r#"{"op":"unsubscribe","subscriptionIds":"0"}"#,
            r#"{"op":"launch"}"#,
        ] {
            assert!(parse_client(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn message_data_layout() {
        let f = message_data(0x0102_0304, 0x1122_3344_5566_7788, b"{}");
        assert_eq!(
            f,
            [1, 4, 3, 2, 1, 0x88, 0x77, 0x66, 0x55, 0x44, 0x33, 0x22, 0x11, b'{', b'}']
        );
        assert_eq!(parse_message_data(&f[..12]), None);
        assert_eq!(parse_message_data(&[2; 20]), None);
    }

    proptest! {
        #[test]
        fn message_data_round_trips(id: u32, t: u64, payload in proptest::collection::vec(any::<u8>(), 0..64)) {
            let f = message_data(id, t, &payload);
            prop_assert_eq!(parse_message_data(&f), Some((id, t, payload.as_slice())));
        }

        #[test]
        fn any_text_parses_or_is_an_error(s in ".{0,200}") {
            let _ = parse_client(&s);
        }
    }
}
