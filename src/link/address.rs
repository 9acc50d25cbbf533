//! MAVLink address strings, as rust-mavlink and MAVProxy users know them, validated once.
//!
//! Accepted: `udpin:HOST:PORT` (listen; what a PX4 SITL sends to), `udpout:HOST:PORT`,
//! `tcpout:HOST:PORT` (ArduPilot SITL: 5760), `tcpin:HOST:PORT`, `serial:DEVICE:BAUD`. MAVSDK's
//! `scheme://` spelling is accepted too and normalised, because users copy it from MAVSDK docs.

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
        match self {
            Address::UdpIn { host, port } => write!(f, "udpin:{host}:{port}"),
            Address::UdpOut { host, port } => write!(f, "udpout:{host}:{port}"),
            Address::TcpOut { host, port } => write!(f, "tcpout:{host}:{port}"),
            Address::TcpIn { host, port } => write!(f, "tcpin:{host}:{port}"),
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
        // MAVSDK writes `udpin://0.0.0.0:14540` and `serial:///dev/ttyACM0:57600`.
        let rest = rest.strip_prefix("//").unwrap_or(rest);
        let (head, tail) = rest
            .rsplit_once(':')
            .ok_or_else(|| err("missing `:PORT` (or `:BAUD` for serial)"))?;
        if head.is_empty() {
            return Err(err("missing the host (or device)"));
        }
        let scheme = scheme.to_ascii_lowercase();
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
            "udpin" => Ok(Address::UdpIn { host, port }),
            "udpout" | "udp" => Ok(Address::UdpOut { host, port }),
            "tcpout" | "tcp" => Ok(Address::TcpOut { host, port }),
            "tcpin" => Ok(Address::TcpIn { host, port }),
            other => Err(err(&format!("unknown scheme `{other}`"))),
        }
    }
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
        ] {
            let e = given.parse::<Address>().unwrap_err().to_string();
            assert!(e.contains(says), "{given}: {e}");
            assert!(e.contains("expected udpin:"), "{e}");
        }
    }
}
