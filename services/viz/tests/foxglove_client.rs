//! A Foxglove WebSocket client (`foxglove.sdk.v1`, spoken here from the
//! protocol's own framing) against a running simulated system with the
//! live view: the channels and services it advertises with their schemas,
//! each subscribed channel's rate and its messages against the advertised
//! schema, the scene's geometry, a scheme switched through a service; and
//! a client that never reads, which must neither grow the view's memory
//! without bound nor disturb the loop.

use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::net::TcpStream;
use std::time::{Duration, Instant};
use testkit::{LiveRig, Start};
use tungstenite::client::IntoClientRequest;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

type Socket = WebSocket<MaybeTlsStream<TcpStream>>;

const VIZ: &str = env!("CARGO_BIN_EXE_viz");

/// One system at a time: two on two cores would disturb each other's loop.
static ONE_SYSTEM: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn free_port() -> u16 {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    listener.local_addr().unwrap().port()
}

/// The simulated system with the live view on `port`.
fn system(tag: &str, port: u16) -> LiveRig {
    let addr = format!("127.0.0.1:{port}");
    let viz_args = ["--viz-addr", addr.as_str()];
    let rig = LiveRig::system(
        VIZ,
        tag,
        None,
        &[
            Start::new("rig-sim", &[]),
            Start::new("motor-io", &[]),
            Start::new("ads", &[]),
            Start::new("change-detector", &[]),
            Start::new("reference", &[]),
            Start::new("teleop", &["--device", "/nonexistent/js0"]),
            Start::new("controller", &["--scheme", "feedback"]),
            Start::new("viz", &viz_args),
        ],
    );
    rig
}

/// Connects as Foxglove does, retrying while the server comes up.
fn connect(port: u16, receive_buffer: Option<i32>) -> Socket {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let mut request = format!("ws://127.0.0.1:{port}")
            .into_client_request()
            .unwrap();
        request
            .headers_mut()
            .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
        let attempt = TcpStream::connect(("127.0.0.1", port)).inspect(|tcp| {
            if let Some(bytes) = receive_buffer {
                shrink_receive_buffer(tcp, bytes);
            }
        });
        if let Ok(tcp) = attempt {
            if let Ok((socket, response)) = tungstenite::client(request, MaybeTlsStream::Plain(tcp))
            {
                let protocol = response.headers().get("Sec-WebSocket-Protocol");
                assert_eq!(protocol.unwrap(), "foxglove.sdk.v1");
                return socket;
            }
        }
        assert!(
            Instant::now() < deadline,
            "the live view did not accept a client on {port}"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// A client that reads slowly: a small window, so the server's side backs up.
fn shrink_receive_buffer(tcp: &TcpStream, bytes: i32) {
    use std::os::fd::AsRawFd;
    // SAFETY: a valid socket and an int option of the size given.
    let rc = unsafe {
        libc::setsockopt(
            tcp.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_RCVBUF,
            (&bytes as *const i32).cast(),
            std::mem::size_of::<i32>() as u32,
        )
    };
    assert_eq!(rc, 0, "SO_RCVBUF");
}

#[derive(Debug, Clone)]
struct Channel {
    topic: String,
    encoding: String,
    schema_name: String,
    schema_encoding: String,
    schema: String,
}

/// The server's advertisements: channels by id, services by name.
#[derive(Debug, Default)]
struct Advertised {
    channels: BTreeMap<u64, Channel>,
    services: BTreeMap<String, Value>,
}

/// Reads until `serverInfo`, the channels and the services have come.
fn advertisements(socket: &mut Socket) -> Advertised {
    let mut seen = Advertised::default();
    let mut info = false;
    let deadline = Instant::now() + Duration::from_secs(10);
    while !(info && seen.channels.len() >= 10 && seen.services.len() >= 2) {
        assert!(Instant::now() < deadline, "advertisements so far: {seen:?}");
        let Message::Text(text) = socket.read().unwrap() else {
            continue;
        };
        let m: Value = serde_json::from_str(&text).unwrap();
        match m["op"].as_str().unwrap() {
            "serverInfo" => {
                let caps = m["capabilities"].as_array().unwrap();
                assert!(caps.contains(&json!("services")), "{m}");
                info = true;
            }
            "advertise" => {
                for c in m["channels"].as_array().unwrap() {
                    let s = |k: &str| c[k].as_str().unwrap_or_default().to_string();
                    seen.channels.insert(
                        c["id"].as_u64().unwrap(),
                        Channel {
                            topic: s("topic"),
                            encoding: s("encoding"),
                            schema_name: s("schemaName"),
                            schema_encoding: s("schemaEncoding"),
                            schema: s("schema"),
                        },
                    );
                }
            }
            "advertiseServices" => {
                for s in m["services"].as_array().unwrap() {
                    seen.services
                        .insert(s["name"].as_str().unwrap().into(), s.clone());
                }
            }
            _ => {}
        }
    }
    seen
}

fn subscribe(socket: &mut Socket, channels: &[u64]) {
    let subscriptions: Vec<Value> = channels
        .iter()
        .map(|&id| json!({ "id": id, "channelId": id }))
        .collect();
    let message = json!({ "op": "subscribe", "subscriptions": subscriptions });
    socket.send(Message::text(message.to_string())).unwrap();
}

/// One `messageData`: subscription id, log time, payload.
fn message_data(bytes: &[u8]) -> Option<(u64, u64, &[u8])> {
    (bytes.first() == Some(&1) && bytes.len() >= 13).then(|| {
        let id = u32::from_le_bytes(bytes[1..5].try_into().unwrap());
        let time = u64::from_le_bytes(bytes[5..13].try_into().unwrap());
        (u64::from(id), time, &bytes[13..])
    })
}

/// Checks `value` against `schema` (the keywords schemars writes); a
/// keyword it does not know is an error, not a pass.
fn validate(root: &Value, schema: &Value, value: &Value, at: &str) -> Result<(), String> {
    let check = |ok: bool, why: String| {
        if ok {
            Ok(())
        } else {
            Err(format!("{at}: {why}"))
        }
    };
    let Some(rules) = schema.as_object() else {
        return check(schema == &json!(true), format!("schema {schema}"));
    };
    for (keyword, rule) in rules {
        match keyword.as_str() {
            "$schema" | "title" | "description" | "definitions" | "format" => {}
            "$ref" => {
                let name = rule.as_str().unwrap().trim_start_matches("#/definitions/");
                validate(root, &root["definitions"][name], value, at)?;
            }
            "type" => {
                let types: Vec<&str> = match rule {
                    Value::String(t) => vec![t.as_str()],
                    Value::Array(ts) => ts.iter().filter_map(Value::as_str).collect(),
                    _ => return check(false, format!("type {rule}")),
                };
                let fits = |t: &str| match t {
                    "null" => value.is_null(),
                    "boolean" => value.is_boolean(),
                    "integer" => value.is_i64() || value.is_u64(),
                    "number" => value.is_number(),
                    "string" => value.is_string(),
                    "array" => value.is_array(),
                    "object" => value.is_object(),
                    _ => false,
                };
                check(
                    types.iter().any(|t| fits(t)),
                    format!("{value} is not {types:?}"),
                )?;
            }
            "properties" => {
                for (field, s) in rule.as_object().unwrap() {
                    if let Some(v) = value.get(field) {
                        validate(root, s, v, &format!("{at}.{field}"))?;
                    }
                }
            }
            "required" => {
                for field in rule.as_array().unwrap().iter().filter_map(Value::as_str) {
                    check(value.get(field).is_some(), format!("no {field} in {value}"))?;
                }
            }
            "items" => {
                for (i, v) in value.as_array().into_iter().flatten().enumerate() {
                    validate(root, rule, v, &format!("{at}[{i}]"))?;
                }
            }
            "minItems" | "maxItems" => {
                let n = value.as_array().map_or(0, Vec::len) as u64;
                let bound = rule.as_u64().unwrap();
                let ok = if keyword == "minItems" {
                    n >= bound
                } else {
                    n <= bound
                };
                check(ok, format!("{n} items, {keyword} {bound}"))?;
            }
            "minimum" => {
                let v = value.as_f64().unwrap_or(f64::INFINITY);
                check(v >= rule.as_f64().unwrap(), format!("{value} below {rule}"))?;
            }
            "anyOf" => {
                let options = rule.as_array().unwrap();
                let fits = options.iter().any(|s| validate(root, s, value, at).is_ok());
                check(fits, format!("{value} fits none of {rule}"))?;
            }
            other => {
                return check(
                    false,
                    format!("the test's validator does not know {other:?}"),
                )
            }
        }
    }
    Ok(())
}

/// What one subscriber saw of each topic over a while.
#[derive(Debug, Default)]
struct Seen {
    count: BTreeMap<String, usize>,
    last: BTreeMap<String, Vec<u8>>,
    first_ns: BTreeMap<String, u64>,
    last_ns: BTreeMap<String, u64>,
}

fn watch(
    socket: &mut Socket,
    ad: &Advertised,
    for_: Duration,
    mut check: impl FnMut(&str, &[u8]),
) -> Seen {
    let mut seen = Seen::default();
    let end = Instant::now() + for_;
    while Instant::now() < end {
        let Message::Binary(bytes) = socket.read().unwrap() else {
            continue;
        };
        let Some((id, time, payload)) = message_data(&bytes) else {
            continue;
        };
        let topic = ad.channels[&id].topic.clone();
        let previous = seen.last_ns.insert(topic.clone(), time);
        assert!(
            previous.is_none_or(|p| p <= time),
            "{topic}: log time went back"
        );
        seen.first_ns.entry(topic.clone()).or_insert(time);
        *seen.count.entry(topic.clone()).or_default() += 1;
        check(&topic, payload);
        seen.last.insert(topic, payload.to_vec());
    }
    seen
}

/// A service call (`serviceCallRequest`, binary opcode 2) and its JSON answer.
fn call(socket: &mut Socket, ad: &Advertised, name: &str, request: Value) -> Value {
    let service_id = ad.services[name]["id"].as_u64().unwrap() as u32;
    let call_id = 7u32;
    let mut frame = vec![2u8];
    frame.extend(service_id.to_le_bytes());
    frame.extend(call_id.to_le_bytes());
    frame.extend(4u32.to_le_bytes());
    frame.extend(b"json");
    frame.extend(request.to_string().as_bytes());
    socket.send(Message::binary(frame)).unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        assert!(Instant::now() < deadline, "{name}: no answer");
        match socket.read().unwrap() {
            Message::Binary(b) if b.first() == Some(&3) => {
                assert_eq!(u32::from_le_bytes(b[5..9].try_into().unwrap()), call_id);
                let encoding_len = u32::from_le_bytes(b[9..13].try_into().unwrap()) as usize;
                assert_eq!(&b[13..13 + encoding_len], b"json");
                return serde_json::from_slice(&b[13 + encoding_len..]).unwrap();
            }
            Message::Text(t) if t.contains("serviceCallFailure") => panic!("{name}: {t}"),
            _ => {}
        }
    }
}

fn rate_hz(seen: &Seen, topic: &str) -> f64 {
    let n = seen.count.get(topic).copied().unwrap_or(0);
    let span_s = (seen.last_ns[topic] - seen.first_ns[topic]) as f64 * 1e-9;
    (n - 1) as f64 / span_s
}

#[test]
fn a_foxglove_client_sees_the_channels_at_their_rates_and_switches_the_scheme() {
    let _one = ONE_SYSTEM.lock().unwrap_or_else(|e| e.into_inner());
    let port = free_port();
    let rig = system("vz", port);
    let mut socket = connect(port, None);
    let ad = advertisements(&mut socket);
    let by_topic: BTreeMap<&str, (u64, &Channel)> = ad
        .channels
        .iter()
        .map(|(id, c)| (c.topic.as_str(), (*id, c)))
        .collect();
    let json_topics = [
        "/tip",
        "/tendons",
        "/shape",
        "/controller",
        "/guard",
        "/teleop",
        "/services",
        "/viz/stats",
    ];
    let mut schemas = BTreeMap::new();
    for topic in json_topics {
        let (_, c) = by_topic
            .get(topic)
            .unwrap_or_else(|| panic!("{topic} not advertised"));
        assert_eq!(
            (c.encoding.as_str(), c.schema_encoding.as_str()),
            ("json", "jsonschema"),
            "{topic}"
        );
        assert!(
            c.schema_name.starts_with("capstan.viz."),
            "{topic}: {}",
            c.schema_name
        );
        let schema: Value = serde_json::from_str(&c.schema).unwrap();
        assert_eq!(schema["type"], "object", "{topic}");
        schemas.insert(topic, schema);
    }
    assert_eq!(by_topic["/scene"].1.schema_name, "foxglove.SceneUpdate");
    assert_eq!(by_topic["/scene"].1.encoding, "protobuf");
    assert_eq!(by_topic["/log"].1.schema_name, "foxglove.Log");
    for service in ["/capstan/switch_scheme", "/capstan/teleop"] {
        let s = &ad.services[service];
        let request: Value =
            serde_json::from_str(s["request"]["schema"].as_str().unwrap()).unwrap();
        assert_eq!(request["type"], "object", "{service}: {s}");
    }

    subscribe(
        &mut socket,
        &ad.channels.keys().copied().collect::<Vec<_>>(),
    );
    let mut scenes = 0;
    let seen = watch(
        &mut socket,
        &ad,
        Duration::from_secs(6),
        |topic, payload| {
            if let Some(schema) = schemas.get(topic) {
                let value: Value = serde_json::from_slice(payload)
                    .unwrap_or_else(|e| panic!("{topic}: not JSON: {e}"));
                if let Err(e) = validate(schema, schema, &value, topic) {
                    panic!("{e}");
                }
            } else if topic == "/scene" {
                use foxglove::Decode;
                let scene = foxglove::messages::SceneUpdate::decode(payload).unwrap();
                let tube = scene
                    .entities
                    .iter()
                    .find(|e| e.id == "tube")
                    .expect("a tube");
                assert_eq!(tube.frame_id, "endoscope");
                assert!(tube.lines[0].points.len() > 100);
                scenes += 1;
            }
        },
    );
    eprintln!("seen in 6 s: {:?}", seen.count);
    // The configured rates (100 Hz, the scene 30 Hz), with room for a busy host.
    for (topic, rate) in [
        ("/tip", 100.0),
        ("/tendons", 100.0),
        ("/guard", 100.0),
        ("/scene", 30.0),
    ] {
        let got = rate_hz(&seen, topic);
        assert!(
            got > 0.7 * rate && got < 1.1 * rate,
            "{topic}: {got:.1} Hz, configured {rate}"
        );
    }
    assert!(scenes > 100, "{scenes} scenes");
    assert!(
        seen.count.get("/services").copied().unwrap_or(0) >= 3,
        "{:?}",
        seen.count
    );
    let tip: Value = serde_json::from_slice(&seen.last["/tip"]).unwrap();
    assert!(
        tip["dofs"][0]["measured_m"].is_number(),
        "the ADS measures: {tip}"
    );
    assert!(
        tip["dofs"][0]["truth_m"].is_number(),
        "the simulator's truth: {tip}"
    );
    let stats: Value = serde_json::from_slice(&seen.last["/viz/stats"]).unwrap();
    assert_eq!(stats["clients"], 1, "{stats}");

    // The operator's actions, checked where the CLI's are.
    let refused = call(
        &mut socket,
        &ad,
        "/capstan/switch_scheme",
        json!({ "scheme": "turbo" }),
    );
    assert_eq!(refused["accepted"], false, "{refused}");
    assert!(
        refused["message"]
            .as_str()
            .unwrap()
            .contains("expected feedback"),
        "{refused}"
    );
    let switched = call(
        &mut socket,
        &ad,
        "/capstan/switch_scheme",
        json!({ "scheme": "mixed" }),
    );
    assert_eq!(switched["accepted"], true, "{switched}");
    let teleop = call(
        &mut socket,
        &ad,
        "/capstan/teleop",
        json!({ "action": "status" }),
    );
    assert_eq!(teleop["accepted"], true, "{teleop}");
    let enable = call(
        &mut socket,
        &ad,
        "/capstan/teleop",
        json!({ "action": "enable" }),
    );
    assert_eq!(enable["accepted"], false, "no master device: {enable}");
    assert!(
        enable["message"]
            .as_str()
            .unwrap()
            .contains("device is gone"),
        "{enable}"
    );
    let after = watch(&mut socket, &ad, Duration::from_secs(2), |_, _| {});
    let controller: Value = serde_json::from_slice(&after.last["/controller"]).unwrap();
    let active: Vec<&Value> = controller["instances"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|i| i["role"] == "active")
        .collect();
    assert_eq!(active.len(), 1, "{controller}");
    assert_eq!(active[0]["scheme"], "mixed", "{controller}");

    drop(socket);
    let _dir = rig.stop();
}

/// The CPU time the process has used, s.
fn cpu_s(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    let fields: Vec<&str> = stat
        .rsplit(')')
        .next()
        .unwrap()
        .split_whitespace()
        .collect();
    let ticks: u64 = fields[11].parse::<u64>().unwrap() + fields[12].parse::<u64>().unwrap();
    ticks as f64 / 100.0
}

/// The view's resident memory, kB.
fn rss_kb(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let line = status.lines().find(|l| l.starts_with("VmRSS:")).unwrap();
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}

#[test]
fn a_client_that_never_reads_costs_bounded_memory_and_leaves_the_loop_alone() {
    let _one = ONE_SYSTEM.lock().unwrap_or_else(|e| e.into_inner());
    let port = free_port();
    let mut rig = system("vs", port);
    let viz = rig.take("viz");
    // A client that reads every guard state: the loop's deadline misses.
    let mut watcher = connect(port, None);
    let ad = advertisements(&mut watcher);
    let guard_id = ad
        .channels
        .iter()
        .find(|(_, c)| c.topic == "/guard")
        .map(|(id, _)| *id)
        .unwrap();
    subscribe(&mut watcher, &[guard_id]);
    let missed = |seen: &Seen| -> u64 {
        let g: Value = serde_json::from_slice(&seen.last["/guard"]).unwrap();
        g["missed_answers"].as_u64().unwrap()
    };
    let period = Duration::from_secs(12);
    let start = missed(&watch(&mut watcher, &ad, Duration::from_secs(5), |_, _| {}));
    let cpu_start = cpu_s(viz.id());
    let alone = watch(&mut watcher, &ad, period, |_, _| {});
    let missed_alone = missed(&alone) - start;
    let cpu_alone = cpu_s(viz.id()) - cpu_start;

    // Then a client that subscribes to everything and reads nothing.
    let mut stalled = connect(port, Some(4096));
    let everything: Vec<u64> = advertisements(&mut stalled)
        .channels
        .keys()
        .copied()
        .collect();
    subscribe(&mut stalled, &everything);
    // Long enough for its socket buffers and its queue to fill.
    let filled = watch(&mut watcher, &ad, Duration::from_secs(8), |_, _| {});
    let rss_filled = rss_kb(viz.id());
    let cpu_filled = cpu_s(viz.id());
    let mut held = false;
    let beside = watch(&mut watcher, &ad, period, |_, payload| {
        let g: Value = serde_json::from_slice(payload).unwrap();
        held |= g["holding"] == true;
    });
    let rss_end = rss_kb(viz.id());
    let cpu_beside = cpu_s(viz.id()) - cpu_filled;
    let missed_beside = missed(&beside) - missed(&filled);
    eprintln!(
        "viz RSS {rss_filled} -> {rss_end} kB over {period:?} beside a stalled client; \
         the loop missed {missed_alone} answers alone, {missed_beside} beside it; \
         viz used {cpu_alone:.2} s of CPU alone, {cpu_beside:.2} s beside it"
    );
    assert!(
        rss_end < rss_filled + 8 * 1024,
        "viz grew {rss_filled} -> {rss_end} kB"
    );
    assert!(!held, "the guard held while a client stalled");
    // A normal-priority system on a shared 2-core host misses tens to
    // hundreds of its 12 000 cycles alone (the timing is `capstan bench
    // loop`'s); a loop the stalled client held up would miss thousands.
    assert!(
        missed_beside <= 2 * missed_alone + 150,
        "{missed_beside} deadline misses beside a stalled client, {missed_alone} alone"
    );
    assert!(
        rate_hz(&beside, "/guard") > 70.0,
        "the watcher was starved too"
    );
    drop((stalled, watcher));
    assert!(viz.terminate().success());
    let _dir = rig.stop();
}
