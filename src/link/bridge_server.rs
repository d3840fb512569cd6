//! The I/O shell of `fieldpilot bridge`: one UDP socket to the autopilot, wall-clock time
//! for staleness, the pure [`crate::bridge::Bridge`] for everything else.
//!
//! Autopilot addresses as rust-mavlink and MAVSDK spell them: `udpin://IP:PORT` (bind, answer
//! whoever writes — PX4 SITL's onboard link sends to 14540), `udpout://IP:PORT` (send to the
//! autopilot's port first), and `udp://:PORT` (= udpin, MAVSDK's deprecated form).

use crate::bridge::{Bridge, BridgeStats, State, StopReport};
use crate::wire::MavId;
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
    use tracing::Instrument as _;
    let mut bridge = bridge;
    let tlog = Tlog::open(link.tlog.as_deref())?;
    let changed = ChangedParams::open(link.state_file.clone(), &mut bridge);
    // One span per link session: every event of the shell and the bridge under it names the
    // vehicle and the link.
    let span = tracing::info_span!("link", system = bridge.target_system(), endpoint = ?link.endpoint);
    let session = Session::new(bridge, MavId::new(link.system_id, link.component_id), tlog, changed, on_event);
    match link.endpoint {
        Endpoint::Stream(url) => run_bridge_stream(session, &url, stop).instrument(span).await,
        Endpoint::In(a) => run_bridge_udp(session, a, None, stop).instrument(span).await,
        Endpoint::Out(a) => {
            let bind = SocketAddr::new(if a.ip().is_loopback() { a.ip() } else { [0, 0, 0, 0].into() }, 0);
            run_bridge_udp(session, bind, Some(a), stop).instrument(span).await
        }
    }
}

/// What a link session keeps whatever the transport: the bridge and its clock, what goes out
/// (sender ids, sequence, the texts held while the link is down, the tlog), the changed
/// parameters' file, and the report.
struct Session<E> {
    bridge: Bridge,
    start: Instant,
    ids: MavId,
    seq: u8,
    held: Held,
    tlog: Tlog,
    changed: ChangedParams,
    out: Vec<Msg>,
    summary: BridgeSummary,
    on_event: E,
}

impl<E: FnMut(ShellEvent<'_>)> Session<E> {
    fn new(bridge: Bridge, ids: MavId, tlog: Tlog, changed: ChangedParams, on_event: E) -> Self {
        Self {
            bridge,
            start: Instant::now(),
            ids,
            seq: 0,
            held: Held::default(),
            tlog,
            changed,
            out: Vec::new(),
            summary: BridgeSummary::default(),
            on_event,
        }
    }

    /// The bridge's time (s since the session started).
    fn now_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    /// The periodic tick, and what the bridge has to say to its operator.
    fn tick(&mut self) {
        let now = self.now_s();
        self.bridge.tick(now, &mut self.out);
        for note in self.bridge.take_notes() {
            (self.on_event)(ShellEvent::Note(&note));
        }
    }

    /// A received message, at `t_s`.
    fn handle(&mut self, h: MavHeader, msg: &Msg, t_s: f64) {
        self.tlog.record_msg(h, msg);
        self.bridge.handle(msg, h.system_id as u8, h.component_id, t_s, &mut self.out);
    }

    /// The header of the next message sent.
    fn next_header(&mut self) -> MavHeader {
        let h =
            MavHeader { system_id: u32::from(self.ids.system), component_id: self.ids.component, sequence: self.seq };
        self.seq = self.seq.wrapping_add(1);
        h
    }

    /// What is to go out, when nothing can be sent: the texts are held.
    fn hold_back(&mut self) {
        self.held.keep(&mut self.out);
    }

    /// What is to go out, the held texts first.
    fn take_out(&mut self) -> Vec<Msg> {
        self.held.release_into(&mut self.out);
        std::mem::take(&mut self.out)
    }

    /// The session's end: the changed parameters recorded, the tlog flushed, the report.
    fn finish(mut self) -> BridgeSummary {
        self.changed.update(&self.bridge);
        self.tlog.flush();
        self.summary.bridge = self.bridge.stats();
        self.summary.state = Some(self.bridge.state());
        self.summary
    }
}

/// The UDP side of a session: the socket and where the autopilot is.
struct Udp {
    sock: UdpSocket,
    /// udpout's address, or where the autopilot was heard (udpin).
    peer: Option<SocketAddr>,
    /// udpout: the peer never changes.
    fixed: bool,
    buf: Vec<u8>,
    frames: Vec<Frame>,
}

impl Udp {
    /// Sends what the session has to send (held while no peer is known).
    fn send<E: FnMut(ShellEvent<'_>)>(&self, s: &mut Session<E>) {
        let Some(peer) = self.peer else {
            s.hold_back();
            return;
        };
        for msg in s.take_out() {
            let bytes = frame::encode_v2(s.next_header(), &msg);
            if self.sock.try_send_to(&bytes, peer).is_ok() {
                s.summary.tx += 1;
                s.tlog.record(&bytes);
            }
        }
    }

    /// The `n` bytes received from `from` (None: do not learn the peer from them), decoded and
    /// handed to the bridge.
    fn receive<E: FnMut(ShellEvent<'_>)>(&mut self, n: usize, from: Option<SocketAddr>, s: &mut Session<E>) {
        self.frames.clear();
        s.summary.rx.add(&frame::decode(&self.buf[..n], &mut self.frames));
        // udpin answers where the autopilot is heard (its system, component 1), not whoever
        // wrote last: a proximity sensor on the companion sends to the same port.
        let autopilot = u32::from(s.bridge.target_system());
        if let Some(from) = from
            && !self.fixed
            && (self.peer.is_none()
                || self.frames.iter().any(|f| f.header.system_id == autopilot && f.header.component_id == 1))
        {
            self.peer = Some(from);
        }
        let t = s.now_s();
        for f in &self.frames {
            s.handle(f.header, &f.msg, t);
        }
    }
}

/// Over UDP: bound at `bind`, sending to `out_to` (udpout) or to whoever wrote last (udpin).
async fn run_bridge_udp<E: FnMut(ShellEvent<'_>)>(
    mut s: Session<E>,
    bind: SocketAddr,
    out_to: Option<SocketAddr>,
    stop: Arc<AtomicBool>,
) -> std::io::Result<BridgeSummary> {
    let sock = UdpSocket::bind(bind).await?;
    // The reactor learns a new socket's write readiness only when polled: until then
    // `try_send_to` says WouldBlock, and the first tick's heartbeat and requests were
    // dropped, so an autopilot on udpout heard the bridge only at its next heartbeat, 1 s on.
    sock.writable().await?;
    (s.on_event)(ShellEvent::Link(&format!("local {}", sock.local_addr()?)));
    let mut udp = Udp { sock, peer: out_to, fixed: out_to.is_some(), buf: vec![0u8; 65536], frames: Vec::new() };
    let mut next_tick = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        if now >= next_tick {
            s.tick();
            udp.send(&mut s);
            s.changed.update(&s.bridge);
            next_tick = now + TICK;
        }
        let r = tokio::time::timeout_at(next_tick.into(), udp.sock.recv_from(&mut udp.buf)).await;
        let Ok(Ok((n, from))) = r else { continue };
        udp.receive(n, Some(from), &mut s);
        udp.send(&mut s);
    }
    // The clean stop, a handshake (issue #31): the profile's stop mode repeated until the
    // autopilot acknowledges it and shows it, the parameters set back, all bounded.
    s.out.clear();
    let now = s.now_s();
    s.bridge.begin_stop(now, &mut s.out);
    loop {
        udp.send(&mut s);
        let now = s.now_s();
        if let Some(r) = s.bridge.stop_step(now, &mut s.out) {
            udp.send(&mut s);
            s.summary.stop = Some(r);
            break;
        }
        if let Ok(Ok((n, _))) = tokio::time::timeout(STOP_SLICE, udp.sock.recv_from(&mut udp.buf)).await {
            udp.receive(n, None, &mut s);
        }
    }
    Ok(s.finish())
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

/// The stream side of a session: the connection (when open) and its reopening with back-off.
struct StreamLink<'a> {
    url: &'a str,
    stream: Option<Stream>,
    reopen_at: Instant,
    backoff: Duration,
    failures: u32,
}

impl StreamLink<'_> {
    /// Opens the stream when it is closed and its time has come. A serial device that is not
    /// there at start is a mistake in the command line, said at once; a TCP autopilot may
    /// still be starting (a SITL), and a link that worked once is reopened whatever the error.
    async fn open_when_due<E: FnMut(ShellEvent<'_>)>(&mut self, s: &mut Session<E>) -> std::io::Result<()> {
        if self.stream.is_some() || Instant::now() < self.reopen_at {
            return Ok(());
        }
        let url = self.url;
        match open_stream(url).await {
            Ok(st) => {
                if self.failures > 0 || s.summary.reconnects > 0 {
                    tracing::info!(target: "fieldpilot::link", "{url}: link open again");
                }
                (s.on_event)(ShellEvent::Link(if s.summary.reconnects == 0 { "connected" } else { "connected again" }));
                self.stream = Some(st);
                self.failures = 0;
                self.backoff = REOPEN_FIRST;
            }
            Err(e) if url.starts_with("serial:") && s.summary.reconnects == 0 && self.failures == 0 => return Err(e),
            Err(e) => {
                self.failures += 1;
                tracing::warn!(target: "fieldpilot::link", "{url}: cannot open ({e}); trying again in {:.1} s", self.backoff.as_secs_f64());
                self.reopen_at = Instant::now() + self.backoff;
                self.backoff = (self.backoff * 2).min(REOPEN_MAX);
            }
        }
        Ok(())
    }

    /// The stream closed: never spin on it (issue #14), reopen it after a wait.
    async fn closed<E>(&mut self, s: &mut Session<E>) {
        if let Some(st) = self.stream.take() {
            s.summary.rx.parse_errors += st.reader.await.unwrap_or(0);
        }
        s.summary.reconnects += 1;
        tracing::warn!(target: "fieldpilot::link", "{}: link closed; reopening in {:.1} s", self.url, self.backoff.as_secs_f64());
        self.reopen_at = Instant::now() + self.backoff;
    }

    /// Sends what the session has to send (held while the stream is closed).
    async fn send<E: FnMut(ShellEvent<'_>)>(&self, s: &mut Session<E>) {
        use mavlink::AsyncMavConnection as _;
        let Some(st) = &self.stream else {
            s.hold_back();
            return;
        };
        for msg in s.take_out() {
            let h = s.next_header();
            if st.conn.send(&h, &msg).await.is_ok() {
                s.summary.tx += 1;
                s.tlog.record_msg(h, &msg);
            }
        }
    }

    /// The reader's count of rejected frames, once it is stopped.
    async fn close(self) -> u64 {
        match self.stream {
            Some(st) => {
                st.reader.abort();
                st.reader.await.unwrap_or(0)
            }
            None => 0,
        }
    }
}

/// What came on a stream by `until`: a message, `Some(None)` when it closed, `None` for
/// nothing.
async fn listen(stream: &mut Stream, until: Instant) -> Option<Option<(MavHeader, Msg)>> {
    tokio::time::timeout_at(until.into(), stream.rx.recv()).await.ok()
}

/// [`run_bridge`] over a rust-mavlink connection (TCP or serial), reopened when it closes.
async fn run_bridge_stream<E: FnMut(ShellEvent<'_>)>(
    mut s: Session<E>,
    url: &str,
    stop: Arc<AtomicBool>,
) -> std::io::Result<BridgeSummary> {
    let mut link = StreamLink { url, stream: None, reopen_at: Instant::now(), backoff: REOPEN_FIRST, failures: 0 };
    let mut next_tick = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        link.open_when_due(&mut s).await?;
        if Instant::now() >= next_tick {
            s.tick();
            s.changed.update(&s.bridge);
            next_tick = Instant::now() + TICK;
        } else if let Some(st) = link.stream.as_mut() {
            match listen(st, next_tick).await {
                Some(Some((h, msg))) => {
                    s.summary.rx.frames += 1;
                    let now = s.now_s();
                    s.handle(h, &msg, now);
                }
                Some(None) => link.closed(&mut s).await,
                None => {}
            }
        } else {
            tokio::time::sleep_until(next_tick.min(link.reopen_at).max(Instant::now()).into()).await;
        }
        link.send(&mut s).await;
    }
    // The clean stop, a handshake (issue #31): over TCP ArduCopter read a stop sent just
    // before the socket closed only when the next client connected.
    let now = s.now_s();
    s.bridge.begin_stop(now, &mut s.out);
    loop {
        link.send(&mut s).await;
        let now = s.now_s();
        if let Some(r) = s.bridge.stop_step(now, &mut s.out) {
            link.send(&mut s).await;
            s.summary.stop = Some(r);
            break;
        }
        // No link, or it closed under the stop: nothing more can be sent or confirmed, and
        // the report says what was.
        let Some(st) = link.stream.as_mut() else {
            s.summary.stop = s.bridge.end_stop(s.now_s());
            break;
        };
        match listen(st, Instant::now() + STOP_SLICE).await {
            Some(Some((h, msg))) => {
                s.summary.rx.frames += 1;
                let now = s.now_s();
                s.handle(h, &msg, now);
            }
            Some(None) => {
                s.summary.stop = s.bridge.end_stop(s.now_s());
                break;
            }
            None => {}
        }
    }
    s.changed.update(&s.bridge);
    s.summary.rx.parse_errors += link.close().await;
    Ok(s.finish())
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
