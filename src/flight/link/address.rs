//! MAVLink address strings, as rust-mavlink and MAVProxy users know them, validated once.
//!
//! Accepted: `udpin:HOST:PORT` (listen; what a PX4 SITL sends to), `udpout:HOST:PORT`,
//! `tcpout:HOST:PORT` (ArduPilot SITL: 5760), `tcpin:HOST:PORT`, `serial:DEVICE:BAUD`. The
//! spellings users copy from MAVSDK and pymavlink mean here what they mean there:
//! MAVSDK's `udpin://`, `udpout://`, `tcpout://`, `tcpin://`, `serial://` (the `//` dropped),
//! MAVSDK's older `udp://[HOST]:PORT` (listen; an empty host is every interface, `[::1]` a
//! bracketed IPv6 host) and `tcp://HOST:PORT` (connect), pymavlink's `udp:HOST:PORT` (listen,
//! as `mavutil.mavlink_connection`) and `tcp:HOST:PORT` (connect). An address without a scheme
//! (`127.0.0.1:14540`) is refused as such, with the two forms it could mean.

use std::fmt;
use std::str::FromStr;

/// A validated MAVLink connection address.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Address {
    /// Listen for UDP packets on `host:port`; can send only after a peer has sent to us.
    UdpIn { host: String, port: u16 },
    /// Send UDP packets to `host:port` (and receive the replies).
    UdpOut { host: String, port: u16 },
    /// Connect to a TCP server.
    TcpOut { host: String, port: u16 },
    /// Accept one TCP client.
    TcpIn { host: String, port: u16 },
    /// A serial port (USB or UART) at a baud rate.
    Serial { device: String, baud: u32 },
}

/// Why an address string was refused; the message says what to write instead.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("bad MAVLink address `{input}`: {reason} (expected udpin:0.0.0.0:14540, udpout:HOST:PORT, tcpout:127.0.0.1:5760, tcpin:HOST:PORT or serial:/dev/ttyACM0:921600)")]
pub struct AddressError {
    pub input: String,
    pub reason: String,
}

impl Address {
    /// The string rust-mavlink's `connect_async` takes.
    pub fn to_mavlink_string(&self) -> String {
        self.to_string()
    }

    /// Whether this side must wait for the peer to speak first (a `udpin` socket has nobody
    /// to send to until a packet arrives).
    pub fn waits_for_peer(&self) -> bool {
        matches!(self, Address::UdpIn { .. })
    }
}

impl fmt::Display for Address {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // An IPv6 host is bracketed, as socket addresses write it (`[::1]:14540`).
        let b = |h: &str| {
            if h.contains(':') {
                format!("[{h}]")
            } else {
                h.to_string()
            }
        };
        match self {
            Address::UdpIn { host, port } => write!(f, "udpin:{}:{port}", b(host)),
            Address::UdpOut { host, port } => write!(f, "udpout:{}:{port}", b(host)),
            Address::TcpOut { host, port } => write!(f, "tcpout:{}:{port}", b(host)),
            Address::TcpIn { host, port } => write!(f, "tcpin:{}:{port}", b(host)),
            Address::Serial { device, baud } => write!(f, "serial:{device}:{baud}"),
        }
    }
}

impl FromStr for Address {
    type Err = AddressError;

    fn from_str(input: &str) -> Result<Self, Self::Err> {
        let err = |reason: &str| AddressError {
            input: input.to_string(),
            reason: reason.to_string(),
        };
        let s = input.trim();
        let (scheme, rest) = s
            .split_once(':')
            .ok_or_else(|| err("missing the `scheme:` prefix"))?;
        let scheme = scheme.to_ascii_lowercase();
        if !KNOWN_SCHEMES.contains(&scheme.as_str()) && looks_like_host_port(s) {
            return Err(err(&format!(
                "missing the scheme: `udpin:{s}` listens there, `udpout:{s}` sends there"
            )));
        }
        // MAVSDK writes `udpin://0.0.0.0:14540` and `serial:///dev/ttyACM0:57600`.
        let rest = rest.strip_prefix("//").unwrap_or(rest);
        let (head, tail) = rest
            .rsplit_once(':')
            .ok_or_else(|| err("missing `:PORT` (or `:BAUD` for serial)"))?;
        // MAVSDK's `udp://:14540` listens on every interface; `[::1]` is a bracketed IPv6 host.
        let head = match head.strip_prefix('[').and_then(|h| h.strip_suffix(']')) {
            Some(h) => h,
            None if head.is_empty() && scheme == "udp" => "0.0.0.0",
            None => head,
        };
        if head.is_empty() {
            return Err(err("missing the host (or device)"));
        }
        if scheme == "serial" {
            let baud: u32 = tail
                .parse()
                .map_err(|_| err(&format!("baud rate `{tail}` is not a number")))?;
            if baud == 0 {
                return Err(err("baud rate must be > 0"));
            }
            return Ok(Address::Serial {
                device: head.to_string(),
                baud,
            });
        }
        let port: u16 = tail
            .parse()
            .map_err(|_| err(&format!("port `{tail}` is not a number in 0..=65535")))?;
        let host = head.to_string();
        match scheme.as_str() {
            // `udp` listens in MAVSDK (`udp://`) and in pymavlink (`udp:`) alike.
            "udpin" | "udp" => Ok(Address::UdpIn { host, port }),
            "udpout" => Ok(Address::UdpOut { host, port }),
            "tcpout" | "tcp" => Ok(Address::TcpOut { host, port }),
            "tcpin" => Ok(Address::TcpIn { host, port }),
            other => Err(err(&format!("unknown scheme `{other}`"))),
        }
    }
}

/// Every scheme [`Address::from_str`] knows.
const KNOWN_SCHEMES: [&str; 7] = ["udpin", "udpout", "udp", "tcpout", "tcp", "tcpin", "serial"];

/// `HOST:PORT` with no scheme: a host (an IPv4 address, `localhost`, a name, `[v6]`) and a
/// port number, such as `127.0.0.1:14540`.
fn looks_like_host_port(s: &str) -> bool {
    let Some((host, port)) = s.rsplit_once(':') else {
        return false;
    };
    let host_ok = !host.is_empty()
        && !host.contains("//")
        && (host.starts_with('[')
            || host
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '.' || c == '-'));
    host_ok && !port.is_empty() && port.chars().all(|c| c.is_ascii_digit())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_every_documented_form() {
        let cases = [
            ("udpin:0.0.0.0:14540", "udpin:0.0.0.0:14540"),
            ("udpout:127.0.0.1:14580", "udpout:127.0.0.1:14580"),
            ("tcpout:127.0.0.1:5760", "tcpout:127.0.0.1:5760"),
            ("serial:/dev/ttyACM0:921600", "serial:/dev/ttyACM0:921600"),
            ("udpin://0.0.0.0:14540", "udpin:0.0.0.0:14540"),
            ("serial:///dev/ttyUSB0:57600", "serial:/dev/ttyUSB0:57600"),
            // MAVSDK's spellings, as they mean there
            ("udpout://127.0.0.1:14580", "udpout:127.0.0.1:14580"),
            ("tcpout://127.0.0.1:5760", "tcpout:127.0.0.1:5760"),
            ("tcp://127.0.0.1:5760", "tcpout:127.0.0.1:5760"),
            ("udp://:14540", "udpin:0.0.0.0:14540"),
            ("udp://[::1]:14540", "udpin:[::1]:14540"),
            ("udp://127.0.0.1:14540", "udpin:127.0.0.1:14540"),
            // pymavlink's: `udp:` listens, `tcp:` connects
            ("udp:0.0.0.0:14540", "udpin:0.0.0.0:14540"),
            ("tcp:localhost:5760", "tcpout:localhost:5760"),
        ];
        for (given, want) in cases {
            let a: Address = given.parse().unwrap();
            assert_eq!(a.to_mavlink_string(), want, "{given}");
        }
        assert!("udpin:0.0.0.0:14540"
            .parse::<Address>()
            .unwrap()
            .waits_for_peer());
    }

    #[test]
    fn bad_addresses_are_clear_errors() {
        for (given, says) in [
            ("14540", "scheme"),
            ("udpin:0.0.0.0", "missing `:PORT`"),
            ("udpin:0.0.0.0:99999", "port `99999`"),
            ("quic:1.2.3.4:5", "unknown scheme `quic`"),
            ("serial:/dev/ttyACM0:fast", "baud rate `fast`"),
            ("tcpout::5760", "missing the host"),
            (
                "127.0.0.1:14540",
                "missing the scheme: `udpin:127.0.0.1:14540` listens there",
            ),
            ("localhost:5760", "missing the scheme"),
        ] {
            let e = given.parse::<Address>().unwrap_err().to_string();
            assert!(e.contains(says), "{given}: {e}");
            assert!(e.contains("expected udpin:"), "{e}");
        }
    }
}
