//! The server's transport: the UDP links and TCP clients it sends on and reads from, the tlog of
//! everything sent and received, and the signing of outgoing frames. Socket readers are small
//! tasks that forward bytes over a channel and `select!` on shutdown (mini-redis style); sends
//! never block the loop: UDP `try_send_to`, TCP through a bounded per-client channel to a writer
//! task. What the packets say is not decided here (that is `dispatch` and `telemetry`).

use std::net::SocketAddr;
use std::sync::Arc;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream, UdpSocket};
use tokio::sync::{mpsc, watch};
use tokio::task::JoinSet;

use mavlink::Message;

use super::codec::{Encoder, Framer, Incoming};
use super::config::ServerConfig;
use super::error::AutopilotError;
use crate::contract::mav::{MavMessage, MavResult};
use crate::contract::signing::{unix_now_us, Signer, SigningKey};
use crate::contract::tlog::{TlogError, TlogWriter};

/// Per TCP client, packets queued before new ones are dropped (a stalled client).
const TCP_QUEUE: usize = 4096;

/// Where the server listens and sends.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Endpoints {
    pub links: Vec<LinkEndpoint>,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LinkEndpoint {
    pub name: String,
    /// "udp" or "tcp".
    pub transport: &'static str,
    pub local: SocketAddr,
    /// Where it sends before a peer talks to it (UDP).
    pub remote: Option<SocketAddr>,
}

impl Endpoints {
    /// The local address of the link called `name`.
    pub fn local(&self, name: &str) -> Option<SocketAddr> {
        self.links.iter().find(|l| l.name == name).map(|l| l.local)
    }
}

impl std::fmt::Display for Endpoints {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for l in &self.links {
            match (l.transport, l.remote) {
                ("tcp", _) => writeln!(f, "  {:<9} tcp server on {}", l.name, l.local)?,
                (_, Some(r)) => writeln!(
                    f,
                    "  {:<9} udp bound on {}, sending to {} (and to whoever talks to it)",
                    l.name, l.local, r
                )?,
                (_, None) => writeln!(
                    f,
                    "  {:<9} udp bound on {}, answering whoever talks to it",
                    l.name, l.local
                )?,
            }
        }
        Ok(())
    }
}

struct UdpLink {
    socket: Arc<UdpSocket>,
    /// The last peer that talked to us, else the configured send address. With a signing key,
    /// only a peer whose frame passed the signature check (a forger cannot steal the telemetry).
    remote: Option<SocketAddr>,
    enc: Encoder,
    /// Signs what this link sends (with a key).
    signer: Option<Signer>,
}

struct TcpClient {
    id: u64,
    tx: mpsc::Sender<Vec<u8>>,
    framer: Framer,
    enc: Encoder,
    signer: Option<Signer>,
}

/// Which link a packet came from / a reply goes to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum LinkId {
    Udp(usize),
    Tcp(u64),
}

/// What a reader task forwards to the loop.
pub(super) enum Inbound {
    Udp {
        link: usize,
        from: SocketAddr,
        bytes: Vec<u8>,
    },
    TcpData {
        id: u64,
        bytes: Vec<u8>,
    },
    TcpClosed {
        id: u64,
    },
}

/// Every link the server talks on, the tlog, and what was sent.
pub(super) struct Links {
    udp: Vec<UdpLink>,
    tcp: Option<TcpListener>,
    tcp_clients: Vec<TcpClient>,
    next_tcp_id: u64,
    tlog: Option<TlogWriter>,
    tlog_enc: Encoder,
    /// Wall-clock µs of simulated time 0 (tlog stamps are this plus simulated time).
    tlog_epoch_us: u64,
    scratch: Vec<u8>,
    /// Signs every frame sent (one [`Signer`] per link, its own link id).
    signing_key: Option<SigningKey>,
    /// Packets handed to a socket or a TCP writer.
    pub(super) packets_sent: u64,
    /// Outbound packets dropped (socket buffer full, stalled TCP client, cannot be signed).
    pub(super) send_drops: u64,
}

fn bind_err(addr: SocketAddr) -> impl FnOnce(std::io::Error) -> AutopilotError {
    move |source| AutopilotError::Bind { addr, source }
}

impl Links {
    /// Binds every UDP link and the TCP listener of `cfg` and opens its tlog; fails with the
    /// address that could not be bound or the tlog that could not be created.
    pub(super) async fn bind(
        cfg: &ServerConfig,
    ) -> Result<(Links, Vec<LinkEndpoint>), AutopilotError> {
        let mut udp = Vec::new();
        let mut links = Vec::new();
        for l in &cfg.udp_links {
            let s = UdpSocket::bind(l.bind).await.map_err(bind_err(l.bind))?;
            let local = s.local_addr().map_err(bind_err(l.bind))?;
            links.push(LinkEndpoint {
                name: l.name.clone(),
                transport: "udp",
                local,
                remote: l.send_to,
            });
            // Link ids 0.. for the UDP links in order; TCP clients take the ids after them.
            let link_id = udp.len() as u8;
            udp.push(UdpLink {
                socket: Arc::new(s),
                remote: l.send_to,
                enc: Encoder::new(),
                signer: cfg.signing_key.as_ref().map(|k| Signer::new(k, link_id)),
            });
        }
        let tcp = match cfg.tcp_listen {
            Some(a) => {
                let l = TcpListener::bind(a).await.map_err(bind_err(a))?;
                links.push(LinkEndpoint {
                    name: "tcp".into(),
                    transport: "tcp",
                    local: l.local_addr().map_err(bind_err(a))?,
                    remote: None,
                });
                Some(l)
            }
            None => None,
        };
        let tlog = match &cfg.tlog {
            Some(p) => Some(TlogWriter::create(p)?),
            None => None,
        };
        let links_out = Links {
            udp,
            tcp,
            tcp_clients: Vec::new(),
            next_tcp_id: 0,
            tlog,
            tlog_enc: Encoder::new(),
            tlog_epoch_us: unix_now_us(),
            scratch: Vec::with_capacity(512),
            signing_key: cfg.signing_key.clone(),
            packets_sent: 0,
            send_drops: 0,
        };
        Ok((links_out, links))
    }

    /// Starts a reader task per UDP link; hands the TCP listener (if any) to the caller's loop.
    pub(super) fn start_readers(
        &mut self,
        in_tx: &mpsc::Sender<Inbound>,
        stop_rx: &watch::Receiver<bool>,
        tasks: &mut JoinSet<()>,
    ) -> Option<TcpListener> {
        for (i, l) in self.udp.iter().enumerate() {
            tasks.spawn(udp_reader(
                i,
                l.socket.clone(),
                in_tx.clone(),
                stop_rx.clone(),
            ));
        }
        self.tcp.take()
    }

    /// Flushes the tlog; the number of records written (`None`: no tlog, or it was disabled).
    pub(super) fn flush_tlog(&mut self) -> Result<Option<u64>, TlogError> {
        match self.tlog.as_mut() {
            Some(t) => {
                t.flush()?;
                Ok(Some(t.records()))
            }
            None => Ok(None),
        }
    }

    /// Replies on UDP link `link` go to `from` from now on.
    pub(super) fn set_udp_remote(&mut self, link: usize, from: SocketAddr) {
        self.udp[link].remote = Some(from);
    }

    /// Appends bytes received from TCP client `id` to its framer (false: no such client).
    pub(super) fn tcp_push(&mut self, id: u64, bytes: &[u8]) -> bool {
        match self.tcp_clients.iter_mut().find(|c| c.id == id) {
            Some(c) => {
                c.framer.push(bytes);
                true
            }
            None => false,
        }
    }

    /// The next whole packet from TCP client `id` (`None`: none yet, or the client is gone),
    /// with the number of bad packets the framer skipped to find it.
    pub(super) fn tcp_next_packet(&mut self, id: u64) -> (Option<Incoming>, u64) {
        let Some(c) = self.tcp_clients.iter_mut().find(|c| c.id == id) else {
            return (None, 0);
        };
        let before = c.framer.bad_packets;
        let p = c.framer.next_packet();
        (p, c.framer.bad_packets - before)
    }

    /// Forgets TCP client `id` (its reader saw the connection close).
    pub(super) fn remove_tcp(&mut self, id: u64) {
        self.tcp_clients.retain(|c| c.id != id);
    }

    pub(super) fn tlog_write(&mut self, packet: &[u8], time_s: f64) {
        if let Some(t) = self.tlog.as_mut() {
            let us = self.tlog_epoch_us + (time_s * 1e6) as u64;
            if let Err(e) = t.write_packet(us, packet) {
                tracing::warn!("{e}; tlog disabled");
                self.tlog = None;
            }
        }
    }

    /// Sends `msg` on every link that has a peer (and logs it once).
    pub(super) fn broadcast(&mut self, msg: &MavMessage, time_s: f64) {
        if self.tlog.is_some() {
            let mut buf = std::mem::take(&mut self.scratch);
            buf.clear();
            self.tlog_enc.encode(msg, &mut buf);
            self.tlog_write(&buf, time_s);
            self.scratch = buf;
        }
        for i in 0..self.udp.len() {
            self.send_udp(i, msg);
        }
        for k in 0..self.tcp_clients.len() {
            self.send_tcp(k, msg);
        }
    }

    fn send_udp(&mut self, i: usize, msg: &MavMessage) {
        let l = &mut self.udp[i];
        let Some(to) = l.remote else { return };
        let mut buf = std::mem::take(&mut self.scratch);
        buf.clear();
        l.enc.encode(msg, &mut buf);
        if !sign_in_place(l.signer.as_mut(), &mut buf, msg.message_id()) {
            self.send_drops += 1;
            self.scratch = buf;
            return;
        }
        match l.socket.try_send_to(&buf, to) {
            Ok(_) => self.packets_sent += 1,
            Err(_) => self.send_drops += 1,
        }
        self.scratch = buf;
    }

    fn send_tcp(&mut self, k: usize, msg: &MavMessage) {
        let c = &mut self.tcp_clients[k];
        let mut buf = Vec::with_capacity(64);
        c.enc.encode(msg, &mut buf);
        if !sign_in_place(c.signer.as_mut(), &mut buf, msg.message_id()) {
            self.send_drops += 1;
            return;
        }
        match c.tx.try_send(buf) {
            Ok(()) => self.packets_sent += 1,
            Err(_) => self.send_drops += 1,
        }
    }

    /// Sends `msg` only on the link a request came from (and logs it).
    pub(super) fn reply(&mut self, link: LinkId, msg: &MavMessage, time_s: f64) {
        if self.tlog.is_some() {
            let mut buf = Vec::with_capacity(64);
            self.tlog_enc.encode(msg, &mut buf);
            self.tlog_write(&buf, time_s);
        }
        match link {
            LinkId::Udp(i) => self.send_udp(i, msg),
            LinkId::Tcp(id) => {
                if let Some(k) = self.tcp_clients.iter().position(|c| c.id == id) {
                    self.send_tcp(k, msg);
                }
            }
        }
    }

    pub(super) fn reply_raw_ack(
        &mut self,
        link: LinkId,
        command: u16,
        result: MavResult,
        time_s: f64,
    ) {
        let mut buf = Vec::with_capacity(16);
        let write = |enc: &mut Encoder, signer: Option<&mut Signer>, buf: &mut Vec<u8>| {
            buf.clear();
            enc.encode_ack_raw(command, result as u8, buf);
            // COMMAND_ACK is message 77; a frame the signer refuses is not sent.
            if !sign_in_place(signer, buf, 77) {
                buf.clear();
            }
        };
        match link {
            LinkId::Udp(i) => {
                let l = &mut self.udp[i];
                write(&mut l.enc, l.signer.as_mut(), &mut buf);
                if buf.is_empty() {
                    self.send_drops += 1;
                } else if let Some(to) = l.remote {
                    match l.socket.try_send_to(&buf, to) {
                        Ok(_) => self.packets_sent += 1,
                        Err(_) => self.send_drops += 1,
                    }
                }
            }
            LinkId::Tcp(id) => {
                if let Some(c) = self.tcp_clients.iter_mut().find(|c| c.id == id) {
                    write(&mut c.enc, c.signer.as_mut(), &mut buf);
                    if buf.is_empty() {
                        self.send_drops += 1;
                        return;
                    }
                    match c.tx.try_send(buf.clone()) {
                        Ok(()) => self.packets_sent += 1,
                        Err(_) => self.send_drops += 1,
                    }
                }
            }
        }
        self.tlog_write(&buf, time_s);
    }

    /// Serves a new TCP client (a reader and a writer task) and greets it with `greeting` at
    /// once (ArduPilot's heartbeat is what clients wait for).
    pub(super) fn add_tcp_client(
        &mut self,
        stream: TcpStream,
        in_tx: &mpsc::Sender<Inbound>,
        stop_rx: &watch::Receiver<bool>,
        tasks: &mut JoinSet<()>,
        greeting: &MavMessage,
    ) {
        let _ = stream.set_nodelay(true);
        let id = self.next_tcp_id;
        self.next_tcp_id += 1;
        let (rd, wr) = stream.into_split();
        let (tx, rx) = mpsc::channel::<Vec<u8>>(TCP_QUEUE);
        tasks.spawn(tcp_reader(id, rd, in_tx.clone(), stop_rx.clone()));
        tasks.spawn(tcp_writer(wr, rx, stop_rx.clone()));
        // Link ids after the UDP links' (wrapping: a stream is (system, component, link id), so
        // a reused id only matters to a verifier that sees two such clients of one sender).
        let link_id = (self.udp.len() as u64).wrapping_add(id) as u8;
        self.tcp_clients.push(TcpClient {
            id,
            tx,
            framer: Framer::new(),
            enc: Encoder::new(),
            signer: self.signing_key.as_ref().map(|k| Signer::new(k, link_id)),
        });
        let k = self.tcp_clients.len() - 1;
        self.send_tcp(k, greeting);
    }
}

/// Signs the unsigned frame in `buf` in place when the link has a signer (`msg_id` gives the
/// CRC's extra byte). False when it cannot be signed (then it must not be sent: a signed link
/// never sends unsigned frames); frames from our own encoder always can.
fn sign_in_place(signer: Option<&mut Signer>, buf: &mut Vec<u8>, msg_id: u32) -> bool {
    let Some(s) = signer else {
        return true;
    };
    match s.sign_frame(buf, MavMessage::extra_crc(msg_id), unix_now_us()) {
        Ok(signed) => {
            *buf = signed;
            true
        }
        Err(e) => {
            tracing::warn!("cannot sign outgoing message {msg_id}: {e}; not sent");
            false
        }
    }
}

pub(super) async fn accept(l: &Option<TcpListener>) -> std::io::Result<(TcpStream, SocketAddr)> {
    match l {
        Some(l) => l.accept().await,
        None => std::future::pending().await,
    }
}

async fn udp_reader(
    link: usize,
    socket: Arc<UdpSocket>,
    tx: mpsc::Sender<Inbound>,
    mut stop: watch::Receiver<bool>,
) {
    let mut buf = vec![0u8; 65_536];
    loop {
        tokio::select! {
            _ = stop.changed() => break,
            r = socket.recv_from(&mut buf) => match r {
                Ok((n, from)) => {
                    let bytes = buf[..n].to_vec();
                    if tx.send(Inbound::Udp { link, from, bytes }).await.is_err() {
                        break;
                    }
                }
                // ICMP port-unreachable / reset from a peer that went away: keep serving.
                Err(e) if matches!(
                    e.kind(),
                    std::io::ErrorKind::ConnectionRefused
                        | std::io::ErrorKind::ConnectionReset
                        | std::io::ErrorKind::Interrupted
                        | std::io::ErrorKind::WouldBlock
                ) => continue,
                // Anything else will not go away: stop reading this link rather than spin.
                Err(e) => {
                    tracing::warn!("link {link}: receive failed ({e}); no longer reading it");
                    break;
                }
            }
        }
    }
}

async fn tcp_reader(
    id: u64,
    mut rd: tokio::net::tcp::OwnedReadHalf,
    tx: mpsc::Sender<Inbound>,
    mut stop: watch::Receiver<bool>,
) {
    let mut buf = vec![0u8; 8192];
    loop {
        tokio::select! {
            _ = stop.changed() => break,
            r = rd.read(&mut buf) => match r {
                Ok(0) | Err(_) => {
                    let _ = tx.send(Inbound::TcpClosed { id }).await;
                    break;
                }
                Ok(n) => {
                    if tx.send(Inbound::TcpData { id, bytes: buf[..n].to_vec() }).await.is_err() {
                        break;
                    }
                }
            }
        }
    }
}

async fn tcp_writer(
    mut wr: tokio::net::tcp::OwnedWriteHalf,
    mut rx: mpsc::Receiver<Vec<u8>>,
    mut stop: watch::Receiver<bool>,
) {
    loop {
        tokio::select! {
            _ = stop.changed() => break,
            m = rx.recv() => match m {
                Some(bytes) => {
                    if wr.write_all(&bytes).await.is_err() {
                        break;
                    }
                }
                None => break,
            }
        }
    }
    let _ = wr.shutdown().await;
}
