//! Every file qavoid reads or writes fails cleanly: each TOML file shipped in `configs/` is
//! loaded, then mutated field by field (unknown fields, wrong types, non-finite and
//! out-of-range values, missing fields) through the library loaders; a representative set of
//! bad files and paths goes through the real binary (exit code 2, the file named, no panic, no
//! half-written or clobbered output).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use qavoid::config::PaperConfig;
use qavoid_sitl::autopilot::config::ProfileFile;
use qavoid_sitl::sim::SimConfig;
use qavoid_sitl::world::World;

/// The kinds of TOML file in `configs/`, by directory.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    /// `configs/*.toml`: training configs (`PaperConfig`).
    Paper,
    /// `configs/worlds/*.toml`.
    World,
    /// `configs/vehicle/*.toml` (`SimConfig`).
    Vehicle,
    /// `configs/autopilot/*.toml` (`ProfileFile`).
    Autopilot,
}

fn configs_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("configs")
}

/// Every `.toml` under `configs/` with its kind; a file in a directory this test does not know
/// fails the test, so a new kind of config cannot slip in untested.
fn config_files() -> Vec<(PathBuf, Kind)> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "toml") {
                out.push(p);
            }
        }
    }
    let root = configs_dir();
    let mut files = Vec::new();
    walk(&root, &mut files);
    files.sort();
    files
        .into_iter()
        .map(|p| {
            let rel = p.strip_prefix(&root).unwrap().to_path_buf();
            let kind = match rel.parent().and_then(|d| d.to_str()) {
                Some("") => Kind::Paper,
                Some("worlds") => Kind::World,
                Some("vehicle") => Kind::Vehicle,
                Some("autopilot") => Kind::Autopilot,
                other => panic!("{}: no loader known for configs/{other:?}", p.display()),
            };
            (p, kind)
        })
        .collect()
}

/// Loads a file with the loader of its kind (the same one the commands use).
fn load(kind: Kind, path: &Path) -> Result<(), String> {
    let r = match kind {
        Kind::Paper => PaperConfig::load(path).map(|_| ()),
        Kind::World => World::load(path).map(|_| ()),
        Kind::Vehicle => SimConfig::load(path).map(|_| ()),
        Kind::Autopilot => ProfileFile::load(path).map(|_| ()),
    };
    r.map_err(|e| e.to_string())
}

/// A step into a TOML document.
#[derive(Debug, Clone)]
enum Seg {
    Key(String),
    Index(usize),
}

type TomlPath = Vec<Seg>;

fn show(p: &TomlPath) -> String {
    let mut s = String::new();
    for seg in p {
        match seg {
            Seg::Key(k) if s.is_empty() => s.push_str(k),
            Seg::Key(k) => s.push_str(&format!(".{k}")),
            Seg::Index(i) => s.push_str(&format!("[{i}]")),
        }
    }
    if s.is_empty() {
        "<top level>".into()
    } else {
        s
    }
}

/// The last key on the path: what an error must name.
fn key_of(p: &TomlPath) -> &str {
    p.iter()
        .rev()
        .find_map(|s| match s {
            Seg::Key(k) => Some(k.as_str()),
            Seg::Index(_) => None,
        })
        .unwrap_or("")
}

fn at<'a>(v: &'a mut toml::Value, p: &TomlPath) -> &'a mut toml::Value {
    p.iter().fold(v, |v, s| match s {
        Seg::Key(k) => &mut v[k.as_str()],
        Seg::Index(i) => &mut v[*i],
    })
}

/// Collects the tables and the leaves (scalars, arrays of scalars) of a document. Of an array
/// of tables only the first and the last element are walked (a world has hundreds of
/// obstacles of a few kinds; the suite stays fast).
fn walk(v: &toml::Value, p: TomlPath, tables: &mut Vec<TomlPath>, leaves: &mut Vec<TomlPath>) {
    let with = |s: Seg| {
        let mut q = p.clone();
        q.push(s);
        q
    };
    match v {
        toml::Value::Table(t) => {
            tables.push(p.clone());
            for (k, c) in t {
                walk(c, with(Seg::Key(k.clone())), tables, leaves);
            }
        }
        toml::Value::Array(a) if a.iter().any(|x| x.is_table()) => {
            let mut idx = vec![0, a.len() - 1];
            idx.dedup();
            for i in idx {
                walk(&a[i], with(Seg::Index(i)), tables, leaves);
            }
        }
        toml::Value::Array(a) => {
            leaves.push(p.clone());
            if !a.is_empty() {
                // the first element too, to put a bad number inside the array
                leaves.push(with(Seg::Index(0)));
            }
        }
        _ => leaves.push(p),
    }
}

/// Writes `doc` as `name` into `dir` and loads it; returns the error text.
fn load_mutated(kind: Kind, dir: &Path, name: &str, doc: &toml::Value) -> Result<(), String> {
    let p = dir.join(name);
    std::fs::write(&p, toml::to_string(doc).unwrap()).unwrap();
    load(kind, &p)
}

/// A needle meaning "the error says what is allowed" (`must be in [lo, hi]`, `must divide
/// ...`, a parameter's `is outside [lo, hi]`).
const ALLOWED: &str = "<what is allowed>";

/// One shipped file being mutated: where failures are collected.
struct Run<'a> {
    kind: Kind,
    dir: &'a Path,
    name: &'a str,
    shipped: &'a Path,
    failures: &'a mut Vec<String>,
    checked: &'a mut usize,
}

impl Run<'_> {
    /// `m` (the file with `what` done at `p`) must be refused by an error naming the file and
    /// every needle.
    fn expect_refused(&mut self, what: String, p: &TomlPath, m: toml::Value, needles: &[&str]) {
        *self.checked += 1;
        match load_mutated(self.kind, self.dir, self.name, &m) {
            Ok(()) => self.failures.push(format!(
                "{}: {what} at `{}` was accepted",
                self.shipped.display(),
                show(p)
            )),
            Err(e) => {
                let missing: Vec<&str> = std::iter::once(self.name)
                    .chain(needles.iter().copied())
                    .filter(|n| match *n {
                        ALLOWED => !(e.contains("must") || e.contains("is outside [")),
                        n => !e.contains(n),
                    })
                    .collect();
                if !missing.is_empty() {
                    self.failures.push(format!(
                        "{}: {what} at `{}`: the error does not name {missing:?}: {e}",
                        self.shipped.display(),
                        show(p)
                    ));
                }
            }
        }
    }
}

#[test]
fn every_shipped_config_loads_and_refuses_each_kind_of_bad_value_naming_the_field() {
    let files = config_files();
    let kinds: Vec<Kind> = files.iter().map(|(_, k)| *k).collect();
    for k in [Kind::Paper, Kind::World, Kind::Vehicle, Kind::Autopilot] {
        assert!(kinds.contains(&k), "no {k:?} file in configs/");
    }
    let d = tempfile::tempdir().unwrap();
    let mut failures = Vec::new();
    let mut checked = 0usize;
    for (path, kind) in &files {
        // GIVEN a shipped file THEN it loads as it is
        if let Err(e) = load(*kind, path) {
            failures.push(format!("{}: does not load: {e}", path.display()));
            continue;
        }
        let text = std::fs::read_to_string(path).unwrap();
        let doc: toml::Value = toml::from_str::<toml::Table>(&text).unwrap().into();
        let name = format!("mutated-{}", path.file_name().unwrap().to_string_lossy());
        let (mut tables, mut leaves) = (Vec::new(), Vec::new());
        walk(&doc, vec![], &mut tables, &mut leaves);
        let mut run = Run {
            kind: *kind,
            dir: d.path(),
            name: &name,
            shipped: path,
            failures: &mut failures,
            checked: &mut checked,
        };
        // WHEN an unknown field is added to any table THEN it is refused, named
        for t in &tables {
            let mut m = doc.clone();
            at(&mut m, t)
                .as_table_mut()
                .unwrap()
                .insert("qavoid_unknown_field".into(), 1.into());
            run.expect_refused("an unknown field".into(), t, m, &["qavoid_unknown_field"]);
        }
        for l in &leaves {
            let key = key_of(l);
            let mut m = doc.clone();
            let v = at(&mut m, l);
            // WHEN a value has the wrong type THEN it is refused, the field named
            *v = if v.is_str() {
                toml::Value::Integer(12345)
            } else {
                toml::Value::String("wrong".into())
            };
            run.expect_refused("a wrong type".into(), l, m, &[key]);
            // WHEN a number is not finite, or far out of any range THEN it is refused, the
            // field and (for a range check) what is allowed named
            let mut m = doc.clone();
            match at(&mut m, l).clone() {
                toml::Value::Float(_) => {
                    for bad in [f64::NAN, f64::INFINITY, 1e300, -1e300] {
                        let mut m = doc.clone();
                        *at(&mut m, l) = toml::Value::Float(bad);
                        run.expect_refused(format!("{bad}"), l, m, &[key, ALLOWED]);
                    }
                }
                toml::Value::Integer(_) => {
                    for bad in [-1i64, i64::MAX] {
                        let mut m = doc.clone();
                        *at(&mut m, l) = toml::Value::Integer(bad);
                        run.expect_refused(format!("{bad}"), l, m, &[key]);
                    }
                }
                _ => {}
            }
            // WHEN a field is left out THEN the file still loads (the field has a default) or
            // is refused naming it
            if let Some(Seg::Key(k)) = l.last() {
                let mut parent = l.clone();
                parent.pop();
                at(&mut m, &parent).as_table_mut().unwrap().remove(k);
                *run.checked += 1;
                if let Err(e) = load_mutated(*kind, d.path(), &name, &m) {
                    if !e.contains(k.as_str()) || !e.contains(&name) {
                        run.failures.push(format!(
                            "{}: `{}` left out: the error does not name it: {e}",
                            path.display(),
                            show(l)
                        ));
                    }
                }
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {checked} mutations failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

fn qavoid(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_qavoid"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("the qavoid binary runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The command exited with 2, without a panic, and its error names every needle.
fn assert_bad_input(o: &Output, what: &str, needles: &[&str]) {
    let e = stderr(o);
    assert_eq!(o.status.code(), Some(2), "{what}: {e}");
    assert!(!e.contains("panicked"), "{what}: {e}");
    for n in needles {
        assert!(e.contains(n), "{what}: expected {n:?} in: {e}");
    }
}
