//! The engines' collision counter against a brute-force count: after
//! every step, each pair inside r2 that was at r2 or beyond after the step
//! before is one collision (all N² pairs, minimum image).

mod common;
use common::*;

use grancool_core::{Model, Particles, SimBox};
use grancool_md::{Collisions, Engine, EngineMode, MdParams};

/// The pairs within r2, by particle id.
fn inside(p: &Particles, b: SimBox, r2: f64) -> std::collections::BTreeSet<(u32, u32)> {
    let mut s = std::collections::BTreeSet::new();
    for i in 0..p.len() {
        for j in i + 1..p.len() {
            let d = [
                b.min_image(p.x[j] - p.x[i]),
                b.min_image(p.y[j] - p.y[i]),
                b.min_image(p.z[j] - p.z[i]),
            ];
            if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < r2 * r2 {
                let (a, c) = (p.id[i].min(p.id[j]), p.id[i].max(p.id[j]));
                s.insert((a, c));
            }
        }
    }
    s
}

fn counted(engine: EngineMode, collisions: Collisions, t: f64, dt_max: bool) -> (u64, u64) {
    let (p, b) = cold(300, t, 5);
    let model = Model {
        mu: 0.1,
        ..Model::default()
    };
    let mut prm = MdParams {
        engine,
        collisions,
        ..MdParams::new(model, 0.0005)
    };
    if dt_max {
        prm.dt_rule = Some(grancool_md::DtRule::new(0.0005, 0.004, 12.0).unwrap());
    }
    let mut e = Engine::new(p, b, prm).unwrap();
    let mut before = inside(&e.particles(), b, model.r2);
    let c0 = e.collisions();
    let mut brute = 0u64;
    for _ in 0..1500 {
        let stride = e.dt_level();
        e.step_by(stride).unwrap();
        let now = inside(&e.particles(), b, model.r2);
        brute += now.difference(&before).count() as u64;
        before = now;
    }
    (e.collisions() - c0, brute)
}

#[test]
fn every_engine_counts_the_collisions_a_brute_force_count_finds() {
    for (engine, collisions, t, rule) in [
        (EngineMode::Stepped, Collisions::Stepped, 1.0, false),
        (EngineMode::Stepped, Collisions::Stepped, 0.05, true),
        (EngineMode::Event, Collisions::Stepped, 0.05, false),
        (EngineMode::Event, Collisions::Stepped, 0.05, true),
        (EngineMode::Auto, Collisions::Stepped, 1.0, false),
        (EngineMode::Event, Collisions::Exact, 0.05, true),
    ] {
        let (got, brute) = counted(engine, collisions, t, rule);
        let what = format!("{engine:?} {collisions:?} T = {t} rule {rule}");
        assert!(brute > 50, "{what}: only {brute} collisions");
        // Held pairs (exact) are read on their path at each step; the
        // brute count sees them as the engine does.
        assert_eq!(got, brute, "{what}");
    }
}
