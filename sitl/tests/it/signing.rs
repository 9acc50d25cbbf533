//! MAVLink 2 signing on the wire: a rust-mavlink connection set up with
//! `SigningKey::to_mavlink_config` talks through the impairment proxy to a side that uses our
//! `Verifier` and `Signer` on raw datagrams.

use std::net::SocketAddr;
use std::time::Duration;

use mavlink::dialects::ardupilotmega::{MavMessage, HEARTBEAT_DATA};
use mavlink::{AsyncMavConnection, MAVLinkV2MessageRaw, MavHeader};
use qavoid_sitl::netem::{Impairment, LinkProxy, ProxyConfig};
use qavoid_sitl::signing::{unix_now_us, Accepted, Rejected, Signer, SigningKey, Verifier};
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
