//! The I/O shell of `fieldpilot bridge`: one UDP socket to the autopilot, wall-clock time
//! for staleness, the pure [`crate::bridge::Bridge`] for everything else.
//!
//! Autopilot addresses as rust-mavlink and MAVSDK spell them: `udpin://IP:PORT` (bind, answer
//! whoever writes — PX4 SITL's onboard link sends to 14540), `udpout://IP:PORT` (send to the
//! autopilot's port first), and `udp://:PORT` (= udpin, MAVSDK's deprecated form).

use crate::bridge::{Bridge, BridgeStats, State, StopReport};
use crate::wire::Msg;
use crate::wire::frame::{self, Frame, RxStats};
use mavlink::MavHeader;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use tokio::net::UdpSocket;

/// A parsed autopilot address.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Endpoint {
    /// Bind here and answer the first sender.
    In(SocketAddr),
    /// Bind an ephemeral port and send here.
    Out(SocketAddr),
    /// A byte stream through rust-mavlink's connection, in its spelling: `tcpin:IP:PORT`,
    /// `tcpout:IP:PORT`, `serial:DEVICE:BAUD`.
    Stream(String),
}

/// Parses `udpin://`, `udpout://` or `udp://` addresses.
///
/// # Errors
/// A message naming what is wrong (unsupported scheme, bad address).
pub fn parse_endpoint(url: &str) -> Result<Endpoint, String> {
    // MAVSDK writes `scheme://rest`, rust-mavlink `scheme:rest`: take both.
    let (scheme, rest) = url.split_once("://").or_else(|| url.split_once(':')).ok_or_else(|| {
        format!("{url}: expected udpin://IP:PORT, udpout://IP:PORT, tcpout:IP:PORT or serial:DEVICE:BAUD")
    })?;
    if matches!(scheme, "tcpin" | "tcpout" | "serial") {
        let ok = match scheme {
            "serial" => rest.rsplit_once(':').is_some_and(|(dev, baud)| !dev.is_empty() && baud.parse::<u32>().is_ok()),
            _ => rest.parse::<SocketAddr>().is_ok(),
        };
        if !ok {
            return Err(format!(
                "{url}: expected {scheme}:{}",
                if scheme == "serial" { "DEVICE:BAUD" } else { "IP:PORT" }
            ));
        }
        return Ok(Endpoint::Stream(format!("{scheme}:{rest}")));
    }
    let rest = if rest.starts_with(':') { format!("0.0.0.0{rest}") } else { rest.to_string() };
    let addr: SocketAddr = rest.parse().map_err(|_| format!("{url}: {rest} is not IP:PORT"))?;
    match scheme {
        "udpin" | "udp" => Ok(Endpoint::In(addr)),
        "udpout" => Ok(Endpoint::Out(addr)),
        _ => Err(format!("{url}: unknown scheme {scheme}")),
    }
}

/// What a bridge run did.
#[derive(Debug, Clone, Default)]
pub struct BridgeSummary {
    /// Frames received / rejected.
    pub rx: RxStats,
    /// Frames sent.
    pub tx: u64,
    /// The bridge's counters.
    pub bridge: BridgeStats,
    /// Final state.
    pub state: Option<State>,
    /// Times a stream link closed and was reopened (or is being).
    pub reconnects: u32,
    /// How the clean stop went (issue #31: a handshake, not fire-and-forget).
    pub stop: Option<StopReport>,
}

/// Messages made while the link is down or its peer is not known yet (a UDP `udpin` link
/// before the autopilot's first datagram, a stream being reopened): STATUSTEXTs are kept, up
/// to [`HELD_TEXTS`], and go out first once the link is up — the startup and goal messages
/// must reach the ground station — while setpoints and heartbeats, stale by then, are dropped.
const HELD_TEXTS: usize = 32;

#[derive(Debug, Default)]
struct Held(std::collections::VecDeque<Msg>);

impl Held {
    fn keep(&mut self, out: &mut Vec<Msg>) {
        for m in out.drain(..) {
            if matches!(m, Msg::Std(crate::wire::dialect::std_msgs::MavMessage::STATUSTEXT(_))) {
                if self.0.len() == HELD_TEXTS {
                    self.0.pop_front();
                }
                self.0.push_back(m);
            }
        }
    }

    /// The held messages, then `out`'s.
    fn release_into(&mut self, out: &mut Vec<Msg>) {
        if !self.0.is_empty() {
            let later = std::mem::take(out);
            out.extend(self.0.drain(..));
            out.extend(later);
        }
    }
}

/// Where and how the bridge talks to its autopilot.
#[derive(Debug, Clone)]
pub struct LinkOptions {
    /// The autopilot's address.
    pub endpoint: Endpoint,
    /// The system id the bridge sends with.
    pub system_id: u8,
    /// Its component id.
    pub component_id: u8,
    /// Record every frame received and sent on the link here (a `.tlog`, as MAVProxy and
    /// QGroundControl write them), flushed every second so a killed bridge leaves it readable.
    pub tlog: Option<std::path::PathBuf>,
    /// Where the bridge records the autopilot parameters it has changed and not yet set back
    /// (`NAME VALUE` lines, the values to set back): written when they change, removed when
    /// the stop has set them all back, and read at the next start, so that a bridge killed
    /// before its stop is noticed and undone by the next one.
    pub state_file: Option<std::path::PathBuf>,
}

impl LinkOptions {
    /// `endpoint`, sending as `system_id`/`component_id`, no tlog, no state file.
    pub fn new(endpoint: Endpoint, system_id: u8, component_id: u8) -> Self {
        Self { endpoint, system_id, component_id, tlog: None, state_file: None }
    }
}

/// The record of the parameters a bridge changed ([`LinkOptions::state_file`]).
struct ChangedParams {
    path: Option<std::path::PathBuf>,
    written: Vec<(String, f32)>,
}

impl ChangedParams {
    /// Opens the record at `path`: what an earlier bridge left behind goes to `bridge`.
    fn open(path: Option<std::path::PathBuf>, bridge: &mut Bridge) -> Self {
        let mut written = Vec::new();
        if let Some(text) = path.as_ref().and_then(|p| std::fs::read_to_string(p).ok()) {
            for line in text.lines() {
                let mut w = line.split_whitespace();
                if let (Some(name), Some(Ok(v))) = (w.next(), w.next().map(str::parse::<f32>)) {
                    tracing::warn!(target: "fieldpilot::link", "an earlier bridge left {name} changed (it was {v}): it is set back at this one's stop");
                    bridge.left_behind(name, v);
                    written.push((name.to_string(), v));
                }
            }
        }
        Self { path, written }
    }

    /// Writes the record when `bridge`'s changes differ from it (removes it when none are left).
    fn update(&mut self, bridge: &Bridge) {
        let Some(path) = &self.path else { return };
        let now = bridge.changed_params();
        if now == self.written {
            return;
        }
        let ok = if now.is_empty() {
            std::fs::remove_file(path)
                .or_else(|e| if e.kind() == std::io::ErrorKind::NotFound { Ok(()) } else { Err(e) })
        } else {
            let text: String = now.iter().map(|(n, v)| format!("{n} {v}\n")).collect();
            path.parent().map_or(Ok(()), std::fs::create_dir_all).and_then(|()| std::fs::write(path, text))
        };
        match ok {
            Ok(()) => self.written = now,
            Err(e) => {
                tracing::warn!(target: "fieldpilot::link", "cannot record the changed parameters in {}: {e}", path.display())
            }
        }
    }
}

/// Period of the clean stop's receive slices (s).
const STOP_SLICE: Duration = Duration::from_millis(20);

/// The link's tlog, if one was asked for: frames with their UNIX time.
struct Tlog {
    w: Option<std::io::BufWriter<std::fs::File>>,
    flushed: Instant,
}

impl Tlog {
    fn open(path: Option<&std::path::Path>) -> std::io::Result<Self> {
        let w = path.map(|p| std::fs::File::create(p).map(std::io::BufWriter::new)).transpose()?;
        Ok(Self { w, flushed: Instant::now() })
    }

    /// Records one frame; a write error stops the log (said once), never the bridge.
    fn record(&mut self, bytes: &[u8]) {
        use std::io::Write as _;
        let Some(w) = self.w.as_mut() else { return };
        let t_us =
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_micros() as u64);
        let mut ok = crate::wire::tlog::write_record(w, t_us, bytes).is_ok();
        if ok && self.flushed.elapsed() >= Duration::from_secs(1) {
            self.flushed = Instant::now();
            ok = w.flush().is_ok();
        }
        if !ok {
            tracing::warn!(target: "fieldpilot::link", "tlog write failed: recording stopped");
            self.w = None;
        }
    }

    fn record_msg(&mut self, header: MavHeader, msg: &Msg) {
        if self.w.is_some() {
            self.record(&frame::encode_v2(header, msg));
        }
    }

    fn flush(&mut self) {
        use std::io::Write as _;
        if let Some(w) = self.w.as_mut() {
            let _ = w.flush();
        }
    }
}

/// Period of the bridge's [`Bridge::tick`] (s).
const TICK: Duration = Duration::from_millis(50);
/// First and longest wait before a closed or refused stream link is opened again.
const REOPEN_FIRST: Duration = Duration::from_millis(500);
const REOPEN_MAX: Duration = Duration::from_secs(8);

/// What a bridge's shell tells its caller.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShellEvent<'a> {
    /// The link is up: "local ADDR" for UDP, "connected" (or "connected again") for a stream.
    Link(&'a str),
    /// A line for the operator from the bridge ([`Bridge::take_notes`]): the settings it chose
    /// for the autopilot it found, and why.
    Note(&'a str),
}

/// Runs one bridge over `link` until `stop` is set, telling `on_event` when the link is up
/// and what the bridge has to say to its operator ([`ShellEvent`]).
///
/// A stream link (TCP, serial) that closes or cannot be opened is reopened with back-off
/// (0.5 s doubling to 8 s), each attempt reported as a warning; the bridge keeps ticking
/// meanwhile, so its heartbeat-loss rules apply as on a silent UDP link.
///
/// # Errors
/// Socket errors at bind time (UDP), a serial device that cannot be opened at start, or the
/// tlog cannot be created.
pub async fn run_bridge(
    bridge: Bridge,
    link: LinkOptions,
    stop: Arc<AtomicBool>,
    on_event: impl FnMut(ShellEvent<'_>),
) -> std::io::Result<BridgeSummary> {
    let mut bridge = bridge;
    let ids = (link.system_id, link.component_id);
    let tlog = Tlog::open(link.tlog.as_deref())?;
    let changed = ChangedParams::open(link.state_file.clone(), &mut bridge);
    match link.endpoint {
        Endpoint::Stream(url) => run_bridge_stream(bridge, &url, ids, tlog, changed, stop, on_event).await,
        Endpoint::In(a) => run_bridge_udp(bridge, a, None, ids, tlog, changed, stop, on_event).await,
        Endpoint::Out(a) => {
            let bind = SocketAddr::new(if a.ip().is_loopback() { a.ip() } else { [0, 0, 0, 0].into() }, 0);
            run_bridge_udp(bridge, bind, Some(a), ids, tlog, changed, stop, on_event).await
        }
    }
}

/// Over UDP: bound at `bind`, sending to `out_to` (udpout) or to whoever wrote last (udpin).
#[allow(clippy::too_many_arguments)]
async fn run_bridge_udp(
    mut bridge: Bridge,
    bind: SocketAddr,
    out_to: Option<SocketAddr>,
    (system_id, component_id): (u8, u8),
    mut tlog: Tlog,
    mut changed: ChangedParams,
    stop: Arc<AtomicBool>,
    mut on_event: impl FnMut(ShellEvent<'_>),
) -> std::io::Result<BridgeSummary> {
    let mut peer = out_to;
    let sock = UdpSocket::bind(bind).await?;
    // The reactor learns a new socket's write readiness only when polled: until then
    // `try_send_to` says WouldBlock, and the first tick's heartbeat and requests were
    // dropped, so an autopilot on udpout heard the bridge only at its next heartbeat, 1 s on.
    sock.writable().await?;
    on_event(ShellEvent::Link(&format!("local {}", sock.local_addr()?)));
    let start = Instant::now();
    let mut summary = BridgeSummary::default();
    let mut buf = vec![0u8; 65536];
    let mut frames: Vec<Frame> = Vec::new();
    let mut out: Vec<Msg> = Vec::new();
    let mut held = Held::default();
    let mut seq: u8 = 0;
    let mut next_tick = Instant::now();
    let send = |sock: &UdpSocket,
                peer: Option<SocketAddr>,
                out: &mut Vec<Msg>,
                held: &mut Held,
                tlog: &mut Tlog,
                seq: &mut u8,
                tx: &mut u64| {
        let Some(peer) = peer else {
            held.keep(out);
            return;
        };
        held.release_into(out);
        for msg in out.drain(..) {
            let h = MavHeader { system_id: u32::from(system_id), component_id, sequence: *seq };
            *seq = seq.wrapping_add(1);
            let bytes = frame::encode_v2(h, &msg);
            if sock.try_send_to(&bytes, peer).is_ok() {
                *tx += 1;
                tlog.record(&bytes);
            }
        }
    };
    while !stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        if now >= next_tick {
            bridge.tick(start.elapsed().as_secs_f64(), &mut out);
            for note in bridge.take_notes() {
                on_event(ShellEvent::Note(&note));
            }
            send(&sock, peer, &mut out, &mut held, &mut tlog, &mut seq, &mut summary.tx);
            changed.update(&bridge);
            next_tick = now + TICK;
        }
        let r = tokio::time::timeout_at(next_tick.into(), sock.recv_from(&mut buf)).await;
        let Ok(Ok((n, from))) = r else { continue };
        frames.clear();
        summary.rx.add(&frame::decode(&buf[..n], &mut frames));
        // udpin answers where the autopilot is heard (its system, component 1), not whoever
        // wrote last: a proximity sensor on the companion sends to the same port.
        let autopilot = bridge.target_system();
        if out_to.is_none()
            && (peer.is_none()
                || frames.iter().any(|f| f.header.system_id == u32::from(autopilot) && f.header.component_id == 1))
        {
            peer = Some(from);
        }
        let t = start.elapsed().as_secs_f64();
        for f in &frames {
            tlog.record_msg(f.header, &f.msg);
            bridge.handle(&f.msg, f.header.system_id as u8, f.header.component_id, t, &mut out);
        }
        send(&sock, peer, &mut out, &mut held, &mut tlog, &mut seq, &mut summary.tx);
    }
    // The clean stop, a handshake (issue #31): the profile's stop mode repeated until the
    // autopilot acknowledges it and shows it, the parameters set back, all bounded.
    out.clear();
    bridge.begin_stop(start.elapsed().as_secs_f64(), &mut out);
    loop {
        send(&sock, peer, &mut out, &mut held, &mut tlog, &mut seq, &mut summary.tx);
        if let Some(r) = bridge.stop_step(start.elapsed().as_secs_f64(), &mut out) {
            send(&sock, peer, &mut out, &mut held, &mut tlog, &mut seq, &mut summary.tx);
            summary.stop = Some(r);
            break;
        }
        if let Ok(Ok((n, _))) = tokio::time::timeout(STOP_SLICE, sock.recv_from(&mut buf)).await {
            frames.clear();
            summary.rx.add(&frame::decode(&buf[..n], &mut frames));
            let t = start.elapsed().as_secs_f64();
            for f in &frames {
                tlog.record_msg(f.header, &f.msg);
                bridge.handle(&f.msg, f.header.system_id as u8, f.header.component_id, t, &mut out);
            }
        }
    }
    changed.update(&bridge);
    tlog.flush();
    summary.bridge = bridge.stats();
    summary.state = Some(bridge.state());
    Ok(summary)
}

/// One opened stream: the connection and the reader task that owns its receiving side (so a
/// tick never cancels a half-read frame); the channel closes when the stream does.
struct Stream {
    conn: Arc<mavlink::AsyncConnection<Msg>>,
    rx: tokio::sync::mpsc::Receiver<(MavHeader, Msg)>,
    reader: tokio::task::JoinHandle<u64>,
}

async fn open_stream(url: &str) -> std::io::Result<Stream> {
    use mavlink::AsyncMavConnection as _;
    let mut conn = tokio::time::timeout(Duration::from_secs(5), mavlink::connect_async::<Msg>(url))
        .await
        .map_err(|_| std::io::Error::new(std::io::ErrorKind::TimedOut, "no answer in 5 s"))??;
    conn.set_protocol_version(mavlink::MavlinkVersion::V2);
    let conn = Arc::new(conn);
    let (tx, rx) = tokio::sync::mpsc::channel::<(MavHeader, Msg)>(1024);
    let reader = {
        let conn = conn.clone();
        // The reader runs until the stream closes or the shell aborts it, not until the stop
        // flag: the clean stop still reads the autopilot's answers (issue #31).
        tokio::spawn(async move {
            let mut rejected = 0u64;
            loop {
                match conn.recv().await {
                    Ok(m) => {
                        if tx.send(m).await.is_err() {
                            break;
                        }
                    }
                    // An I/O error is the stream closing (EOF, reset, device gone): the reader
                    // ends and the channel with it; a bad frame is counted and skipped.
                    Err(mavlink::error::MessageReadError::Io(_)) => break,
                    Err(_) => rejected += 1,
                }
            }
            rejected
        })
    };
    Ok(Stream { conn, rx, reader })
}

/// [`run_bridge`] over a rust-mavlink connection (TCP or serial), reopened when it closes.
async fn run_bridge_stream(
    mut bridge: Bridge,
    url: &str,
    (system_id, component_id): (u8, u8),
    mut tlog: Tlog,
    mut changed: ChangedParams,
    stop: Arc<AtomicBool>,
    mut on_event: impl FnMut(ShellEvent<'_>),
) -> std::io::Result<BridgeSummary> {
    let start = Instant::now();
    let mut summary = BridgeSummary::default();
    let mut out: Vec<Msg> = Vec::new();
    let mut held = Held::default();
    let mut seq: u8 = 0;
    let mut next_tick = Instant::now();
    let mut stream: Option<Stream> = None;
    let mut reopen_at = Instant::now();
    let mut backoff = REOPEN_FIRST;
    let mut failures = 0u32;
    while !stop.load(Ordering::Relaxed) {
        if stream.is_none() && Instant::now() >= reopen_at {
            match open_stream(url).await {
                Ok(s) => {
                    if failures > 0 || summary.reconnects > 0 {
                        tracing::info!(target: "fieldpilot::link", "{url}: link open again");
                    }
                    on_event(ShellEvent::Link(if summary.reconnects == 0 { "connected" } else { "connected again" }));
                    stream = Some(s);
                    failures = 0;
                    backoff = REOPEN_FIRST;
                }
                // A serial device that is not there at start is a mistake in the command
                // line, said at once; a TCP autopilot may still be starting (a SITL), and a
                // link that worked once is reopened whatever the error.
                Err(e) if url.starts_with("serial:") && summary.reconnects == 0 && failures == 0 => return Err(e),
                Err(e) => {
                    failures += 1;
                    tracing::warn!(target: "fieldpilot::link", "{url}: cannot open ({e}); trying again in {:.1} s", backoff.as_secs_f64());
                    reopen_at = Instant::now() + backoff;
                    backoff = (backoff * 2).min(REOPEN_MAX);
                }
            }
        }
        if Instant::now() >= next_tick {
            bridge.tick(start.elapsed().as_secs_f64(), &mut out);
            for note in bridge.take_notes() {
                on_event(ShellEvent::Note(&note));
            }
            changed.update(&bridge);
            next_tick = Instant::now() + TICK;
        } else if let Some(s) = stream.as_mut() {
            match tokio::time::timeout_at(next_tick.into(), s.rx.recv()).await {
                Ok(Some((h, msg))) => {
                    summary.rx.frames += 1;
                    tlog.record_msg(h, &msg);
                    bridge.handle(&msg, h.system_id as u8, h.component_id, start.elapsed().as_secs_f64(), &mut out);
                }
                Ok(None) => {
                    // The stream closed: never spin on it (issue #14), reopen it after a wait.
                    if let Some(s) = stream.take() {
                        summary.rx.parse_errors += s.reader.await.unwrap_or(0);
                    }
                    summary.reconnects += 1;
                    tracing::warn!(target: "fieldpilot::link", "{url}: link closed; reopening in {:.1} s", backoff.as_secs_f64());
                    reopen_at = Instant::now() + backoff;
                }
                Err(_) => {}
            }
        } else {
            tokio::time::sleep_until(next_tick.min(reopen_at).max(Instant::now()).into()).await;
        }
        send_stream(
            stream.as_ref(),
            &mut out,
            &mut held,
            &mut tlog,
            (system_id, component_id),
            &mut seq,
            &mut summary.tx,
        )
        .await;
    }
    // The clean stop, a handshake (issue #31): over TCP ArduCopter read a stop sent just
    // before the socket closed only when the next client connected.
    bridge.begin_stop(start.elapsed().as_secs_f64(), &mut out);
    loop {
        let ids = (system_id, component_id);
        send_stream(stream.as_ref(), &mut out, &mut held, &mut tlog, ids, &mut seq, &mut summary.tx).await;
        if let Some(r) = bridge.stop_step(start.elapsed().as_secs_f64(), &mut out) {
            send_stream(stream.as_ref(), &mut out, &mut held, &mut tlog, ids, &mut seq, &mut summary.tx).await;
            summary.stop = Some(r);
            break;
        }
        match stream.as_mut() {
            Some(s) => {
                match tokio::time::timeout(STOP_SLICE, s.rx.recv()).await {
                    Ok(Some((h, msg))) => {
                        summary.rx.frames += 1;
                        tlog.record_msg(h, &msg);
                        bridge.handle(&msg, h.system_id as u8, h.component_id, start.elapsed().as_secs_f64(), &mut out);
                    }
                    // The link closed under the stop: nothing more can be confirmed, and
                    // the report says what was.
                    Ok(None) => {
                        summary.stop = bridge.end_stop(start.elapsed().as_secs_f64());
                        break;
                    }
                    Err(_) => {}
                }
            }
            // No link: nothing can be sent or confirmed.
            None => {
                summary.stop = bridge.end_stop(start.elapsed().as_secs_f64());
                break;
            }
        }
    }
    changed.update(&bridge);
    if let Some(s) = stream {
        s.reader.abort();
        summary.rx.parse_errors += s.reader.await.unwrap_or(0);
    }
    tlog.flush();
    summary.bridge = bridge.stats();
    summary.state = Some(bridge.state());
    Ok(summary)
}

async fn send_stream(
    stream: Option<&Stream>,
    out: &mut Vec<Msg>,
    held: &mut Held,
    tlog: &mut Tlog,
    (system_id, component_id): (u8, u8),
    seq: &mut u8,
    tx: &mut u64,
) {
    use mavlink::AsyncMavConnection as _;
    let Some(s) = stream else {
        held.keep(out);
        return;
    };
    held.release_into(out);
    for msg in out.drain(..) {
        let h = MavHeader { system_id: u32::from(system_id), component_id, sequence: *seq };
        *seq = seq.wrapping_add(1);
        if s.conn.send(&h, &msg).await.is_ok() {
            *tx += 1;
            tlog.record_msg(h, &msg);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_parse_like_rust_mavlink_and_mavsdk() {
        assert_eq!(parse_endpoint("udpin://0.0.0.0:14540"), Ok(Endpoint::In("0.0.0.0:14540".parse().unwrap())));
        assert_eq!(parse_endpoint("udp://:14540"), Ok(Endpoint::In("0.0.0.0:14540".parse().unwrap())));
        assert_eq!(parse_endpoint("udpout://127.0.0.1:14580"), Ok(Endpoint::Out("127.0.0.1:14580".parse().unwrap())));
        assert_eq!(parse_endpoint("udpin:0.0.0.0:14540"), Ok(Endpoint::In("0.0.0.0:14540".parse().unwrap())));
        assert_eq!(
            parse_endpoint("serial:///dev/ttyACM0:921600"),
            Ok(Endpoint::Stream("serial:/dev/ttyACM0:921600".into()))
        );
        assert_eq!(parse_endpoint("tcpout:127.0.0.1:5760"), Ok(Endpoint::Stream("tcpout:127.0.0.1:5760".into())));
        assert!(parse_endpoint("serial:/dev/ttyACM0").is_err(), "no baud rate");
        assert!(parse_endpoint("tcpin://nowhere").is_err());
        assert!(parse_endpoint("udpin://nowhere").is_err());
        assert!(parse_endpoint("14540").is_err());
    }
}
