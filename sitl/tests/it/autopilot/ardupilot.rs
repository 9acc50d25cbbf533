//! The ArduPilot profile over TCP, and bind errors.

use std::sync::Arc;
use std::time::Duration;

use mav::{MavCmd, MavMessage, MavResult};
use mavlink::dialects::ardupilotmega as mav;
use qavoid_sitl::autopilot::codec::{Encoder, Framer, Incoming};
use qavoid_sitl::autopilot::{Profile, Server, ServerConfig};
use tokio::net::{TcpStream, UdpSocket};
use tokio::time::{timeout, Instant};

use crate::support::{command_long, spawn_facing, start};

use super::point::*;

#[tokio::test]
async fn ardupilot_over_tcp_streams_only_on_request_and_guards_takeoff() {
    // GIVEN an ardupilot server on a free TCP port, EKF ready after 4 s simulated, 2x speed
    let mut cfg = ServerConfig::new(Profile::ArduPilot, 0);
    cfg.tcp_listen = Some("127.0.0.1:0".parse().unwrap());
    cfg.speedup = 2.0;
    cfg.params.insert("SIM_EKF_READY_S".into(), 4.0);
    let spawn = spawn_facing(0.0);
    let server = Server::bind_with_vehicle(cfg, Box::new(Point::new(None)), spawn)
        .await
        .unwrap();
    let addr = server.endpoints().local("tcp").unwrap();
    let srv = start(server).await;
    let mut tcp = TcpStream::connect(addr).await.unwrap();
    let mut t = TcpClient {
        enc: Encoder::new(),
        framer: Framer::new(),
        seen: Vec::new(),
    };
    // WHEN nothing was requested for 0.5 s
    t.collect(&mut tcp, Duration::from_millis(500)).await;
    // THEN only HEARTBEAT (and STATUSTEXT) came, an ArduCopter in STABILIZE
    assert!(
        t.seen.iter().all(|p| p.msg_id == 0 || p.msg_id == 253),
        "{:?}",
        t.seen.iter().map(|p| p.msg_id).collect::<Vec<_>>()
    );
    let hb = t
        .seen
        .iter()
        .find_map(|p| match &p.message {
            Some(MavMessage::HEARTBEAT(h)) => Some(h.clone()),
            _ => None,
        })
        .unwrap();
    assert_eq!(hb.autopilot, mav::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA);
    assert_eq!(hb.custom_mode, 0);
    // The three commands of a GUIDED take-off, asked before and after the EKF is ready.
    let mut tk = p(0.0, 0.0, 0.0);
    tk[6] = 3.0;
    let sequence = [
        ("GUIDED", MavCmd::MAV_CMD_DO_SET_MODE, p(1.0, 4.0, 0.0)),
        (
            "arm",
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            p(1.0, 0.0, 0.0),
        ),
        ("take-off", MavCmd::MAV_CMD_NAV_TAKEOFF, tk),
    ];
    // WHEN they are asked before the EKF is ready THEN GUIDED is ACCEPTED on the ground
    // disarmed (as ArduCopter: the position check bites at arming), arming there FAILED,
    // take-off FAILED
    let before = [
        MavResult::MAV_RESULT_ACCEPTED,
        MavResult::MAV_RESULT_FAILED,
        MavResult::MAV_RESULT_FAILED,
    ];
    for ((what, cmd, params), want) in sequence.iter().zip(before) {
        assert_eq!(t.command(&mut tcp, *cmd, *params).await, want, "{what}");
    }
    // AND EKF_STATUS_REPORT, once requested, gains POS_HORIZ_ABS
    assert_eq!(
        t.command(
            &mut tcp,
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            p(193.0, 100_000.0, 0.0)
        )
        .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert_eq!(
        t.command(
            &mut tcp,
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            p(32.0, 100_000.0, 0.0)
        )
        .await,
        MavResult::MAV_RESULT_ACCEPTED
    );
    t.until(
        &mut tcp,
        "POS_HORIZ_ABS",
        Duration::from_secs(3),
        |m| match m {
            MavMessage::EKF_STATUS_REPORT(e) if e.flags.bits() & 16 != 0 => Some(()),
            _ => None,
        },
    )
    .await;
    // THEN GUIDED + arm + take-off works and it climbs
    for (what, cmd, params) in &sequence {
        assert_eq!(
            t.command(&mut tcp, *cmd, *params).await,
            MavResult::MAV_RESULT_ACCEPTED,
            "{what} once the EKF is ready"
        );
    }
    t.until(&mut tcp, "3 m", Duration::from_secs(5), |m| match m {
        MavMessage::LOCAL_POSITION_NED(p) if (p.z + 3.0).abs() < 0.1 => Some(()),
        _ => None,
    })
    .await;
    assert!(
        t.seen.iter().all(|p| p.msg_id != 330),
        "ArduPilot never sends OBSTACLE_DISTANCE"
    );
    drop(tcp);
    srv.stop().await;
}

struct TcpClient {
    enc: Encoder,
    framer: Framer,
    seen: Vec<Incoming>,
}

impl TcpClient {
    async fn collect(&mut self, s: &mut TcpStream, d: Duration) {
        use tokio::io::AsyncReadExt;
        let end = Instant::now() + d;
        let mut buf = vec![0u8; 8192];
        while let Ok(Ok(n)) = timeout(
            end.saturating_duration_since(Instant::now()),
            s.read(&mut buf),
        )
        .await
        {
            if n == 0 {
                break;
            }
            self.framer.push(&buf[..n]);
            while let Some(p) = self.framer.next_packet() {
                self.seen.push(p);
            }
        }
    }

    async fn until<T>(
        &mut self,
        s: &mut TcpStream,
        what: &str,
        wait: Duration,
        mut f: impl FnMut(&MavMessage) -> Option<T>,
    ) -> T {
        use tokio::io::AsyncReadExt;
        let end = Instant::now() + wait;
        let mut buf = vec![0u8; 8192];
        loop {
            while let Some(p) = self.framer.next_packet() {
                let r = p.message.as_ref().and_then(&mut f);
                self.seen.push(p);
                if let Some(r) = r {
                    return r;
                }
            }
            match timeout(
                end.saturating_duration_since(Instant::now()),
                s.read(&mut buf),
            )
            .await
            {
                Ok(Ok(n)) if n > 0 => self.framer.push(&buf[..n]),
                _ => panic!("timed out waiting for {what}"),
            }
        }
    }

    async fn command(&mut self, s: &mut TcpStream, cmd: MavCmd, p: [f32; 7]) -> MavResult {
        use tokio::io::AsyncWriteExt;
        let mut buf = Vec::new();
        self.enc.encode(&command_long(cmd, p, 1, 1), &mut buf);
        s.write_all(&buf).await.unwrap();
        self.until(s, "COMMAND_ACK", Duration::from_millis(500), |m| match m {
            MavMessage::COMMAND_ACK(a) if a.command == cmd => Some(a.result),
            _ => None,
        })
        .await
    }
}

#[tokio::test]
async fn bind_errors_name_the_address() {
    let busy = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let addr = busy.local_addr().unwrap();
    let mut cfg = ServerConfig::loopback_udp(Profile::Px4, addr);
    cfg.udp_links[0].bind = addr;
    let spawn = spawn_facing(0.0);
    let e = Server::bind_with_vehicle(cfg, Box::new(Point::new(None)), spawn)
        .await
        .err()
        .unwrap();
    assert!(e.to_string().contains(&addr.to_string()), "{e}");
    let _ = Arc::new(());
}
