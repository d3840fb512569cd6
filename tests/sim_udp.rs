//! `fieldpilot sim` end to end over real UDP on loopback (ephemeral ports, every wait
//! bounded): an offboard client flies attitude setpoints in lockstep, and the trajectory is
//! bitwise the same over UDP twice and in-process without sockets.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use fieldpilot::estimate::{EstimateParams, EstimatePreset};
use fieldpilot::link::sim_server::{ServerConfig, run};
use fieldpilot::sim::Realism;
use fieldpilot::sitl::{Sitl, SitlConfig};
use fieldpilot::vehicle::{Quadrotor, VehicleParams};
use fieldpilot::wire::Msg;
use fieldpilot::wire::dialect::std_msgs as m;
use fieldpilot::wire::frame::{Frame, decode, encode_v2};
use fieldpilot::world::{VehicleSpec, World};
use mavlink::{MavHeader, MavlinkVersion};
use std::net::UdpSocket;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

const GCS: MavHeader = MavHeader { system_id: 245, component_id: 190, sequence: 0 };

fn sitl() -> Sitl {
    sitl_with(Realism::OFF)
}

/// The test vehicle, flying on `realism`'s estimate in its wind (noise seed 5).
fn sitl_with(realism: Realism) -> Sitl {
    let v = VehicleSpec {
        name: "a".into(),
        start_m: [1.0, 2.0, 2.5],
        start_yaw_rad: 0.3,
        target_m: [1.0, 2.0, 2.5],
        target_yaw_rad: 0.3,
    };
    let mut cfg = SitlConfig::new(World::new("t", vec![v], vec![]), Quadrotor::new(VehicleParams::cf2x()));
    cfg.realism = realism;
    cfg.seed = 5;
    Sitl::try_new(cfg).unwrap()
}

/// Issue #28's realism: PX4 SIH's estimate in 2 m/s of gusting wind from the east.
fn real_world() -> Realism {
    Realism {
        estimate: EstimateParams::preset(EstimatePreset::Px4Sih),
        wind: Some(fieldpilot::wind::WindParams::new(2.0, 90.0)),
    }
}

fn cmd(command: m::MavCmd, p1: f32, p2: f32, p3: f32) -> Msg {
    Msg::Std(m::MavMessage::COMMAND_LONG(m::COMMAND_LONG_DATA {
        param1: p1,
        param2: p2,
        param3: p3,
        param4: 0.0,
        param5: 0.0,
        param6: 0.0,
        param7: 0.0,
        command,
        target_system: 1,
        target_component: 1,
        confirmation: 0,
    }))
}

/// The client's control law: a P-D altitude hold to 1.5 m on normalised thrust, level,
/// heading 0.3 rad; a pure function of the state it is answering.
fn setpoint(boot_ms: u32, z_ned: f32, vz_ned: f32) -> Msg {
    let thrust = (0.52 + 0.15 * (z_ned + 1.5) + 0.1 * vz_ned).clamp(0.0, 1.0);
    let q = fieldpilot::math::quaternion_from_euler_zyx(0.0, 0.0, std::f64::consts::FRAC_PI_2 - 0.3);
    Msg::Std(m::MavMessage::SET_ATTITUDE_TARGET(m::SET_ATTITUDE_TARGET_DATA {
        time_boot_ms: boot_ms,
        q: [q.w as f32, q.i as f32, q.j as f32, q.k as f32],
        body_roll_rate: 0.0,
        body_pitch_rate: 0.0,
        body_yaw_rate: 0.0,
        thrust,
        target_system: 1,
        target_component: 1,
        type_mask: m::AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
            | m::AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
            | m::AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE,
        thrust_body: [0.0; 3],
    }))
}

struct Client {
    sock: UdpSocket,
    sim: std::net::SocketAddr,
    frames: Vec<Frame>,
    /// time_boot_ms of the last ATTITUDE seen: the state a lockstep answer is for.
    last_boot_ms: u32,
}

impl Client {
    fn send(&self, msg: &Msg) {
        self.sock.send_to(&encode_v2(GCS, msg), self.sim).unwrap();
    }

    /// Next frame satisfying `f`, within `timeout`.
    fn wait<T>(&mut self, timeout: Duration, mut f: impl FnMut(&Msg) -> Option<T>) -> Option<T> {
        let end = Instant::now() + timeout;
        let mut buf = [0u8; 2048];
        loop {
            while let Some(fr) = (!self.frames.is_empty()).then(|| self.frames.remove(0)) {
                if let Msg::Std(m::MavMessage::ATTITUDE(a)) = &fr.msg {
                    self.last_boot_ms = a.time_boot_ms;
                }
                if let Some(t) = f(&fr.msg) {
                    return Some(t);
                }
            }
            let left = end.checked_duration_since(Instant::now())?;
            self.sock.set_read_timeout(Some(left.max(Duration::from_millis(1)))).unwrap();
            match self.sock.recv_from(&mut buf) {
                Ok((n, _)) => {
                    decode(&buf[..n], &mut self.frames);
                }
                Err(_) => return None,
            }
        }
    }

    fn ack(&mut self, command: m::MavCmd) -> m::MavResult {
        self.wait(Duration::from_secs(3), |msg| match msg {
            Msg::Std(m::MavMessage::COMMAND_ACK(a)) if a.command == command => Some(a.result),
            _ => None,
        })
        .expect("COMMAND_ACK")
    }
}

/// Arms, enters OFFBOARD and flies `ticks` lockstep ticks; returns the LOCAL_POSITION_NED
/// samples (time relative to the OFFBOARD entry, x, y, z) as raw bits.
fn fly_over_udp(ticks: u32) -> Vec<(u32, [u32; 3])> {
    fly_over_udp_with(ticks, Realism::OFF)
}

fn fly_over_udp_with(ticks: u32, realism: Realism) -> Vec<(u32, [u32; 3])> {
    let client = UdpSocket::bind("127.0.0.1:0").unwrap();
    let gcs_sink = UdpSocket::bind("127.0.0.1:0").unwrap();
    let cfg = ServerConfig {
        onboard_port: 0,
        gcs_port: 0,
        onboard_remote: client.local_addr().unwrap().port(),
        gcs_remote: gcs_sink.local_addr().unwrap().port(),
        lockstep: true,
        speed: 0.0,
        lockstep_timeout: Duration::from_secs(5),
        // With an estimate, noise is drawn every tick, landed or not: time is held at 0 until
        // the client has taken over, so the run does not depend on how long that took.
        wait_for_takeover: (!realism.is_off()).then_some(Duration::from_secs(5)),
        ..ServerConfig::default()
    };
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let stop = Arc::new(AtomicBool::new(false));
    let stop2 = stop.clone();
    let server = std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
        rt.block_on(run(
            sitl_with(realism),
            ServerConfig { speed: 50.0, ..cfg },
            |lines| ready_tx.send(lines.to_vec()).unwrap(),
            stop2,
        ))
        .unwrap()
    });
    let lines = ready_rx.recv_timeout(Duration::from_secs(5)).unwrap();
    let addr: std::net::SocketAddr = lines[0].local;
    let mut c = Client { sock: client, sim: addr, frames: Vec::new(), last_boot_ms: 0 };
    assert!(
        c.wait(Duration::from_secs(3), |msg| matches!(msg, Msg::Std(m::MavMessage::HEARTBEAT(_))).then_some(()))
            .is_some()
    );
    // LOCAL_POSITION_NED every control period, so the client sees every state.
    c.send(&cmd(m::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, 32.0, 20_000.0, 0.0));
    assert_eq!(c.ack(m::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL), m::MavResult::MAV_RESULT_ACCEPTED);
    c.send(&cmd(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0, 0.0));
    assert_eq!(c.ack(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM), m::MavResult::MAV_RESULT_ACCEPTED);
    c.send(&setpoint(0, 0.0, 0.0));
    c.send(&cmd(m::MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 6.0, 0.0));
    assert_eq!(c.ack(m::MavCmd::MAV_CMD_DO_SET_MODE), m::MavResult::MAV_RESULT_ACCEPTED);
    // The sim now waits for a setpoint for the state it last published.
    c.send(&setpoint(c.last_boot_ms, 0.0, 0.0));
    // Lockstep: answer every LOCAL_POSITION_NED-carrying tick. ATTITUDE comes every tick
    // (100 Hz asked, one per 20 ms period); answer it with the latest position.
    let (mut z, mut vz) = (0.0f32, 0.0f32);
    let mut t0 = None;
    let mut out = Vec::new();
    let mut answered = 0;
    let mut last_answered = 0;
    while answered < ticks {
        let ev = c
            .wait(Duration::from_secs(5), |msg| match msg {
                Msg::Std(m::MavMessage::LOCAL_POSITION_NED(p)) => Some((None, Some(p.clone()))),
                Msg::Std(m::MavMessage::ATTITUDE(a)) => Some((Some(a.time_boot_ms), None)),
                _ => None,
            })
            .expect("telemetry in lockstep");
        // A lockstep re-send (the sim waited 20 ms of wall time for an answer) repeats a
        // state already seen: recorded and counted once, answered again.
        if let (_, Some(p)) = ev
            && out.last().is_none_or(|(t, _)| p.time_boot_ms - t0.unwrap_or(0) > *t)
        {
            z = p.z;
            vz = p.vz;
            let t0 = *t0.get_or_insert(p.time_boot_ms);
            out.push((p.time_boot_ms - t0, [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()]));
        }
        if let (Some(t), _) = ev {
            c.send(&setpoint(t, z, vz));
            if t > last_answered {
                last_answered = t;
                answered += 1;
            }
        }
    }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    // Wake the server (it checks `stop` between frames and ticks).
    c.send(&setpoint(u32::MAX, z, vz));
    let summary = server.join().unwrap();
    assert_eq!(summary.lockstep_timeouts, 0, "every tick was answered");
    assert_eq!(summary.rx.rejected(), 0);
    out
}

#[test]
fn lockstep_offboard_flight_is_bitwise_repeatable_over_udp() {
    let a = fly_over_udp(150);
    let b = fly_over_udp(150);
    assert!(a.len() > 50, "{} samples", a.len());
    let n = a.len().min(b.len()) - 2;
    assert_eq!(a[..n], b[..n], "same setpoints, same trajectory");
    // It climbed towards 1.5 m.
    let z = f32::from_bits(a[n - 1].1[2]);
    assert!(z < -0.8, "z = {z}");
}

#[test]
fn in_process_and_over_udp_agree() {
    // The same client law fed directly (no sockets): the trajectory matches the UDP run.
    let udp = fly_over_udp(100);
    let samples = fly_in_process(100, Realism::OFF);
    let n = udp.len().min(samples.len()) - 2;
    assert!(n > 30);
    assert_eq!(udp[..n], samples[..n]);
}

#[test]
fn with_an_estimate_and_wind_the_same_seed_flies_the_same_over_udp_and_in_process() {
    // Issue #28: the estimate's noise and the gusts are drawn per tick, never per message, so
    // lockstep over UDP repeats the run bit for bit, and matches the run without sockets.
    let a = fly_over_udp_with(120, real_world());
    let b = fly_over_udp_with(120, real_world());
    let c = fly_in_process(120, real_world());
    let n = a.len().min(b.len()).min(c.len()) - 2;
    assert!(n > 40, "{n} samples");
    assert_eq!(a[..n], b[..n]);
    assert_eq!(a[..n], c[..n]);
    // And it is not the truth's flight: the estimate (and the vehicle) moved.
    let truth = fly_in_process(120, Realism::OFF);
    assert_ne!(a[..n], truth[..n]);
}

fn fly_in_process(ticks: u32, realism: Realism) -> Vec<(u32, [u32; 3])> {
    let held = !realism.is_off();
    let mut s = sitl_with(realism);
    let mut out = Vec::new();
    let hdr = GCS;
    let feed = |s: &mut Sitl, msg: Msg, out: &mut Vec<_>| {
        let f = Frame { header: hdr, version: MavlinkVersion::V2, msg, signed: false };
        s.handle(0, &f, out);
    };
    if !held {
        s.step(&mut out);
    }
    feed(&mut s, cmd(m::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, 32.0, 20_000.0, 0.0), &mut out);
    feed(&mut s, cmd(m::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0, 0.0), &mut out);
    feed(&mut s, setpoint(0, 0.0, 0.0), &mut out);
    feed(&mut s, cmd(m::MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 6.0, 0.0), &mut out);
    // As the UDP client: answer the state last published, with no position seen yet.
    let now = s.time_boot_ms();
    feed(&mut s, setpoint(now, 0.0, 0.0), &mut out);
    out.clear();
    let (mut z, mut vz) = (0.0f32, 0.0f32);
    let mut t0 = None;
    let mut samples = Vec::new();
    for _ in 0..ticks {
        s.step(&mut out);
        // The onboard link's telemetry in the order the UDP client reads it; the client
        // answers at the ATTITUDE with the latest position it has seen.
        let msgs: Vec<Msg> = out.drain(..).filter(|o| o.link == 0).map(|o| o.msg).collect();
        for msg in msgs {
            match msg {
                Msg::Std(m::MavMessage::LOCAL_POSITION_NED(p)) => {
                    z = p.z;
                    vz = p.vz;
                    let t0 = *t0.get_or_insert(p.time_boot_ms);
                    samples.push((p.time_boot_ms - t0, [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()]));
                }
                Msg::Std(m::MavMessage::ATTITUDE(a)) => feed(&mut s, setpoint(a.time_boot_ms, z, vz), &mut out),
                _ => {}
            }
        }
        out.clear();
    }
    samples
}

#[test]
fn regress_13_one_tlog_per_link_so_rates_read_as_sent() {
    // Issue #13: the tlog held both links of a vehicle in one file, so every rate a ground
    // station's log viewer showed was doubled. Now `tlog` is the GCS link (what QGC's own
    // tlog holds) and `tlog_onboard` the companion computer's.
    let dir = std::env::temp_dir().join(format!("fieldpilot-tlog-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (gcs_log, onboard_log) = (dir.join("gcs.tlog"), dir.join("onboard.tlog"));
    let sinks = [UdpSocket::bind("127.0.0.1:0").unwrap(), UdpSocket::bind("127.0.0.1:0").unwrap()];
    let cfg = ServerConfig {
        onboard_port: 0,
        gcs_port: 0,
        onboard_remote: sinks[0].local_addr().unwrap().port(),
        gcs_remote: sinks[1].local_addr().unwrap().port(),
        lockstep: true,
        speed: 0.0,
        duration_s: Some(10.0),
        tlog: Some(gcs_log.clone()),
        tlog_onboard: Some(onboard_log.clone()),
        ..ServerConfig::default()
    };
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    rt.block_on(run(sitl(), cfg, |_| {}, Arc::new(AtomicBool::new(false)))).unwrap();
    let count = |path: &std::path::Path, id: u32| {
        let (records, st) = fieldpilot::wire::tlog::read(&std::fs::read(path).unwrap());
        assert_eq!(st.rejected(), 0);
        records.iter().filter(|r| mavlink::Message::message_id(&r.frame.msg) == id).count()
    };
    // HEARTBEAT at 1 Hz on each link: about 10 in 10 s in each file, not 20 in one.
    for log in [&gcs_log, &onboard_log] {
        let n = count(log, 0);
        assert!((9..=12).contains(&n), "{}: {n} heartbeats in 10 s", log.display());
    }
    // ODOMETRY streams on the onboard link only (30 Hz), LOCAL_POSITION_NED at 50 Hz on the
    // GCS link and 30 Hz onboard.
    assert!(count(&onboard_log, 331) > 250 && count(&gcs_log, 331) == 0);
    let (lp_gcs, lp_onboard) = (count(&gcs_log, 32), count(&onboard_log, 32));
    assert!((480..=520).contains(&lp_gcs) && (280..=320).contains(&lp_onboard), "{lp_gcs} {lp_onboard}");
    let _ = std::fs::remove_dir_all(&dir);
}
