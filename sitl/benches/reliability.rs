//! Link-fault and signing benchmarks: the cost of signing and verifying one MAVLink 2 frame
//! (the SITL verifies every inbound frame when a key is set), one impairment decision, and
//! datagram throughput through the loopback proxy.
//!
//! Run: `cargo bench -p qavoid-sitl --bench reliability`. Figures go in docs/PERFORMANCE.md.

use std::hint::black_box;
use std::net::SocketAddr;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use mavlink::dialects::ardupilotmega::{MavMessage, OBSTACLE_DISTANCE_DATA};
use mavlink::MavHeader;
use qavoid_sitl::contract::signing::{Signer, SigningKey, Verifier};
use qavoid_sitl::netem::{Impairment, JitterDist, LinkModel, LinkProxy, ProxyConfig};

/// 2026-01-01T00:00:00Z, µs.
const NOW_US: u64 = 1_767_225_600 * 1_000_000;

fn header() -> MavHeader {
    MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    }
}

/// The largest frame the SITL sends at rate: OBSTACLE_DISTANCE (72 sectors, 158 bytes).
fn obstacle_distance() -> MavMessage {
    MavMessage::OBSTACLE_DISTANCE(OBSTACLE_DISTANCE_DATA {
        distances: [1234; 72],
        increment: 5,
        min_distance: 10,
        max_distance: 1000,
        ..Default::default()
    })
}

fn signing(c: &mut Criterion) {
    let key = SigningKey::from_passphrase("bench");
    let msg = obstacle_distance();
    let mut g = c.benchmark_group("signing");
    g.throughput(Throughput::Elements(1));
    g.bench_function("sign OBSTACLE_DISTANCE", |b| {
        let mut signer = Signer::new(&key, 0);
        let mut out = Vec::with_capacity(300);
        let mut t = NOW_US;
        b.iter(|| {
            out.clear();
            t += 10;
            signer.encode(header(), black_box(&msg), t, &mut out);
            black_box(out.len())
        })
    });
    // Verification of fresh frames (each newer than the last, as on a live link).
    let mut signer = Signer::new(&key, 0);
    let frames: Vec<Vec<u8>> = (0..10_000u64)
        .map(|i| {
            let mut out = Vec::new();
            signer.encode(header(), &msg, NOW_US + i * 10, &mut out);
            out
        })
        .collect();
    g.bench_function("verify OBSTACLE_DISTANCE", |b| {
        let mut verifier = Verifier::new(&key, false);
        let mut i = 0usize;
        b.iter(|| {
            if i == frames.len() {
                verifier = Verifier::new(&key, false);
                i = 0;
            }
            let r = verifier.verify(black_box(&frames[i]), NOW_US + 100_000);
            i += 1;
            black_box(r.is_ok())
        })
    });
    g.finish();
}

fn impairment_model(c: &mut Criterion) {
    let imp = Impairment {
        loss: 0.2,
        delay_ms: 50.0,
        jitter_ms: 100.0,
        jitter_dist: JitterDist::Normal,
        duplicate: 0.01,
        reorder: 0.05,
        reorder_hold_ms: 30.0,
        in_order: true,
    };
    let mut m = LinkModel::new(imp, 1);
    c.bench_function("netem decide (all impairments on)", |b| {
        b.iter(|| black_box(m.decide()))
    });
}

/// Datagrams per second through a clean proxy (A -> proxy -> B), 100-byte datagrams sent in
/// bursts of 64 and all received before the next burst.
fn proxy_throughput(c: &mut Criterion) {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("a runtime for the benchmark");
    let lo: SocketAddr = "127.0.0.1:0".parse().expect("a literal address");
    let (a, b, proxy_addr, stop) = rt.block_on(async {
        let b = tokio::net::UdpSocket::bind(lo).await.expect("bind B");
        let proxy = LinkProxy::bind(ProxyConfig::new(lo, b.local_addr().expect("B addr")))
            .await
            .expect("bind proxy");
        let addr = proxy.local_addr();
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        tokio::spawn(proxy.run(async {
            let _ = rx.await;
        }));
        let a = tokio::net::UdpSocket::bind(lo).await.expect("bind A");
        (a, b, addr, tx)
    });
    let burst = 64u64;
    let mut g = c.benchmark_group("proxy");
    g.throughput(Throughput::Elements(burst));
    g.measurement_time(Duration::from_secs(5));
    g.bench_function("relay 64 x 100-byte datagrams", |bch| {
        let payload = [0u8; 100];
        let mut buf = [0u8; 256];
        bch.iter(|| {
            rt.block_on(async {
                for _ in 0..burst {
                    a.send_to(&payload, proxy_addr).await.expect("send");
                }
                for _ in 0..burst {
                    b.recv_from(&mut buf).await.expect("recv");
                }
            })
        })
    });
    g.finish();
    let _ = stop.send(());
}

criterion_group!(benches, signing, impairment_model, proxy_throughput);
criterion_main!(benches);
