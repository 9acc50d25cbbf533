//! What several test modules need to fly the companion against the built-in SITL: a trained
//! table, the SITL started on free loopback ports and stopped, and a companion link opened
//! and waiting for its autopilot.
//!
//! Only the harness lives here; what a test checks (and its GIVEN / WHEN / THEN) stays in its
//! module.

use std::net::SocketAddr;
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use qavoid::flight::link::address::Address;
use qavoid::flight::link::connection::Link;
use qavoid::flight::link::telemetry::AutopilotId;
use qavoid::flight::policy::design_policy::DesignPolicy;
use qavoid::offline::train::paper::{train, TrainOptions};
use qavoid_sitl::autopilot::{
    AutopilotError, Endpoints, Profile, RunStats, Server, ServerConfig, UdpLinkConfig,
};
use qavoid_sitl::contract::signing::SigningKey;
use tokio::sync::oneshot;
use tokio::task::JoinHandle;

/// A table trained on the paper world (the demo's recipe: seed 1, Table I).
pub fn trained() -> (TrainOptions, DesignPolicy) {
    let opts = TrainOptions::from_files(Path::new("configs/paper.toml"), None, 1).unwrap();
    let r = train(&opts, &mut |_| {}).unwrap();
    (opts, DesignPolicy::new(r.table))
}

/// A `profile` server config with one UDP link per name in `links`, each bound to a free
/// loopback port and answering whoever talks to it, no TCP listener, at `speedup`.
pub fn loopback_config(profile: Profile, links: &[&str], speedup: f64) -> ServerConfig {
    let mut cfg = ServerConfig::new(profile, 0);
    cfg.udp_links = links
        .iter()
        .map(|name| UdpLinkConfig {
            name: (*name).into(),
            bind: "127.0.0.1:0".parse().unwrap(),
            send_to: None,
        })
        .collect();
    cfg.tcp_listen = None;
    cfg.speedup = speedup;
    cfg
}

/// A SITL server task and the shutdown signal it `select!`s on.
pub struct Running {
    stop: oneshot::Sender<()>,
    task: JoinHandle<Result<RunStats, AutopilotError>>,
    /// Where it listens and sends, taken before it started.
    pub endpoints: Endpoints,
}

impl Running {
    /// The local address of the link named `name` ("offboard", "gcs", "tcp").
    pub fn local(&self, name: &str) -> SocketAddr {
        self.endpoints
            .local(name)
            .unwrap_or_else(|| panic!("the SITL has no link named {name}"))
    }

    /// Signals shutdown and returns the run's counters; panics if it takes over 5 s, panicked
    /// or ended in an error (each a failed test).
    pub async fn stop(self) -> RunStats {
        let _ = self.stop.send(());
        tokio::time::timeout(Duration::from_secs(5), self.task)
            .await
            .expect("the SITL stops within 5 s")
            .expect("the SITL task did not panic")
            .expect("the SITL ran without error")
    }
}

/// Runs `server` on the test's runtime until [`Running::stop`].
pub fn start(server: Server) -> Running {
    let endpoints = server.endpoints();
    let (stop, rx) = oneshot::channel::<()>();
    let task = tokio::spawn(server.run(async move {
        let _ = rx.await;
    }));
    Running {
        stop,
        task,
        endpoints,
    }
}

/// A companion-side link to `addr` as `system_id` (signing with `key`, logging to `tlog`), its
/// heartbeat task started, once the autopilot was heard (within `wait_s`).
pub async fn open_link(
    addr: &Address,
    system_id: u8,
    tlog: Option<&Path>,
    key: Option<&SigningKey>,
    wait_s: f64,
) -> (Arc<Link>, JoinHandle<()>, AutopilotId) {
    let link = Link::open_signed(addr, system_id, None, tlog, key)
        .await
        .unwrap();
    let hb = link.start_heartbeat();
    let id = link.wait_autopilot(wait_s).await.unwrap();
    (link, hb, id)
}

/// Runs the built `qavoid` binary with `args` from the crate root (where `configs/` is).
pub fn qavoid(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_qavoid"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("the qavoid binary runs")
}

/// A finished command's stderr as text.
pub fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Reads `child`'s piped stderr up to the first line containing `needle` (or its end), and
/// hands back the reader: the rest of the output stays readable and the pipe stays open.
pub fn read_stderr_until(
    child: &mut std::process::Child,
    needle: &str,
) -> std::io::BufReader<std::process::ChildStderr> {
    let mut err = std::io::BufReader::new(child.stderr.take().expect("stderr is piped"));
    let mut line = String::new();
    while std::io::BufRead::read_line(&mut err, &mut line).unwrap() > 0 && !line.contains(needle) {
        line.clear();
    }
    err
}

/// `qavoid train --config CONFIG --episodes N -q --out DIR/NAME` (a brief training), asserted to
/// succeed: the table it wrote.
pub fn train_briefly(
    dir: &std::path::Path,
    name: &str,
    config: &str,
    episodes: &str,
) -> std::path::PathBuf {
    let out = dir.join(name);
    let o = qavoid(&[
        "train",
        "--config",
        config,
        "--episodes",
        episodes,
        "-q",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{name}: {}", stderr(&o));
    trained_table(&out)
}

/// The table `qavoid train` wrote under `out` (one seed: `out/qtable.json` or
/// `out/seed-1/qtable.json`).
pub fn trained_table(out: &std::path::Path) -> std::path::PathBuf {
    [out.join("qtable.json"), out.join("seed-1/qtable.json")]
        .into_iter()
        .find(|p| p.is_file())
        .unwrap_or_else(|| panic!("no qtable.json under {}", out.display()))
}
