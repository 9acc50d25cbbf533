//! Server configuration: the profile files (`configs/autopilot/{px4,ardupilot}.toml`: links,
//! rates, behaviour, parameter defaults) and the resolved [`ServerConfig`] (addresses, speedup,
//! seed, home, spawn, tlog) that `Server::bind` takes.

use std::collections::BTreeMap;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::path::{Path, PathBuf};

use super::codec::GeoPoint;
use super::params::Params;
use super::streams::Stream;
use crate::contract::config::{Check, ConfigError};
use crate::contract::Profile;

/// One UDP link as written in a profile file (ports before the instance offset).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UdpLinkFile {
    pub name: String,
    pub bind_port: u16,
    /// 0 = only answer whoever talks to it.
    #[serde(default)]
    pub send_port: u16,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinksFile {
    #[serde(default)]
    pub udp: Vec<UdpLinkFile>,
    /// 0 = no TCP server.
    #[serde(default)]
    pub tcp_port: u16,
    #[serde(default = "default_tcp_step")]
    pub tcp_instance_step: u16,
}

fn default_tcp_step() -> u16 {
    10
}

/// Behaviour switches of a profile that are not MAVLink parameters.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Behaviour {
    /// PX4's estimator warm-up, simulated seconds.
    pub ekf_ready_s: f64,
    /// Send OBSTACLE_DISTANCE (72 x 5°) from the lidar.
    pub obstacle_distance: bool,
    /// Send eight 45° DISTANCE_SENSOR messages (ArduPilot's proximity sectors) from the lidar.
    pub distance_sensor: bool,
}

/// A profile file.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProfileFile {
    pub profile: Profile,
    pub links: LinksFile,
    pub behaviour: Behaviour,
    /// Message name -> Hz of simulated time (0 = off until requested).
    #[serde(default)]
    pub streams: BTreeMap<String, f64>,
    /// Parameter name -> default value for the session.
    #[serde(default)]
    pub params: BTreeMap<String, f64>,
}

impl ProfileFile {
    /// The built-in file of a profile.
    pub fn builtin(profile: Profile) -> ProfileFile {
        let (text, name) = super::profiles::rules(profile).builtin_file();
        let f: ProfileFile = crate::contract::config::parse_toml(text, Path::new(name))
            .expect("the built-in profile files parse (unit-tested)");
        f
    }

    pub fn load(path: &Path) -> Result<ProfileFile, ConfigError> {
        let f: ProfileFile = crate::contract::config::load_toml(path)?;
        f.validate(path)?;
        Ok(f)
    }

    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let c = Check::new(path);
        c.range(
            "behaviour.ekf_ready_s",
            self.behaviour.ekf_ready_s,
            0.0,
            600.0,
        )?;
        for (name, hz) in &self.streams {
            c.require(
                Stream::from_name(name).is_some(),
                &format!("streams.{name}"),
                hz,
                "not a message this autopilot streams",
            )?;
            c.range(&format!("streams.{name}"), *hz, 0.0, 1000.0)?;
        }
        let mut params = Params::defaults(self.profile);
        for (name, v) in &params_sorted(&self.params) {
            params.set(name, *v).map_err(|e| ConfigError::Invalid {
                path: path.to_path_buf(),
                field: format!("params.{name}"),
                value: v.to_string(),
                allowed: e.to_string(),
            })?;
        }
        for (i, l) in self.links.udp.iter().enumerate() {
            c.require(
                l.bind_port != 0 || l.send_port != 0,
                &format!("links.udp[{i}].bind_port"),
                l.bind_port,
                "a link needs a bind_port or a send_port",
            )?;
        }
        Ok(())
    }
}

fn params_sorted(m: &BTreeMap<String, f64>) -> Vec<(String, f64)> {
    m.iter().map(|(k, v)| (k.clone(), *v)).collect()
}

/// One UDP link, resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct UdpLinkConfig {
    pub name: String,
    /// Where to bind (port 0: any free port).
    pub bind: SocketAddr,
    /// Where to send before anyone has talked to the link (`None`: stay silent until then).
    pub send_to: Option<SocketAddr>,
}

/// The vehicle's start pose on the floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spawn {
    pub north_m: f64,
    pub east_m: f64,
    /// Heading, degrees clockwise from north.
    pub yaw_deg: f64,
}

/// Everything `Server::bind` needs besides the world and the vehicle config.
#[derive(Debug, Clone, PartialEq)]
pub struct ServerConfig {
    pub profile: Profile,
    /// Instance N: port offsets as the real SITLs.
    pub instance: u16,
    pub udp_links: Vec<UdpLinkConfig>,
    /// TCP server address (ArduPilot SERIAL0 style), many clients.
    pub tcp_listen: Option<SocketAddr>,
    /// Simulated seconds per wall second (1 = real time).
    pub speedup: f64,
    pub seed: u64,
    /// Geodetic position of the local NED origin.
    pub home: GeoPoint,
    /// Start pose; `None` = the free spot nearest the centre of the world's spawn region.
    pub spawn: Option<Spawn>,
    /// Write every packet sent and received to this MAVProxy-format tlog.
    pub tlog: Option<PathBuf>,
    /// Message name -> Hz of simulated time.
    pub stream_rates_hz: BTreeMap<String, f64>,
    pub behaviour: Behaviour,
    /// Parameter defaults for the session (on top of the firmware defaults).
    pub params: BTreeMap<String, f64>,
    /// Wall-clock tick of the server loop, seconds (each tick runs speedup x tick of physics).
    pub tick_s: f64,
    /// MAVLink 2 signing key: with one, everything sent is signed and every frame received must
    /// carry a good signature (unsigned, badly signed, replayed and stale frames are ignored and
    /// counted in [`crate::autopilot::RunStats::signing`]). `None`: unsigned, as MAVSDK needs.
    /// `SigningKey`'s `Debug` never shows the key, so neither does this config's.
    pub signing_key: Option<crate::contract::signing::SigningKey>,
}

/// Zurich airfield-ish: a plausible default, like PX4 SITL's default home.
pub const DEFAULT_HOME: GeoPoint = GeoPoint {
    lat_deg: 47.397742,
    lon_deg: 8.545594,
    alt_m: 488.0,
};

fn loopback(port: u16) -> SocketAddr {
    SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), port)
}

impl ServerConfig {
    /// The built-in profile at instance `instance`.
    pub fn new(profile: Profile, instance: u16) -> ServerConfig {
        let f = ProfileFile::builtin(profile);
        ServerConfig::from_profile(&f, instance)
    }

    /// A profile file (validated) at instance `instance`.
    pub fn from_file(path: &Path, instance: u16) -> Result<ServerConfig, ConfigError> {
        let f = ProfileFile::load(path)?;
        Ok(ServerConfig::from_profile(&f, instance))
    }

    /// Resolves a profile's ports for instance N (ports wrap at 65535 rather than overflow).
    pub fn from_profile(f: &ProfileFile, instance: u16) -> ServerConfig {
        let add = |p: u16, k: u16| p.wrapping_add(k.wrapping_mul(instance));
        ServerConfig {
            profile: f.profile,
            instance,
            udp_links: f
                .links
                .udp
                .iter()
                .map(|l| UdpLinkConfig {
                    name: l.name.clone(),
                    bind: loopback(if l.bind_port == 0 {
                        0
                    } else {
                        add(l.bind_port, 1)
                    }),
                    send_to: (l.send_port != 0).then(|| loopback(add(l.send_port, 1))),
                })
                .collect(),
            tcp_listen: (f.links.tcp_port != 0)
                .then(|| loopback(add(f.links.tcp_port, f.links.tcp_instance_step))),
            speedup: 1.0,
            seed: 0,
            home: DEFAULT_HOME,
            spawn: None,
            tlog: None,
            stream_rates_hz: f.streams.clone(),
            behaviour: f.behaviour,
            params: f.params.clone(),
            tick_s: 0.004,
            signing_key: None,
        }
    }

    /// For tests and in-process use: one UDP link bound to a free loopback port, sending to
    /// `client` (where the client listens), no TCP server.
    pub fn loopback_udp(profile: Profile, client: SocketAddr) -> ServerConfig {
        let mut c = ServerConfig::new(profile, 0);
        c.udp_links = vec![UdpLinkConfig {
            name: "offboard".into(),
            bind: loopback(0),
            send_to: Some(client),
        }];
        c.tcp_listen = None;
        c
    }

    /// Checks the values a caller may have changed; `<server config>` names the source.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let path = Path::new("<server config>");
        let c = Check::new(path);
        c.range("speedup", self.speedup, 0.01, 10_000.0)?;
        c.range("tick_s", self.tick_s, 0.0005, 0.1)?;
        c.range("home.lat_deg", self.home.lat_deg, -89.0, 89.0)?;
        c.range("home.lon_deg", self.home.lon_deg, -180.0, 180.0)?;
        c.range("home.alt_m", self.home.alt_m, -500.0, 9000.0)?;
        if let Some(s) = self.spawn {
            c.range("spawn.north_m", s.north_m, -1e5, 1e5)?;
            c.range("spawn.east_m", s.east_m, -1e5, 1e5)?;
            c.range("spawn.yaw_deg", s.yaw_deg, -360.0, 360.0)?;
        }
        c.require(
            !self.udp_links.is_empty() || self.tcp_listen.is_some(),
            "links",
            "none",
            "at least one UDP link or a TCP server is needed",
        )?;
        let f = ProfileFile {
            profile: self.profile,
            links: LinksFile {
                udp: vec![],
                tcp_port: 0,
                tcp_instance_step: 10,
            },
            behaviour: self.behaviour,
            streams: self.stream_rates_hz.clone(),
            params: self.params.clone(),
        };
        f.validate(path)
    }

    /// The session's parameter table.
    pub fn param_table(&self) -> Params {
        let mut p = Params::defaults(self.profile);
        for (k, v) in &self.params {
            // Validated by `validate`; an invalid override keeps the firmware default.
            let _ = p.set(k, *v);
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_profiles_parse_and_validate() {
        for p in [Profile::Px4, Profile::ArduPilot] {
            let f = ProfileFile::builtin(p);
            f.validate(Path::new("builtin")).unwrap();
            assert_eq!(f.profile, p);
            ServerConfig::new(p, 0).validate().unwrap();
        }
    }

    #[test]
    fn px4_ports_follow_the_instance() {
        let c = ServerConfig::new(Profile::Px4, 2);
        assert_eq!(c.udp_links[0].bind, loopback(14582));
        assert_eq!(c.udp_links[0].send_to, Some(loopback(14542)));
        assert_eq!(c.udp_links[1].bind, loopback(18572));
        assert_eq!(c.udp_links[1].send_to, Some(loopback(14552)));
        assert_eq!(c.tcp_listen, None);
        let a = ServerConfig::new(Profile::ArduPilot, 1);
        assert_eq!(a.tcp_listen, Some(loopback(5770)));
        assert!(a.udp_links.is_empty());
    }

    #[test]
    fn bad_values_name_the_field() {
        let mut c = ServerConfig::new(Profile::Px4, 0);
        c.speedup = 0.0;
        assert!(c.validate().unwrap_err().to_string().contains("speedup"));
        let mut c = ServerConfig::new(Profile::Px4, 0);
        c.params.insert("MIS_TAKEOFF_ALT".into(), -1.0);
        assert!(c
            .validate()
            .unwrap_err()
            .to_string()
            .contains("params.MIS_TAKEOFF_ALT"));
        let mut c = ServerConfig::new(Profile::Px4, 0);
        c.stream_rates_hz.insert("NOT_A_MSG".into(), 1.0);
        assert!(c
            .validate()
            .unwrap_err()
            .to_string()
            .contains("streams.NOT_A_MSG"));
    }
}
