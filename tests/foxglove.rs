//! The Foxglove WebSocket server as a client sees it (tokio-tungstenite; the server
//! negotiates `foxglove.sdk.v1`, the ws-protocol v1 messages under the name the Foxglove
//! app offers, and refuses a client offering only the old `foxglove.websocket.v1`): a session's channels advertised with their ros2msg schema and
//! `cdr` encoding, a subscriber handed the writer's bytes with their log time, the last
//! camera_info sent at once to a late subscriber, the channels unadvertised at the end.
//! The session is driven through its tap directly; `tests/python/check_foxglove.py` checks
//! a real recording under `serve`.
#![allow(clippy::unwrap_used)]

use std::time::Duration;

use futures_util::{SinkExt, StreamExt};
use graspdb::capture::streams::{Payload, StreamSpec};
use graspdb::capture::tap::{Tap, TapMessage, TapOutput, TapSession};
use graspdb::config::FoxgloveConfig;
use graspdb::encoding::{CameraInfo, CdrWriter, Event, Header, MessageType};
use graspdb::live::foxglove::FoxgloveServer;
use serde_json::{json, Value};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;

type Ws = tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

async fn connect(port: u16, offered: &str) -> Result<Ws, tokio_tungstenite::tungstenite::Error> {
    let mut request = format!("ws://127.0.0.1:{port}").into_client_request().unwrap();
    request.headers_mut().insert("Sec-WebSocket-Protocol", offered.parse().unwrap());
    let (ws, response) = tokio_tungstenite::connect_async(request).await?;
    let chosen = response.headers().get("Sec-WebSocket-Protocol").unwrap();
    assert_eq!(chosen, "foxglove.sdk.v1");
    Ok(ws)
}

/// The next message: JSON text as a value, binary as bytes.
async fn next(ws: &mut Ws) -> Result<Value, Vec<u8>> {
    loop {
        let m = tokio::time::timeout(Duration::from_secs(10), ws.next()).await.unwrap().unwrap().unwrap();
        match m {
            Message::Text(t) => return Ok(serde_json::from_str(&t).unwrap()),
            Message::Binary(b) => return Err(b.to_vec()),
            _ => {}
        }
    }
}

async fn next_op(ws: &mut Ws, op: &str) -> Value {
    loop {
        if let Ok(v) = next(ws).await {
            if v["op"] == op {
                return v;
            }
        }
    }
}

async fn next_binary(ws: &mut Ws) -> (u32, u64, Vec<u8>) {
    loop {
        if let Err(b) = next(ws).await {
            assert_eq!(b[0], 0x01, "message data opcode");
            let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
            let t = u64::from_le_bytes(b[5..13].try_into().unwrap());
            return (sub, t, b[13..].to_vec());
        }
    }
}

fn encoded(payload: &Payload) -> Vec<u8> {
    let mut w = CdrWriter::new();
    payload.encode(&mut w);
    w.into_bytes()
}

fn send(tap: &mut dyn Tap, specs: &[StreamSpec], stream: usize, t: u64, payload: &Payload) -> Vec<u8> {
    let cdr = encoded(payload);
    tap.message(&TapMessage {
        stream,
        spec: &specs[stream],
        log_time_ns: t,
        publish_time_ns: t,
        sequence: 1,
        payload,
        cdr: &cdr,
    });
    cdr
}

fn channel_id(advertise: &Value, topic: &str) -> u64 {
    let ch = advertise["channels"].as_array().unwrap().iter().find(|c| c["topic"] == topic).unwrap();
    ch["id"].as_u64().unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_sees_a_session_live() {
    let config = FoxgloveConfig { listen: "127.0.0.1:0".parse().unwrap(), ..FoxgloveConfig::default() };
    let server = FoxgloveServer::start(&config).await.unwrap();
    let port = server.port();
    assert!(connect(port, "foxglove.websocket.v1").await.is_err(), "the old name alone is refused");
    let mut ws = connect(port, "foxglove.sdk.v1, foxglove.websocket.v1").await.unwrap();
    let info = next_op(&mut ws, "serverInfo").await;
    assert!(info["name"].as_str().unwrap().starts_with("graspdb"));

    let specs = vec![
        StreamSpec { topic: "/events".into(), device: String::new(), message_type: MessageType::Event },
        StreamSpec {
            topic: "/camera_left/camera_info".into(),
            device: "camera_left".into(),
            message_type: MessageType::CameraInfo,
        },
    ];
    let source = server.tap_source();
    let clock = graspdb::clock::SessionClock::start();
    let session =
        TapSession { id: "s-1", started_ns: clock.anchor_utc_ns(), clock, streams: &specs, devices: &[] };
    let mut tap = source.open(&session, TapOutput::none()).unwrap();

    // One advertise per channel, or several channels in one.
    let mut channels = Vec::new();
    while channels.len() < specs.len() {
        let advertise = next_op(&mut ws, "advertise").await;
        channels.extend(advertise["channels"].as_array().unwrap().iter().cloned());
    }
    channels.sort_by_key(|c| c["id"].as_u64());
    let advertise = json!({ "channels": channels });
    for (c, spec) in channels.iter().zip(&specs) {
        assert_eq!(c["topic"], spec.topic.as_str());
        assert_eq!(c["encoding"], "cdr");
        assert_eq!(c["schemaName"], spec.message_type.name());
        assert_eq!(c["schemaEncoding"], "ros2msg");
        assert_eq!(c["schema"], spec.message_type.schema_text().as_str());
    }
    let events = channel_id(&advertise, "/events");
    let info_channel = channel_id(&advertise, "/camera_left/camera_info");

    // Latched: a camera_info written before anyone subscribed.
    let info_msg = Payload::CameraInfo(CameraInfo {
        header: Header::new(1_700_000_000_100_000_000, "camera_left"),
        ..Default::default()
    });
    let info_bytes = send(tap.as_mut(), &specs, 1, 1_700_000_000_100_000_000, &info_msg);
    // Not subscribed: an event goes nowhere.
    let event = Payload::Event(Event { kind: "annotation".into(), ..Default::default() });
    send(tap.as_mut(), &specs, 0, 1_700_000_000_150_000_000, &event);
    tokio::time::sleep(Duration::from_millis(200)).await;

    let subscribe = json!({"op": "subscribe", "subscriptions": [
        {"id": 7, "channelId": events}, {"id": 8, "channelId": info_channel}]});
    ws.send(Message::Text(subscribe.to_string().into())).await.unwrap();
    let (sub, t, bytes) = next_binary(&mut ws).await;
    assert_eq!((sub, t), (8, 1_700_000_000_100_000_000), "the latched camera_info first");
    assert_eq!(bytes, info_bytes);

    // Subscribed: the writer's bytes and log time. (The subscription reaches the channel
    // asynchronously; write until it arrives.)
    let (got, written) = loop {
        let written = send(tap.as_mut(), &specs, 0, 1_700_000_000_200_000_000, &event);
        let r = tokio::time::timeout(Duration::from_millis(200), next_binary(&mut ws)).await;
        if let Ok(m) = r {
            break (m, written);
        }
    };
    assert_eq!(got, (7, 1_700_000_000_200_000_000, written));

    tap.end();
    drop(tap);
    let unadvertise = next_op(&mut ws, "unadvertise").await;
    let mut ids: Vec<u64> =
        unadvertise["channelIds"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect();
    while ids.len() < 2 {
        let more = next_op(&mut ws, "unadvertise").await;
        ids.extend(more["channelIds"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()));
    }
    ids.sort_unstable();
    let mut expected = vec![events, info_channel];
    expected.sort_unstable();
    assert_eq!(ids, expected);
    server.stop().await;
}
