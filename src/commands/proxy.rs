//! `qavoid proxy`: a UDP relay that impairs the link (loss, delay, jitter, duplication,
//! reordering) between two MAVLink endpoints, to test a setup under a bad link. Wraps
//! `qavoid_sitl::netem`; prints the counters when stopped with Ctrl-C.

use std::net::SocketAddr;

use anyhow::Context;
use qavoid_sitl::netem::{Impairment, JitterDist, LinkProxy, NetemError, ProxyConfig};

use super::common::{stop_signal, InputError};

/// Which way the impairments apply.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Which {
    /// Both directions (each with its own random stream).
    Both,
    /// Only datagrams from the --listen side to --forward.
    AToB,
    /// Only replies from --forward back to the --listen side.
    BToA,
}

/// How jitter is drawn.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dist {
    /// Uniform in delay ± jitter.
    Uniform,
    /// Normal, mean delay, standard deviation jitter.
    Normal,
}

/// Arguments of `qavoid proxy`.
#[derive(clap::Args, Debug, Clone)]
#[command(
    after_help = "Example: a GCS or companion sends to 127.0.0.1:14550, the SITL listens on \
    127.0.0.1:14540:\n  qavoid proxy --listen 127.0.0.1:14550 --forward 127.0.0.1:14540 --loss 0.2 \
    --delay-ms 50 --jitter-ms 100"
)]
pub struct Args {
    /// Address side A sends to (the proxy binds it; port 0 picks a free one, printed).
    #[arg(long)]
    pub listen: SocketAddr,
    /// Address of side B; its replies go back to the last side-A sender.
    #[arg(long)]
    pub forward: SocketAddr,
    /// Probability a datagram is lost, 0..=1.
    #[arg(long, default_value_t = 0.0)]
    pub loss: f64,
    /// One-way delay added, ms (0..=10000).
    #[arg(long, default_value_t = 0.0)]
    pub delay_ms: f64,
    /// Jitter around the delay, ms (0..=10000): half-width (uniform) or sigma (normal).
    #[arg(long, default_value_t = 0.0)]
    pub jitter_ms: f64,
    /// Jitter distribution.
    #[arg(long, value_enum, default_value_t = Dist::Uniform)]
    pub jitter_dist: Dist,
    /// Probability a datagram is sent twice, 0..=1.
    #[arg(long, default_value_t = 0.0)]
    pub duplicate: f64,
    /// Probability a datagram is held back so later ones overtake it, 0..=1.
    #[arg(long, default_value_t = 0.0)]
    pub reorder: f64,
    /// How long a reordered datagram is held back, ms (0..=10000).
    #[arg(long, default_value_t = 30.0)]
    pub reorder_hold_ms: f64,
    /// Let jitter reorder datagrams (independent delays, like Linux netem); by default a
    /// datagram never leaves before the one that arrived before it.
    #[arg(long)]
    pub jitter_reorders: bool,
    /// Which directions are impaired.
    #[arg(long, value_enum, default_value_t = Which::Both)]
    pub direction: Which,
    /// Seed of the loss/delay/duplication/reordering decisions.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Most delayed datagrams held per direction (1..=65536); more are dropped and counted.
    #[arg(long, default_value_t = 1024)]
    pub queue: usize,
}

impl Args {
    /// The validated proxy configuration; an out-of-range value names its flag.
    pub fn to_config(&self) -> Result<ProxyConfig, InputError> {
        if self.listen == self.forward {
            return Err(InputError(format!(
                "--listen and --forward are both {}: the proxy would send to itself",
                self.listen
            )));
        }
        let imp = Impairment {
            loss: self.loss,
            delay_ms: self.delay_ms,
            jitter_ms: self.jitter_ms,
            jitter_dist: match self.jitter_dist {
                Dist::Uniform => JitterDist::Uniform,
                Dist::Normal => JitterDist::Normal,
            },
            duplicate: self.duplicate,
            reorder: self.reorder,
            reorder_hold_ms: self.reorder_hold_ms,
            in_order: !self.jitter_reorders,
        };
        let mut cfg = ProxyConfig::new(self.listen, self.forward);
        cfg.seed = self.seed;
        cfg.queue_cap = self.queue;
        match self.direction {
            Which::Both => cfg = cfg.with_both(imp),
            Which::AToB => cfg.a_to_b = imp,
            Which::BToA => cfg.b_to_a = imp,
        }
        // Validate the impairment as given, whichever direction it applies to.
        imp.validate("x")
            .and_then(|_| cfg.validate())
            .map_err(flag_error)?;
        Ok(cfg)
    }
}

/// A netem range error, in terms of the command-line flag.
fn flag_error(e: NetemError) -> InputError {
    match e {
        NetemError::Invalid {
            field,
            value,
            allowed,
        } => {
            let name = field.rsplit('.').next().unwrap_or(&field);
            let flag = if name == "queue_cap" {
                "queue".to_string()
            } else {
                name.replace('_', "-")
            };
            InputError(format!("--{flag} {value}: {allowed}"))
        }
        other => InputError(other.to_string()),
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let cfg = args.to_config()?;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    rt.block_on(async move {
        let proxy = LinkProxy::bind(cfg.clone()).await?;
        let upstream = proxy
            .upstream_addr()
            .map(|a| a.to_string())
            .unwrap_or_else(|| "?".into());
        println!(
            "proxy listening on {}, forwarding to {} from {upstream} (Ctrl-C prints the counters and stops)",
            proxy.local_addr(),
            cfg.forward
        );
        let stats = proxy
            .run(stop_signal())
            .await;
        println!("{stats}");
        anyhow::Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct T {
        #[command(flatten)]
        a: Args,
    }

    fn parse(extra: &[&str]) -> Args {
        let mut v = vec![
            "t",
            "--listen",
            "127.0.0.1:14550",
            "--forward",
            "127.0.0.1:14540",
        ];
        v.extend_from_slice(extra);
        T::parse_from(v).a
    }

    #[test]
    fn flags_become_the_impairment_of_the_chosen_directions() {
        // GIVEN loss and delay on A->B only
        let cfg = parse(&["--loss", "0.2", "--delay-ms", "50", "--direction", "a-to-b"])
            .to_config()
            .unwrap();
        // THEN A->B has them and B->A is clean
        assert_eq!(cfg.a_to_b.loss, 0.2);
        assert_eq!(cfg.a_to_b.delay_ms, 50.0);
        assert_eq!(cfg.b_to_a, Impairment::default());
    }

    #[test]
    fn out_of_range_values_name_the_flag() {
        for (flags, want) in [
            (&["--loss", "1.2"][..], "--loss 1.2"),
            (&["--jitter-ms=-5"][..], "--jitter-ms -5"),
            (&["--delay-ms", "NaN"][..], "--delay-ms NaN"),
            (&["--queue", "0"][..], "--queue 0"),
            (
                &["--reorder", "2", "--direction", "b-to-a"][..],
                "--reorder 2",
            ),
        ] {
            let e = parse(flags).to_config().unwrap_err().to_string();
            assert!(e.starts_with(want), "{flags:?}: {e}");
        }
        let e = Args {
            forward: "127.0.0.1:14550".parse().unwrap(),
            ..parse(&[])
        }
        .to_config()
        .unwrap_err();
        assert!(e.to_string().contains("send to itself"));
    }
}
