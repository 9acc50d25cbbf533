//! Runs a fuzz target's body on seeded random inputs, without libFuzzer: random bytes and
//! random mutations (bit flips, byte overwrites, truncations, splices, interesting values) of
//! the target's seeds. The same bodies libFuzzer runs; a panic is a finding, saved to
//! `artifacts/<target>/` with the seed that reproduces it.
//!
//! ```text
//! cargo run --release --example random_inputs -- <target|all> <seconds> [seed]
//! cargo run --release --example random_inputs -- --write-seeds      # refresh seeds/<target>/
//! ```

use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn mutate(rng: &mut ChaCha8Rng, seeds: &[Vec<u8>]) -> Vec<u8> {
    if seeds.is_empty() || rng.random_bool(0.2) {
        let n = rng.random_range(0..512);
        return (0..n).map(|_| rng.random()).collect();
    }
    let mut d = seeds[rng.random_range(0..seeds.len())].clone();
    for _ in 0..rng.random_range(1..8) {
        if d.is_empty() {
            d.push(rng.random());
            continue;
        }
        let i = rng.random_range(0..d.len());
        match rng.random_range(0..7) {
            0 => d[i] ^= 1 << rng.random_range(0..8),
            1 => d[i] = rng.random(),
            2 => d.truncate(i),
            3 => {
                // Interesting f32 bit patterns over 4 bytes.
                let v: f32 = [
                    f32::NAN,
                    f32::INFINITY,
                    -f32::INFINITY,
                    1e30,
                    -5.0,
                    0.0,
                    1e9,
                ][rng.random_range(0..7)];
                for (k, b) in v.to_le_bytes().iter().enumerate() {
                    if let Some(x) = d.get_mut(i + k) {
                        *x = *b;
                    }
                }
            }
            4 => {
                let v = [0u8, 0xFF, 0xFD, 0xFE, 0x7F, 0x80][rng.random_range(0..6)];
                d[i] = v;
            }
            5 => {
                let other = &seeds[rng.random_range(0..seeds.len())];
                let j = rng.random_range(0..=other.len());
                d.splice(i..i, other[..j].iter().copied());
            }
            _ => {
                let j = rng.random_range(i..d.len());
                d.drain(i..=j);
            }
        }
    }
    d
}

fn run(name: &str, body: fn(&[u8]), secs: f64, seed: u64) -> bool {
    let seeds = qavoid_fuzz::seeds(name);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let start = Instant::now();
    let limit = Duration::from_secs_f64(secs);
    let mut execs: u64 = 0;
    for s in &seeds {
        body(s);
        execs += 1;
    }
    while start.elapsed() < limit {
        let input = mutate(&mut rng, &seeds);
        let r = std::panic::catch_unwind(|| body(&input));
        execs += 1;
        if r.is_err() {
            let dir = std::path::Path::new("artifacts").join(name);
            let _ = std::fs::create_dir_all(&dir);
            let path = dir.join(format!("crash-seed{seed}-exec{execs}"));
            let _ = std::fs::write(&path, &input);
            println!(
                "{name}: FINDING after {execs} executions ({:.1} s), input saved to {}",
                start.elapsed().as_secs_f64(),
                path.display()
            );
            return false;
        }
    }
    let t = start.elapsed().as_secs_f64();
    println!(
        "{name}: {execs} executions in {t:.1} s ({:.0}/s), seed {seed}, no finding",
        execs as f64 / t
    );
    true
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().map(String::as_str) == Some("--write-seeds") {
        for (name, _) in qavoid_fuzz::TARGETS {
            let dir = std::path::Path::new("seeds").join(name);
            std::fs::create_dir_all(&dir).expect("cannot create the seeds folder");
            for (i, s) in qavoid_fuzz::seeds(name).iter().enumerate() {
                std::fs::write(dir.join(format!("seed-{i}")), s).expect("cannot write a seed");
            }
        }
        return;
    }
    let (Some(target), Some(secs)) = (args.first(), args.get(1).and_then(|s| s.parse().ok()))
    else {
        eprintln!("usage: random_inputs <target|all> <seconds> [seed] | --write-seeds");
        eprintln!(
            "targets: {}",
            qavoid_fuzz::TARGETS.map(|(n, _)| n).join(", ")
        );
        std::process::exit(2);
    };
    let seed = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let mut ok = true;
    let mut any = false;
    for (name, body) in qavoid_fuzz::TARGETS {
        if target == "all" || target == name {
            any = true;
            ok &= run(name, body, secs, seed);
        }
    }
    if !any {
        eprintln!("unknown target {target}");
        std::process::exit(2);
    }
    std::process::exit(if ok { 0 } else { 1 });
}
