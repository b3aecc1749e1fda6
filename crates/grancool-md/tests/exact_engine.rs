//! Exact collisions in the event engine (`collisions: exact`): an isolated
//! pair's contact solved whole, against an independent fine RK4 of the same
//! contact; a gas's momentum and energy balance with pairs held mid-contact;
//! bit-identical restores from a state with held pairs and across thread
//! counts; the contacts counted by how they went.

mod common;
use common::*;

use grancool_core::{Model, Particles, SimBox};
use grancool_md::{Collisions, Engine, EngineMode, EngineState, MdParams};

fn params(mu: f64) -> MdParams {
    MdParams {
        engine: EngineMode::Event,
        collisions: Collisions::Exact,
        ..MdParams::new(
            Model {
                mu,
                ..Model::default()
            },
            0.0005,
        )
    }
}

#[test]
fn a_two_body_collision_through_the_engine_is_exact() {
    // Cold and hot speeds, head on to grazing, three frictions, run by the
    // engine to well past the contact: the outgoing relative velocity
    // against the independent RK4 (step 5e-8, its own error about 1e-10).
    let mut worst: f64 = 0.0;
    for mu in [0.1, 0.15, 0.3] {
        for s in [0.02, 0.2, 3.0] {
            for bfrac in [0.0, 0.45, 0.9] {
                let m = Model {
                    mu,
                    ..Model::default()
                };
                let r2 = m.r2;
                let gap = 0.02;
                let x0 = 3.0;
                let bimp = bfrac * r2;
                // The flights enter the shell after `gap` of relative travel.
                let dx = (r2 * r2 - bimp * bimp).sqrt() + gap;
                let start = [[x0, x0, x0], [x0 + dx, x0 + bimp, x0]];
                let vel = [[0.5 * s, 0.0, 0.0], [-0.5 * s, 0.0, 0.0]];
                let (p, b) = two(8.0, start, vel);
                let mut e = Engine::new(p, b, params(mu)).unwrap();
                let e0 = e.kinetic_energy();
                let t_end = gap / s + 0.2;
                let steps = (t_end / 0.0005).ceil() as u64;
                for _ in 0..steps {
                    e.step_once().unwrap();
                    // Held mid-contact: the path's kinetic and shell energy
                    // and the friction so far.
                    let bal = e.kinetic_energy() + e.potential_energy() + e.w_friction() - e0;
                    assert!(bal.abs() < 1e-10 * e0, "balance {bal:e} of {e0:e}");
                }
                let (vi, vj) = (vel_of(&e, 0), vel_of(&e, 1));
                let u: [f64; 3] = std::array::from_fn(|k| vj[k] - vi[k]);
                let d0 = [dx, bimp, 0.0];
                let u0 = [-s, 0.0, 0.0];
                let want = if bfrac == 0.0 {
                    // Head on, closed form: |u_out| = |u_in| sqrt((1 − μ)/(1 + μ)),
                    // straight back.
                    [s * ((1.0 - mu) / (1.0 + mu)).sqrt(), 0.0, 0.0]
                } else {
                    rk4_relative(&m, d0, u0, t_end, 5e-8 * (0.05f64).min(0.1 / s) / 0.05)
                };
                let n = want.iter().map(|x| x * x).sum::<f64>().sqrt();
                let err = (0..3).map(|k| (u[k] - want[k]).powi(2)).sum::<f64>().sqrt() / n;
                worst = worst.max(err);
                assert!(err < 1e-8, "mu {mu}, s {s}, b {bfrac}: {err:e}");
                let c = e.collision_counts();
                assert_eq!(
                    (c.exact, c.clustered, c.refused),
                    (1, 0, 0),
                    "mu {mu}, s {s}, b {bfrac}"
                );
                // Momentum exact to round-off.
                let mom: Vec<f64> = (0..3).map(|k| vi[k] + vj[k]).collect();
                assert!(mom.iter().all(|x| x.abs() < 1e-15), "{mom:?}");
            }
        }
    }
    eprintln!("worst relative error of the outgoing relative velocity: {worst:e}");
}

#[test]
fn a_cold_gas_keeps_momentum_and_held_pairs_add_nothing_to_the_energy_residual() {
    // The same gas with stepped and with exact collisions: the energy
    // residual E_kin + E_pot + W − E_0 comes from the stepped contacts'
    // integration (the paper's dt); the held pairs, read on their paths at
    // every check, add none, so the exact run's residual stays within the
    // stepped run's. Momentum is exact in both.
    let run = |mode: Collisions| {
        let (p, b) = cold(4000, 0.01, 5);
        let mut e = Engine::new(
            p,
            b,
            MdParams {
                collisions: mode,
                ..params(0.1)
            },
        )
        .unwrap();
        let e0 = e.kinetic_energy() + e.potential_energy();
        let (mut res, mut held_seen) = (Vec::new(), 0);
        for k in 0..4000 {
            e.step_once().unwrap();
            if k % 200 == 0 {
                held_seen += e.state().flight.as_ref().map_or(0, |f| f.held.len());
                res.push((e.kinetic_energy() + e.potential_energy() + e.w_friction() - e0) / e0);
                let mo = e.momentum();
                assert!(mo.iter().all(|x| x.abs() < 1e-11), "{mo:?}");
            }
        }
        (res, held_seen, e.collision_counts(), e.w_friction())
    };
    let (stepped, _, _, _) = run(Collisions::Stepped);
    let (exact, held_seen, c, w) = run(Collisions::Exact);
    for (k, (a, b)) in exact.iter().zip(&stepped).enumerate() {
        assert!(
            a.abs() <= 1.5 * b.abs() + 1e-12,
            "check {k}: exact {a:e}, stepped {b:e}"
        );
    }
    assert!(held_seen > 0, "no pair held at a check");
    assert!(c.exact > 100, "{c:?}");
    assert!(w > 0.0);
    eprintln!("{c:?}, held at the checks: {held_seen}");
}

#[test]
fn a_state_with_held_pairs_restores_bit_identically_on_any_thread_count() {
    let (p, b) = cold(3000, 0.02, 9);
    let prm = params(0.15);
    let run = |threads: usize, p: Particles| {
        on_threads(threads, move || {
            let mut a = Engine::new(p, b, prm).unwrap();
            for _ in 0..3000 {
                a.step_once().unwrap();
            }
            bits(&a)
        })
    };
    let whole = run(1, p.clone());
    assert_eq!(whole, run(2, p.clone()), "one and two threads");
    // Stop at a step with pairs held, restore, go on.
    let mut c = Engine::new(p, b, prm).unwrap();
    let mut state: Option<EngineState> = None;
    for k in 0..3000 {
        c.step_once().unwrap();
        if k >= 1200 {
            let s = c.state();
            if s.flight.as_ref().is_some_and(|f| !f.held.is_empty()) {
                state = Some(s);
                break;
            }
        }
    }
    let state = state.expect("a step with held pairs");
    let done = state.step;
    let mut d = Engine::from_state(state, b, prm).unwrap();
    for _ in done..3000 {
        d.step_once().unwrap();
    }
    assert_eq!(bits(&d), whole, "restored at step {done}");
}

/// A slow pair colliding in a big box while a fast third particle far
/// from it sets off a list build every 17 steps or so: each build ends the
/// pair's hold mid-contact (it renumbers the particles) and the pair is held
/// again from its solved state (md 0.5.4).
fn pair_with_a_fast_bystander(s: f64, bfrac: f64) -> (Particles, SimBox, [f64; 3], f64) {
    let r2 = Model::default().r2;
    let gap = 0.01;
    let bimp = bfrac * r2;
    let dx = (r2 * r2 - bimp * bimp).sqrt() + gap;
    let mut p = Particles::default();
    p.push(0, [3.0, 3.0, 3.0], [0.5 * s, 0.0, 0.0]);
    p.push(1, [3.0 + dx, 3.0 + bimp, 3.0], [-0.5 * s, 0.0, 0.0]);
    // Never within 12 of the pair (minimum image in the box of 20).
    p.push(2, [10.0, 12.0, 15.0], [12.0, 0.0, 0.0]);
    (
        p,
        SimBox::new(20.0).unwrap(),
        [dx, bimp, 0.0],
        gap / s + 0.1,
    )
}

#[test]
fn list_builds_in_mid_contact_leave_the_collision_exact() {
    for mu in [0.1, 0.3] {
        for (s, bfrac) in [(0.05, 0.45), (0.2, 0.8), (0.1, 0.0)] {
            let (p, b, d0, t_end) = pair_with_a_fast_bystander(s, bfrac);
            let mut e = Engine::new(p, b, params(mu)).unwrap();
            let e0 = e.kinetic_energy();
            for _ in 0..(t_end / 0.0005).ceil() as u64 {
                e.step_once().unwrap();
                let bal = e.kinetic_energy() + e.potential_energy() + e.w_friction() - e0;
                assert!(bal.abs() < 1e-10 * e0, "balance {bal:e} of {e0:e}");
            }
            let c = e.collision_counts();
            assert!(c.interrupted >= 2 && c.reheld == c.interrupted, "{c:?}");
            assert_eq!((c.exact, c.clustered, c.refused), (1, 0, 0), "{c:?}");
            let (vi, vj) = (vel_of(&e, 0), vel_of(&e, 1));
            let u: [f64; 3] = std::array::from_fn(|k| vj[k] - vi[k]);
            let m = Model {
                mu,
                ..Model::default()
            };
            let want = if bfrac == 0.0 {
                [s * ((1.0 - mu) / (1.0 + mu)).sqrt(), 0.0, 0.0]
            } else {
                rk4_relative(
                    &m,
                    d0,
                    [-s, 0.0, 0.0],
                    t_end,
                    5e-8 * (0.05f64).min(0.1 / s) / 0.05,
                )
            };
            let n = want.iter().map(|x| x * x).sum::<f64>().sqrt();
            let err = (0..3).map(|k| (u[k] - want[k]).powi(2)).sum::<f64>().sqrt() / n;
            // Stepped from the first build on (md 0.5.3) it was about 1e-3.
            assert!(err < 1e-8, "mu {mu}, s {s}, b {bfrac}: {err:e} after {c:?}");
        }
    }
}

#[test]
fn a_state_held_from_inside_the_shell_restores_bit_identically() {
    let (p, b, _, _) = pair_with_a_fast_bystander(0.05, 0.45);
    let prm = params(0.15);
    let steps = 600;
    let whole = {
        let mut a = Engine::new(p.clone(), b, prm).unwrap();
        for _ in 0..steps {
            a.step_once().unwrap();
        }
        bits(&a)
    };
    let mut c = Engine::new(p, b, prm).unwrap();
    let mut restored = 0;
    for _ in 0..steps {
        c.step_once().unwrap();
        let s = c.state();
        if s.flight
            .as_ref()
            .is_some_and(|f| f.held.iter().any(|r| r.inside))
        {
            // Restore here and go on from the restored engine.
            c = Engine::from_state(s, b, prm).unwrap();
            restored += 1;
        }
    }
    assert!(restored >= 10, "held from inside at {restored} steps");
    assert_eq!(bits(&c), whole, "restored at {restored} steps");
}

#[test]
fn two_pairs_colliding_side_by_side_are_both_held_and_exact() {
    // Two pairs 1.25 apart across their paths (list neighbours: r2 + skin
    // = 1.3, never closer than r2), the second contact beginning 2 steps
    // after the first: md 0.5.3 refused a hold beside a held pair and
    // stepped it (clustered 1); since 0.5.4 the held pair counts by its
    // own hold's bound, and both are exact.
    let mu = 0.15;
    let (s, bfrac) = (0.05, 0.45);
    let r2 = Model::default().r2;
    let bimp = bfrac * r2;
    let dx = (r2 * r2 - bimp * bimp).sqrt();
    let mut p = Particles::default();
    let gaps = [0.01, 0.0101];
    for (q, gap) in gaps.into_iter().enumerate() {
        let z = 3.0 + 1.25 * q as f64;
        p.push(2 * q as u32, [3.0, 3.0, z], [0.5 * s, 0.0, 0.0]);
        p.push(
            2 * q as u32 + 1,
            [3.0 + dx + gap, 3.0 + bimp, z],
            [-0.5 * s, 0.0, 0.0],
        );
    }
    let b = SimBox::new(12.0).unwrap();
    let mut e = Engine::new(p, b, params(mu)).unwrap();
    let e0 = e.kinetic_energy();
    let t_end = 0.0101 / s + 0.1;
    let mut both_held = false;
    for _ in 0..(t_end / 0.0005).ceil() as u64 {
        e.step_once().unwrap();
        let held = e.state().flight.map_or(0, |f| f.held.len());
        both_held |= held == 2;
        let bal = e.kinetic_energy() + e.potential_energy() + e.w_friction() - e0;
        assert!(bal.abs() < 1e-10 * e0, "balance {bal:e} of {e0:e}");
    }
    let c = e.collision_counts();
    assert_eq!((c.exact, c.clustered, c.interrupted), (2, 0, 0), "{c:?}");
    assert!(both_held, "never both held at once");
    let m = Model {
        mu,
        ..Model::default()
    };
    for (q, gap) in gaps.into_iter().enumerate() {
        let (vi, vj) = (vel_of(&e, 2 * q as u32), vel_of(&e, 2 * q as u32 + 1));
        let u: [f64; 3] = std::array::from_fn(|k| vj[k] - vi[k]);
        let want = rk4_relative(&m, [dx + gap, bimp, 0.0], [-s, 0.0, 0.0], t_end, 5e-8);
        let n = want.iter().map(|x| x * x).sum::<f64>().sqrt();
        let err = (0..3).map(|k| (u[k] - want[k]).powi(2)).sum::<f64>().sqrt() / n;
        assert!(err < 1e-8, "pair {q}: {err:e}");
    }
}

/// Runs the engine on `p` to time `t` with `prm`, step by step: every
/// particle's velocity (by id) and the collision counts.
fn run_to(
    p: &Particles,
    b: grancool_core::SimBox,
    prm: MdParams,
    t: f64,
) -> (Vec<[f64; 3]>, grancool_md::CollisionCounts) {
    let mut e = Engine::new(p.clone(), b, prm).unwrap();
    let steps = (t / prm.dt).round() as u64;
    for _ in 0..steps {
        e.step_once().unwrap();
    }
    let v = (0..p.len() as u32).map(|id| vel_of(&e, id)).collect();
    (v, e.collision_counts())
}

/// Each particle's velocity within `rel` of the reference's (or of 0.1,
/// for a slow one).
fn assert_velocities_close(got: &[[f64; 3]], want: &[[f64; 3]], rel: f64) {
    for (id, (g, w)) in got.iter().zip(want).enumerate() {
        let n = w.iter().map(|x| x * x).sum::<f64>().sqrt();
        let err = (0..3).map(|k| (g[k] - w[k]).powi(2)).sum::<f64>().sqrt();
        assert!(err < rel * n.max(0.1), "particle {id}: {g:?} against {w:?}");
    }
}

#[test]
fn a_hold_is_ended_when_a_neighbour_is_knocked_towards_it() {
    // A head-on pair (0, 1) whose contact begins at t = 0.01; particle 2
    // rests beside particle 0, 0.015 outside its shell's reach, so its
    // straight flight cannot touch the pair and the pair is held; particle
    // 3, outside both lists, hits 2 at t ≈ 0.015 and knocks it into 0
    // while the pair is still held. The engine must see that and step the
    // pair on: the four velocities against the stepped engine at a tenth
    // of the step (whose own error is about 1e-5 here).
    let m = Model {
        mu: 0.1,
        ..Model::default()
    };
    let r2 = m.r2;
    let c = [4.0, 4.0, 4.0];
    let y2 = c[1] + r2 + 0.015;
    let mut p = Particles::default();
    p.push(0, c, [0.1, 0.0, 0.0]);
    p.push(1, [c[0] + r2 + 0.002, c[1], c[2]], [-0.1, 0.0, 0.0]);
    p.push(2, [c[0], y2, c[2]], [0.0; 3]);
    p.push(3, [c[0], y2 + r2 + 0.03, c[2]], [0.0, -2.0, 0.0]);
    let b = grancool_core::SimBox::new(12.0).unwrap();
    let (want, _) = run_to(&p, b, MdParams::new(m, 0.00005), 0.3);
    // The knock reaches the pair: 0 leaves with a sizeable sideways speed.
    assert!(want[0][1] < -0.1, "{want:?}");
    let (got, counts) = run_to(&p, b, params(0.1), 0.3);
    assert!(counts.rechecked >= 1, "{counts:?}");
    assert_velocities_close(&got, &want, 2e-3);
}

#[test]
fn holds_are_ended_when_a_speed_passes_their_bound() {
    // A head-on pair (0, 1) entering its contact in the first step is held
    // with a speed bound of twice the gas's fastest speed then. Far away,
    // particles 2 and 3 start at rest deep in each other's shell
    // (separation r1 + 0.05, shell energy 10, a tenth of it to friction):
    // they fly apart at 3.0 each within 0.01 time units, past the bound
    // while the pair is still in contact, so the engine must end the hold
    // and step the pair on. The four velocities against the stepped engine
    // at a tenth of the step, with the ended hold counted.
    let m = Model {
        mu: 0.1,
        ..Model::default()
    };
    let (r1, r2) = (m.r1, m.r2);
    let c = [4.0, 4.0, 4.0];
    let mut p = Particles::default();
    p.push(0, c, [0.1, 0.0, 0.0]);
    p.push(1, [c[0] + r2 + 1e-5, c[1], c[2]], [-0.1, 0.0, 0.0]);
    p.push(2, [9.0, 8.0, 8.0], [0.0; 3]);
    p.push(3, [9.0 + r1 + 0.05, 8.0, 8.0], [0.0; 3]);
    let b = grancool_core::SimBox::new(14.0).unwrap();
    let (want, _) = run_to(&p, b, MdParams::new(m, 0.00005), 0.2);
    // The shell's energy went into 2 and 3, half each.
    let speed = want[2].iter().map(|x| x * x).sum::<f64>().sqrt();
    assert!(speed > 2.5, "{want:?}");
    let (got, counts) = run_to(&p, b, params(0.1), 0.2);
    assert!(counts.speed_bound >= 1, "{counts:?}");
    assert!(counts.interrupted >= 1, "{counts:?}");
    assert_velocities_close(&got, &want, 2e-3);
}

/// The 27 cold two-body collisions (relative speed 0.02, 0.06, 0.2; impact
/// parameter 0, 0.45, 0.9 r2; μ 0.1, 0.15, 0.3) and 18 hot ones (relative
/// speed 1 and 3, as in the hot gas at T = 1) through every engine mode,
/// their outgoing relative velocities printed for an independent ODE
/// solution to judge (scripts/two-body-check.py, scipy's DOP853).
#[test]
#[ignore = "a measurement: prints for scripts/two-body-check.py"]
fn print_two_body_collisions_for_an_ode_check() {
    use grancool_md::DtRule;
    for mu in [0.1, 0.15, 0.3] {
        for s in [0.02, 0.06, 0.2, 1.0, 3.0] {
            for bfrac in [0.0, 0.45, 0.9] {
                let r2 = Model::default().r2;
                let (gap, x0, bimp) = (0.02, 3.0, bfrac * r2);
                let dx = (r2 * r2 - bimp * bimp).sqrt() + gap;
                let start = [[x0, x0, x0], [x0 + dx, x0 + bimp, x0]];
                let vel = [[0.5 * s, 0.0, 0.0], [-0.5 * s, 0.0, 0.0]];
                let t_end = gap / s + 0.3;
                for mode in ["stepped-fixed", "event-study-step", "exact-study-step"] {
                    let mut prm = params(mu);
                    prm.engine = if mode == "stepped-fixed" {
                        EngineMode::Stepped
                    } else {
                        EngineMode::Event
                    };
                    prm.collisions = if mode.starts_with("exact") {
                        Collisions::Exact
                    } else {
                        Collisions::Stepped
                    };
                    if mode != "stepped-fixed" {
                        prm.dt_rule = Some(DtRule::new(0.0005, 0.004, 12.0).unwrap());
                    }
                    let (p, b) = two(8.0, start, vel);
                    let mut e = Engine::new(p, b, prm).unwrap();
                    let target = (t_end / 0.0005).ceil() as u64;
                    while e.step() < target {
                        let st = e.dt_level().min(target - e.step());
                        e.step_by(st).unwrap();
                    }
                    let (vi, vj) = (vel_of(&e, 0), vel_of(&e, 1));
                    println!(
                        "case {mu} {s} {bfrac} {dx} {bimp} {mode} {:e} {:e} {:e}",
                        vj[0] - vi[0],
                        vj[1] - vi[1],
                        vj[2] - vi[2]
                    );
                }
            }
        }
    }
}

/// Σ v_k, Σ v_k², Σ v_k⁴ (k = x, y, z) by a plain pass over the velocities.
fn recount(e: &Engine) -> [f64; 9] {
    let p = e.particles();
    let mut s = [0.0; 9];
    for i in 0..p.len() {
        let v = [p.vx[i], p.vy[i], p.vz[i]];
        for k in 0..3 {
            s[k] += v[k];
            s[3 + k] += v[k] * v[k];
            s[6 + k] += v[k].powi(4);
        }
    }
    s
}

#[test]
fn the_event_engines_thermo_sums_are_a_recounts_and_restore_bit_identically() {
    // Thermo rows in O(contacts) (#38 item 5): the running sums against a
    // plain recount of the materialised velocities at every 25th step, with
    // stepped and with exact collisions (pairs held mid-contact included);
    // then a restore mid-run gives the uninterrupted run's moments bit for
    // bit.
    for mode in [Collisions::Stepped, Collisions::Exact] {
        let (p, b) = cold(4000, 0.01, 5);
        let prm = MdParams {
            collisions: mode,
            ..params(0.1)
        };
        let mut e = Engine::new(p.clone(), b, prm).unwrap();
        let mut rows = Vec::new();
        let mut saved = None;
        for k in 0..3000u64 {
            e.step_once().unwrap();
            if k % 25 != 0 {
                continue;
            }
            assert_eq!(e.running_sums_agree(), Some(true), "{mode:?} step {k}");
            let m = e.velocity_moments();
            let s = recount(&e);
            let n = e.n_particles() as f64;
            let e_kin = 0.5 * (s[3] + s[4] + s[5]);
            assert!((m.e_kin / e_kin - 1.0).abs() < 1e-12, "{mode:?} step {k}");
            assert_eq!(m.e_kin, e.kinetic_energy());
            let kurt: f64 = (0..3)
                .map(|q| s[6 + q] / n / (s[3 + q] / n).powi(2) / 3.0)
                .sum();
            assert!((m.kurtosis / kurt - 1.0).abs() < 1e-12, "{mode:?} step {k}");
            for (got, want) in m.momentum.iter().zip(&s[..3]) {
                assert!((got - want).abs() < 1e-12, "{mode:?} step {k}");
            }
            rows.push(m);
            if k >= 1500 && saved.is_none() {
                let st = e.state();
                if mode == Collisions::Stepped
                    || st.flight.as_ref().is_some_and(|f| !f.held.is_empty())
                {
                    saved = Some((st, rows.len()));
                }
            }
        }
        let (st, at) = saved.expect("a state to restore");
        let from = st.step;
        let mut d = Engine::from_state(st, b, prm).unwrap();
        let mut again = Vec::new();
        for k in from..3000 {
            d.step_once().unwrap();
            if k % 25 == 0 {
                again.push(d.velocity_moments());
            }
        }
        assert_eq!(again, rows[at..], "{mode:?} restored at step {from}");
    }
}
