//! MAVLink 2 signing on the wire: a rust-mavlink connection set up with
//! `SigningKey::to_mavlink_config` talks through the impairment proxy to a side that uses our
//! `Verifier` and `Signer` on raw datagrams.

use std::net::SocketAddr;
use std::time::Duration;

use mavlink::dialects::ardupilotmega::{MavMessage, HEARTBEAT_DATA};
use mavlink::{AsyncMavConnection, MAVLinkV2MessageRaw, MavHeader};
use qavoid_sitl::contract::signing::{
    unix_now_us, Accepted, Rejected, Signer, SigningKey, Verifier,
};
use qavoid_sitl::netem::{Impairment, LinkProxy, ProxyConfig};
use tokio::net::UdpSocket;
use tokio::time::timeout;

fn lo() -> SocketAddr {
    "127.0.0.1:0".parse().unwrap()
}

fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA::default())
}

#[tokio::test]
async fn signed_connection_through_a_duplicating_link_verifies_once_per_frame() {
    // GIVEN side B on a raw socket with our verifier, behind a proxy that duplicates 30%
    let key = SigningKey::from_passphrase("qavoid test");
    let b = UdpSocket::bind(lo()).await.unwrap();
    let mut cfg = ProxyConfig::new(lo(), b.local_addr().unwrap());
    cfg.a_to_b = Impairment {
        duplicate: 0.3,
        ..Impairment::default()
    };
    cfg.seed = 3;
    let proxy = LinkProxy::bind(cfg).await.unwrap().spawn();
    let proxy_addr = proxy.local_addr;
    // AND side A: a rust-mavlink connection signing with link id 5
    let mut conn = mavlink::connect_async::<MavMessage>(&format!("udpout:{proxy_addr}"))
        .await
        .unwrap();
    conn.setup_signing(Some(key.to_mavlink_config(5, true, false)));
    // WHEN A sends 100 heartbeats
    let header = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };
    for _ in 0..100 {
        conn.send(&header, &heartbeat()).await.unwrap();
        tokio::time::sleep(Duration::from_millis(1)).await;
    }
    let mut verifier = Verifier::new(&key, false);
    let mut buf = [0u8; 512];
    let mut peer = None;
    while let Ok(Ok((n, from))) = timeout(Duration::from_millis(300), b.recv_from(&mut buf)).await {
        peer = Some(from);
        let r = verifier.verify(&buf[..n], unix_now_us());
        // THEN every datagram is signed with link 5 or is a duplicate rejected as a replay
        match r {
            Ok(Accepted::Signed { link_id, .. }) => assert_eq!(link_id, 5),
            Err(Rejected::Replayed { .. }) => {}
            other => panic!("unexpected {other:?}"),
        }
    }
    let c = verifier.counts();
    let dup = proxy.handle.stats().a_to_b.duplicated;
    assert_eq!(c.accepted_signed, 100, "{c:?}");
    assert_eq!(c.replayed, dup, "{c:?}");
    assert!(dup > 0);

    // WHEN B answers with one unsigned and then one signed heartbeat
    let peer = peer.unwrap();
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message(MavHeader::default(), &heartbeat());
    b.send_to(raw.raw_bytes(), peer).await.unwrap();
    let mut signer = Signer::new(&key, 1);
    let mut signed = Vec::new();
    let h = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 9,
    };
    signer.encode(h, &heartbeat(), unix_now_us(), &mut signed);
    b.send_to(&signed, peer).await.unwrap();
    // THEN the connection (unsigned not allowed) skips the unsigned one and receives ours
    let (got, _) = timeout(Duration::from_secs(2), conn.recv())
        .await
        .expect("the signed heartbeat arrives")
        .unwrap();
    assert_eq!(
        got.sequence, 9,
        "the unsigned frame (sequence 0) was not delivered"
    );
    proxy.stop().await;
}

// ---------------------------------------------------------------------------------------------
// The SITL server with a signing key, and rogue senders on its links.

mod sitl {
    use std::net::SocketAddr;
    use std::sync::Arc;
    use std::time::Duration;

    use mav::{MavCmd, MavMessage, MavResult};
    use mavlink::dialects::ardupilotmega as mav;
    use mavlink::MavHeader;
    use qavoid_sitl::autopilot::codec::Framer;
    use qavoid_sitl::autopilot::{Profile, Server, ServerConfig};
    use qavoid_sitl::contract::signing::{unix_now_us, Accepted, Signer, SigningKey, Verifier};
    use qavoid_sitl::fixtures::FrameSender;
    use qavoid_sitl::world::World;
    use tokio::net::UdpSocket;
    use tokio::time::{timeout, Instant};

    use crate::support::{self, setpoint_to, spawn_facing, square_world, Running, WEST_WALL};

    /// PX4 AUTO.LOITER ("Hold"): main mode 4, sub mode 3.
    const PX4_HOLD: u32 = (4 << 16) | (3 << 24);
    /// HEARTBEAT base_mode: armed.
    const ARMED_FLAG: u8 = 128;

    fn key() -> SigningKey {
        SigningKey::from_passphrase("qavoid sitl test key")
    }

    fn empty_world() -> Arc<World> {
        square_world("empty", WEST_WALL)
    }

    /// The PX4-profile SITL over the real simulator at 5x on one free UDP port, answering
    /// whoever talks to it, with `key` (or unsigned).
    async fn start(key: Option<SigningKey>) -> Running {
        let mut cfg = ServerConfig::new(Profile::Px4, 0);
        cfg.udp_links = vec![qavoid_sitl::autopilot::UdpLinkConfig {
            name: "offboard".into(),
            bind: "127.0.0.1:0".parse().unwrap(),
            send_to: None,
        }];
        cfg.tcp_listen = None;
        cfg.speedup = 5.0;
        cfg.spawn = Some(spawn_facing(0.0));
        cfg.signing_key = key;
        let server = Server::bind(cfg, empty_world(), Default::default())
            .await
            .unwrap();
        support::start(server).await
    }

    /// A raw MAVLink client: sends unsigned or signed (with its own signer) frames, records the
    /// raw frames it receives.
    struct Client {
        sock: UdpSocket,
        to: SocketAddr,
        system_id: u8,
        sender: FrameSender,
        framer: Framer,
    }

    impl Client {
        async fn new(to: SocketAddr, system_id: u8, key: Option<&SigningKey>) -> Client {
            Client {
                sock: UdpSocket::bind("127.0.0.1:0").await.unwrap(),
                to,
                system_id,
                sender: FrameSender::new(key, 7),
                framer: Framer::new(),
            }
        }

        /// The frame for `m` (signed when the client has a key).
        fn frame(&mut self, m: &MavMessage) -> Vec<u8> {
            self.sender.frame(self.system_id, 190, m)
        }

        async fn send(&mut self, m: &MavMessage) -> Vec<u8> {
            let f = self.frame(m);
            self.sock.send_to(&f, self.to).await.unwrap();
            f
        }

        async fn send_bytes(&self, bytes: &[u8]) {
            self.sock.send_to(bytes, self.to).await.unwrap();
        }

        /// Raw frames received until `f` returns Some, or `wait` passes (`None`).
        async fn until<T>(
            &mut self,
            wait: Duration,
            mut f: impl FnMut(&[u8], &MavMessage) -> Option<T>,
        ) -> Option<T> {
            let deadline = Instant::now() + wait;
            let mut buf = vec![0u8; 65536];
            loop {
                while let Some(p) = self.framer.next_packet() {
                    if let Some(m) = &p.message {
                        if let Some(r) = f(&p.packet, m) {
                            return Some(r);
                        }
                    }
                }
                let left = deadline.saturating_duration_since(Instant::now());
                match timeout(left, self.sock.recv_from(&mut buf)).await {
                    Ok(Ok((n, _))) => self.framer.push(&buf[..n]),
                    Ok(Err(e)) => panic!("recv: {e}"),
                    Err(_) => return None,
                }
            }
        }

        /// The next HEARTBEAT: (custom_mode, armed).
        async fn heartbeat(&mut self) -> (u32, bool) {
            self.until(Duration::from_secs(3), |_, m| match m {
                MavMessage::HEARTBEAT(h) => {
                    Some((h.custom_mode, h.base_mode.bits() & ARMED_FLAG != 0))
                }
                _ => None,
            })
            .await
            .expect("a HEARTBEAT within 3 s")
        }

        /// Forgets what was received so far.
        fn drain(&mut self) {
            let mut buf = vec![0u8; 65536];
            while self.sock.try_recv_from(&mut buf).is_ok() {}
            self.framer = Framer::new();
        }

        /// The COMMAND_ACK for `cmd` within 0.5 s, if any.
        async fn ack(&mut self, cmd: MavCmd) -> Option<MavResult> {
            self.until(Duration::from_millis(500), |_, m| match m {
                MavMessage::COMMAND_ACK(a) if a.command == cmd => Some(a.result),
                _ => None,
            })
            .await
        }
    }

    fn hello() -> MavMessage {
        MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA {
            mavtype: mav::MavType::MAV_TYPE_GCS,
            autopilot: mav::MavAutopilot::MAV_AUTOPILOT_INVALID,
            mavlink_version: 3,
            ..Default::default()
        })
    }

    fn arm(arm: bool, target_system: u8, target_component: u8) -> MavMessage {
        MavMessage::COMMAND_LONG(mav::COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            param1: if arm { 1.0 } else { 0.0 },
            target_system,
            target_component,
            ..Default::default()
        })
    }

    fn set_mode(custom_mode: u32, target_system: u8) -> MavMessage {
        #[allow(deprecated)] // SET_MODE: superseded, still sent by pymavlink / MAVProxy
        MavMessage::SET_MODE(mav::SET_MODE_DATA {
            custom_mode,
            target_system,
            ..Default::default()
        })
    }

    fn setpoint(target_system: u8, target_component: u8) -> MavMessage {
        setpoint_to(
            (3.0, 0.0, -2.5),
            mav::MavFrame::MAV_FRAME_LOCAL_NED,
            0x09F8,
            target_system,
            target_component,
        )
    }

    /// The unsigned and wrongly keyed rogue's attempts: arm, a mode change, setpoints.
    async fn attack(rogue: &mut Client) {
        rogue.send(&arm(true, 1, 1)).await;
        rogue.send(&set_mode(PX4_HOLD, 1)).await;
        for _ in 0..3 {
            rogue.send(&setpoint(1, 1)).await;
        }
    }

    #[tokio::test]
    async fn a_signed_sitl_signs_everything_and_obeys_only_frames_signed_with_its_key() {
        // GIVEN a signed SITL and a client holding the key (it registers with a heartbeat)
        let srv = start(Some(key())).await;
        let mut good = Client::new(srv.offboard(), 255, Some(&key())).await;
        good.send(&hello()).await;
        // THEN everything it sends verifies with the key
        let mut verifier = Verifier::new(&key(), false);
        let mut checked = 0;
        good.until(Duration::from_secs(2), |frame, _| {
            assert!(
                matches!(
                    verifier.verify(frame, unix_now_us()),
                    Ok(Accepted::Signed { link_id: 0, .. })
                ),
                "an unsigned or badly signed frame from the SITL"
            );
            checked += 1;
            (checked >= 50).then_some(())
        })
        .await
        .expect("50 frames within 2 s");
        // (the EKF is ready after 1 s simulated: 0.2 s at 5x)
        tokio::time::sleep(Duration::from_millis(400)).await;
        good.drain();
        let (mode_before, armed) = good.heartbeat().await;
        assert!(!armed);

        // WHEN an unsigned rogue and one signing with another key try to arm, change the mode
        // and stream setpoints (5 frames each, all addressed to the SITL)
        let mut unsigned = Client::new(srv.offboard(), 255, None).await;
        let other_key = SigningKey::from_passphrase("not the key");
        let mut wrong = Client::new(srv.offboard(), 255, Some(&other_key)).await;
        attack(&mut unsigned).await;
        attack(&mut wrong).await;
        // THEN neither gets an answer (not even telemetry: replies only go to verified peers)
        assert!(unsigned
            .ack(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM)
            .await
            .is_none());
        assert!(wrong
            .until(Duration::from_millis(300), |_, _| Some(()))
            .await
            .is_none());
        // AND the vehicle stays disarmed in its mode
        good.drain();
        assert_eq!(good.heartbeat().await, (mode_before, false));

        // WHEN the key holder arms and disarms, and a rogue replays the captured signed ARM
        let arm_frame = good.send(&arm(true, 1, 1)).await;
        assert_eq!(
            good.ack(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM).await,
            Some(MavResult::MAV_RESULT_ACCEPTED)
        );
        good.send(&arm(false, 1, 1)).await;
        assert_eq!(
            good.ack(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM).await,
            Some(MavResult::MAV_RESULT_ACCEPTED)
        );
        unsigned.send_bytes(&arm_frame).await;
        // AND one signs a new stream (another system) with a timestamp two minutes old
        let mut stale = Signer::new(&key(), 3);
        let mut stale_frame = Vec::new();
        stale.encode(
            MavHeader {
                system_id: 250,
                component_id: 190,
                sequence: 0,
            },
            &arm(true, 1, 1),
            unix_now_us() - 120_000_000,
            &mut stale_frame,
        );
        unsigned.send_bytes(&stale_frame).await;
        // THEN the vehicle stays disarmed
        tokio::time::sleep(Duration::from_millis(200)).await;
        good.drain();
        assert!(
            !good.heartbeat().await.1,
            "a replayed or stale ARM was obeyed"
        );

        // AND every rejection is counted by its reason, the key holder's frames all accepted
        let stats = srv.stop().await;
        let c = stats.signing;
        assert_eq!(c.unsigned, 5, "{c:?}");
        assert_eq!(c.bad_signature, 5, "{c:?}");
        assert_eq!(c.replayed, 1, "{c:?}");
        assert_eq!(c.stale, 1, "{c:?}");
        assert_eq!(c.malformed, 0, "{c:?}");
        assert_eq!(c.accepted_signed, 3, "hello, arm, disarm: {c:?}");
        assert_eq!(stats.setpoints_accepted, 0, "{stats:?}");
    }

    #[tokio::test]
    async fn an_unsigned_sitl_ignores_commands_modes_and_setpoints_for_another_system() {
        // GIVEN an unsigned SITL (EKF ready) and a rogue client with system id 42
        let srv = start(None).await;
        let mut rogue = Client::new(srv.offboard(), 42, None).await;
        rogue.send(&hello()).await;
        tokio::time::sleep(Duration::from_millis(400)).await;
        rogue.drain();
        let (mode_before, armed) = rogue.heartbeat().await;
        assert!(!armed);
        // WHEN it sends ARM to system 2, to system 0 (a broadcast PX4 ignores for commands)
        // and to component 5; SET_MODE to system 2 and to 0; setpoints to system 2 and to
        // component 5 (8 requests)
        rogue.send(&arm(true, 2, 1)).await;
        rogue.send(&arm(true, 0, 0)).await;
        rogue.send(&arm(true, 1, 5)).await;
        rogue.send(&set_mode(PX4_HOLD, 2)).await;
        rogue.send(&set_mode(PX4_HOLD, 0)).await;
        rogue.send(&setpoint(2, 1)).await;
        rogue.send(&setpoint(1, 5)).await;
        rogue.send(&setpoint(2, 0)).await;
        // THEN no ACK, the vehicle stays disarmed in its mode
        assert!(rogue
            .ack(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM)
            .await
            .is_none());
        rogue.drain();
        assert_eq!(rogue.heartbeat().await, (mode_before, false));
        // AND the same requests addressed to system 1 are obeyed (the path works)
        rogue.send(&set_mode(PX4_HOLD, 1)).await;
        rogue.send(&setpoint(1, 1)).await;
        rogue.send(&arm(true, 1, 1)).await;
        assert_eq!(
            rogue.ack(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM).await,
            Some(MavResult::MAV_RESULT_ACCEPTED)
        );
        rogue.drain();
        assert_eq!(rogue.heartbeat().await, (PX4_HOLD, true));
        // AND the 8 misaddressed requests are counted, only the one good setpoint taken
        let stats = srv.stop().await;
        assert_eq!(stats.misaddressed, 8, "{stats:?}");
        assert_eq!(stats.setpoints_accepted, 1, "{stats:?}");
        assert_eq!(
            stats.signing,
            Default::default(),
            "unsigned: no signature checks"
        );
    }
}
