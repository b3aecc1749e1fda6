//! The event-aware engine against the stepped one and against all-pairs
//! scans: the same contacts, the same dynamics up to rounding, bit-identical
//! restores and thread counts, and the automatic choice.

mod common;
use common::*;

use grancool_core::{Model, Particles, SimBox, min_image};
use grancool_md::{DtRule, Engine, EngineMode, EngineState, MdParams};

fn params(mu: f64, mode: EngineMode) -> MdParams {
    MdParams {
        engine: mode,
        ..MdParams::new(
            Model {
                mu,
                ..Model::default()
            },
            0.0005,
        )
    }
}

/// Every pair closer than r2 by brute force, as (id, id, r) with the lower
/// id first, sorted.
fn all_pair_contacts(p: &Particles, b: SimBox, r2: f64) -> Vec<(u32, u32, f64)> {
    let (l, half) = (b.l, 0.5 * b.l);
    let mut out = Vec::new();
    for i in 0..p.len() {
        for j in i + 1..p.len() {
            let d = [
                min_image(p.x[j] - p.x[i], l, half),
                min_image(p.y[j] - p.y[i], l, half),
                min_image(p.z[j] - p.z[i], l, half),
            ];
            let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            if r < r2 {
                let (a, c) = (p.id[i].min(p.id[j]), p.id[i].max(p.id[j]));
                out.push((a, c, r));
            }
        }
    }
    out.sort_by_key(|a| (a.0, a.1));
    out
}

fn engine_contacts(e: &Engine) -> Vec<(u32, u32, f64)> {
    let p = e.particles();
    let mut out: Vec<(u32, u32, f64)> = e
        .contacts()
        .map(|c| {
            let (a, b) = (p.id[c.i as usize], p.id[c.j as usize]);
            (a.min(b), a.max(b), c.r)
        })
        .collect();
    out.sort_by_key(|a| (a.0, a.1));
    out
}

#[test]
fn event_contacts_are_every_pair_inside_the_shell_at_every_step() {
    // A cool gas (many free flights, some contacts), through list builds:
    // the contacts the event engine finds from its queue and the particles
    // in contact are all the pairs inside r2 at the step's positions.
    let (p, b) = cold(1500, 0.05, 7);
    let mut e = Engine::new(p, b, params(0.1, EngineMode::Event)).unwrap();
    assert!(e.in_event());
    let r2 = Model::default().r2;
    let mut seen = 0;
    for s in 0..1500 {
        e.step_once().unwrap();
        if s % 5 == 0 {
            let want = all_pair_contacts(&e.particles(), b, r2);
            let got = engine_contacts(&e);
            assert_eq!(
                got.iter().map(|c| (c.0, c.1)).collect::<Vec<_>>(),
                want.iter().map(|c| (c.0, c.1)).collect::<Vec<_>>(),
                "step {}",
                e.step()
            );
            for (g, w) in got.iter().zip(&want) {
                assert!((g.2 - w.2).abs() < 1e-12, "{g:?} vs {w:?}");
            }
            seen += got.len();
        }
    }
    assert!(e.n_rebuilds() >= 1, "no list build was crossed");
    assert!(seen > 100, "too few contacts to test: {seen}");
    let (popped, _) = e.event_queue_counts();
    assert!(popped > 0, "no contact began from the queue");
}

#[test]
fn event_and_stepped_engines_agree_up_to_rounding() {
    // The same state, mu = 0.1, 600 steps: both engines find the same
    // contacts at every step and end within rounding of each other (the
    // flights x0 + v t and the stepped sums x += v dt differ in the last
    // bits only).
    let (p, b) = cold(3000, 0.2, 11);
    let mut a = Engine::new(p.clone(), b, params(0.1, EngineMode::Stepped)).unwrap();
    let mut e = Engine::new(p, b, params(0.1, EngineMode::Event)).unwrap();
    for _ in 0..600 {
        a.step_once().unwrap();
        e.step_once().unwrap();
        assert_eq!(a.n_contacts(), e.n_contacts(), "step {}", a.step());
    }
    let (pa, pe) = (a.particles(), e.particles());
    let by_id = |p: &Particles| {
        let mut k: Vec<usize> = (0..p.len()).collect();
        k.sort_by_key(|&i| p.id[i]);
        k
    };
    let (ka, ke) = (by_id(&pa), by_id(&pe));
    let mut worst: f64 = 0.0;
    for (&i, &j) in ka.iter().zip(&ke) {
        let d = [
            b.min_image(pa.x[i] - pe.x[j]),
            b.min_image(pa.y[i] - pe.y[j]),
            b.min_image(pa.z[i] - pe.z[j]),
            pa.vx[i] - pe.vx[j],
            pa.vy[i] - pe.vy[j],
            pa.vz[i] - pe.vz[j],
        ];
        worst = d.iter().fold(worst, |m, x| m.max(x.abs()));
    }
    assert!(worst < 1e-9, "largest difference {worst:.3e}");
    let rel = (a.w_friction() - e.w_friction()).abs() / a.w_friction();
    assert!(
        a.w_friction() > 0.0 && rel < 1e-9,
        "friction work {rel:.3e}"
    );
}

#[test]
fn event_energy_balance_holds() {
    let (p, b) = cold(3000, 0.1, 5);
    let mut e = Engine::new(p, b, params(0.1, EngineMode::Event)).unwrap();
    let e0 = e.e0();
    let mut worst: f64 = 0.0;
    for s in 1..=4000 {
        e.step_once().unwrap();
        if s % 50 == 0 {
            let res = e.kinetic_energy() + e.potential_energy() + e.w_friction() - e0;
            worst = worst.max(res.abs() / e0);
        }
    }
    assert!(e.w_friction() > 0.05 * e0, "W {} of {e0}", e.w_friction());
    // The stepped engine's bound on the same test (Verlet's O(dt²) error).
    assert!(worst < 5e-4, "relative energy residual {worst:.3e}");
    let m = e.momentum();
    assert!(m.iter().all(|x| x.abs() < 1e-10), "momentum {m:?}");
}

fn restore_case(mode: EngineMode, dt_rule: bool, split_at: u64, total: u64) {
    let (p, b) = cold(2500, 0.02, 9);
    let mut prm = params(0.15, mode);
    if dt_rule {
        prm.dt_rule = Some(DtRule::new(0.0005, 0.0015, 24.0).unwrap());
    }
    let run = |e: &mut Engine, to: u64| {
        while e.step() < to {
            let s = e.dt_level().min(to - e.step());
            e.step_by(s).unwrap();
        }
    };
    let mut a = Engine::new(p.clone(), b, prm).unwrap();
    run(&mut a, total);
    // C stops on a step that A lands on too: it never shortens a stride.
    let mut c = Engine::new(p, b, prm).unwrap();
    while c.step() < split_at {
        let s = c.dt_level();
        c.step_by(s).unwrap();
    }
    let state: EngineState = c.state();
    assert_eq!(state.flight.is_some(), c.in_event());
    drop(c);
    let mut d = Engine::from_state(state, b, prm).unwrap();
    run(&mut d, total);
    assert!(a.n_rebuilds() > 1, "no list build crossed");
    assert_eq!(a.event_steps(), d.event_steps());
    assert_eq!(bits(&a), bits(&d), "{mode:?}, rule {dt_rule}");
}

#[test]
fn event_restores_bit_identically() {
    restore_case(EngineMode::Event, false, 1337, 3000);
    restore_case(EngineMode::Event, true, 1001, 3000);
    restore_case(EngineMode::Auto, true, 2000, 4000);
}

#[test]
fn event_bit_identical_for_one_and_two_threads() {
    let run = |threads: usize| {
        on_threads(threads, || {
            let (p, b) = cold(9000, 0.05, 3);
            let mut e = Engine::new(p, b, params(0.1, EngineMode::Event)).unwrap();
            for _ in 0..1500 {
                e.step_once().unwrap();
            }
            assert!(e.n_rebuilds() >= 1);
            bits(&e)
        })
    };
    assert_eq!(run(1), run(2));
}

#[test]
fn auto_enters_the_event_engine_once_contacts_are_few() {
    // Shells overlapping at the start (pairs inside r2) in a cold gas: many
    // contacts first, so auto starts stepped; they push apart, the contacts
    // fall below the threshold and auto enters the event engine at a list
    // build. A restore across the switch continues bit-identically.
    let (mut p, b) = dense(3000, 1.097, 13);
    let t0 = p.temperature(1.0);
    for v in [&mut p.vx, &mut p.vy, &mut p.vz] {
        for x in v.iter_mut() {
            *x *= (0.0005 / t0).sqrt();
        }
    }
    let prm = params(0.5, EngineMode::Auto);
    let mut a = Engine::new(p.clone(), b, prm).unwrap();
    assert!(!a.in_event(), "{} contacts at the start", a.n_contacts());
    let mut switched_at = None;
    for _ in 0..6000 {
        a.step_once().unwrap();
        if a.in_event() && switched_at.is_none() {
            switched_at = Some(a.step());
        }
    }
    let at = switched_at.expect("auto never entered the event engine");
    assert!(at > 1, "entered at the start, not at a list build");
    assert!(a.in_event() && a.event_steps() > 0);
    assert_eq!(a.event_steps(), a.step() - at + 1);
    let mut c = Engine::new(p, b, prm).unwrap();
    for _ in 0..at - 1 {
        c.step_once().unwrap();
    }
    assert!(!c.in_event());
    let mut d = Engine::from_state(c.state(), b, prm).unwrap();
    while d.step() < a.step() {
        d.step_once().unwrap();
    }
    assert_eq!(bits(&a), bits(&d));
}

/// Kinetic energy, momentum and kurtosis of the velocities `e.particles()`
/// reports (in event mode, the flights'), summed in index order as the
/// engine sums one chunk (fewer than 2048 particles).
fn moments_of_reported(e: &Engine) -> (f64, [f64; 3], f64) {
    let p = e.particles();
    let m = e.params().model.mass;
    let n = p.len() as f64;
    let mut s = [-0.0f64; 10];
    for i in 0..p.len() {
        let v = p.vel(i);
        s[0] += v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
        for k in 0..3 {
            s[1 + k] += v[k];
            s[4 + k] += v[k] * v[k];
            s[7 + k] += v[k].powi(4);
        }
    }
    let mut kurtosis = 0.0;
    for k in 0..3 {
        let (m2, m4) = (s[4 + k] / n, s[7 + k] / n);
        kurtosis += m4 / (m2 * m2) / 3.0;
    }
    (0.5 * m * s[0], [m * s[1], m * s[2], m * s[3]], kurtosis)
}

#[test]
fn thermo_sums_follow_the_flights_velocities_at_every_step() {
    // The thermo rows must follow the velocities the engine reports, which
    // the event engine updates only for the particles in contact before or
    // after a step. The stepped engine sums them in a pass (bit for bit the
    // sums below); the event engine from running sums kept exactly (md
    // 0.5.2), which equal an exact recount (`running_sums_agree`) and so
    // the plain float sums to rounding: a stale velocity would move them
    // by far more. With the adaptive rule (the kinks where contacts begin
    // and end), across list builds, and across the automatic switch into
    // the event engine.
    let check = |e: &mut Engine, steps: usize| {
        let mut in_event = 0;
        for _ in 0..steps {
            let s = e.dt_level();
            e.step_by(s).unwrap();
            let vm = e.velocity_moments();
            let (ek, mom, ku) = moments_of_reported(e);
            let step = e.step();
            assert_eq!(
                e.kinetic_energy().to_bits(),
                vm.e_kin.to_bits(),
                "step {step}"
            );
            if e.in_event() {
                in_event += 1;
                assert_eq!(e.running_sums_agree(), Some(true), "step {step}");
                let close = |a: f64, b: f64, scale: f64| (a - b).abs() <= 1e-12 * scale;
                assert!(
                    close(vm.e_kin, ek, ek),
                    "e_kin at step {step}: {} {ek}",
                    vm.e_kin
                );
                assert!(close(vm.kurtosis, ku, ku), "kurtosis at step {step}");
                // Σ v_k is near zero: its rounding scales with Σ |v_k|.
                let scale = (2.0 * ek * e.n_particles() as f64).sqrt();
                for (&got, &want) in vm.momentum.iter().zip(&mom) {
                    assert!(close(got, want, scale), "momentum at step {step}");
                }
            } else {
                assert_eq!(vm.e_kin.to_bits(), ek.to_bits(), "e_kin at step {step}");
                let bits3 = |a: [f64; 3]| a.map(f64::to_bits);
                assert_eq!(bits3(vm.momentum), bits3(mom), "momentum at step {step}");
                assert_eq!(
                    vm.kurtosis.to_bits(),
                    ku.to_bits(),
                    "kurtosis at step {step}"
                );
            }
        }
        in_event
    };
    let rule = Some(DtRule::new(0.0005, 0.0015, 24.0).unwrap());
    let (p, b) = cold(1500, 0.05, 11);
    let mut prm = params(0.1, EngineMode::Event);
    prm.dt_rule = rule;
    let mut e = Engine::new(p, b, prm).unwrap();
    assert_eq!(check(&mut e, 2000), 2000);
    assert!(e.n_rebuilds() >= 1 && e.w_friction() > 0.0);
    // Overlapping shells in a cold gas: auto starts stepped and switches.
    let (mut p, b) = dense(1500, 1.097, 13);
    let t0 = p.temperature(1.0);
    for v in [&mut p.vx, &mut p.vy, &mut p.vz] {
        for x in v.iter_mut() {
            *x *= (0.0005 / t0).sqrt();
        }
    }
    let mut prm = params(0.5, EngineMode::Auto);
    prm.dt_rule = rule;
    let mut a = Engine::new(p, b, prm).unwrap();
    assert!(!a.in_event());
    let in_event = check(&mut a, 5000);
    assert!(
        in_event > 0 && in_event < 5000,
        "{in_event} of 5000 steps event"
    );
}

#[test]
fn memory_per_particle_counts_the_event_engines_arrays() {
    // The event engine keeps each particle's flight in 128 bytes besides
    // the particles (52 bytes), their reference positions (24) and the
    // lists: a count that left them out would stay near the stepped one.
    let (p, b) = cold(3000, 0.05, 3);
    let stepped = Engine::new(p.clone(), b, params(0.1, EngineMode::Stepped)).unwrap();
    let event = Engine::new(p, b, params(0.1, EngineMode::Event)).unwrap();
    assert!(event.in_event());
    let (s, e) = (stepped.bytes_per_particle(), event.bytes_per_particle());
    assert!(e >= 128.0 + 52.0 + 24.0, "event {e:.1} bytes a particle");
    assert!(e > s + 128.0, "event {e:.1} against stepped {s:.1}");
}
