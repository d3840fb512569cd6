//! The I/O shell of `fieldpilot bridge`: one UDP socket to the autopilot, wall-clock time
//! for staleness, the pure [`crate::bridge::Bridge`] for everything else.
//!
//! Autopilot addresses as rust-mavlink and MAVSDK spell them: `udpin://IP:PORT` (bind, answer
//! whoever writes — PX4 SITL's onboard link sends to 14540), `udpout://IP:PORT` (send to the
//! autopilot's port first), and `udp://:PORT` (= udpin, MAVSDK's deprecated form).

use crate::bridge::{Bridge, BridgeStats, State};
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
#[derive(Debug, Clone, Copy, Default)]
pub struct BridgeSummary {
    /// Frames received / rejected.
    pub rx: RxStats,
    /// Frames sent.
    pub tx: u64,
    /// The bridge's counters.
    pub bridge: BridgeStats,
    /// Final state.
    pub state: Option<State>,
}

/// Runs one bridge until `stop` is set. `on_ready` gets the local address.
///
/// # Errors
/// Socket errors at bind time.
pub async fn run_bridge(
    mut bridge: Bridge,
    endpoint: Endpoint,
    system_id: u8,
    component_id: u8,
    stop: Arc<AtomicBool>,
    on_ready: impl FnOnce(SocketAddr),
) -> std::io::Result<BridgeSummary> {
    let (bind, mut peer) = match &endpoint {
        Endpoint::In(a) => (*a, None),
        Endpoint::Out(a) => {
            (SocketAddr::new(if a.ip().is_loopback() { a.ip() } else { [0, 0, 0, 0].into() }, 0), Some(*a))
        }
        Endpoint::Stream(url) => return run_bridge_stream(bridge, url, system_id, component_id, stop).await,
    };
    let sock = UdpSocket::bind(bind).await?;
    on_ready(sock.local_addr()?);
    let start = Instant::now();
    let mut summary = BridgeSummary::default();
    let mut buf = vec![0u8; 65536];
    let mut frames: Vec<Frame> = Vec::new();
    let mut out: Vec<Msg> = Vec::new();
    let mut seq: u8 = 0;
    let mut next_tick = Instant::now();
    let send = |sock: &UdpSocket, peer: Option<SocketAddr>, out: &mut Vec<Msg>, seq: &mut u8, tx: &mut u64| {
        let Some(peer) = peer else {
            out.clear();
            return;
        };
        for msg in out.drain(..) {
            let h = MavHeader { system_id: u32::from(system_id), component_id, sequence: *seq };
            *seq = seq.wrapping_add(1);
            if sock.try_send_to(&frame::encode_v2(h, &msg), peer).is_ok() {
                *tx += 1;
            }
        }
    };
    while !stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        if now >= next_tick {
            bridge.tick(start.elapsed().as_secs_f64(), &mut out);
            send(&sock, peer, &mut out, &mut seq, &mut summary.tx);
            next_tick = now + Duration::from_millis(50);
        }
        let r = tokio::time::timeout_at(next_tick.into(), sock.recv_from(&mut buf)).await;
        let Ok(Ok((n, from))) = r else { continue };
        if peer.is_none() || matches!(endpoint, Endpoint::In(_)) {
            peer = Some(from);
        }
        frames.clear();
        summary.rx.add(&frame::decode(&buf[..n], &mut frames));
        let t = start.elapsed().as_secs_f64();
        for f in &frames {
            bridge.handle(&f.msg, f.header.system_id as u8, f.header.component_id, t, &mut out);
        }
        send(&sock, peer, &mut out, &mut seq, &mut summary.tx);
    }
    // A clean stop while commanding: leave the vehicle in Hold rather than let the last
    // setpoint run until the autopilot's own timeout.
    out.clear();
    bridge.release(&mut out);
    send(&sock, peer, &mut out, &mut seq, &mut summary.tx);
    summary.bridge = bridge.stats();
    summary.state = Some(bridge.state());
    Ok(summary)
}

/// [`run_bridge`] over a rust-mavlink connection (TCP or serial). A reader task owns the
/// receiving side, so a tick never cancels a half-read frame.
async fn run_bridge_stream(
    mut bridge: Bridge,
    url: &str,
    system_id: u8,
    component_id: u8,
    stop: Arc<AtomicBool>,
) -> std::io::Result<BridgeSummary> {
    use mavlink::AsyncMavConnection;
    let mut conn = mavlink::connect_async::<Msg>(url).await?;
    conn.set_protocol_version(mavlink::MavlinkVersion::V2);
    let conn = Arc::new(conn);
    let (tx, mut rx) = tokio::sync::mpsc::channel::<(MavHeader, Msg)>(1024);
    let reader = {
        let conn = conn.clone();
        let stop = stop.clone();
        tokio::spawn(async move {
            let mut rejected = 0u64;
            while !stop.load(Ordering::Relaxed) {
                match conn.recv().await {
                    Ok(m) => {
                        if tx.send(m).await.is_err() {
                            break;
                        }
                    }
                    // Bad frames are counted and skipped; a closed stream ends the reader.
                    Err(mavlink::error::MessageReadError::Io(e)) if e.kind() == std::io::ErrorKind::UnexpectedEof => {
                        break;
                    }
                    Err(_) => rejected += 1,
                }
            }
            rejected
        })
    };
    let start = Instant::now();
    let mut summary = BridgeSummary::default();
    let mut out: Vec<Msg> = Vec::new();
    let mut seq: u8 = 0;
    let mut next_tick = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        if Instant::now() >= next_tick {
            bridge.tick(start.elapsed().as_secs_f64(), &mut out);
            next_tick = Instant::now() + Duration::from_millis(50);
        } else if let Ok(Some((h, msg))) = tokio::time::timeout_at(next_tick.into(), rx.recv()).await {
            summary.rx.frames += 1;
            bridge.handle(&msg, h.system_id as u8, h.component_id, start.elapsed().as_secs_f64(), &mut out);
        }
        for msg in out.drain(..) {
            let h = MavHeader { system_id: u32::from(system_id), component_id, sequence: seq };
            seq = seq.wrapping_add(1);
            if conn.send(&h, &msg).await.is_ok() {
                summary.tx += 1;
            }
        }
    }
    bridge.release(&mut out);
    for msg in out.drain(..) {
        let h = MavHeader { system_id: u32::from(system_id), component_id, sequence: seq };
        seq = seq.wrapping_add(1);
        let _ = conn.send(&h, &msg).await;
    }
    reader.abort();
    summary.bridge = bridge.stats();
    summary.state = Some(bridge.state());
    Ok(summary)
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
