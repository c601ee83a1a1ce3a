//! Issue 29, finding 5: every preset's joint ranges and speeds are the figures of the
//! source table in `docs/kinematics.md` (section 11), figure by figure, and every figure
//! there names its source — so the code cannot drift from its cited data sheet unseen.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

use zenarm_kinematics::model::presets;

/// One row of the table: preset, joint index, (min, max) in degrees, speed in °/s, source.
struct Row {
    preset: String,
    joint: usize,
    range: (f64, f64),
    speed: f64,
    source: String,
}

fn number(s: &str) -> f64 {
    s.trim().replace('−', "-").parse().unwrap_or_else(|e| panic!("`{s}` is not a number: {e}"))
}

fn rows() -> Vec<Row> {
    let doc = include_str!("../../docs/kinematics.md");
    let section = doc.split("## 11. ").nth(1).expect("docs/kinematics.md has section 11");
    section
        .lines()
        .filter_map(|l| l.strip_prefix("| "))
        .map(|l| l.split(" | ").map(str::trim).collect::<Vec<_>>())
        .filter(|c| c.len() == 5 && c[0] != "preset" && !c[0].starts_with("---"))
        .map(|c| {
            let joint = c[1].strip_prefix('J').and_then(|j| j.parse::<usize>().ok()).expect("a joint J1…J6");
            let (lo, hi) = c[2].split_once('…').expect("a range `min … max`");
            Row {
                preset: c[0].to_string(),
                joint: joint - 1,
                range: (number(lo), number(hi)),
                speed: number(c[3]),
                source: c[4].trim_end_matches('|').trim().to_string(),
            }
        })
        .collect()
}

#[test]
fn every_preset_figure_is_its_cited_sources_figure() {
    let rows = rows();
    let mut wrong = Vec::new();
    for name in presets::ALL {
        let m = presets::by_name(name).unwrap();
        let mine: Vec<&Row> = rows.iter().filter(|r| r.preset == name).collect();
        assert_eq!(mine.len(), 6, "{name}: the source table has {} rows, not 6", mine.len());
        for r in mine {
            assert!(!r.source.is_empty(), "{name} J{}: no source named", r.joint + 1);
            let l = &m.joints()[r.joint].limits;
            let got = (l.min.to_degrees(), l.max.to_degrees(), l.max_speed.to_degrees());
            let want = (r.range.0, r.range.1, r.speed);
            let close = |a: f64, b: f64| (a - b).abs() < 1e-9;
            if !(close(got.0, want.0) && close(got.1, want.1) && close(got.2, want.2)) {
                wrong.push(format!("{name} J{}: preset {got:?}, source table {want:?}", r.joint + 1));
            }
        }
    }
    assert!(wrong.is_empty(), "figures differ from the cited sources:\n{}", wrong.join("\n"));
    // No row for a preset that does not exist.
    for r in &rows {
        assert!(presets::ALL.contains(&r.preset.as_str()), "the table names an unknown preset `{}`", r.preset);
    }
}

#[test]
fn the_m10ia_takes_the_data_sheets_whole_degrees_and_the_tx2_60_the_more_restrictive_figures() {
    // The rules of the finding, not the figures again: ROS-Industrial's rounded radians were
    // ±179.91°, 210.28 °/s …, so every M-10iA figure in whole degrees is the data sheet's;
    // where the TX2-60's two sources disagree, the narrower range and the slower joint.
    let deg = |name: &str, j: usize| {
        let l = presets::by_name(name).unwrap().joints()[j].limits;
        [l.min.to_degrees(), l.max.to_degrees(), l.max_speed.to_degrees()]
    };
    for j in 0..6 {
        for x in deg("m10ia", j) {
            assert!((x - x.round()).abs() < 1e-9, "M-10iA J{}: {x}° is not a whole degree", j + 1);
        }
    }
    // (recorded from the data sheet, ROS-Industrial's staubli_tx2_60_support)
    let two_sources = [(1, 2, 410.0, 385.0), (2, 2, 540.0, 500.0), (2, 1, 142.5, 152.5)];
    for (j, figure, recorded, ros) in two_sources {
        let got = deg("tx2-60", j)[figure];
        let restrictive = f64::min(recorded, ros);
        assert!((got - restrictive).abs() < 1e-9, "TX2-60 J{}: {got}, the more restrictive is {restrictive}", j + 1);
    }
}
