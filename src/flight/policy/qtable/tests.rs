//! The version-1 table file: round trips, and every bad file refused with its name and problem.

use super::*;
use qavoid_sitl::world::{Rect, World};

pub(crate) fn meta() -> TableMeta {
    let r = Rect {
        north_min_m: -5.0,
        north_max_m: 5.0,
        east_min_m: -5.0,
        east_max_m: 5.0,
    };
    TableMeta {
        config: PaperConfig::with_world("w.toml"),
        seed: 7,
        world_name: "test".into(),
        world_path: "w.toml".into(),
        world: crate::offline::provenance::record(&World::new("test", 2.0, r, r, vec![])),
        sim: crate::offline::provenance::record(&qavoid_sitl::sim::SimConfig::default()),
        episodes: 3,
        interrupted: false,
    }
}

fn table() -> V1Table {
    let mut t = V1Table::new(meta());
    let s = State::from_id(1023).unwrap();
    t.set(s, Action::Left, 0.1 + 0.2);
    t.set(s, Action::Right, -1e-300);
    t.visit(s, Action::Left);
    t
}

#[test]
fn save_load_round_trips_bit_for_bit() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("q.json");
    let t = table();
    t.save(&p).unwrap();
    let u = V1Table::load(&p).unwrap();
    assert_eq!(t, u);
    assert_eq!(u.visits(State::from_id(1023).unwrap()), &[0, 1, 0]);
}

#[test]
fn greedy_breaks_ties_forward_first() {
    let mut t = V1Table::new(meta());
    let s = State::from_index(0).unwrap();
    assert_eq!(t.greedy(s), Action::Forward);
    t.set(s, Action::Left, 1.0);
    t.set(s, Action::Right, 1.0);
    assert_eq!(t.greedy(s), Action::Left);
    t.set(s, Action::Forward, 1.0);
    assert_eq!(t.greedy(s), Action::Forward);
}

fn err_of(text: &str) -> String {
    V1Table::from_json(text, Path::new("bad.json"))
        .unwrap_err()
        .to_string()
}

#[test]
fn bad_files_are_errors_naming_the_file_and_the_problem() {
    let good = table().to_json();
    assert!(err_of("{").contains("bad.json"));
    assert!(
        err_of(&good.replace("\"format_version\": 1", "\"format_version\": 9"))
            .contains("format_version")
    );
    // a non-finite value (serde_json writes NaN as null)
    let v = good.replacen("0.30000000000000004", "null", 1);
    assert!(err_of(&v).contains("not a finite number"), "{}", err_of(&v));
    // a missing row
    let mut j: serde_json::Value = serde_json::from_str(&good).unwrap();
    j["rows"].as_array_mut().unwrap().pop();
    assert!(err_of(&j.to_string()).contains("143 rows"));
    // a short row
    let mut j: serde_json::Value = serde_json::from_str(&good).unwrap();
    j["rows"][3]["q"].as_array_mut().unwrap().pop();
    assert!(err_of(&j.to_string()).contains("expected 3"));
    // a state space that does not match its config
    let mut j: serde_json::Value = serde_json::from_str(&good).unwrap();
    j["state_space"]["perception"]["bins_m"][0] = 2.0.into();
    assert!(err_of(&j.to_string()).contains("state_space"));
}

#[test]
fn load_expecting_refuses_another_state_space() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("q.json");
    table().save(&p).unwrap();
    let other = PerceptionConfig {
        bins_m: [2.0, 4.0],
        ..PerceptionConfig::default()
    };
    let e = V1Table::load_expecting(&p, &StateSpace::new(&other, &ActionConfig::default()))
        .unwrap_err()
        .to_string();
    assert!(e.contains("different state space"), "{e}");
    let same = StateSpace::new(&PerceptionConfig::default(), &ActionConfig::default());
    assert!(V1Table::load_expecting(&p, &same).is_ok());
    let e = V1Table::load(&d.path().join("missing.json"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("missing.json") && e.contains("cannot read"),
        "{e}"
    );
}

/// Every problem a bad table file has must come back as an error naming the file.
fn assert_refused(text: &str, what: &str, needle: &str) {
    match V1Table::from_json(text, Path::new("bad.json")) {
        Ok(_) => panic!("{what}: accepted"),
        Err(e) => {
            let e = e.to_string();
            assert!(e.starts_with("bad.json: "), "{what}: {e}");
            assert!(e.contains(needle), "{what}: expected {needle:?} in: {e}");
        }
    }
}

fn edited(good: &str, edit: impl FnOnce(&mut serde_json::Value)) -> String {
    let mut j: serde_json::Value = serde_json::from_str(good).unwrap();
    edit(&mut j);
    j.to_string()
}

#[test]
fn a_truncated_table_is_refused_at_every_length() {
    // GIVEN a good table cut short anywhere before its closing brace
    let good = table().to_json();
    let end = good.rfind('}').unwrap();
    let mut cuts: Vec<usize> = (0..end).step_by(97).collect();
    cuts.extend([1, end - 1, end]);
    for cut in cuts {
        if !good.is_char_boundary(cut) {
            continue;
        }
        // THEN it is refused as truncated (or not JSON at all when nothing is left)
        let needle = if good[..cut].trim().is_empty() {
            "ends early"
        } else {
            "truncated"
        };
        assert_refused(&good[..cut], &format!("cut at {cut}"), needle);
    }
}

#[test]
fn a_corrupted_table_never_panics_and_never_loads_bad_values() {
    // GIVEN a good table with one byte changed at 400 seeded positions, to 4 kinds of
    // garbage
    use rand::{Rng, SeedableRng};
    let good = table().to_json().into_bytes();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
    let mut refused = 0;
    for n in 0..400 {
        let mut b = good.clone();
        let at = rng.random_range(0..b.len());
        b[at] = [b'x', b'9', b'"', b'{'][n % 4];
        let text = String::from_utf8(b).unwrap();
        // THEN it is refused naming the file, or (a digit changed into a digit) loads as a
        // valid table: finite values, the state space its config defines
        match V1Table::from_json(&text, Path::new("bad.json")) {
            Err(e) => {
                refused += 1;
                assert!(e.to_string().starts_with("bad.json: "), "{e}");
            }
            Ok(t) => {
                for i in 0..State::COUNT {
                    let s = State::from_index(i).unwrap();
                    assert!(t.row(s).iter().all(|v| v.is_finite()));
                }
                assert!(t.meta.config.validate(Path::new("x")).is_ok());
                assert!(t.meta.world.is_object() && t.meta.sim.is_object());
            }
        }
    }
    assert!(refused > 200, "only {refused} of 400 refused");
}

#[test]
fn a_table_of_another_format_or_version_is_refused_naming_the_field() {
    let good = table().to_json();
    for (what, edit, needle) in [
        ("version 2", serde_json::json!(2), "`format_version` is 2"),
        ("version 0", serde_json::json!(0), "`format_version` is 0"),
        ("version \"1\"", serde_json::json!("1"), "reads version 1"),
        (
            "version -1",
            serde_json::json!(-1),
            "`format_version` is -1",
        ),
    ] {
        let t = edited(&good, |j| j["format_version"] = edit);
        assert_refused(&t, what, needle);
    }
    let t = edited(&good, |j| {
        j.as_object_mut().unwrap().remove("format_version");
    });
    assert_refused(&t, "no version", "`format_version` is missing");
    let t = edited(&good, |j| j["format"] = "qavoid-world".into());
    assert_refused(&t, "another format", "not a qavoid Q-table");
    assert_refused("[1, 2, 3]", "an array", "not an object");
    assert_refused("name = \"paper\"\n", "a TOML file", "not valid JSON");
    let t = edited(&good, |j| j["colour"] = "blue".into());
    assert_refused(&t, "an unknown field", "colour");
}

#[test]
fn a_table_of_another_shape_is_refused() {
    let good = table().to_json();
    // 143 x 3 and 145 x 3
    let t = edited(&good, |j| {
        j["rows"].as_array_mut().unwrap().pop();
    });
    assert_refused(&t, "143 x 3", "has 143 rows, expected 144");
    let t = edited(&good, |j| {
        let r = j["rows"][0].clone();
        j["rows"].as_array_mut().unwrap().push(r);
    });
    assert_refused(&t, "145 x 3", "has 145 rows");
    // 144 x 4 and 144 x 2: every row, or just one
    let t = edited(&good, |j| {
        for r in j["rows"].as_array_mut().unwrap() {
            r["q"].as_array_mut().unwrap().push(0.0.into());
            r["visits"].as_array_mut().unwrap().push(0.into());
        }
    });
    assert_refused(&t, "144 x 4", "row 0 (state 0000): 4 q values");
    let t = edited(&good, |j| {
        j["rows"][77]["q"].as_array_mut().unwrap().pop();
    });
    assert_refused(&t, "one row of 2", "row 77");
    let t = edited(&good, |j| {
        j["rows"][5]["visits"]
            .as_array_mut()
            .unwrap()
            .push(1.into());
    });
    assert_refused(&t, "4 visit counts", "4 visit counts");
    // rows swapped, a state id changed, no rows at all
    let t = edited(&good, |j| j["rows"].as_array_mut().unwrap().swap(3, 4));
    assert_refused(&t, "rows swapped", "row 3");
    let t = edited(&good, |j| j["rows"][9]["state_id"] = 9999.into());
    assert_refused(&t, "state id", "state_id 9999");
    let t = edited(&good, |j| j["rows"] = serde_json::json!([]));
    assert_refused(&t, "no rows", "has 0 rows");
    // a state space that claims 143 states or 4 actions
    let t = edited(&good, |j| j["state_space"]["states"] = 143.into());
    assert_refused(&t, "states = 143", "`state_space.states`");
    let t = edited(&good, |j| {
        j["state_space"]["actions"]
            .as_array_mut()
            .unwrap()
            .push("up".into())
    });
    assert_refused(&t, "4 actions", "`state_space.actions`");
}

#[test]
fn non_finite_and_mistyped_values_are_refused() {
    let good = table().to_json();
    // NaN is written by JSON libraries as null, infinity as an overflowing literal or a
    // bare word
    let row = good.find("0.30000000000000004").unwrap();
    for (bad, needle) in [
        ("null", "not a finite number"),
        ("1e999", "number out of range"),
        ("-1e999", "number out of range"),
        ("NaN", "not valid JSON"),
        ("Infinity", "not valid JSON"),
        ("\"0.3\"", "not a valid Q-table"),
    ] {
        let t = format!("{}{bad}{}", &good[..row], &good[row + 19..]);
        assert_refused(&t, bad, needle);
    }
    // a negative or fractional visit count
    let t = edited(&good, |j| j["rows"][2]["visits"][0] = (-1).into());
    assert_refused(&t, "visits -1", "not a valid Q-table");
    let t = edited(&good, |j| j["rows"][2]["visits"][0] = 0.5.into());
    assert_refused(&t, "visits 0.5", "not a valid Q-table");
}

#[test]
fn a_recorded_config_world_or_simulator_out_of_range_is_refused() {
    let good = table().to_json();
    let t = edited(&good, |j| {
        j["meta"]["config"]["training"]["alpha"] = 7.into()
    });
    assert_refused(&t, "alpha", "training.alpha");
    // the training record must be one (its values are `provenance`'s to check)
    let t = edited(&good, |j| j["meta"]["world"] = 3.into());
    assert_refused(&t, "world not an object", "`meta.world`");
    let t = edited(&good, |j| j["meta"]["sim"] = "x".into());
    assert_refused(&t, "sim not an object", "`meta.sim`");
    // bins changed in both places alike are a valid other state space, caught only by
    // `load_expecting` (tested above); changed in one place they are refused
    let t = edited(&good, |j| {
        j["state_space"]["perception"]["bins_m"][0] = 2.0.into()
    });
    assert_refused(&t, "bins", "`state_space.perception`");
}

#[test]
fn unreadable_table_paths_name_the_file() {
    let d = tempfile::tempdir().unwrap();
    let e = V1Table::load(d.path()).unwrap_err().to_string();
    assert!(e.contains("is a directory"), "{e}");
    let p = d.path().join("bin.json");
    std::fs::write(&p, [0x7b, 0xff, 0x00, 0x7d]).unwrap();
    let e = V1Table::load(&p).unwrap_err().to_string();
    assert!(e.contains("bin.json") && e.contains("not UTF-8"), "{e}");
}

#[test]
fn a_failing_save_keeps_the_good_table() {
    // GIVEN a good table on disk
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("q.json");
    table().save(&p).unwrap();
    let before = std::fs::read(&p).unwrap();
    // WHEN a save to a path under that file fails (a file is in the way of the directory)
    let e = V1Table::new(meta())
        .save(&p.join("nested.json"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("nested.json"), "{e}");
    // AND a save is interrupted half-way (the writer fails after writing part)
    let r = qavoid_sitl::contract::config::write_atomic_with(&p, |tmp| {
        std::fs::write(tmp, &before[..before.len() / 2])?;
        Err::<(), _>(std::io::Error::other("interrupted"))
    });
    assert!(r.is_err());
    // THEN the good table is still there, whole, and nothing else is left beside it
    assert_eq!(std::fs::read(&p).unwrap(), before);
    assert!(V1Table::load(&p).is_ok());
    assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 1);
}
