//! Tests of the sector map: carving, the sweep, what is forgotten and what is not trusted.
use crate::flight::sense::sector_map::*;
use qavoid_sitl::contract::geometry::Vec3;

fn design(sweep_deg: f64) -> SectorMapDesign {
    SectorMapDesign {
        cell_m: 0.25,
        forget_s: 4.0,
        window_m: 60.0,
        sweep_deg,
        sweep_period_s: 1.2,
    }
}

fn pose(n: f64, e: f64, yaw_deg: f64) -> Pose {
    Pose {
        pos_ned_m: Vec3::new(n, e, -3.0),
        yaw_rad: yaw_deg.to_radians(),
    }
}

/// The 8 sectors seen from `p` of one post (a point) at `post` (N, E) before a far
/// backdrop: the post's sector reads its distance, the others 18 m.
fn sectors_of_post(p: &Pose, post: (f64, f64)) -> Scan {
    let (dn, de) = (post.0 - p.pos_ned_m.x, post.1 - p.pos_ned_m.y);
    let left_deg = (p.yaw_rad - de.atan2(dn)).to_degrees();
    let beams = (0..8)
        .map(|k| {
            let angle_deg = if k <= 4 {
                45.0 * k as f64
            } else {
                45.0 * k as f64 - 360.0
            };
            let off = (left_deg - angle_deg + 180.0).rem_euclid(360.0) - 180.0;
            Beam {
                angle_deg,
                range_m: Some(if off.abs() <= 22.5 {
                    dn.hypot(de)
                } else {
                    18.0
                }),
            }
        })
        .collect();
    Scan {
        beams,
        max_range_m: 20.0,
    }
}

fn beam_at(scan: &Scan, left_deg: f64) -> Option<f64> {
    scan.beams
        .iter()
        .min_by(|a, b| {
            (a.angle_deg - left_deg)
                .abs()
                .total_cmp(&(b.angle_deg - left_deg).abs())
        })
        .unwrap()
        .range_m
}

#[test]
fn one_reading_is_the_whole_arc_and_never_farther_than_the_return() {
    // GIVEN a post 10 m ahead and 1.5 m left, seen once from the origin facing north
    let mut m = SectorMap::new(design(0.0));
    let p = pose(0.0, 0.0, 0.0);
    m.observe(&sectors_of_post(&p, (10.0, -1.5)), &p, 0.0);
    let mut s = Scan::default();
    m.scan_into(&p, 0.0, &mut s);
    // THEN the synthetic scan is OBSTACLE_DISTANCE's 72 sectors
    assert_eq!(s.beams.len(), 72);
    assert_eq!(
        crate::flight::sense::sensor::SensorLayout::of_scan(&s),
        Some(crate::flight::sense::sensor::SensorLayout::ObstacleDistance72)
    );
    // AND every 5° of the front sector reads about the post's distance (the arc), none farther
    let r = 10.0f64.hypot(1.5);
    for a in [-20.0, -10.0, 0.0, 10.0, 20.0] {
        let got = beam_at(&s, a).unwrap();
        assert!(got <= r + 0.01 && got > r - 0.8, "{a}: {got}");
    }
    // AND a side sector reads free out to its own return
    assert!(
        beam_at(&s, 90.0).is_some_and(|x| x > 17.0),
        "{:?}",
        beam_at(&s, 90.0)
    );
}

#[test]
fn sweeping_the_yaw_narrows_a_return_to_its_side_of_the_travel() {
    // GIVEN the same post, seen while the yaw swings 20° either side of north
    let mut m = SectorMap::new(design(20.0));
    let post = (10.0, -1.5);
    for i in 0..=12 {
        let t = i as f64 * 0.1;
        let yaw = m.design().sweep().offset_rad(t).to_degrees();
        let p = pose(0.0, 0.0, yaw);
        m.observe(&sectors_of_post(&p, post), &p, t);
    }
    let p = pose(0.0, 0.0, 0.0);
    let mut s = Scan::default();
    m.scan_into(&p, 1.2, &mut s);
    // THEN the right of the travel (negative angles) reads past the post's distance
    let r = 10.0f64.hypot(1.5);
    assert!(
        beam_at(&s, -10.0).is_none_or(|x| x > r + 1.0),
        "{:?}",
        beam_at(&s, -10.0)
    );
    // AND the post's own 5° still read it, never farther
    let at = (1.5f64 / 10.0).atan().to_degrees();
    assert!(
        beam_at(&s, at).unwrap() <= r + 0.01,
        "{:?}",
        beam_at(&s, at)
    );
}

#[test]
fn free_space_is_forgotten_after_forget_s_and_when_the_window_moves_on() {
    let mut m = SectorMap::new(design(0.0));
    let p = pose(0.0, 0.0, 0.0);
    m.observe(&sectors_of_post(&p, (10.0, 0.0)), &p, 0.0);
    let mut s = Scan::default();
    m.scan_into(&p, 3.9, &mut s);
    assert!(beam_at(&s, 90.0).is_some_and(|x| x > 17.0));
    m.scan_into(&p, 4.1, &mut s);
    assert!(beam_at(&s, 90.0).unwrap() < 1.0, "{:?}", beam_at(&s, 90.0));
    // far away, the window recentres and knows nothing
    m.observe(
        &Scan {
            beams: vec![],
            max_range_m: 20.0,
        },
        &pose(40.0, 0.0, 0.0),
        1.0,
    );
    m.scan_into(&pose(40.0, 0.0, 0.0), 1.0, &mut s);
    assert!(s.beams.iter().all(|b| b.range_m.unwrap() < 1.0));
}

#[test]
fn recentring_the_window_keeps_what_the_old_and_new_windows_share() {
    // GIVEN free space proved all round the origin (a post 10 m east, a backdrop 18 m away)
    let mut m = SectorMap::new(design(0.0));
    let p = pose(0.0, 0.0, 0.0);
    m.observe(&sectors_of_post(&p, (0.0, 10.0)), &p, 0.0);
    // WHEN the vehicle flies 16 m north (past a quarter window: it recentres)
    let on = pose(16.0, 0.0, 0.0);
    let empty = Scan {
        beams: vec![],
        max_range_m: 20.0,
    };
    m.observe(&empty, &on, 1.0);
    let mut s = Scan::default();
    m.scan_into(&on, 1.0, &mut s);
    // THEN looking back south it still knows the way it came is free (16 m back to the
    // origin, and on)
    assert!(
        beam_at(&s, 180.0).is_none_or(|x| x > 19.0),
        "{:?}",
        beam_at(&s, 180.0)
    );
}

#[test]
fn nothing_in_range_counts_for_its_decision_only_and_a_return_on_a_freed_arc_comes_back() {
    // GIVEN a post 6 m ahead, seen, then the front sector reading nothing (a dropout)
    let mut m = SectorMap::new(design(0.0));
    let p = pose(0.0, 0.0, 0.0);
    m.observe(&sectors_of_post(&p, (6.0, 0.0)), &p, 0.0);
    let mut dropout = sectors_of_post(&p, (6.0, 0.0));
    dropout.beams[0].range_m = None;
    let p1 = pose(0.3, 0.0, 0.0);
    m.observe(&dropout, &p1, 0.1);
    let mut s = Scan::default();
    // THEN it reads free at that decision only, as the sector itself says
    m.scan_into(&p1, 0.1, &mut s);
    assert!(
        beam_at(&s, 0.0).is_none_or(|x| x > 5.7),
        "{:?}",
        beam_at(&s, 0.0)
    );
    // AND at the next decision the post is where it was seen
    m.scan_into(&p1, 0.3, &mut s);
    assert!(
        beam_at(&s, 0.0).unwrap() <= 5.7 + 0.01,
        "{:?}",
        beam_at(&s, 0.0)
    );
    // AND WHEN memory wrongly holds a post's whole arc free (here: free proved by a
    // far reading before the post was there to see), a return on it brings it back
    let mut m = SectorMap::new(design(0.0));
    let far = sectors_of_post(&p, (15.0, 0.0));
    m.observe(&far, &p, 0.0);
    let p2 = pose(0.5, 0.0, 0.0);
    m.observe(&sectors_of_post(&p2, (6.0, 0.0)), &p2, 0.1);
    m.scan_into(&p2, 0.1, &mut s);
    assert!(
        beam_at(&s, 0.0).unwrap() <= 5.5 + 0.01,
        "{:?}",
        beam_at(&s, 0.0)
    );
}

#[test]
fn nothing_in_range_read_for_a_second_is_trusted_like_a_return() {
    let mut m = SectorMap::new(design(0.0));
    let mut open = sectors_of_post(&pose(0.0, 0.0, 0.0), (0.0, -18.0));
    open.beams[0].range_m = None;
    for i in 0..=12 {
        let t = i as f64 * 0.1;
        let p = pose(0.1 * i as f64, 0.0, 0.0);
        m.observe(&open, &p, t);
    }
    let mut s = Scan::default();
    let p = pose(1.2, 0.0, 0.0);
    m.scan_into(&p, 3.0, &mut s);
    assert!(
        beam_at(&s, 0.0).is_none_or(|x| x > 15.0),
        "{:?}",
        beam_at(&s, 0.0)
    );
}

#[test]
fn a_return_held_while_the_vehicle_moves_carves_nothing() {
    let mut m = SectorMap::new(design(0.0));
    let p = pose(0.0, 0.0, 0.0);
    let scan = sectors_of_post(&p, (8.0, 0.0));
    m.observe(&scan, &p, 0.0);
    // the same 8 m read 2 m further on: the post is 6 m away, not 8
    let mut held = m.clone();
    let p2 = pose(2.0, 0.0, 0.0);
    held.observe(&scan, &p2, 0.1);
    let mut a = Scan::default();
    let mut b = Scan::default();
    held.scan_into(&p2, 0.1, &mut a);
    m.scan_into(&p2, 0.1, &mut b);
    let front = |x: &Scan| -> Vec<Beam> {
        x.beams
            .iter()
            .filter(|b| b.angle_deg.abs() < 18.0)
            .copied()
            .collect()
    };
    assert_eq!(front(&a), front(&b), "the held value carved");
    assert!(
        beam_at(&a, 0.0).unwrap() <= 6.0 + 0.01,
        "{:?}",
        beam_at(&a, 0.0)
    );
}

#[test]
fn the_sweep_is_a_triangle_of_the_asked_amplitude() {
    let d = design(15.0).sweep();
    assert!(d.offset_rad(0.0).abs() < 1e-12);
    assert!((d.offset_rad(0.3).to_degrees() - 15.0).abs() < 1e-9);
    assert!((d.offset_rad(0.9).to_degrees() + 15.0).abs() < 1e-9);
    assert!(design(0.0).sweep().offset_rad(0.3) == 0.0);
}
