//! The docs' command lines against the binary's own argument definitions: every `qavoid ...`
//! (or `cargo run --release -- ...`, `target/*/qavoid ...`) in README.md and docs/*.md.
//!
//! - A concrete line (no placeholder: no `...`, `[..]`, `a | b`, `FILE`, `<dir>`, `$VAR`) is
//!   parsed whole with clap's `try_parse_from` on the real [`Cli`]: flags, values, required
//!   options and conflicts, exactly as the binary would (in prose, where a sentence names a
//!   command with only the options it is about, a missing required option is let pass).
//! - A synopsis (a line with placeholders, as the README's command table writes them) must
//!   name a real subcommand, and every `--flag` in it must be one of that subcommand's (or a
//!   global one).
//! - A table read by a concrete line (`--qtable runs/X/...`) must be one a documented command
//!   writes: under the `--out` of a documented `train`/`train-design`/`demo` line, or
//!   `runs/demo/` (the demo's default).
//!
//! Run by `cargo test` (so by scripts/test-all's cargo stage):
//! `cargo test --bin qavoid docs_check`.

use std::path::{Path, PathBuf};

use clap::{CommandFactory, Parser};

use crate::cli::Cli;

/// One command line found in a file.
#[derive(Debug)]
struct Found {
    file: String,
    line: usize,
    /// The words after the program name.
    words: Vec<String>,
    /// As written (for the failure message).
    text: String,
    /// In prose (an inline code span), where a command is often named with only the options
    /// the sentence is about: a missing required option is not a fault there.
    inline: bool,
}

/// Splits a shell line into words (quotes and backslashes as a shell reads them; `$VAR` kept
/// as written), stopping at a comment, a pipe, a redirection or a command separator.
fn shell_words(line: &str) -> Vec<String> {
    let mut words = Vec::new();
    let mut w = String::new();
    let mut has = false;
    let mut chars = line.chars().peekable();
    let mut quote: Option<char> = None;
    while let Some(c) = chars.next() {
        match (quote, c) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), c) => w.push(c),
            (None, '\'' | '"') => {
                quote = Some(c);
                has = true;
            }
            (None, '\\') => {
                if let Some(n) = chars.next() {
                    w.push(n);
                    has = true;
                }
            }
            (None, '#') if !has => break,
            (None, '|' | '>' | ';' | '&' | '<') if !has => break,
            (None, c) if c.is_whitespace() => {
                if has {
                    words.push(std::mem::take(&mut w));
                    has = false;
                }
            }
            (None, c) => {
                w.push(c);
                has = true;
            }
        }
    }
    if has {
        words.push(w);
    }
    words
}

/// The words after the program name, when `words` run qavoid.
fn after_program(words: &[String]) -> Option<Vec<String>> {
    // Environment assignments before the command (`RUST_LOG=debug qavoid ...`).
    let start = words
        .iter()
        .position(|w| !w.contains('=') || w.starts_with('-'))?;
    let w = &words[start..];
    match w.first()?.as_str() {
        "qavoid" => Some(w[1..].to_vec()),
        p if p.ends_with("/qavoid") => Some(w[1..].to_vec()),
        "cargo" if w.get(1).is_some_and(|s| s == "run") => {
            let dd = w.iter().position(|s| s == "--")?;
            // `cargo run --example ...` runs something else.
            (!w[..dd].iter().any(|s| s == "--example")).then(|| w[dd + 1..].to_vec())
        }
        _ => None,
    }
}

/// Every command line of `text` (from `file`): the lines of fenced code blocks, and the inline
/// code spans of prose and tables.
fn command_lines(file: &str, text: &str) -> Vec<Found> {
    let mut found = Vec::new();
    let mut in_block = false;
    let mut pending = String::new();
    let mut pending_line = 0;
    let lines: Vec<&str> = text.lines().collect();
    for (i, raw) in lines.iter().enumerate() {
        let line = raw.trim();
        if line.starts_with("```") {
            in_block = !in_block;
            continue;
        }
        if in_block {
            if pending.is_empty() {
                pending_line = i + 1;
            }
            // A line continues with a trailing backslash, or (a YAML folded block) when the
            // next line goes on with an option.
            let next_is_option = lines
                .get(i + 1)
                .is_some_and(|n| n.trim_start().starts_with("--"));
            if let Some(cont) = line.strip_suffix('\\') {
                pending.push_str(cont);
                pending.push(' ');
                continue;
            }
            if next_is_option && !line.starts_with('#') {
                pending.push_str(line);
                pending.push(' ');
                continue;
            }
            pending.push_str(line);
            let whole = std::mem::take(&mut pending);
            let words = shell_words(&whole);
            if let Some(w) = after_program(&words) {
                found.push(Found {
                    file: file.into(),
                    line: pending_line,
                    words: w,
                    text: whole.trim().into(),
                    inline: false,
                });
            }
            continue;
        }
        // Inline code spans: `...`, with `\|` (a table's escaped bar) as a plain bar.
        let spans: Vec<&str> = raw.split('`').collect();
        for span in spans.iter().skip(1).step_by(2) {
            let span = span.replace("\\|", "|");
            let t = span.trim();
            if !(t.starts_with("qavoid ") || t.starts_with("cargo run")) {
                continue;
            }
            if let Some(w) = after_program(&placeholder_words(t)) {
                found.push(Found {
                    file: file.into(),
                    line: i + 1,
                    words: w,
                    text: t.into(),
                    inline: true,
                });
            }
        }
    }
    found
}

/// A synopsis's words: split on whitespace only (its `[`, `|` and `<..>` are notation, not
/// shell).
fn placeholder_words(t: &str) -> Vec<String> {
    t.split_whitespace().map(str::to_string).collect()
}

/// Whether a word is notation or a placeholder rather than something to type.
fn is_placeholder(w: &str) -> bool {
    let bare = w.trim_matches(|c| c == '[' || c == ']' || c == ',');
    w.contains('[')
        || w.contains(']')
        || w.contains('$')
        || w == "|"
        || w.contains("...")
        || w.contains('<')
        || (!bare.is_empty()
            && bare.chars().any(|c| c.is_ascii_uppercase())
            && bare
                .chars()
                .all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || "_,.:/-".contains(c))
            && !bare.starts_with('-'))
}

/// The long flags (`--name`, aliases too) of subcommand `sub` and the global ones; `None`:
/// no such subcommand.
fn flags_of(sub: &str) -> Option<Vec<String>> {
    let cli = Cli::command();
    let globals = cli.get_arguments().filter_map(|a| a.get_long());
    let mut flags: Vec<String> = globals.map(|l| format!("--{l}")).collect();
    flags.extend(["--help".to_string(), "--version".to_string()]);
    let s = cli.get_subcommands().find(|s| s.get_name() == sub)?;
    for a in s.get_arguments() {
        for l in a.get_long_and_visible_aliases().into_iter().flatten() {
            flags.push(format!("--{l}"));
        }
        for l in a.get_all_aliases().into_iter().flatten() {
            flags.push(format!("--{l}"));
        }
    }
    Some(flags)
}

/// What is wrong with one found line, if anything; `outs`: the directories documented
/// commands write into.
fn problem(f: &Found, outs: &[String]) -> Option<String> {
    // In prose a span ending in an option names that option ("`qavoid fly --log` writes").
    let names_an_option = f.inline && f.words.last().is_some_and(|w| w.starts_with("--"));
    let concrete = !names_an_option && !f.words.iter().any(|w| is_placeholder(w));
    if concrete {
        let argv = std::iter::once("qavoid".to_string()).chain(f.words.iter().cloned());
        return match Cli::try_parse_from(argv) {
            Ok(_) => table_problem(&f.words, outs),
            Err(e) if e.kind() == clap::error::ErrorKind::DisplayHelp => None,
            Err(e) if e.kind() == clap::error::ErrorKind::DisplayVersion => None,
            Err(e) if f.inline && e.kind() == clap::error::ErrorKind::MissingRequiredArgument => {
                None
            }
            Err(e) => Some(e.render().to_string()),
        };
    }
    let sub = f.words.first()?;
    let flags = match flags_of(sub) {
        Some(f) => f,
        None => return Some(format!("no subcommand `{sub}`")),
    };
    let unknown: Vec<&str> = f
        .words
        .iter()
        .map(|w| w.trim_matches(|c| c == '[' || c == ']' || c == '(' || c == ')'))
        .filter(|w| w.starts_with("--"))
        .map(|w| w.split('=').next().unwrap_or(w))
        .filter(|w| !flags.iter().any(|f| f == w))
        .collect();
    if !unknown.is_empty() {
        return Some(format!("`{sub}` has no {}", unknown.join(", ")));
    }
    // A synopsis of a whole command (a code block's, or a table's with no `...` standing for
    // the rest) names every option the command requires.
    if f.inline && (f.words.iter().any(|w| w.contains("...")) || f.words.len() < 3) {
        return None;
    }
    let missing: Vec<String> = required_of(sub)
        .into_iter()
        .filter(|r| {
            !f.words
                .iter()
                .any(|w| w.trim_start_matches('[') == r.as_str())
        })
        .collect();
    (!missing.is_empty()).then(|| format!("`{sub}` requires {}", missing.join(", ")))
}

/// The required long options of subcommand `sub`.
fn required_of(sub: &str) -> Vec<String> {
    let cli = Cli::command();
    let Some(s) = cli.get_subcommands().find(|s| s.get_name() == sub) else {
        return Vec::new();
    };
    s.get_arguments()
        .filter(|a| a.is_required_set())
        .filter_map(|a| a.get_long().map(|l| format!("--{l}")))
        .collect()
}

/// A `--qtable runs/...` that no documented command writes; `outs`: what they write.
fn table_problem(words: &[String], outs: &[String]) -> Option<String> {
    let i = words.iter().position(|w| w == "--qtable")?;
    let p = words.get(i + 1)?;
    if !p.starts_with("runs/") || outs.iter().any(|o| p.starts_with(o.as_str())) {
        return None;
    }
    Some(format!(
        "--qtable {p}: no documented command writes it (documented tables: {})",
        outs.join("*, ")
    ))
}

/// The value of `--flag` in `words`.
fn value_of<'a>(words: &'a [String], flag: &str) -> Option<&'a str> {
    let i = words.iter().position(|w| w == flag)?;
    words.get(i + 1).map(String::as_str)
}

/// Where the concrete documented commands write their tables, as path prefixes: a one-seed
/// paper training `OUT/qtable.json`, several seeds or a design `OUT/seed-N/qtable.json`, an
/// ensemble `OUT` itself, a sweep or a demo under `OUT/`; and the demo's default `runs/demo/`.
fn outputs(found: &[Found]) -> Vec<String> {
    let mut outs = vec!["runs/demo/".to_string()];
    for f in found
        .iter()
        .filter(|f| !f.words.iter().any(|w| is_placeholder(w)))
    {
        let Some(out) = value_of(&f.words, "--out") else {
            continue;
        };
        let out = out.trim_end_matches('/');
        let seeds = value_of(&f.words, "--seeds").and_then(|s| s.parse::<u32>().ok());
        let paper = value_of(&f.words, "--config").is_none_or(|c| c.contains("paper"));
        outs.push(match f.words[0].as_str() {
            "train" if paper && seeds.unwrap_or(1) == 1 => format!("{out}/qtable.json"),
            "train" | "train-design" => format!("{out}/seed-"),
            "ensemble" => out.to_string(),
            _ => format!("{out}/"),
        });
    }
    outs
}

/// README.md and docs/*.md, relative to the crate root.
fn doc_files() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = vec![root.join("README.md")];
    let mut docs: Vec<PathBuf> = std::fs::read_dir(root.join("docs"))
        .expect("docs/ is readable")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    docs.sort();
    files.extend(docs);
    files
}

#[test]
fn every_command_line_in_the_docs_parses_against_the_binary() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut found = Vec::new();
    for p in doc_files() {
        let text = std::fs::read_to_string(&p).expect("a doc file is readable");
        let name = p.strip_prefix(root).unwrap_or(&p).display().to_string();
        found.extend(command_lines(&name, &text));
    }
    assert!(
        found.len() > 50,
        "only {} command lines found: the extraction is broken",
        found.len()
    );
    let outs = outputs(&found);
    let bad: Vec<String> = found
        .iter()
        .filter_map(|f| {
            problem(f, &outs)
                .map(|why| format!("{}:{}: `{}`\n    {}", f.file, f.line, f.text, why.trim()))
        })
        .collect();
    assert!(
        bad.is_empty(),
        "{} of {} documented command lines do not parse:\n{}",
        bad.len(),
        found.len(),
        bad.join("\n")
    );
}

#[test]
fn the_check_itself_catches_what_it_should() {
    // GIVEN lines a doc might hold
    let doc = "```sh\nqavoid fly --qtable q.json --fence -10,10,-10,10 # ok\n\
               qavoid sweep --grid g.toml\nqavoid fly --connect x --nope 1 \\\n  --qtable q.json\n```\n\
               Run `qavoid eval --qtable FILE [--json]` or `qavoid eval --qtabel FILE`; \
               `qavoid sweep --grid FILE [--shard K/N]`; \
               `qavoid fly --qtable runs/paper/qtable.json`.\n\
               ```sh\nqavoid train --config configs/paper.toml --seeds 3 --out runs/paper\n\
               qavoid fly --qtable runs/paper/seed-1/qtable.json\n```\n";
    let found = command_lines("t.md", doc);
    let probs: Vec<Option<String>> = found.iter().map(|f| problem(f, &outputs(&found))).collect();
    // THEN the good line passes, a missing required flag, an unknown flag (joined across a
    // continuation), a misspelt flag in a synopsis, a synopsis without a required option and
    // a table no command writes fail
    assert_eq!(found.len(), 9, "{found:?}");
    assert!(probs[0].is_none(), "{:?}", probs[0]);
    assert!(
        probs[1].as_deref().is_some_and(|p| p.contains("--out")),
        "{:?}",
        probs[1]
    );
    assert!(
        probs[2].as_deref().is_some_and(|p| p.contains("--nope")),
        "{:?}",
        probs[2]
    );
    assert!(found[2].words.contains(&"--qtable".to_string()));
    assert!(probs[3].is_none(), "{:?}", probs[3]);
    assert!(
        probs[4].as_deref().is_some_and(|p| p.contains("--qtabel")),
        "{:?}",
        probs[4]
    );
    let says = |i: usize, needle: &str| probs[i].as_deref().is_some_and(|p| p.contains(needle));
    assert!(says(5, "requires --out"), "{:?}", probs[5]);
    assert!(says(6, "runs/paper"), "{:?}", probs[6]);
    // AND a table a documented training writes passes
    assert!(probs[7].is_none() && probs[8].is_none(), "{probs:?}");
}
