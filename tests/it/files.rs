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

use crate::support::{qavoid, read_stderr_until, stderr};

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
    /// `configs/*.toml` with `[[worlds]]`: long-flight design configs (`LongFlightConfig`).
    LongFlight,
    /// `configs/suites/*.toml` (`Suite`).
    Suite,
    /// `configs/grids/*.toml` (`Grid`).
    Grid,
    /// `configs/waypoints/*.toml` (`WaypointFile`, then its route).
    Waypoints,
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
                Some("") if std::fs::read_to_string(&p).unwrap().contains("[[worlds]]") => {
                    Kind::LongFlight
                }
                Some("") => Kind::Paper,
                Some("suites") => Kind::Suite,
                Some("grids") => Kind::Grid,
                Some("waypoints") => Kind::Waypoints,
                Some("worlds" | "worlds/foreign") => Kind::World,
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
        Kind::LongFlight => {
            qavoid::offline::train::long_flight::LongFlightConfig::load(path).map(|_| ())
        }
        Kind::Suite => qavoid::offline::suite::Suite::load(path).map(|_| ()),
        Kind::Grid => qavoid::offline::sweep::Grid::load(path).map(|_| ()),
        Kind::Waypoints => qavoid::flight::goal::route::WaypointFile::load(path)
            .and_then(|w| w.route(path, None))
            .map(|_| ()),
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
    eprintln!("{checked} mutations of {} files", files.len());
    assert!(
        failures.is_empty(),
        "{} of {checked} mutations failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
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

/// A good table (the paper config and world, a few values set) saved as `dir/name`.
fn good_table(dir: &Path, name: &str) -> PathBuf {
    use qavoid::flight::policy::actions::Action;
    use qavoid::flight::policy::qtable::{TableMeta, V1Table};
    use qavoid::flight::sense::perception::State;
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = PaperConfig::load(&root.join("configs/paper.toml")).unwrap();
    let world = World::load(&root.join("configs/worlds/paper.toml")).unwrap();
    let sim = SimConfig {
        physics_dt_s: config.sim.physics_dt_s,
        ..SimConfig::default()
    };
    let mut t = V1Table::new(TableMeta {
        config,
        seed: 1,
        world_name: world.name.clone(),
        world_path: "configs/worlds/paper.toml".into(),
        world: qavoid::offline::provenance::record(&world),
        sim: qavoid::offline::provenance::record(&sim),
        episodes: 1,
        interrupted: false,
    });
    t.set(State::from_index(5).unwrap(), Action::Left, 0.75);
    let p = dir.join(name);
    t.save(&p).unwrap();
    p
}

fn json_edit(p: &Path, edit: impl FnOnce(&mut serde_json::Value)) -> String {
    let mut j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
    edit(&mut j);
    j.to_string()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn bad_q_tables_exit_2_naming_the_file_from_every_command_that_reads_one() {
    let d = tempfile::tempdir().unwrap();
    let good = good_table(d.path(), "good.json");
    let text = std::fs::read_to_string(&good).unwrap();
    // GIVEN a table truncated, corrupted, of another version, 143 x 3, 144 x 4, with a NaN; a
    // directory and a missing path
    let mut corrupted = text.clone().into_bytes();
    corrupted[text.find("\"rows\"").unwrap() + 30] = b'}';
    let cases: Vec<(&str, Option<String>, &str)> = vec![
        (
            "truncated.json",
            Some(text[..text.len() / 2].to_string()),
            "truncated",
        ),
        (
            "corrupted.json",
            Some(String::from_utf8(corrupted).unwrap()),
            "corrupted",
        ),
        (
            "version.json",
            Some(json_edit(&good, |j| j["format_version"] = 3.into())),
            "format_version",
        ),
        (
            "143x3.json",
            Some(json_edit(&good, |j| {
                j["rows"].as_array_mut().unwrap().pop();
            })),
            "143 rows",
        ),
        (
            "144x4.json",
            Some(json_edit(&good, |j| {
                for r in j["rows"].as_array_mut().unwrap() {
                    r["q"].as_array_mut().unwrap().push(0.0.into());
                }
            })),
            "4 q values",
        ),
        (
            "nan.json",
            Some(json_edit(&good, |j| {
                j["rows"][5]["q"][1] = serde_json::Value::Null
            })),
            "not a finite number",
        ),
        ("missing.json", None, "check the path"),
    ];
    let mut paths = Vec::new();
    for (name, text, needle) in &cases {
        let p = d.path().join(name);
        if let Some(t) = text {
            std::fs::write(&p, t).unwrap();
        }
        paths.push((p, *needle));
    }
    let sub = d.path().join("a-directory");
    std::fs::create_dir(&sub).unwrap();
    paths.push((sub, "is a directory"));
    // WHEN inspect reads each THEN exit 2, the file and the problem named
    for (p, needle) in &paths {
        let o = qavoid(&["inspect", "--qtable", s(p)]);
        let name = p.file_name().unwrap().to_str().unwrap();
        assert_bad_input(&o, &format!("inspect {name}"), &[name, needle]);
    }
    // AND eval, fly (before connecting to anything) and replay too
    for (p, needle) in [&paths[0], &paths[3], &paths[5]] {
        let name = p.file_name().unwrap().to_str().unwrap();
        let o = qavoid(&["eval", "--qtable", s(p), "--starts", "1"]);
        assert_bad_input(&o, &format!("eval {name}"), &[name, needle]);
        let o = qavoid(&["fly", "--qtable", s(p), "--connect", "udpout:127.0.0.1:9"]);
        assert_bad_input(&o, &format!("fly {name}"), &[name, needle]);
        // (replay reads the table before the tlog: the tlog need not exist)
        let o = qavoid(&["replay", "no.tlog", "--qtable", s(p)]);
        assert_bad_input(&o, &format!("replay {name}"), &[name, needle]);
    }
    // AND demo, finding a broken table where it keeps its own, says how to replace it
    let demo = d.path().join("demo");
    std::fs::create_dir(&demo).unwrap();
    std::fs::write(demo.join("qtable.json"), &text[..100]).unwrap();
    let o = qavoid(&["demo", "--out", s(&demo)]);
    assert_bad_input(&o, "demo", &["qtable.json", "truncated", "--retrain"]);
    // AND the good table works, so the failures above are the files' fault
    let o = qavoid(&["inspect", "--qtable", s(&good)]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn bad_toml_files_exit_2_naming_file_and_field_from_every_command_that_reads_one() {
    let d = tempfile::tempdir().unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let write = |name: &str, shipped: &str, from: &str, to: &str| {
        let text = std::fs::read_to_string(root.join(shipped)).unwrap();
        assert!(text.contains(from), "{shipped} has no {from:?}");
        let p = d.path().join(name);
        std::fs::write(&p, text.replacen(from, to, 1)).unwrap();
        p
    };
    // training config: an unknown field and a wrong type
    let cfg = write(
        "unknown.toml",
        "configs/paper.toml",
        "alpha = 0.5",
        "alpha = 0.5\nalfa = 0.5",
    );
    let o = qavoid(&["train", "--config", s(&cfg)]);
    assert_bad_input(&o, "train unknown field", &["unknown.toml", "alfa"]);
    let cfg = write(
        "type.toml",
        "configs/paper.toml",
        "gamma = 0.95",
        "gamma = \"high\"",
    );
    let o = qavoid(&["train", "--config", s(&cfg)]);
    assert_bad_input(&o, "train wrong type", &["type.toml", "gamma"]);
    // a vehicle file named by the config that is not there
    let cfg_v = write(
        "vehicle.toml",
        "configs/paper.toml",
        "# vehicle = \"vehicle/quad.toml\"",
        "vehicle = \"no-such-quad.toml\"",
    );
    let o = qavoid(&[
        "train",
        "--config",
        s(&cfg_v),
        "--world",
        "configs/worlds/paper.toml",
    ]);
    assert_bad_input(
        &o,
        "train vehicle",
        &[
            "no-such-quad.toml",
            "named by `vehicle` in",
            "check the path",
        ],
    );
    // world, vehicle and autopilot profile files given to the SITL
    let w = write(
        "world.toml",
        "configs/worlds/paper.toml",
        "altitude_m = ",
        "altitude_m = \"up\"\nold_altitude_m = ",
    );
    let o = qavoid(&["sitl", "--world", s(&w)]);
    assert_bad_input(&o, "sitl world", &["world.toml", "altitude_m"]);
    let v = write(
        "quad.toml",
        "configs/vehicle/quad.toml",
        "mass_kg = 1.5",
        "mass_kg = 1500.0",
    );
    let o = qavoid(&["sitl", "--vehicle", s(&v)]);
    assert_bad_input(
        &o,
        "sitl vehicle",
        &["quad.toml", "vehicle.mass_kg", "[0.05, 100]"],
    );
    let a = write(
        "px4.toml",
        "configs/autopilot/px4.toml",
        "[behaviour]",
        "[behaviour]\nwarp_drive = true",
    );
    let o = qavoid(&["sitl", "--profile-file", s(&a)]);
    assert_bad_input(&o, "sitl profile", &["px4.toml", "warp_drive"]);
    // a world for eval and fly that is missing, or a directory
    let table = good_table(d.path(), "q.json");
    let o = qavoid(&[
        "eval",
        "--qtable",
        s(&table),
        "--world",
        "no/such/world.toml",
    ]);
    assert_bad_input(&o, "eval world", &["no/such/world.toml", "check the path"]);
    let o = qavoid(&["fly", "--qtable", s(&table), "--world", s(d.path())]);
    assert_bad_input(&o, "fly world", &["is a directory"]);
    let o = qavoid(&["fly", "--qtable", s(&table), "--config", s(&cfg)]);
    assert_bad_input(&o, "fly config", &["type.toml", "gamma"]);
}

/// Names of the entries in `dir`, sorted.
fn listing(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn output_paths_that_cannot_be_written_exit_2_before_any_work_and_clobber_nothing() {
    let d = tempfile::tempdir().unwrap();
    let a_file = d.path().join("a-file");
    std::fs::write(&a_file, b"keep").unwrap();
    let t0 = std::time::Instant::now();
    // GIVEN `train --out` naming a file, or a file under a file
    let o = qavoid(&[
        "train",
        "--config",
        "configs/paper.toml",
        "--out",
        s(&a_file),
    ]);
    assert_bad_input(&o, "train --out file", &["a-file", "not a directory"]);
    let under = a_file.join("run");
    let o = qavoid(&[
        "train",
        "--config",
        "configs/paper.toml",
        "--out",
        s(&under),
    ]);
    assert_bad_input(&o, "train --out under a file", &["a-file"]);
    // GIVEN a run directory with a good table, where another output's name is a directory
    let run = d.path().join("run");
    std::fs::create_dir(&run).unwrap();
    let table = good_table(&run, "qtable.json");
    let before = std::fs::read(&table).unwrap();
    std::fs::create_dir(run.join("summary.json")).unwrap();
    let o = qavoid(&["train", "--config", "configs/paper.toml", "--out", s(&run)]);
    assert_bad_input(
        &o,
        "train summary.json taken",
        &["summary.json", "is a directory"],
    );
    // AND a failing config
    let o = qavoid(&["train", "--config", "no/such.toml", "--out", s(&run)]);
    assert_bad_input(&o, "train bad config", &["no/such.toml"]);
    // THEN the good table is untouched and nothing was left beside it
    assert_eq!(std::fs::read(&table).unwrap(), before);
    assert_eq!(listing(&run), ["qtable.json", "summary.json"]);
    // GIVEN eval, fly, sitl and demo outputs that are directories or under a file
    let o = qavoid(&["eval", "--qtable", s(&table), "--figure", s(d.path())]);
    assert_bad_input(&o, "eval --figure dir", &["is a directory"]);
    let o = qavoid(&["fly", "--qtable", s(&table), "--log", s(d.path())]);
    assert_bad_input(&o, "fly --log dir", &["is a directory"]);
    let o = qavoid(&[
        "fly",
        "--qtable",
        s(&table),
        "--tlog",
        s(&a_file.join("f.tlog")),
    ]);
    assert_bad_input(&o, "fly --tlog under a file", &["f.tlog"]);
    let o = qavoid(&["fly", "--qtable", s(&table), "--picture", s(&run)]);
    assert_bad_input(&o, "fly --picture dir", &["is a directory"]);
    let o = qavoid(&["sitl", "--tlog", s(d.path())]);
    assert_bad_input(&o, "sitl --tlog dir", &["is a directory"]);
    let o = qavoid(&["demo", "--out", s(&a_file)]);
    assert_bad_input(&o, "demo --out file", &["a-file", "not a directory"]);
    // THEN the file in the way is untouched, and all of it took no training, flight or wait
    assert_eq!(std::fs::read(&a_file).unwrap(), b"keep");
    assert_eq!(std::fs::read(&table).unwrap(), before);
    assert!(t0.elapsed().as_secs() < 20, "{:?}", t0.elapsed());
    // AND a read-only directory is refused the same way (root writes anywhere: then say so)
    if permissions_are_enforced(d.path()) {
        use std::os::unix::fs::PermissionsExt;
        let ro = d.path().join("ro");
        std::fs::create_dir(&ro).unwrap();
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o500)).unwrap();
        let out = ro.join("run");
        let o = qavoid(&["train", "--config", "configs/paper.toml", "--out", s(&out)]);
        assert_bad_input(&o, "train --out read-only", &["ro", "permission"]);
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o700)).unwrap();
    } else {
        eprintln!("note: running as root, a read-only output directory is not testable here");
    }
}

/// Can this process be refused a read? (root is never refused.)
fn permissions_are_enforced(dir: &Path) -> bool {
    use std::os::unix::fs::PermissionsExt;
    let p = dir.join(".perm-probe");
    std::fs::write(&p, b"x").unwrap();
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o000)).unwrap();
    let enforced = std::fs::read(&p).is_err();
    std::fs::remove_file(&p).unwrap();
    enforced
}

#[test]
fn a_missing_file_is_named_once_with_its_cause_once() {
    // GIVEN a table path that does not exist
    let d = tempfile::tempdir().unwrap();
    let q = d.path().join("q.json");
    // WHEN the binary is asked to read it
    let o = qavoid(&["inspect", "--qtable", q.to_str().unwrap()]);
    // THEN it exits 2 with one line naming the file, the OS's reason appearing once
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.starts_with("error: ") && e.contains("q.json"), "{e}");
    assert_eq!(e.matches("No such file").count(), 1, "{e}");
}

#[test]
fn truncated_or_garbled_tlogs_are_errors_naming_the_file_never_panics() {
    use qavoid_sitl::contract::tlog::read_checked;
    use qavoid_sitl::contract::wire::{STX_V1, STX_V2};
    use rand::{Rng, SeedableRng};
    // GIVEN 300 seeded files of tlog-shaped records (timestamps, start bytes, lengths, flags
    // and payloads at random), cut at a random length
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("flight.tlog");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
    let mut errors = 0;
    for _ in 0..300 {
        let mut bytes = Vec::new();
        for _ in 0..rng.random_range(0..6) {
            bytes.extend(rng.random::<u64>().to_be_bytes());
            bytes.push([STX_V1, STX_V2, STX_V2, rng.random()][rng.random_range(0..4)]);
            let len: u8 = rng.random();
            bytes.push(len);
            bytes.push(rng.random_range(0..2));
            bytes.extend((0..len as usize + 24).map(|_| rng.random::<u8>()));
        }
        let cut = rng.random_range(0..=bytes.len());
        bytes.truncate(cut);
        std::fs::write(&p, &bytes).unwrap();
        // WHEN read with CRC checks THEN records or an error naming the file, never a panic
        if let Err(e) = read_checked(&p) {
            errors += 1;
            assert!(e.to_string().contains("flight.tlog"), "{e}");
        }
    }
    assert!(
        errors > 250,
        "only {errors} of 300 garbled files were errors"
    );
    // AND a missing file or a directory
    for bad in [d.path().join("none.tlog"), d.path().to_path_buf()] {
        let e = read_checked(&bad).unwrap_err().to_string();
        assert!(e.contains(bad.to_str().unwrap()), "{e}");
    }
}

#[test]
fn a_training_killed_mid_run_leaves_the_good_table_whole() {
    // GIVEN a run directory holding a good table, and a training into it far too long to end
    let d = tempfile::tempdir().unwrap();
    let table = good_table(d.path(), "qtable.json");
    let before = std::fs::read(&table).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_qavoid"))
        .args([
            "train",
            "--config",
            "configs/paper.toml",
            "--fidelity",
            "kinematic",
        ])
        .args([
            "--episodes",
            "100000000",
            "--eval-starts",
            "0",
            "--out",
            s(d.path()),
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let _err = read_stderr_until(&mut child, "training");
    std::thread::sleep(std::time::Duration::from_millis(200));
    // WHEN it is killed (no chance to clean up: a crash, a power cut of the process)
    child.kill().unwrap();
    child.wait().unwrap();
    // THEN the old table is there byte for byte, and no partial file was left beside it
    assert_eq!(std::fs::read(&table).unwrap(), before);
    assert_eq!(listing(d.path()), ["qtable.json"]);
}
