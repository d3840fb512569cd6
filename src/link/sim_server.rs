//! The I/O shell of `fieldpilot sim`: one UDP socket per link, pacing (real time with a
//! speed factor, or lockstep), tlog recording. Everything it does to the vehicles goes
//! through [`crate::sitl::Sitl`]; this file only moves bytes and keeps time.
//!
//! Sockets: vehicle i's onboard link binds `onboard_port + i` and sends to
//! `onboard_remote + i` until someone writes to it, then answers the last sender (PX4's
//! behaviour). The GCS link binds `gcs_port + i` and sends to `gcs_remote` (14550 for every
//! vehicle, as PX4 SITL). A base port of 0 binds ephemeral ports (tests); the bound
//! addresses are reported ([`BoundLink`]) before the first tick. When to tick is
//! [`crate::sitl::pacing`]'s decision; this file only moves bytes and reads the clock.

use crate::sitl::pacing::{Next, PaceConfig, Pacer};
use crate::sitl::{Outgoing, Sitl};
use crate::wire::Msg;
use crate::wire::dialect::std_msgs as m;
use crate::wire::frame::{self, Frame, RxStats};
use std::io::Write as _;
use std::net::{IpAddr, SocketAddr};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::net::UdpSocket;
use tokio::sync::mpsc;

/// Where and how the simulator talks.
#[derive(Debug, Clone)]
pub struct ServerConfig {
    /// Address to bind (loopback unless told otherwise).
    pub bind_ip: IpAddr,
    /// Address of the default partners (before anyone writes).
    pub remote_ip: IpAddr,
    /// Onboard link local port of vehicle 0 (PX4: 14580); 0 = ephemeral.
    pub onboard_port: u16,
    /// Onboard link default remote port of vehicle 0 (PX4: 14540).
    pub onboard_remote: u16,
    /// GCS link local port of vehicle 0 (PX4: 18570); 0 = ephemeral.
    pub gcs_port: u16,
    /// GCS link default remote port, shared by every vehicle (PX4: 14550).
    pub gcs_remote: u16,
    /// Lockstep: wait for offboard setpoints stamped with the current time before a tick.
    pub lockstep: bool,
    /// Simulated seconds per wall second; 0 = as fast as possible (lockstep only).
    pub speed: f64,
    /// Lockstep: longest wait for setpoints before ticking anyway.
    pub lockstep_timeout: Duration,
    /// Lockstep: while a setpoint is owed, re-send the tick's state this often (a datagram
    /// lost either way then costs this much wall time, not the timeout).
    /// `None`: never.
    pub lockstep_resend: Option<Duration>,
    /// Stop after this much simulated time (s).
    pub duration_s: Option<f64>,
    /// Record the GCS links here — what a ground station on 14550 sends and receives, as
    /// QGroundControl's and MAVProxy's own tlogs hold it (8-byte big-endian µs + frame).
    pub tlog: Option<std::path::PathBuf>,
    /// Record the onboard links here (what a companion computer sends and receives).
    pub tlog_onboard: Option<std::path::PathBuf>,
    /// Hold simulated time at 0 until every vehicle is in OFFBOARD (its companion computer
    /// has taken over), re-publishing the initial state every 50 ms of wall time, for at most
    /// this long. `fieldpilot fly` uses it so every run starts from the same state.
    pub wait_for_takeover: Option<Duration>,
    /// MAVLink 2 signing key for the GCS links: their frames are signed, and frames without
    /// a valid signature from the ground are dropped (counted in `rx.bad_signatures` /
    /// `rx.unsigned`), HEARTBEAT and RADIO_STATUS excepted (PX4's list). The onboard links
    /// stay unsigned (the companion computer's own wire). A SETUP_SIGNING received on a link
    /// (MAVProxy's `signing setup`, QGC's signing) sets that link's key, or clears it with an
    /// all-zero key sent signed — as PX4's `mavlink_sign_control.cpp` does, except that PX4
    /// keeps one key for all of a vehicle's links.
    pub gcs_signing_key: Option<[u8; 32]>,
}

impl Default for ServerConfig {
    fn default() -> Self {
        let lo = IpAddr::from([127, 0, 0, 1]);
        Self {
            bind_ip: lo,
            remote_ip: lo,
            onboard_port: 14580,
            onboard_remote: 14540,
            gcs_port: 18570,
            gcs_remote: 14550,
            lockstep: false,
            speed: 1.0,
            lockstep_timeout: Duration::from_millis(500),
            lockstep_resend: Some(Duration::from_millis(20)),
            duration_s: None,
            tlog: None,
            tlog_onboard: None,
            wait_for_takeover: None,
            gcs_signing_key: None,
        }
    }
}

/// Which of a vehicle's two links.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkKind {
    /// The onboard (API / offboard) link: PX4's 14580+i → 14540+i.
    Onboard,
    /// The ground-station link: PX4's 18570+i → 14550.
    Gcs,
}

/// A bound link, as reported when the simulator is ready.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BoundLink {
    /// The vehicle's MAVLink system id (1 + its index).
    pub system_id: u8,
    /// Onboard or GCS.
    pub kind: LinkKind,
    /// The local address it is bound to.
    pub local: SocketAddr,
    /// Where it sends until someone writes to it.
    pub remote: SocketAddr,
}

impl std::fmt::Display for BoundLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let kind = match self.kind {
            LinkKind::Onboard => "onboard",
            LinkKind::Gcs => "gcs",
        };
        write!(f, "vehicle {} {kind} {} -> {}", self.system_id, self.local, self.remote)
    }
}

/// What a run did.
#[derive(Debug, Clone, Default)]
pub struct RunSummary {
    /// Simulated time (s).
    pub sim_s: f64,
    /// Wall time (s).
    pub wall_s: f64,
    /// Frames received / rejected by the codec.
    pub rx: RxStats,
    /// Frames sent.
    pub tx_frames: u64,
    /// Datagrams sent (several frames each, up to [`MAX_DATAGRAM`] bytes).
    pub tx_datagrams: u64,
    /// Sends that failed (socket buffer full, unreachable).
    pub tx_errors: u64,
    /// Lockstep ticks taken after the timeout instead of on a setpoint.
    pub lockstep_timeouts: u64,
    /// The simulator's own counters.
    pub sitl: crate::sitl::SitlStats,
}

/// The two tlogs (GCS links, onboard links), each optional.
struct Tlogs([Option<std::io::BufWriter<std::fs::File>>; 2]);

impl Tlogs {
    fn open(gcs: Option<&std::path::Path>, onboard: Option<&std::path::Path>) -> std::io::Result<Self> {
        let f = |p: Option<&std::path::Path>| -> std::io::Result<_> {
            p.map(|p| std::fs::File::create(p).map(std::io::BufWriter::new)).transpose()
        };
        Ok(Self([f(onboard)?, f(gcs)?]))
    }

    /// Records `bytes` (one frame) of link `k` (even: onboard, odd: GCS).
    fn write(&mut self, k: usize, t_us: u64, bytes: &[u8]) -> std::io::Result<()> {
        match self.0[k % 2].as_mut() {
            Some(w) => crate::wire::tlog::write_record(w, t_us, bytes),
            None => Ok(()),
        }
    }

    fn flush(&mut self) -> std::io::Result<()> {
        for w in self.0.iter_mut().flatten() {
            w.flush()?;
        }
        Ok(())
    }
}

struct Link {
    socket: Arc<UdpSocket>,
    peer: SocketAddr,
    seq: u8,
    signing: Option<frame::Signing>,
    /// Frames of the current burst not yet sent (see [`MAX_DATAGRAM`]).
    pending: Vec<u8>,
    /// Frames in `pending`.
    pending_frames: u64,
}

/// The most bytes of whole MAVLink frames the simulator puts in one UDP datagram: the
/// frames one tick (or one answer) produces for a link go out together instead of one
/// datagram each (issue #16: 44 datagrams per 50 Hz tick before). 1200 bytes stays below
/// any Ethernet or loopback path's MTU with room for IP/UDP headers, so nothing is
/// fragmented; a frame is never split. pymavlink, MAVSDK and MAVProxy, which the test
/// command runs against the sim, take every frame of such a datagram.
pub const MAX_DATAGRAM: usize = 1200;

impl Link {
    /// This link's next sequence number.
    fn next_seq(&mut self) -> u8 {
        let s = self.seq;
        self.seq = self.seq.wrapping_add(1);
        s
    }
}

/// Binds every link; returns them with their local addresses.
async fn bind(n: usize, cfg: &ServerConfig) -> std::io::Result<Vec<Link>> {
    let mut links = Vec::with_capacity(2 * n);
    for i in 0..n {
        let k = i as u16;
        let onboard_local = if cfg.onboard_port == 0 { 0 } else { cfg.onboard_port + k };
        let gcs_local = if cfg.gcs_port == 0 { 0 } else { cfg.gcs_port + k };
        for (gcs, local, remote) in
            [(false, onboard_local, cfg.onboard_remote.saturating_add(k)), (true, gcs_local, cfg.gcs_remote)]
        {
            let socket = UdpSocket::bind(SocketAddr::new(cfg.bind_ip, local)).await?;
            // Write readiness known before the first `try_send_to` (as in the bridge's
            // `run_bridge_udp`): the first telemetry is not dropped as WouldBlock.
            socket.writable().await?;
            let signing = cfg.gcs_signing_key.filter(|_| gcs).map(|key| frame::Signing::new(key, i as u8));
            links.push(Link {
                socket: Arc::new(socket),
                peer: SocketAddr::new(cfg.remote_ip, remote),
                seq: 0,
                signing,
                pending: Vec::with_capacity(MAX_DATAGRAM),
                pending_frames: 0,
            });
        }
    }
    Ok(links)
}

/// Runs the simulator until `duration_s` of simulated time, or until `stop` is set (checked
/// at least every lockstep timeout). `ready` is called once with every bound link (link
/// `2i` onboard and `2i + 1` GCS of vehicle i) before the first tick.
///
/// # Errors
/// Socket errors at bind time, or tlog write errors.
pub async fn run(
    sitl: Sitl,
    cfg: ServerConfig,
    ready: impl FnOnce(&[BoundLink]),
    stop: Arc<std::sync::atomic::AtomicBool>,
) -> std::io::Result<RunSummary> {
    let links = bind(sitl.vehicle_count(), &cfg).await?;
    ready(&bound_links(&links)?);
    let tlog = Tlogs::open(cfg.tlog.as_deref(), cfg.tlog_onboard.as_deref())?;
    let (mut rx, readers) = spawn_readers(&links);
    let mut s = Server { sitl, links, summary: RunSummary::default(), tlog, out: Vec::new(), frames: Vec::new() };
    let start = Instant::now();
    match cfg.wait_for_takeover {
        Some(limit) => s.wait_for_takeover(limit, &mut rx, &stop).await?,
        None => {
            // First telemetry (heartbeats) before the first tick.
            s.sitl.step(&mut s.out);
            s.send()?;
        }
    }
    s.paced(&cfg, start, &mut rx, &stop).await?;
    for r in readers {
        r.abort();
    }
    s.tlog.flush()?;
    s.summary.sim_s = s.sitl.time_s();
    s.summary.wall_s = start.elapsed().as_secs_f64();
    s.summary.sitl = s.sitl.stats();
    Ok(s.summary)
}

/// What each bound socket is: vehicle k's onboard link at 2k, its GCS link at 2k + 1.
fn bound_links(links: &[Link]) -> std::io::Result<Vec<BoundLink>> {
    links
        .iter()
        .enumerate()
        .map(|(k, l)| {
            Ok(BoundLink {
                system_id: (k / 2 + 1) as u8,
                kind: if k % 2 == 0 { LinkKind::Onboard } else { LinkKind::Gcs },
                local: l.socket.local_addr()?,
                remote: l.peer,
            })
        })
        .collect()
}

/// A datagram on link k, from an address.
type Datagram = (usize, Vec<u8>, SocketAddr);

/// One reader task per socket, all into one channel (the tick never waits on a socket).
fn spawn_readers(links: &[Link]) -> (mpsc::Receiver<Datagram>, Vec<tokio::task::JoinHandle<()>>) {
    let (tx, rx) = mpsc::channel::<Datagram>(4096);
    let mut readers = Vec::new();
    for (k, l) in links.iter().enumerate() {
        let (sock, tx) = (l.socket.clone(), tx.clone());
        readers.push(tokio::spawn(async move {
            let mut buf = vec![0u8; 65536];
            while let Ok((len, from)) = sock.recv_from(&mut buf).await {
                if tx.send((k, buf[..len].to_vec(), from)).await.is_err() {
                    break;
                }
            }
        }));
    }
    (rx, readers)
}

/// The simulator and its links while it runs.
struct Server {
    sitl: Sitl,
    links: Vec<Link>,
    summary: RunSummary,
    tlog: Tlogs,
    out: Vec<Outgoing>,
    frames: Vec<Frame>,
}

impl Server {
    /// Sends what the simulator made.
    fn send(&mut self) -> std::io::Result<()> {
        let t = self.sitl.unix_time_us();
        send_all(&mut self.links, &mut self.out, &mut self.summary, &mut self.tlog, t)
    }

    /// Before the clock starts (`fly`): the state published until every vehicle's companion
    /// has taken it over, the stop is set, or `limit` passes.
    async fn wait_for_takeover(
        &mut self,
        limit: Duration,
        rx: &mut mpsc::Receiver<Datagram>,
        stop: &std::sync::atomic::AtomicBool,
    ) -> std::io::Result<()> {
        let until = Instant::now() + limit;
        while Instant::now() < until && !self.sitl.all_offboard() && !stop.load(std::sync::atomic::Ordering::Relaxed) {
            self.sitl.publish_state(&mut self.out);
            self.send()?;
            let t = Instant::now() + Duration::from_millis(50);
            while let Ok(Some((k, bytes, from))) = tokio::time::timeout_at(t.into(), rx.recv()).await {
                self.receive(k, &bytes, from)?;
                if self.sitl.all_offboard() {
                    break;
                }
            }
        }
        Ok(())
    }

    /// The run: ticks as the [`Pacer`] says (real time, faster, or lockstep), until the
    /// duration or the stop.
    async fn paced(
        &mut self,
        cfg: &ServerConfig,
        start: Instant,
        rx: &mut mpsc::Receiver<Datagram>,
        stop: &std::sync::atomic::AtomicBool,
    ) -> std::io::Result<()> {
        let since = |t: Instant| t.duration_since(start).as_secs_f64();
        let at = |s: f64| start + Duration::from_secs_f64(s.max(0.0));
        let pace = PaceConfig {
            speed: cfg.speed,
            lockstep: cfg.lockstep,
            timeout_s: cfg.lockstep_timeout.as_secs_f64(),
            resend_s: cfg.lockstep_resend.map(|d| d.as_secs_f64()),
        };
        let mut pacer = Pacer::new(pace, since(Instant::now()));
        loop {
            if cfg.duration_s.is_some_and(|d| self.sitl.time_s() >= d)
                || stop.load(std::sync::atomic::Ordering::Relaxed)
            {
                return Ok(());
            }
            let now = since(Instant::now());
            match pacer.next(now, self.sitl.time_s(), self.sitl.waiting_for_setpoints()) {
                Next::Resend => {
                    self.sitl.resend_lockstep_state(&mut self.out);
                    self.send()?;
                    pacer.resent(now);
                }
                Next::Tick { timed_out } => {
                    if timed_out {
                        self.summary.lockstep_timeouts += 1;
                        self.sitl.lockstep_timed_out(&mut self.out);
                    }
                    self.sitl.step(&mut self.out);
                    self.send()?;
                    pacer.ticked(since(Instant::now()));
                    while let Ok((k, bytes, from)) = rx.try_recv() {
                        self.receive(k, &bytes, from)?;
                    }
                    if cfg.speed <= 0.0 {
                        // Flat out: let the receive tasks run between ticks.
                        tokio::task::yield_now().await;
                    }
                }
                Next::Wait { until_s } => {
                    let got = match until_s {
                        Some(t) => tokio::select! {
                            m = rx.recv() => m,
                            () = tokio::time::sleep_until(at(t).into()) => None,
                        },
                        None => rx.recv().await,
                    };
                    if let Some((k, bytes, from)) = got {
                        self.receive(k, &bytes, from)?;
                    }
                }
            }
        }
    }

    /// A datagram on link `k`: decoded (signature checked on a signed link), the peer
    /// learned, commands the dialect cannot name answered UNSUPPORTED, every frame logged and
    /// handled, the answers sent.
    fn receive(&mut self, k: usize, bytes: &[u8], from: SocketAddr) -> std::io::Result<()> {
        let Self { sitl, links, summary, tlog, out, frames } = self;
        frames.clear();
        let mut unknown = Vec::new();
        let st = frame::decode_link(bytes, frames, &mut unknown, links[k].signing.as_ref());
        summary.rx.add(&st);
        // Answer whoever writes to the link (on a signed link, only someone with the key: the
        // unsigned HEARTBEAT and RADIO_STATUS it still takes do not move it).
        if if links[k].signing.is_none() { st.frames > 0 } else { frames.iter().any(|f| f.signed) } {
            links[k].peer = from;
        }
        let t = sitl.unix_time_us();
        // A command id the dialect cannot name, for this vehicle's autopilot: UNSUPPORTED (the
        // ACK is built from the raw id, which `Msg` cannot carry).
        for uc in &unknown {
            if sitl.unknown_command(k, uc) {
                let l = &mut links[k];
                let header =
                    mavlink::MavHeader { system_id: (k / 2 + 1) as u32, component_id: 1, sequence: l.next_seq() };
                let unsupported = m::MavResult::MAV_RESULT_UNSUPPORTED as u8;
                let bytes = frame::encode_unknown_command_ack(header, uc, unsupported, l.signing.as_ref());
                transmit(l, k, &bytes, summary, tlog, t)?;
            }
        }
        for f in frames.iter() {
            if let Msg::Std(m::MavMessage::SETUP_SIGNING(s)) = &f.msg {
                // Never logged (it carries the key) and never forwarded.
                setup_signing(&mut links[k], k, s, f.signed);
                continue;
            }
            tlog.write(k, t, &frame::encode_v2(f.header, &f.msg))?;
            sitl.handle(k, f, out);
        }
        send_all(links, out, summary, tlog, t)
    }
}

fn send_all(
    links: &mut [Link],
    out: &mut Vec<Outgoing>,
    summary: &mut RunSummary,
    tlog: &mut Tlogs,
    t_us: u64,
) -> std::io::Result<()> {
    let mut bytes = Vec::with_capacity(280);
    for o in out.drain(..) {
        let Some(l) = links.get_mut(o.link) else { continue };
        let seq = o.sequence.unwrap_or_else(|| l.next_seq());
        let header =
            mavlink::MavHeader { system_id: u32::from(o.system_id), component_id: o.component_id, sequence: seq };
        bytes.clear();
        match &l.signing {
            Some(sg) => bytes.extend_from_slice(&sg.encode(header, &o.msg)),
            None => frame::encode_v2_into(header, &o.msg, &mut bytes),
        }
        if l.pending.len() + bytes.len() > MAX_DATAGRAM {
            flush(l, summary);
        }
        l.pending.extend_from_slice(&bytes);
        l.pending_frames += 1;
        tlog.write(o.link, t_us, &bytes)?;
    }
    for l in links.iter_mut() {
        flush(l, summary);
    }
    Ok(())
}

/// Sends the frames waiting on `l` as one datagram (counted).
fn flush(l: &mut Link, summary: &mut RunSummary) {
    if l.pending.is_empty() {
        return;
    }
    match l.socket.try_send_to(&l.pending, l.peer) {
        Ok(_) => {
            summary.tx_frames += l.pending_frames;
            summary.tx_datagrams += 1;
        }
        Err(_) => summary.tx_errors += 1,
    }
    l.pending.clear();
    l.pending_frames = 0;
}

/// Sends one encoded frame on `l` (link `k`; counted) and records it in that link's tlog.
fn transmit(
    l: &mut Link,
    k: usize,
    bytes: &[u8],
    summary: &mut RunSummary,
    tlog: &mut Tlogs,
    t_us: u64,
) -> std::io::Result<()> {
    flush(l, summary);
    l.pending.extend_from_slice(bytes);
    l.pending_frames = 1;
    flush(l, summary);
    tlog.write(k, t_us, bytes)
}

/// SETUP_SIGNING for this link's vehicle: a key signs the link from now on; the all-zero key
/// with timestamp 0 turns signing off, and must itself be signed while signing is on.
fn setup_signing(l: &mut Link, k: usize, s: &m::SETUP_SIGNING_DATA, signed: bool) {
    if usize::from(s.target_system) != k / 2 + 1 {
        return;
    }
    let blank = s.initial_timestamp == 0 && s.secret_key.iter().all(|b| *b == 0);
    if blank {
        if l.signing.is_none() || signed {
            l.signing = None;
            tracing::info!(target: "fieldpilot::sim", system = k / 2 + 1, link = k, "signing off");
        }
        return;
    }
    l.signing = Some(frame::Signing::new(s.secret_key, (k / 2) as u8));
    tracing::info!(target: "fieldpilot::sim", system = k / 2 + 1, link = k, "signing on (SETUP_SIGNING)");
}
