//! The LSL wire formats, without I/O: stream info XML, discovery queries, the feed
//! handshake, samples (protocol 1.10) and time-correction packets.
//!
//! Facts from liblsl (`sccn/liblsl`): `stream_info_impl.cpp` (the info XML and its field
//! order), `udp_server.cpp` (`LSL:shortinfo` and `LSL:timedata` replies), `tcp_server.cpp`
//! and `data_receiver.cpp` (the `LSL:streamfeed/110` handshake and the two test-pattern
//! samples), `sample.cpp` (the binary sample: a tag byte, 1 = deduced timestamp, 2 = an
//! 8-byte timestamp follows; numbers in the sender's byte order; strings as a length-size
//! byte, the length, the bytes), `time_receiver.cpp` (offset and round-trip time).

use std::fmt::Write as _;

/// The data protocol version spoken here (LSL 1.10).
pub const PROTOCOL_VERSION: u32 = 110;
/// Largest info XML accepted from the network.
pub const MAX_INFO_BYTES: usize = 64 * 1024;
/// Largest channel count accepted from a peer.
pub const MAX_CHANNELS: usize = 4096;
/// Largest string value of a sample accepted from a peer.
pub const MAX_STRING_BYTES: usize = 64 * 1024;
/// The timestamp liblsl's test-pattern samples carry.
pub const TEST_PATTERN_TIMESTAMP: f64 = 123456.789;

const TAG_DEDUCED: u8 = 1;
const TAG_TRANSMITTED: u8 = 2;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ProtocolError {
    #[error("stream info: {0}")]
    Info(String),
    #[error("feed response: {0}")]
    Feed(String),
    #[error("sample: {0}")]
    Sample(String),
}

/// A channel format (`channel_format` in the info).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChannelFormat {
    Float32,
    Double64,
    String,
    Int32,
    Int16,
    Int8,
    Int64,
}

impl ChannelFormat {
    pub fn name(self) -> &'static str {
        match self {
            Self::Float32 => "float32",
            Self::Double64 => "double64",
            Self::String => "string",
            Self::Int32 => "int32",
            Self::Int16 => "int16",
            Self::Int8 => "int8",
            Self::Int64 => "int64",
        }
    }

    pub fn parse(text: &str) -> Option<Self> {
        Some(match text.trim() {
            "float32" => Self::Float32,
            "double64" => Self::Double64,
            "string" => Self::String,
            "int32" => Self::Int32,
            "int16" => Self::Int16,
            "int8" => Self::Int8,
            "int64" => Self::Int64,
            _ => return None,
        })
    }

    /// Bytes of one value (0 for strings, as liblsl's `Value-Size` header says).
    pub fn value_size(self) -> usize {
        match self {
            Self::Float32 | Self::Int32 => 4,
            Self::Double64 | Self::Int64 => 8,
            Self::String => 0,
            Self::Int16 => 2,
            Self::Int8 => 1,
        }
    }
}

/// A stream's description, as in the shortinfo and fullinfo XML.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamInfo {
    pub name: String,
    pub stream_type: String,
    pub channel_count: usize,
    pub channel_format: ChannelFormat,
    pub source_id: String,
    pub nominal_srate: f64,
    pub version: f64,
    pub created_at: f64,
    pub uid: String,
    pub session_id: String,
    pub hostname: String,
    pub v4address: String,
    pub v4data_port: u16,
    pub v4service_port: u16,
    /// The inner XML of `<desc>` (fullinfo only; kept as received, at most [`MAX_INFO_BYTES`]).
    pub desc_xml: String,
}

/// Escapes text for an XML element.
pub fn xml_escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

fn xml_unescape(text: &str) -> String {
    text.replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&apos;", "'")
        .replace("&amp;", "&")
}

/// liblsl writes floating-point fields with up to 16 significant digits.
fn number(v: f64) -> String {
    let s = format!("{v}");
    if s.contains('.') || s.contains('e') || s.contains("inf") || s.contains("NaN") {
        s
    } else {
        format!("{s}.0")
    }
}

impl StreamInfo {
    /// The info XML: `full` adds the `<desc>` content (the fullinfo reply).
    pub fn to_xml(&self, full: bool) -> String {
        let mut s = String::from("<?xml version=\"1.0\"?>\n<info>\n");
        let mut el = |tag: &str, value: &str| {
            if value.is_empty() {
                let _ = writeln!(s, "\t<{tag} />");
            } else {
                let _ = writeln!(s, "\t<{tag}>{}</{tag}>", xml_escape(value));
            }
        };
        el("name", &self.name);
        el("type", &self.stream_type);
        el("channel_count", &self.channel_count.to_string());
        el("channel_format", self.channel_format.name());
        el("source_id", &self.source_id);
        el("nominal_srate", &number(self.nominal_srate));
        el("version", &number(self.version));
        el("created_at", &number(self.created_at));
        el("uid", &self.uid);
        el("session_id", &self.session_id);
        el("hostname", &self.hostname);
        el("v4address", &self.v4address);
        el("v4data_port", &self.v4data_port.to_string());
        el("v4service_port", &self.v4service_port.to_string());
        el("v6address", "");
        el("v6data_port", "0");
        el("v6service_port", "0");
        if full && !self.desc_xml.is_empty() {
            let _ = writeln!(s, "\t<desc>{}</desc>", self.desc_xml);
        } else {
            s.push_str("\t<desc />\n");
        }
        s.push_str("</info>\n");
        s
    }

    /// Parses a shortinfo or fullinfo XML (at most [`MAX_INFO_BYTES`]).
    pub fn from_xml(text: &str) -> Result<Self, ProtocolError> {
        let bad = |m: String| ProtocolError::Info(m);
        if text.len() > MAX_INFO_BYTES {
            return Err(bad(format!("{} bytes, more than {MAX_INFO_BYTES}", text.len())));
        }
        let start = text.find("<info>").ok_or_else(|| bad("no <info> element".into()))?;
        let end = text.rfind("</info>").ok_or_else(|| bad("no </info>".into()))?;
        let body = text.get(start + 6..end).ok_or_else(|| bad("empty <info>".into()))?;
        // The <desc> may contain elements named like the fields: take it out first.
        let (fields, desc_xml) = split_desc(body);
        let field = |tag: &str| element_text(fields, tag).unwrap_or_default();
        let int = |tag: &str| -> Result<u64, ProtocolError> {
            let t = field(tag);
            t.trim()
                .parse::<u64>()
                .map_err(|_| bad(format!("{tag} {:?} is not a count", crate::input::excerpt(&t))))
        };
        let float = |tag: &str| field(tag).trim().parse::<f64>().unwrap_or(0.0);
        let channel_count = usize::try_from(int("channel_count")?).unwrap_or(usize::MAX);
        if channel_count > MAX_CHANNELS {
            return Err(bad(format!("{channel_count} channels, more than {MAX_CHANNELS}")));
        }
        let format_text = field("channel_format");
        let channel_format = ChannelFormat::parse(&format_text)
            .ok_or_else(|| bad(format!("channel format {:?}", crate::input::excerpt(&format_text))))?;
        let port = |tag: &str| u16::try_from(int(tag).unwrap_or(0)).unwrap_or(0);
        let name = field("name");
        if name.is_empty() {
            return Err(bad("no name".into()));
        }
        Ok(Self {
            name,
            stream_type: field("type"),
            channel_count,
            channel_format,
            source_id: field("source_id"),
            nominal_srate: float("nominal_srate"),
            version: float("version"),
            created_at: float("created_at"),
            uid: field("uid"),
            session_id: field("session_id"),
            hostname: field("hostname"),
            v4address: field("v4address"),
            v4data_port: port("v4data_port"),
            v4service_port: port("v4service_port"),
            desc_xml: desc_xml.to_string(),
        })
    }

    /// Whether this stream answers a discovery query (see [`matches_query`]).
    pub fn matches(&self, query: &str) -> bool {
        matches_query(query, |prop| self.property(prop))
    }

    fn property(&self, prop: &str) -> Option<String> {
        Some(match prop {
            "name" => self.name.clone(),
            "type" => self.stream_type.clone(),
            "channel_count" => self.channel_count.to_string(),
            "channel_format" => self.channel_format.name().to_string(),
            "source_id" => self.source_id.clone(),
            "nominal_srate" => number(self.nominal_srate),
            "uid" => self.uid.clone(),
            "session_id" => self.session_id.clone(),
            "hostname" => self.hostname.clone(),
            _ => return None,
        })
    }
}

fn split_desc(body: &str) -> (&str, &str) {
    if let Some(open) = body.find("<desc>") {
        if let Some(close) = body.rfind("</desc>") {
            if close >= open + 6 {
                return (body.get(..open).unwrap_or(""), body.get(open + 6..close).unwrap_or(""));
            }
        }
    }
    (body, "")
}

/// The text of the first `<tag>…</tag>` (an empty `<tag/>` gives `""`).
fn element_text(xml: &str, tag: &str) -> Option<String> {
    let open = format!("<{tag}>");
    let start = xml.find(&open)?;
    let rest = xml.get(start + open.len()..)?;
    let end = rest.find(&format!("</{tag}>"))?;
    Some(xml_unescape(rest.get(..end)?.trim()))
}

/// Evaluates a discovery query as liblsl's resolvers send them: comparisons
/// `prop='value'` (or `!=`) joined by `and` / `or` (`and` binds tighter), each optionally
/// in parentheses, and `starts-with(prop,'value')`. liblsl evaluates full XPath; anything
/// beyond this subset does not match here.
pub fn matches_query(query: &str, prop: impl Fn(&str) -> Option<String>) -> bool {
    let query = query.trim();
    if query.is_empty() {
        return true;
    }
    split_outside_quotes(query, " or ")
        .iter()
        .any(|alt| split_outside_quotes(alt, " and ").iter().all(|term| term_matches(term, &prop)))
}

fn split_outside_quotes<'a>(text: &'a str, sep: &str) -> Vec<&'a str> {
    let mut parts = Vec::new();
    let (mut quoted, mut start, mut i) = (false, 0, 0);
    let bytes = text.as_bytes();
    while i < bytes.len() {
        if bytes[i] == b'\'' || bytes[i] == b'"' {
            quoted = !quoted;
        } else if !quoted && text.get(i..).is_some_and(|r| r.starts_with(sep)) {
            parts.push(text.get(start..i).unwrap_or(""));
            i += sep.len();
            start = i;
            continue;
        }
        i += 1;
    }
    parts.push(text.get(start..).unwrap_or(""));
    parts
}

fn unquote(text: &str) -> Option<&str> {
    let t = text.trim();
    let q = t.chars().next()?;
    if (q == '\'' || q == '"') && t.len() >= 2 && t.ends_with(q) {
        t.get(1..t.len() - 1)
    } else {
        None
    }
}

fn term_matches(term: &str, prop: &impl Fn(&str) -> Option<String>) -> bool {
    let mut t = term.trim();
    while t.starts_with('(') && t.ends_with(')') && t.len() >= 2 {
        t = t[1..t.len() - 1].trim();
    }
    if let Some(args) = t.strip_prefix("starts-with(").and_then(|r| r.strip_suffix(')')) {
        let Some((p, v)) = args.split_once(',') else { return false };
        return match (prop(p.trim()), unquote(v)) {
            (Some(have), Some(want)) => have.starts_with(want),
            _ => false,
        };
    }
    let (p, v, equal) = if let Some((p, v)) = t.split_once("!=") {
        (p, v, false)
    } else if let Some((p, v)) = t.split_once('=') {
        (p, v, true)
    } else {
        return false;
    };
    match (prop(p.trim()), unquote(v)) {
        (Some(have), Some(want)) => (have == want) == equal,
        _ => false,
    }
}

/// A discovery query datagram: `LSL:shortinfo`, the query, the port to answer to and an id.
pub fn shortinfo_query(query: &str, return_port: u16, query_id: &str) -> String {
    format!("LSL:shortinfo\r\n{query}\r\n{return_port} {query_id}\r\n")
}

/// A parsed request datagram to a stream's UDP service.
#[derive(Debug, PartialEq)]
pub enum UdpRequest {
    Shortinfo { query: String, return_port: u16, query_id: String },
    Timedata { wave_id: i64, t0: f64 },
}

pub fn parse_udp_request(packet: &[u8]) -> Option<UdpRequest> {
    let text = std::str::from_utf8(packet).ok()?;
    let mut lines = text.lines();
    let method = lines.next()?.trim();
    match method {
        "LSL:shortinfo" => {
            let query = lines.next()?.trim().to_string();
            let mut rest = lines.next()?.split_whitespace();
            let return_port = rest.next()?.parse().ok()?;
            let query_id = rest.next().unwrap_or("").to_string();
            Some(UdpRequest::Shortinfo { query, return_port, query_id })
        }
        "LSL:timedata" => {
            let mut rest = lines.next()?.split_whitespace();
            let wave_id = rest.next()?.parse().ok()?;
            let t0 = rest.next()?.parse().ok()?;
            Some(UdpRequest::Timedata { wave_id, t0 })
        }
        _ => None,
    }
}

/// The reply to a shortinfo query: its id, then the shortinfo XML.
pub fn shortinfo_reply(query_id: &str, info_xml: &str) -> String {
    format!("{query_id}\r\n{info_xml}")
}

/// Splits a shortinfo reply into its query id and info.
pub fn parse_shortinfo_reply(packet: &[u8]) -> Option<(String, StreamInfo)> {
    let text = std::str::from_utf8(packet).ok()?;
    let (id, xml) = text.split_once('\n')?;
    Some((id.trim().to_string(), StreamInfo::from_xml(xml).ok()?))
}

pub fn timedata_request(wave_id: i64, t0: f64) -> String {
    format!("LSL:timedata\r\n{wave_id} {t0:.9}\r\n")
}

/// The service's answer: the request's wave and `t0`, its receipt `t1` and send `t2`.
pub fn timedata_reply(wave_id: i64, t0: f64, t1: f64, t2: f64) -> String {
    format!(" {wave_id} {t0:.9} {t1:.9} {t2:.9}")
}

/// `(wave_id, t0, t1, t2)` of a timedata reply.
pub fn parse_timedata_reply(packet: &[u8]) -> Option<(i64, f64, f64, f64)> {
    let text = std::str::from_utf8(packet).ok()?;
    let mut it = text.split_whitespace();
    Some((
        it.next()?.parse().ok()?,
        it.next()?.parse().ok()?,
        it.next()?.parse().ok()?,
        it.next()?.parse().ok()?,
    ))
}

/// One probe's round-trip time and offset (`remote - local`), as `time_receiver.cpp`
/// computes them from the four times.
pub fn probe_estimate(t0: f64, t1: f64, t2: f64, t3: f64) -> (f64, f64) {
    let rtt = (t3 - t0) - (t2 - t1);
    let offset = ((t1 - t0) + (t2 - t3)) / 2.0;
    (rtt, offset)
}

/// The request line and headers an inlet sends for a feed.
pub fn feed_request(uid: &str, info: &StreamInfo) -> String {
    format!(
        "LSL:streamfeed/{PROTOCOL_VERSION} {uid}\r\nNative-Byte-Order: 1234\r\nEndian-Performance: 0\r\n\
         Has-IEEE754-Floats: 1\r\nSupports-Subnormals: 1\r\nValue-Size: {}\r\nData-Protocol-Version: {PROTOCOL_VERSION}\r\n\
         Max-Buffer-Length: 360\r\nMax-Chunk-Length: 0\r\nHostname: {}\r\nSource-Id: {}\r\nSession-Id: {}\r\n\r\n",
        info.channel_format.value_size(),
        info.hostname,
        info.source_id,
        info.session_id
    )
}

/// What an inlet asked for in its feed request.
#[derive(Debug, PartialEq)]
pub struct FeedRequest {
    pub protocol: u32,
    pub uid: String,
    pub byte_order: u32,
    pub value_size: Option<usize>,
    pub has_ieee754: bool,
    pub client_protocol: Option<u32>,
}

/// Parses the request line and headers (up to the empty line) of a feed request.
pub fn parse_feed_request(head: &str) -> Option<FeedRequest> {
    let mut lines = head.lines();
    let first = lines.next()?.trim();
    let mut parts = first.split_whitespace();
    let method = parts.next()?;
    let protocol = method.strip_prefix("LSL:streamfeed/")?.parse().ok()?;
    let uid = parts.next().unwrap_or("").to_string();
    let mut req = FeedRequest {
        protocol,
        uid,
        byte_order: 1234,
        value_size: None,
        has_ieee754: true,
        client_protocol: None,
    };
    for line in lines {
        let line = line.split(';').next().unwrap_or("");
        let Some((k, v)) = line.split_once(':') else { continue };
        let (k, v) = (k.trim().to_ascii_lowercase(), v.trim());
        match k.as_str() {
            "native-byte-order" => req.byte_order = v.parse().unwrap_or(1234),
            "value-size" => req.value_size = v.parse().ok(),
            "has-ieee754-floats" => req.has_ieee754 = v != "0" && v != "false",
            "data-protocol-version" | "protocol-version" => req.client_protocol = v.parse().ok(),
            _ => {}
        }
    }
    Some(req)
}

/// The outlet's answer to a feed request it serves with protocol 1.10 in its own
/// (little-endian) byte order.
pub fn feed_response(uid: &str) -> String {
    format!(
        "LSL/{PROTOCOL_VERSION} 200 OK\r\nUID: {uid}\r\nByte-Order: 1234\r\nSuppress-Subnormals: 0\r\n\
         Data-Protocol-Version: {PROTOCOL_VERSION}\r\n\r\n"
    )
}

/// Checks an outlet's feed response (status line and headers, without the empty line).
pub fn check_feed_response(head: &str, uid: &str) -> Result<(), ProtocolError> {
    let bad = |m: String| ProtocolError::Feed(m);
    let mut lines = head.lines();
    let status = lines.next().unwrap_or("").trim();
    let mut parts = status.split_whitespace();
    let version = parts.next().unwrap_or("");
    let code = parts.next().unwrap_or("");
    if !version.starts_with("LSL/") {
        return Err(bad(format!("status line {:?}", crate::input::excerpt(status))));
    }
    if code != "200" {
        return Err(bad(format!("the outlet refused: {}", crate::input::excerpt(status))));
    }
    for line in lines {
        let line = line.split(';').next().unwrap_or("");
        let Some((k, v)) = line.split_once(':') else { continue };
        let (k, v) = (k.trim().to_ascii_lowercase(), v.trim());
        match k.as_str() {
            "byte-order" if v != "1234" && v != "0" => {
                return Err(bad(format!("byte order {v} (only little-endian is read here)")))
            }
            "uid" if !uid.is_empty() && v != uid => return Err(bad(format!("uid {v}, expected {uid}"))),
            "data-protocol-version" if v.parse::<u32>().map_or(true, |p| p < PROTOCOL_VERSION) => {
                return Err(bad(format!("data protocol {v} (1.10 is spoken here)")))
            }
            "suppress-subnormals" => {}
            _ => {}
        }
    }
    Ok(())
}

/// The values of one sample.
#[derive(Debug, Clone, PartialEq)]
pub enum Values {
    Numbers(Vec<f64>),
    Strings(Vec<String>),
}

/// One decoded sample: its timestamp (`None`: deduced from the previous one) and values.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    pub timestamp: Option<f64>,
    pub values: Values,
}

/// Appends one sample in the 1.10 binary format, little-endian.
pub fn encode_sample(out: &mut Vec<u8>, format: ChannelFormat, timestamp: Option<f64>, values: &Values) {
    match timestamp {
        Some(t) => {
            out.push(TAG_TRANSMITTED);
            out.extend_from_slice(&t.to_le_bytes());
        }
        None => out.push(TAG_DEDUCED),
    }
    match values {
        Values::Numbers(v) => {
            for &x in v {
                match format {
                    ChannelFormat::Float32 => out.extend_from_slice(&(x as f32).to_le_bytes()),
                    ChannelFormat::Double64 => out.extend_from_slice(&x.to_le_bytes()),
                    ChannelFormat::Int32 => out.extend_from_slice(&(x as i32).to_le_bytes()),
                    ChannelFormat::Int16 => out.extend_from_slice(&(x as i16).to_le_bytes()),
                    ChannelFormat::Int8 => out.extend_from_slice(&(x as i8).to_le_bytes()),
                    ChannelFormat::Int64 => out.extend_from_slice(&(x as i64).to_le_bytes()),
                    ChannelFormat::String => encode_string(out, &number(x)),
                }
            }
        }
        Values::Strings(v) => {
            for s in v {
                encode_string(out, s);
            }
        }
    }
}

fn encode_string(out: &mut Vec<u8>, s: &str) {
    let n = s.len();
    if let Ok(short) = u8::try_from(n) {
        out.push(1);
        out.push(short);
    } else {
        out.push(4);
        out.extend_from_slice(&u32::try_from(n).unwrap_or(u32::MAX).to_le_bytes());
    }
    out.extend_from_slice(s.as_bytes());
}

/// Decodes one sample from the front of `buf`: `Ok(None)` when more bytes are needed,
/// else the sample and the bytes it took.
pub fn decode_sample(
    buf: &[u8],
    format: ChannelFormat,
    channels: usize,
) -> Result<Option<(Sample, usize)>, ProtocolError> {
    fn take<'a>(buf: &'a [u8], pos: &mut usize, n: usize) -> Option<&'a [u8]> {
        let s = buf.get(*pos..pos.checked_add(n)?)?;
        *pos += n;
        Some(s)
    }
    let mut pos = 0usize;
    let Some(tag) = take(buf, &mut pos, 1) else { return Ok(None) };
    let timestamp = match tag[0] {
        TAG_DEDUCED => None,
        TAG_TRANSMITTED => {
            let Some(b) = take(buf, &mut pos, 8) else { return Ok(None) };
            Some(f64::from_le_bytes(b.try_into().unwrap_or([0; 8])))
        }
        other => return Err(ProtocolError::Sample(format!("timestamp tag {other}"))),
    };
    let values = if format == ChannelFormat::String {
        let mut v = Vec::with_capacity(channels.min(MAX_CHANNELS));
        for _ in 0..channels {
            let Some(size) = take(buf, &mut pos, 1) else { return Ok(None) };
            let len = match size[0] {
                1 => match take(buf, &mut pos, 1) {
                    Some(b) => usize::from(b[0]),
                    None => return Ok(None),
                },
                4 => match take(buf, &mut pos, 4) {
                    Some(b) => u32::from_le_bytes(b.try_into().unwrap_or([0; 4])) as usize,
                    None => return Ok(None),
                },
                8 => match take(buf, &mut pos, 8) {
                    Some(b) => usize::try_from(u64::from_le_bytes(b.try_into().unwrap_or([0; 8])))
                        .unwrap_or(usize::MAX),
                    None => return Ok(None),
                },
                other => return Err(ProtocolError::Sample(format!("string length size {other}"))),
            };
            if len > MAX_STRING_BYTES {
                return Err(ProtocolError::Sample(format!(
                    "a {len}-byte string, more than {MAX_STRING_BYTES}"
                )));
            }
            let Some(b) = take(buf, &mut pos, len) else { return Ok(None) };
            v.push(String::from_utf8_lossy(b).into_owned());
        }
        Values::Strings(v)
    } else {
        let size = format.value_size();
        let Some(b) = take(buf, &mut pos, size * channels) else { return Ok(None) };
        let v = b
            .chunks_exact(size)
            .map(|c| match format {
                ChannelFormat::Float32 => f64::from(f32::from_le_bytes(c.try_into().unwrap_or([0; 4]))),
                ChannelFormat::Double64 => f64::from_le_bytes(c.try_into().unwrap_or([0; 8])),
                ChannelFormat::Int32 => f64::from(i32::from_le_bytes(c.try_into().unwrap_or([0; 4]))),
                ChannelFormat::Int16 => f64::from(i16::from_le_bytes(c.try_into().unwrap_or([0; 2]))),
                ChannelFormat::Int8 => f64::from(c[0] as i8),
                ChannelFormat::Int64 => i64::from_le_bytes(c.try_into().unwrap_or([0; 8])) as f64,
                ChannelFormat::String => 0.0,
            })
            .collect();
        Values::Numbers(v)
    };
    Ok(Some((Sample { timestamp, values }, pos)))
}

/// liblsl's test-pattern sample `offset` (4, then 2, after the feed response).
pub fn test_pattern(format: ChannelFormat, channels: usize, offset: i64) -> Values {
    let numbers = |base: i64, modulo: Option<i64>| {
        Values::Numbers(
            (0..channels as i64)
                .map(|k| {
                    let mut v = k + base;
                    if let Some(m) = modulo {
                        v %= m;
                    }
                    if k % 2 == 0 {
                        v as f64
                    } else {
                        -(v as f64)
                    }
                })
                .collect(),
        )
    };
    match format {
        ChannelFormat::Float32 => numbers(offset, None),
        ChannelFormat::Double64 => numbers(offset + 16_777_217, None),
        ChannelFormat::Int32 => numbers(offset + 65_537, Some(i64::from(i32::MAX))),
        ChannelFormat::Int16 => numbers(offset + 257, Some(i64::from(i16::MAX))),
        ChannelFormat::Int8 => numbers(offset + 1, Some(i64::from(i8::MAX))),
        ChannelFormat::Int64 => numbers(offset + 2_147_483_649, None),
        ChannelFormat::String => Values::Strings(
            (0..channels as i64).map(|k| ((k + 10) * if k % 2 == 0 { 1 } else { -1 }).to_string()).collect(),
        ),
    }
}

/// The two test-pattern samples an outlet sends after its feed response.
pub fn encode_test_patterns(out: &mut Vec<u8>, format: ChannelFormat, channels: usize) {
    for offset in [4, 2] {
        encode_sample(out, format, Some(TEST_PATTERN_TIMESTAMP), &test_pattern(format, channels, offset));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn info() -> StreamInfo {
        StreamInfo {
            name: "glove & co".into(),
            stream_type: "EEG".into(),
            channel_count: 3,
            channel_format: ChannelFormat::Float32,
            source_id: "src1".into(),
            nominal_srate: 100.0,
            version: 1.1,
            created_at: 12.5,
            uid: "u-1".into(),
            session_id: "default".into(),
            hostname: "box".into(),
            v4address: String::new(),
            v4data_port: 16573,
            v4service_port: 16572,
            desc_xml: String::new(),
        }
    }

    #[test]
    fn info_round_trips_through_xml() {
        let i = info();
        assert_eq!(StreamInfo::from_xml(&i.to_xml(false)).unwrap(), i);
        assert!(
            StreamInfo::from_xml("<info><name>x</name><channel_count>99999</channel_count></info>").is_err()
        );
        assert!(StreamInfo::from_xml(&"x".repeat(MAX_INFO_BYTES + 1)).is_err());
    }

    #[test]
    fn queries_as_liblsl_resolvers_send_them() {
        let i = info();
        assert!(i.matches("session_id='default'"));
        assert!(i.matches("session_id='default' and name='glove & co'"));
        assert!(i.matches("type='EEG' and source_id='x' or source_id='src1'"));
        assert!(i.matches("(type='EEG') and name!='other'"));
        assert!(!i.matches("session_id='default' and type='Markers'"));
        assert!(i.matches("starts-with(name,'glove')"));
        assert!(!i.matches("count(x)"));
        assert!(i.matches(""));
    }

    #[test]
    fn samples_round_trip_and_need_more_bytes() {
        let mut buf = Vec::new();
        let v = Values::Numbers(vec![1.5, -2.0, 3.25]);
        encode_sample(&mut buf, ChannelFormat::Float32, Some(10.5), &v);
        let s = Values::Strings(vec!["hello".into(), "x".repeat(300)]);
        encode_sample(&mut buf, ChannelFormat::String, None, &s);
        let (a, n) = decode_sample(&buf, ChannelFormat::Float32, 3).unwrap().unwrap();
        assert_eq!(a, Sample { timestamp: Some(10.5), values: v });
        assert_eq!(n, 1 + 8 + 12);
        let (b, m) = decode_sample(&buf[n..], ChannelFormat::String, 2).unwrap().unwrap();
        assert_eq!(b, Sample { timestamp: None, values: s });
        assert_eq!(n + m, buf.len());
        for cut in 0..buf.len() - n {
            assert_eq!(decode_sample(&buf[n..n + cut], ChannelFormat::String, 2).unwrap(), None);
        }
        assert!(decode_sample(&[7], ChannelFormat::Float32, 1).is_err());
        let mut huge = vec![1u8, 4];
        huge.extend_from_slice(&u32::MAX.to_le_bytes());
        assert!(decode_sample(&huge, ChannelFormat::String, 1).is_err());
    }

    #[test]
    fn test_patterns_match_liblsl() {
        assert_eq!(test_pattern(ChannelFormat::Float32, 3, 4), Values::Numbers(vec![4.0, -5.0, 6.0]));
        assert_eq!(test_pattern(ChannelFormat::Int16, 2, 2), Values::Numbers(vec![259.0, -260.0]));
        assert_eq!(
            test_pattern(ChannelFormat::String, 2, 4),
            Values::Strings(vec!["10".into(), "-11".into()])
        );
    }

    #[test]
    fn udp_requests_parse() {
        let q = shortinfo_query("name='a'", 16600, "42");
        assert_eq!(
            parse_udp_request(q.as_bytes()),
            Some(UdpRequest::Shortinfo {
                query: "name='a'".into(),
                return_port: 16600,
                query_id: "42".into()
            })
        );
        let t = timedata_request(3, 1.25);
        assert_eq!(parse_udp_request(t.as_bytes()), Some(UdpRequest::Timedata { wave_id: 3, t0: 1.25 }));
        let r = timedata_reply(3, 1.25, 2.0, 2.5);
        assert_eq!(parse_timedata_reply(r.as_bytes()), Some((3, 1.25, 2.0, 2.5)));
        assert_eq!(parse_udp_request(b"\xff\xfe"), None);
        let feed = feed_request("u-1", &info());
        let parsed = parse_feed_request(&feed).unwrap();
        assert_eq!(parsed.uid, "u-1");
        assert_eq!(parsed.value_size, Some(4));
        assert!(check_feed_response(feed_response("u-1").trim_end(), "u-1").is_ok());
        assert!(check_feed_response("LSL/110 404 Not found", "u-1").is_err());
    }
}
