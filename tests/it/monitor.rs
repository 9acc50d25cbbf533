//! The live monitor, end to end: `qavoid fly` with `--monitor` against the built-in SITL over
//! loopback, the page opened in a real headless Chromium (read back through the DevTools
//! protocol, screenshot saved), the event stream read with a plain HTTP client, and
//! `qavoid replay` of a flight's tlog.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use qavoid_sitl::autopilot::{Profile, Server, Spawn};

use crate::support::{loopback_config, start, trained, Running};

/// A `qavoid` process with a monitor, its URL and its stderr so far (drained on a thread so
/// the pipe never fills).
struct Flying {
    child: Child,
    url: String,
    stderr: std::sync::Arc<std::sync::Mutex<String>>,
}

impl Flying {
    /// Starts `qavoid ARGS --monitor 127.0.0.1:0` and waits for its "monitor: http://..." line.
    fn start(args: &[&str]) -> Flying {
        let mut child = Command::new(env!("CARGO_BIN_EXE_qavoid"))
            .args(args)
            .args(["--monitor", "127.0.0.1:0"])
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("qavoid starts");
        let mut err = BufReader::new(child.stderr.take().unwrap());
        let mut seen = String::new();
        let url = loop {
            let mut line = String::new();
            if err.read_line(&mut line).unwrap() == 0 {
                panic!("qavoid ended before its monitor was up:\n{seen}");
            }
            seen.push_str(&line);
            if let Some(i) = line.find("http://") {
                let rest = &line[i..];
                break rest[..rest.find(' ').unwrap_or(rest.len())]
                    .trim()
                    .to_string();
            }
        };
        let stderr = std::sync::Arc::new(std::sync::Mutex::new(seen));
        let sink = stderr.clone();
        std::thread::spawn(move || {
            let mut rest = String::new();
            let _ = err.read_to_string(&mut rest);
            sink.lock().unwrap().push_str(&rest);
        });
        Flying { child, url, stderr }
    }

    fn addr(&self) -> SocketAddr {
        self.url
            .trim_start_matches("http://")
            .trim_end_matches('/')
            .parse()
            .unwrap()
    }

    /// Waits for the process to end (at most `wait`) and returns its stdout and stderr.
    fn finish(mut self, wait: Duration) -> (bool, String, String) {
        let t0 = Instant::now();
        let status = loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                break s;
            }
            if t0.elapsed() > wait {
                let _ = self.child.kill();
                break self.child.wait().unwrap();
            }
            std::thread::sleep(Duration::from_millis(100));
        };
        let mut out = String::new();
        let _ = self.child.stdout.take().unwrap().read_to_string(&mut out);
        std::thread::sleep(Duration::from_millis(100));
        let err = self.stderr.lock().unwrap().clone();
        (status.success(), out, err)
    }
}

/// The built-in SITL (PX4 profile, paper world, 4x) on a free loopback port, a table trained
/// on that world saved in `dir`, and the `qavoid fly` arguments that fly them.
async fn sitl_and_fly_args(dir: &Path, steps: u32) -> (Running, Vec<String>) {
    let (opts, policy) = trained();
    let table = dir.join("qtable.json");
    policy.table.save(&table).unwrap();
    let mut cfg = loopback_config(Profile::Px4, &["offboard"], 4.0);
    // Spawned 2.2 m short of the north wall's inner face (north 16 m), facing it: every move
    // of the first decision (ahead, 45 deg left, 45 deg right) has a return closer than the
    // shield's 3.5 m in its cone, so the shield steps in whatever the table learned and however
    // the machine's load times the flight (a flight left to find an obstacle by itself met none
    // within 3.5 m in one CI run of 40 decisions).
    cfg.spawn = Some(Spawn {
        north_m: 13.8,
        east_m: 2.0,
        yaw_deg: 0.0,
    });
    let server = Server::bind(cfg, opts.world.clone(), opts.sim.clone())
        .await
        .unwrap();
    let running = start(server);
    let args = vec![
        "fly".to_string(),
        "--connect".into(),
        format!("udpout:{}", running.local("offboard")),
        "--qtable".into(),
        table.display().to_string(),
        "--world".into(),
        "configs/worlds/paper.toml".into(),
        "--steps".into(),
        steps.to_string(),
        // A wide shield threshold (with the spawn above, the first decision is shielded).
        "--shield-distance-m".into(),
        "3.5".into(),
        "--land-at-end".into(),
        "--log".into(),
        dir.join("decisions.jsonl").display().to_string(),
        "--tlog".into(),
        dir.join("flight.tlog").display().to_string(),
    ];
    (running, args)
}

/// A plain HTTP/1.1 GET; the status line, headers and body as text (read to the end or
/// until `wait` passes without a byte).
fn http_get(addr: SocketAddr, path: &str, headers: &str, wait: Duration) -> String {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(wait)).unwrap();
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n{headers}\r\n"
    )
    .unwrap();
    let mut out = Vec::new();
    let _ = s.read_to_end(&mut out);
    String::from_utf8_lossy(&out).into_owned()
}

/// Reads server-sent events from `/events` for `dur`: (event name, data) in order.
fn read_events(addr: SocketAddr, dur: Duration) -> Vec<(String, String)> {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    write!(
        s,
        "GET /events HTTP/1.1\r\nHost: {addr}\r\nAccept: text/event-stream\r\n\r\n"
    )
    .unwrap();
    let mut r = BufReader::new(s);
    let (mut events, mut name, mut data) = (Vec::new(), String::new(), String::new());
    let t0 = Instant::now();
    let mut line = String::new();
    while t0.elapsed() < dur {
        line.clear();
        match r.read_line(&mut line) {
            Ok(0) => break,
            Ok(_) => {}
            Err(_) => continue, // the read timeout: look at the clock again
        }
        let l = line.trim_end_matches(['\r', '\n']);
        if let Some(v) = l.strip_prefix("event: ") {
            name = v.to_string();
        } else if let Some(v) = l.strip_prefix("data: ") {
            data.push_str(v);
        } else if l.is_empty() && !name.is_empty() {
            events.push((std::mem::take(&mut name), std::mem::take(&mut data)));
        }
    }
    events
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_event_stream_reads_with_plain_http_at_10_hz_for_10_clients_and_commands_nothing() {
    // GIVEN `qavoid fly --monitor` flying the SITL
    let dir = tempfile::tempdir().unwrap();
    let (sitl, args) = sitl_and_fly_args(dir.path(), 30).await;
    let fly = tokio::task::spawn_blocking(move || {
        Flying::start(&args.iter().map(String::as_str).collect::<Vec<_>>())
    })
    .await
    .unwrap();
    let addr = fly.addr();
    assert!(addr.ip().is_loopback());
    // WHEN a client connects to the socket and never reads, and 10 clients read the stream
    let stuck = TcpStream::connect(addr).unwrap();
    let mut stuck_w = stuck.try_clone().unwrap();
    write!(stuck_w, "GET /events HTTP/1.1\r\nHost: {addr}\r\n\r\n").unwrap();
    let readers: Vec<_> = (0..10)
        .map(|_| std::thread::spawn(move || read_events(addr, Duration::from_secs(6))))
        .collect();
    let streams: Vec<_> = readers.into_iter().map(|r| r.join().unwrap()).collect();
    // THEN every client got the scene, the history and then frames at 10 Hz or more
    for ev in &streams {
        assert_eq!(
            ev.first().map(|e| e.0.as_str()),
            Some("scene"),
            "{:?}",
            ev.first()
        );
        assert_eq!(ev.get(1).map(|e| e.0.as_str()), Some("history"));
        let scene: serde_json::Value = serde_json::from_str(&ev[0].1).unwrap();
        assert_eq!(scene["scene"]["source"], "fly");
        assert!(!scene["scene"]["world"]["obstacles"]
            .as_array()
            .unwrap()
            .is_empty());
        assert_eq!(scene["scene"]["goals_ne_m"], serde_json::json!([]));
        let frames: Vec<serde_json::Value> = ev
            .iter()
            .filter(|e| e.0 == "frame")
            .map(|e| serde_json::from_str(&e.1).unwrap())
            .collect();
        assert!(frames.len() >= 50, "{} frames in 6 s", frames.len());
        let seqs: Vec<u64> = frames
            .iter()
            .map(|f| f["frame"]["seq"].as_u64().unwrap())
            .collect();
        assert!(seqs.windows(2).all(|w| w[1] > w[0]), "frames in order");
        let f = &frames.last().unwrap()["frame"];
        assert!(
            f["pose"]["n_m"].is_number() && f["beams"].as_u64().unwrap() > 0,
            "{f}"
        );
        assert!(
            f["mode"].is_string() && f["link"]["heartbeat_age_s"].is_number(),
            "{f}"
        );
    }
    // AND the stream is for our own page only, and there is nothing to POST to
    let mut s = TcpStream::connect(addr).unwrap();
    write!(
        s,
        "GET /ws HTTP/1.1\r\nHost: {addr}\r\nOrigin: http://evil.example\r\nUpgrade: websocket\r\n\
         Connection: Upgrade\r\nSec-WebSocket-Version: 13\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\r\n"
    )
    .unwrap();
    s.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
    let mut foreign = vec![0u8; 512];
    let n = s.read(&mut foreign).unwrap();
    let foreign = String::from_utf8_lossy(&foreign[..n]);
    assert!(foreign.starts_with("HTTP/1.1 403"), "{foreign}");
    let mut s = TcpStream::connect(addr).unwrap();
    write!(
        s,
        "POST / HTTP/1.1\r\nHost: {addr}\r\nContent-Length: 0\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut post = String::new();
    let _ = s.read_to_string(&mut post);
    assert!(post.starts_with("HTTP/1.1 405"), "{post}");
    // AND the flight ends normally although one client never read a byte
    let (ok, out, err) = tokio::task::spawn_blocking(move || fly.finish(Duration::from_secs(120)))
        .await
        .unwrap();
    drop(stuck);
    assert!(ok, "{out}\n{err}");
    assert!(out.contains("flight completed, landed"), "{out}");
    sitl.stop().await;
}

/// The Chromium of the distribution, if installed.
fn chromium() -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    ["chromium", "chromium-browser", "google-chrome"]
        .iter()
        .flat_map(|n| std::env::split_paths(&path).map(move |d| d.join(n)))
        .find(|p| p.is_file())
}

/// A DevTools protocol session with one page.
struct DevTools {
    ws: tungstenite::WebSocket<tungstenite::stream::MaybeTlsStream<TcpStream>>,
    id: u64,
}

impl DevTools {
    fn call(&mut self, method: &str, params: serde_json::Value) -> serde_json::Value {
        self.id += 1;
        let msg = serde_json::json!({"id": self.id, "method": method, "params": params});
        self.ws
            .send(tungstenite::Message::Text(msg.to_string().into()))
            .unwrap();
        loop {
            let m = self.ws.read().unwrap();
            if let tungstenite::Message::Text(t) = m {
                let v: serde_json::Value = serde_json::from_str(&t).unwrap();
                if v["id"] == self.id {
                    return v;
                }
            }
        }
    }

    fn eval(&mut self, js: &str) -> serde_json::Value {
        let r = self.call(
            "Runtime.evaluate",
            serde_json::json!({"expression": js, "returnByValue": true}),
        );
        r["result"]["result"]["value"].clone()
    }
}

/// Decodes standard base64 (the screenshot DevTools returns).
fn base64_decode(s: &str) -> Vec<u8> {
    let val = |c: u8| match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        _ => 63,
    };
    let bytes: Vec<u8> = s
        .bytes()
        .filter(|c| *c != b'=' && !c.is_ascii_whitespace())
        .collect();
    let mut out = Vec::with_capacity(bytes.len() * 3 / 4);
    for chunk in bytes.chunks(4) {
        let mut n = 0u32;
        for (i, c) in chunk.iter().enumerate() {
            n |= u32::from(val(*c)) << (18 - 6 * i);
        }
        out.extend_from_slice(&n.to_be_bytes()[1..chunk.len()]);
    }
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_page_in_a_real_browser_shows_the_vehicle_moving_the_q_values_and_a_shield_event() {
    let Some(chrome) = chromium() else {
        eprintln!(
            "\n********************************************************************\n\
             SKIPPED: no Chromium on PATH, so the monitor page was not opened in a\n\
             browser. Install it (Debian: apt-get install -y chromium); scripts/test-all\n\
             does so when it can.\n\
             ********************************************************************\n"
        );
        return;
    };
    // GIVEN `qavoid fly --monitor` flying the SITL with a wide shield threshold
    let dir = tempfile::tempdir().unwrap();
    let (sitl, args) = sitl_and_fly_args(dir.path(), 40).await;
    let fly = tokio::task::spawn_blocking(move || {
        Flying::start(&args.iter().map(String::as_str).collect::<Vec<_>>())
    })
    .await
    .unwrap();
    // WHEN the page is opened in headless Chromium
    let profile = dir.path().join("chromium");
    let mut browser = Command::new(&chrome)
        .args([
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--no-first-run",
            "--window-size=1100,1000",
            "--remote-debugging-port=0",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg(&fly.url)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("chromium starts");
    let mut err = BufReader::new(browser.stderr.take().unwrap());
    let devtools_port = loop {
        let mut line = String::new();
        assert!(
            err.read_line(&mut line).unwrap() > 0,
            "chromium ended early"
        );
        if let Some(i) = line.find("ws://127.0.0.1:") {
            let rest = &line[i + "ws://127.0.0.1:".len()..];
            break rest[..rest.find('/').unwrap()].parse::<u16>().unwrap();
        }
    };
    std::thread::spawn(move || {
        let mut sink = String::new();
        let _ = err.read_to_string(&mut sink);
    });
    let list = http_get(
        SocketAddr::from(([127, 0, 0, 1], devtools_port)),
        "/json/list",
        "",
        Duration::from_secs(5),
    );
    let body = &list[list.find("\r\n\r\n").unwrap() + 4..];
    let pages: serde_json::Value = serde_json::from_str(body.trim()).unwrap();
    let ws_url = pages
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["type"] == "page")
        .and_then(|p| p["webSocketDebuggerUrl"].as_str())
        .unwrap()
        .to_string();
    let (ws, _) = tungstenite::connect(ws_url.as_str()).unwrap();
    let mut dt = DevTools { ws, id: 0 };
    // THEN within the flight the DOM shows the vehicle moved, the Q-values changed and a
    // shield event, read from the page's own tallies and its elements
    let t0 = Instant::now();
    let facts = loop {
        let f = dt.eval("JSON.stringify(document.getElementById('facts').dataset)");
        let f: serde_json::Value = serde_json::from_str(f.as_str().unwrap_or("{}")).unwrap();
        let num = |k: &str| {
            f[k].as_str()
                .and_then(|v| v.parse::<f64>().ok())
                .unwrap_or(0.0)
        };
        if num("movedM") > 2.0 && num("qChanges") >= 2.0 && num("shieldEvents") >= 1.0 {
            break f;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(150),
            "the page never showed it all: {f}"
        );
        std::thread::sleep(Duration::from_millis(500));
    };
    let shield_items = dt.eval("document.querySelectorAll('#events li.shield').length");
    assert!(shield_items.as_u64().unwrap() >= 1, "{facts}");
    let q_text = dt.eval("document.getElementById('qtable').dataset.q");
    assert_eq!(q_text.as_str().unwrap().split(',').count(), 3, "{q_text}");
    let conn = dt.eval("document.getElementById('conn').textContent");
    assert_eq!(conn, "live");
    // AND a screenshot is taken (and looked at: docs/FLYING.md shows one)
    let shot = dt.call(
        "Page.captureScreenshot",
        serde_json::json!({"format": "png"}),
    );
    let png = base64_decode(shot["result"]["data"].as_str().unwrap());
    assert_eq!(&png[..4], b"\x89PNG");
    let path = Path::new(env!("CARGO_TARGET_TMPDIR")).join("monitor-screenshot.png");
    std::fs::write(&path, &png).unwrap();
    eprintln!("monitor screenshot: {}", path.display());
    let _ = browser.kill();
    let _ = browser.wait();
    let (ok, out, err) = tokio::task::spawn_blocking(move || fly.finish(Duration::from_secs(120)))
        .await
        .unwrap();
    assert!(ok, "{out}\n{err}");
    sitl.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn replay_of_a_flights_tlog_shows_the_same_flight_and_a_truncated_one_says_where_it_stopped()
{
    // GIVEN a flight's tlog and decision log (`qavoid fly` against the SITL)
    let dir = tempfile::tempdir().unwrap();
    let (sitl, args) = sitl_and_fly_args(dir.path(), 15).await;
    let out = tokio::task::spawn_blocking(move || {
        Command::new(env!("CARGO_BIN_EXE_qavoid"))
            .args(&args)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .unwrap()
    })
    .await
    .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    sitl.stop().await;
    // (its picture, not asked for, went beside the decision log, not into the working directory)
    assert!(dir.path().join("decisions.png").is_file());
    let tlog = dir.path().join("flight.tlog");
    let decisions: Vec<serde_json::Value> =
        std::fs::read_to_string(dir.path().join("decisions.jsonl"))
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .filter(|v: &serde_json::Value| v["event"] == "decision")
            .collect();
    assert_eq!(decisions.len(), 15);
    // WHEN it is replayed on the monitor at 20x
    let t = tlog.display().to_string();
    let replay = tokio::task::spawn_blocking(move || {
        Flying::start(&[
            "replay",
            &t,
            "--speed",
            "20",
            "--world",
            "configs/worlds/paper.toml",
        ])
    })
    .await
    .unwrap();
    let addr = replay.addr();
    let t0 = Instant::now();
    let frames = loop {
        let h = http_get(addr, "/history.json", "", Duration::from_secs(5));
        let body = &h[h.find("\r\n\r\n").unwrap() + 4..];
        let v: serde_json::Value = serde_json::from_str(body).unwrap();
        let frames: Vec<serde_json::Value> = v["frames"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f["frame"].clone())
            .collect();
        if frames.last().is_some_and(|f| f["phase"] == "replay done") {
            break frames;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the replay never ended"
        );
        std::thread::sleep(Duration::from_millis(300));
    };
    let (_, stdout, _) = tokio::task::spawn_blocking(move || replay.finish(Duration::ZERO))
        .await
        .unwrap();
    // THEN every decision's pose is on the replayed path, with the vehicle's heading
    for d in &decisions {
        let (n, e) = (
            d["pose"]["pos_ned_m"][0].as_f64().unwrap(),
            d["pose"]["pos_ned_m"][1].as_f64().unwrap(),
        );
        let nearest = frames
            .iter()
            .filter_map(|f| Some((f["pose"]["n_m"].as_f64()?, f["pose"]["e_m"].as_f64()?)))
            .map(|(fn_, fe)| ((fn_ - n).powi(2) + (fe - e).powi(2)).sqrt())
            .fold(f64::INFINITY, f64::min);
        assert!(
            nearest < 0.3,
            "decision at ({n:.2}, {e:.2}): nearest replayed pose {nearest:.2} m"
        );
    }
    assert!(frames
        .iter()
        .any(|f| f["mode"] == "OFFBOARD" && f["armed"] == true));
    assert!(frames
        .iter()
        .any(|f| f["returns"].as_array().is_some_and(|r| !r.is_empty())));
    assert!(stdout.contains("replayed "), "{stdout}");
    // WHEN it is replayed with the flown table, as trained and as loaded and saved again,
    // each writing what it would have decided
    let v2 = dir.path().join("qtable-v2.json");
    qavoid::flight::policy::table::DesignTable::load(&dir.path().join("qtable.json"))
        .unwrap()
        .save(&v2)
        .unwrap();
    let mut what_ifs = Vec::new();
    for (name, table) in [("v1", dir.path().join("qtable.json")), ("v2", v2)] {
        let log = dir.path().join(format!("what-if-{name}.jsonl"));
        let o = crate::support::qavoid(&[
            "replay",
            tlog.to_str().unwrap(),
            "--qtable",
            table.to_str().unwrap(),
            "--shield-distance-m",
            "3.5",
            "--world",
            "configs/worlds/paper.toml",
            "--log",
            log.to_str().unwrap(),
        ]);
        let out = String::from_utf8_lossy(&o.stdout).into_owned();
        assert!(o.status.success(), "{out}\n{}", crate::support::stderr(&o));
        assert!(out.contains("would have decided"), "{out}");
        let lines: Vec<serde_json::Value> = std::fs::read_to_string(&log)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        what_ifs.push(lines);
    }
    // THEN both formats decide alike, at every scan (more often than the flight decided)
    let strip = |v: &serde_json::Value| {
        let mut v = v.clone();
        v.as_object_mut().unwrap().remove("t_s");
        v
    };
    assert_eq!(what_ifs[0].len(), what_ifs[1].len());
    assert!(what_ifs[0]
        .iter()
        .map(strip)
        .eq(what_ifs[1].iter().map(strip)));
    assert!(
        what_ifs[0].len() > decisions.len(),
        "{} decisions",
        what_ifs[0].len()
    );
    // AND at each scan the flight decided on, the replay decided what the flight did: the
    // same decision rule on the same scan and pose (matched by pose and scan summary)
    // AND at each scan the flight decided on, the replay read the same state and the table
    // chose the same; where the replay's pose at that scan is the flight's (the flight may
    // decide on a tick, a pose update after the scan), the decision rule flew the same move
    let pos = |v: &serde_json::Value| -> Vec<f64> {
        v["pose"]["pos_ned_m"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let mut same_pose = 0;
    for d in &decisions {
        let (p, yaw) = (pos(d), d["pose"]["yaw_rad"].as_f64().unwrap());
        let gap = |w: &serde_json::Value| {
            let q = pos(w);
            let dyaw = (w["pose"]["yaw_rad"].as_f64().unwrap() - yaw).abs();
            ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2)).sqrt() + dyaw
        };
        let w = what_ifs[0]
            .iter()
            .filter(|w| w["scan"] == d["scan"])
            .min_by(|a, b| gap(a).total_cmp(&gap(b)))
            .unwrap_or_else(|| panic!("no replayed decision on the flight's scan: {d}"));
        for k in ["state_id", "greedy_action"] {
            assert_eq!(w[k], d[k], "{k}: replay {w} vs flight {d}");
        }
        if gap(w) < 0.01 {
            same_pose += 1;
            for k in ["action", "shield_override", "fence_override"] {
                assert_eq!(w[k], d[k], "{k}: replay {w} vs flight {d}");
            }
        }
    }
    // (8 of 15 when this was written; the rest were decided on a tick after a pose update,
    // and under a loaded machine (the whole suite on 2 cores) fewer than 3 matched: how many
    // share the pose is timing, that they agree where they do is the check)
    assert!(
        same_pose >= 1,
        "{same_pose} of {} at the same pose",
        decisions.len()
    );
    // GIVEN the same tlog cut in the middle of its last record
    let recs = qavoid_sitl::contract::tlog::read_checked(&tlog).unwrap();
    let whole: u64 = recs.iter().map(|r| 8 + r.packet.len() as u64).sum();
    let last_start = whole - 8 - recs.last().unwrap().packet.len() as u64;
    let cut = dir.path().join("cut.tlog");
    let bytes = std::fs::read(&tlog).unwrap();
    std::fs::write(&cut, &bytes[..(last_start + 12) as usize]).unwrap();
    // WHEN it is replayed
    let o = crate::support::qavoid(&["replay", cut.to_str().unwrap()]);
    // THEN it plays every whole record and names the record and the byte where it stopped
    let (out, err) = (
        String::from_utf8_lossy(&o.stdout),
        crate::support::stderr(&o),
    );
    assert!(o.status.success(), "{out}\n{err}");
    assert!(
        out.contains(&format!("replayed {} records", recs.len() - 1)),
        "{out}"
    );
    assert!(
        err.contains(&format!("stopped at record {}", recs.len()))
            && err.contains(&format!("truncated record at byte {last_start}")),
        "{err}"
    );
}
