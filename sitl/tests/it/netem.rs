//! The link impairment proxy over real loopback sockets: loss, delay and jitter, duplication,
//! reordering, cut, replies to the sender, bounded queues.

use std::net::SocketAddr;
use std::time::Duration;

use qavoid_sitl::netem::{
    Direction, Fate, Impairment, JitterDist, LinkModel, LinkProxy, ProxyConfig, RunningProxy,
};
use tokio::net::UdpSocket;
use tokio::task::JoinHandle;
use tokio::time::{timeout, Instant};

fn lo() -> SocketAddr {
    "127.0.0.1:0".parse().unwrap()
}

async fn start(cfg: ProxyConfig) -> RunningProxy {
    LinkProxy::bind(cfg).await.unwrap().spawn()
}

/// Side B that records (sequence number, arrival) of every datagram until `idle` passes with
/// nothing (each datagram: 8-byte sequence number, 8-byte send time in µs since `t0`).
async fn record(sock: UdpSocket, t0: Instant, idle: Duration) -> Vec<(u64, Duration, Duration)> {
    let mut got = Vec::new();
    let mut buf = [0u8; 64];
    while let Ok(Ok((n, _))) = timeout(idle, sock.recv_from(&mut buf)).await {
        if n == 16 {
            let seq = u64::from_le_bytes(buf[..8].try_into().unwrap());
            let sent = Duration::from_micros(u64::from_le_bytes(buf[8..16].try_into().unwrap()));
            got.push((seq, sent, t0.elapsed()));
        }
    }
    got
}

/// Sends `n` sequence-numbered datagrams to `to`, `gap` apart (a pause every 50 when zero, so
/// the loopback buffers never overflow and every loss is the proxy's).
async fn send_numbered(to: SocketAddr, n: u64, gap: Duration, t0: Instant) -> UdpSocket {
    let a = UdpSocket::bind(lo()).await.unwrap();
    for seq in 0..n {
        let mut d = [0u8; 16];
        d[..8].copy_from_slice(&seq.to_le_bytes());
        d[8..].copy_from_slice(&(t0.elapsed().as_micros() as u64).to_le_bytes());
        a.send_to(&d, to).await.unwrap();
        if !gap.is_zero() {
            tokio::time::sleep(gap).await;
        } else if seq % 50 == 49 {
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
    }
    a
}

#[tokio::test]
async fn thirty_percent_loss_drops_about_thirty_percent_and_exactly_what_the_seed_says() {
    // GIVEN a proxy with 30% loss A->B, seed 11
    let b = UdpSocket::bind(lo()).await.unwrap();
    let imp = Impairment {
        loss: 0.3,
        ..Impairment::default()
    };
    let mut cfg = ProxyConfig::new(lo(), b.local_addr().unwrap());
    cfg.a_to_b = imp;
    cfg.seed = 11;
    let p = start(cfg).await;
    let t0 = Instant::now();
    let rec = tokio::spawn(record(b, t0, Duration::from_millis(500)));
    // WHEN 2000 datagrams pass
    let _a = send_numbered(p.local_addr, 2000, Duration::ZERO, t0).await;
    let got = rec.await.unwrap();
    let stats = p.stop().await;
    // THEN all reached the proxy, 30% ± 5 sigma (sigma ≈ 20) were lost
    let s = stats.a_to_b;
    assert_eq!(s.received, 2000, "{stats}");
    assert!((600 - 102..=600 + 102).contains(&s.dropped_loss), "{stats}");
    // AND B got exactly the rest
    assert_eq!(got.len() as u64, 2000 - s.dropped_loss, "{stats}");
    assert_eq!(s.forwarded, got.len() as u64);
    // AND the lost ones are exactly those the model with this seed loses
    let mut m = LinkModel::new(imp, 11);
    let expected_lost: Vec<u64> = (0..2000).filter(|_| m.decide() == Fate::Lost).collect();
    let kept: std::collections::HashSet<u64> = got.iter().map(|g| g.0).collect();
    let lost: Vec<u64> = (0..2000).filter(|i| !kept.contains(i)).collect();
    assert_eq!(lost, expected_lost);
}

#[tokio::test]
async fn delay_and_jitter_stay_within_bounds_and_keep_order() {
    // GIVEN 50 ms ± 20 ms uniform A->B
    let b = UdpSocket::bind(lo()).await.unwrap();
    let mut cfg = ProxyConfig::new(lo(), b.local_addr().unwrap());
    cfg.a_to_b = Impairment {
        delay_ms: 50.0,
        jitter_ms: 20.0,
        jitter_dist: JitterDist::Uniform,
        ..Impairment::default()
    };
    let p = start(cfg).await;
    let t0 = Instant::now();
    let rec = tokio::spawn(record(b, t0, Duration::from_millis(500)));
    // WHEN 100 datagrams are sent 5 ms apart
    let _a = send_numbered(p.local_addr, 100, Duration::from_millis(5), t0).await;
    let got = rec.await.unwrap();
    p.stop().await;
    // THEN all arrive, in order (jitter alone does not reorder)
    assert_eq!(got.len(), 100);
    assert!(got.windows(2).all(|w| w[0].0 < w[1].0));
    // AND each took at least 30 ms and at most 70 ms plus scheduling slack (a shared 2-core
    // machine: 40 ms), with a mean near 50 ms
    let lat_ms: Vec<f64> = got
        .iter()
        .map(|(_, sent, at)| (*at - *sent).as_secs_f64() * 1e3)
        .collect();
    let min = lat_ms.iter().cloned().fold(f64::MAX, f64::min);
    let max = lat_ms.iter().cloned().fold(0.0, f64::max);
    let mean = lat_ms.iter().sum::<f64>() / lat_ms.len() as f64;
    assert!(min >= 29.0, "min {min} ms");
    assert!(max <= 110.0, "max {max} ms");
    assert!((45.0..=65.0).contains(&mean), "mean {mean} ms");
    // AND the spread shows jitter (not a fixed delay)
    assert!(max - min > 15.0, "spread {} ms", max - min);
}

#[tokio::test]
async fn duplicates_are_delivered_and_counted() {
    // GIVEN 20% duplication A->B
    let b = UdpSocket::bind(lo()).await.unwrap();
    let mut cfg = ProxyConfig::new(lo(), b.local_addr().unwrap());
    cfg.a_to_b = Impairment {
        duplicate: 0.2,
        ..Impairment::default()
    };
    let p = start(cfg).await;
    let t0 = Instant::now();
    let rec = tokio::spawn(record(b, t0, Duration::from_millis(400)));
    // WHEN 500 datagrams pass
    let _a = send_numbered(p.local_addr, 500, Duration::ZERO, t0).await;
    let got = rec.await.unwrap();
    let stats = p.stop().await;
    // THEN every one arrived, about 100 twice, and the counter says how many
    let unique: std::collections::HashSet<u64> = got.iter().map(|g| g.0).collect();
    assert_eq!(unique.len(), 500);
    let extra = got.len() as u64 - 500;
    assert_eq!(extra, stats.a_to_b.duplicated, "{stats}");
    assert!((55..=145).contains(&extra), "{extra} duplicates");
}

#[tokio::test]
async fn reordered_datagrams_are_overtaken() {
    // GIVEN 10% of datagrams held 30 ms A->B
    let b = UdpSocket::bind(lo()).await.unwrap();
    let mut cfg = ProxyConfig::new(lo(), b.local_addr().unwrap());
    cfg.a_to_b = Impairment {
        reorder: 0.1,
        reorder_hold_ms: 30.0,
        ..Impairment::default()
    };
    let p = start(cfg).await;
    let t0 = Instant::now();
    let rec = tokio::spawn(record(b, t0, Duration::from_millis(400)));
    // WHEN 300 datagrams are sent 1 ms apart
    let _a = send_numbered(p.local_addr, 300, Duration::from_millis(1), t0).await;
    let got = rec.await.unwrap();
    let stats = p.stop().await;
    // THEN all arrive, some after a later one (inversions), as many held as counted
    assert_eq!(got.len(), 300);
    let late = got
        .iter()
        .enumerate()
        .filter(|(i, g)| got[..*i].iter().any(|h| h.0 > g.0))
        .count() as u64;
    assert!(stats.a_to_b.reordered >= 10, "{stats}");
    // Each held datagram arrives after at least one sent after it (30 ms hold vs 1 ms gaps);
    // the last few sent may have nothing behind them to overtake them.
    assert!(late + 3 >= stats.a_to_b.reordered, "late {late}, {stats}");
    assert!(late <= stats.a_to_b.reordered, "late {late}, {stats}");
}

/// Side B that echoes every datagram back to where it came from.
async fn echo_server() -> (SocketAddr, JoinHandle<()>) {
    let b = UdpSocket::bind(lo()).await.unwrap();
    let addr = b.local_addr().unwrap();
    let task = tokio::spawn(async move {
        let mut buf = [0u8; 2048];
        while let Ok((n, from)) = b.recv_from(&mut buf).await {
            let _ = b.send_to(&buf[..n], from).await;
        }
    });
    (addr, task)
}

async fn ping(a: &UdpSocket, to: SocketAddr, msg: &[u8], wait: Duration) -> Option<Vec<u8>> {
    a.send_to(msg, to).await.unwrap();
    let mut buf = [0u8; 2048];
    match timeout(wait, a.recv_from(&mut buf)).await {
        Ok(Ok((n, from))) => {
            assert_eq!(from, to, "the reply comes from the proxy's address");
            Some(buf[..n].to_vec())
        }
        _ => None,
    }
}

#[tokio::test]
async fn replies_go_back_to_the_last_sender() {
    // GIVEN an echo server behind a clean proxy
    let (b, echo) = echo_server().await;
    let p = start(ProxyConfig::new(lo(), b)).await;
    let a1 = UdpSocket::bind(lo()).await.unwrap();
    let a2 = UdpSocket::bind(lo()).await.unwrap();
    let wait = Duration::from_secs(2);
    // WHEN one client pings THEN it gets its echo
    assert_eq!(
        ping(&a1, p.local_addr, b"one", wait).await.as_deref(),
        Some(&b"one"[..])
    );
    // WHEN another client pings THEN the reply goes to it (the last A peer)
    assert_eq!(
        ping(&a2, p.local_addr, b"two", wait).await.as_deref(),
        Some(&b"two"[..])
    );
    let stats = p.stop().await;
    assert_eq!(stats.a_to_b.forwarded, 2, "{stats}");
    assert_eq!(stats.b_to_a.forwarded, 2, "{stats}");
    echo.abort();
}

#[tokio::test]
async fn stray_datagrams_on_the_upstream_side_are_ignored() {
    // GIVEN a proxy whose upstream address we know
    let (b, echo) = echo_server().await;
    let proxy = LinkProxy::bind(ProxyConfig::new(lo(), b)).await.unwrap();
    let up = proxy.upstream_addr().unwrap();
    let p = proxy.spawn();
    let addr = p.local_addr;
    let a = UdpSocket::bind(lo()).await.unwrap();
    assert!(ping(&a, addr, b"hi", Duration::from_secs(2))
        .await
        .is_some());
    // WHEN a stranger sends to the upstream socket
    let stranger = UdpSocket::bind(lo()).await.unwrap();
    stranger.send_to(b"spoof", up).await.unwrap();
    // THEN A does not receive it, and it is counted as stray
    let mut buf = [0u8; 64];
    assert!(timeout(Duration::from_millis(300), a.recv_from(&mut buf))
        .await
        .is_err());
    assert_eq!(p.handle.stats().stray, 1);
    let stats = p.stop().await;
    assert_eq!(stats.b_to_a.forwarded, 1, "{stats}");
    echo.abort();
}

#[tokio::test]
async fn a_cut_stops_all_traffic_and_restoring_it_resumes() {
    // GIVEN an echo server behind a proxy, working
    let (b, echo) = echo_server().await;
    let p = start(ProxyConfig::new(lo(), b)).await;
    let a = UdpSocket::bind(lo()).await.unwrap();
    let wait = Duration::from_millis(300);
    assert!(ping(&a, p.local_addr, b"before", Duration::from_secs(2))
        .await
        .is_some());
    // WHEN the link is cut THEN nothing comes back, and the drops are counted
    p.handle.cut(true);
    assert!(p.handle.is_cut(Direction::AToB) && p.handle.is_cut(Direction::BToA));
    for _ in 0..3 {
        assert_eq!(ping(&a, p.local_addr, b"during", wait).await, None);
    }
    assert_eq!(p.handle.stats().a_to_b.dropped_cut, 3);
    // WHEN it is restored THEN echoes come back again
    p.handle.cut(false);
    assert_eq!(
        ping(&a, p.local_addr, b"after", Duration::from_secs(2))
            .await
            .as_deref(),
        Some(&b"after"[..])
    );
    // WHEN only B->A is cut THEN A's datagrams still reach B but no reply returns
    p.handle.cut_direction(Direction::BToA, true);
    assert_eq!(ping(&a, p.local_addr, b"one-way", wait).await, None);
    let stats = p.stop().await;
    assert_eq!(stats.a_to_b.forwarded, 3, "{stats}");
    assert_eq!(stats.b_to_a.dropped_cut, 1, "{stats}");
    echo.abort();
}

#[tokio::test]
async fn a_cut_also_drops_datagrams_already_in_flight() {
    // GIVEN a 300 ms link with a datagram in flight
    let b = UdpSocket::bind(lo()).await.unwrap();
    let mut cfg = ProxyConfig::new(lo(), b.local_addr().unwrap());
    cfg.a_to_b.delay_ms = 300.0;
    let p = start(cfg).await;
    let a = UdpSocket::bind(lo()).await.unwrap();
    a.send_to(b"late", p.local_addr).await.unwrap();
    tokio::time::sleep(Duration::from_millis(50)).await;
    // WHEN the link is cut before it is due
    p.handle.cut(true);
    // THEN B never receives it
    let mut buf = [0u8; 16];
    assert!(timeout(Duration::from_millis(600), b.recv_from(&mut buf))
        .await
        .is_err());
    let stats = p.stop().await;
    assert_eq!(stats.a_to_b.dropped_cut, 1, "{stats}");
}

#[tokio::test]
async fn the_delay_queue_is_bounded() {
    // GIVEN a 500 ms link holding at most 10 datagrams
    let b = UdpSocket::bind(lo()).await.unwrap();
    let mut cfg = ProxyConfig::new(lo(), b.local_addr().unwrap());
    cfg.a_to_b.delay_ms = 500.0;
    cfg.queue_cap = 10;
    let p = start(cfg).await;
    let t0 = Instant::now();
    let rec = tokio::spawn(record(b, t0, Duration::from_millis(1200)));
    // WHEN 50 datagrams arrive at once
    let _a = send_numbered(p.local_addr, 50, Duration::ZERO, t0).await;
    let got = rec.await.unwrap();
    let stats = p.stop().await;
    // THEN the first 10 are delivered and 40 dropped as queue-full
    assert_eq!(stats.a_to_b.dropped_queue_full, 40, "{stats}");
    assert_eq!(
        got.iter().map(|g| g.0).collect::<Vec<_>>(),
        (0..10).collect::<Vec<_>>()
    );
}

#[tokio::test]
async fn bind_rejects_out_of_range_values() {
    // GIVEN 150% loss WHEN bound THEN a clear error naming the field
    let mut cfg = ProxyConfig::new(lo(), lo());
    cfg.b_to_a.loss = 1.5;
    let e = LinkProxy::bind(cfg).await.err().unwrap().to_string();
    assert!(e.contains("b_to_a.loss"), "{e}");
}
