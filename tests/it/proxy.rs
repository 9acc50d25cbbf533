//! `qavoid proxy` as a user runs it: bad values exit 2 with the flag named; a running proxy
//! relays and prints its counters when interrupted.

use std::io::{BufRead, BufReader, Read};
use std::net::UdpSocket;
use std::process::{Command, Stdio};
use std::time::Duration;

fn qavoid() -> Command {
    Command::new(env!("CARGO_BIN_EXE_qavoid"))
}

#[test]
fn out_of_range_loss_exits_2_naming_the_flag() {
    // GIVEN a loss of 2 WHEN the proxy is started
    let out = qavoid()
        .args([
            "proxy",
            "--listen",
            "127.0.0.1:0",
            "--forward",
            "127.0.0.1:9",
            "--loss",
            "2",
        ])
        .output()
        .unwrap();
    // THEN exit code 2 and the message names --loss and its range
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--loss 2") && err.contains("0..=1"), "{err}");
}

#[test]
fn a_running_proxy_relays_and_prints_its_counters_at_interrupt() {
    // GIVEN an echo server and `qavoid proxy` in front of it on a free port
    let echo = UdpSocket::bind("127.0.0.1:0").unwrap();
    let echo_addr = echo.local_addr().unwrap();
    std::thread::spawn(move || {
        let mut buf = [0u8; 512];
        while let Ok((n, from)) = echo.recv_from(&mut buf) {
            let _ = echo.send_to(&buf[..n], from);
        }
    });
    let mut child = qavoid()
        .args([
            "proxy",
            "--listen",
            "127.0.0.1:0",
            "--forward",
            &echo_addr.to_string(),
            "--delay-ms",
            "5",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut stdout = BufReader::new(child.stdout.take().unwrap());
    let mut first = String::new();
    stdout.read_line(&mut first).unwrap();
    let addr = first
        .split_whitespace()
        .nth(3)
        .and_then(|a| a.trim_end_matches(',').parse::<std::net::SocketAddr>().ok())
        .unwrap_or_else(|| panic!("no address in {first:?}"));
    // WHEN a client pings through it 3 times
    let a = UdpSocket::bind("127.0.0.1:0").unwrap();
    a.set_read_timeout(Some(Duration::from_secs(3))).unwrap();
    for i in 0..3u8 {
        a.send_to(&[i], addr).unwrap();
        let mut buf = [0u8; 8];
        let (n, _) = a.recv_from(&mut buf).unwrap();
        // THEN each echo comes back
        assert_eq!(&buf[..n], &[i]);
    }
    // WHEN interrupted (as Ctrl-C does)
    let st = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let mut rest = String::new();
    stdout.read_to_string(&mut rest).unwrap();
    let status = child.wait().unwrap();
    // THEN it exits cleanly and prints both directions' counters
    assert!(status.success(), "{status:?}");
    assert!(rest.contains("A->B: received 3, forwarded 3"), "{rest}");
    assert!(rest.contains("B->A: received 3, forwarded 3"), "{rest}");
}
