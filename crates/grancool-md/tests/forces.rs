//! Forces, energies and momentum against independent references.

mod common;
use common::*;

use grancool_core::Model;

/// All-pairs O(N²) normal forces and potential energy.
fn brute(e: &grancool_md::Engine) -> (Vec<[f64; 3]>, f64) {
    let p = e.particles();
    let b = e.simbox();
    let m = Model::default();
    let mut f = vec![[0.0; 3]; p.len()];
    let mut u = 0.0;
    for i in 0..p.len() {
        for (j, fj) in f.iter_mut().enumerate() {
            if i == j {
                continue;
            }
            let d = [0, 1, 2].map(|k| b.min_image(p.pos(j)[k] - p.pos(i)[k]));
            let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            if r < m.r2 {
                // Force on j from i, added to j.
                for k in 0..3 {
                    fj[k] += m.force(r) * d[k] / r;
                }
                u += 0.5 * m.energy(r);
            }
        }
    }
    (f, u)
}

fn compare(e: &grancool_md::Engine) {
    let (fb, ub) = brute(e);
    let f = e.forces();
    let scale = fb.iter().flatten().fold(0.0f64, |a, &x| a.max(x.abs()));
    assert!(scale > 1.0, "configuration has no contacts");
    for i in 0..fb.len() {
        for k in 0..3 {
            assert!(
                (f[k][i] - fb[i][k]).abs() <= 1e-12 * scale,
                "particle {i} component {k}: list {} brute {}",
                f[k][i],
                fb[i][k]
            );
        }
    }
    assert!(
        (e.potential_energy() - ub).abs() <= 1e-12 * ub.abs(),
        "{} vs {ub}",
        e.potential_energy()
    );
}

#[test]
fn list_forces_equal_all_pairs_forces() {
    for seed in 0..3 {
        let (p, b) = dense(1500, 1.02, seed);
        let mut e = engine(p, b, 0.2);
        compare(&e);
        // Along a trajectory the list ages, particles wrap and pairs sleep
        // and wake: the forces must stay exact at every step.
        let mut skipped = false;
        for s in 1..=300 {
            e.step_once().unwrap();
            let c = e.last_cost();
            assert!(c.pairs_checked <= c.list_pairs);
            skipped |= c.pairs_checked < c.list_pairs / 2;
            if s <= 60 || s % 25 == 0 {
                compare(&e);
            }
        }
        assert!(e.n_rebuilds() > 0, "no list rebuild in 300 steps");
        assert!(skipped, "the wake filter never skipped half the list");
    }
}

/// A state restored far from its list build: every particle has moved by up
/// to the bound `d` since the reference positions, so pairs apart at the
/// build may touch now. The restored engine must find them all at once.
#[test]
fn restored_state_far_from_its_build_finds_every_contact() {
    for seed in 0..2 {
        let (p, b) = dense(1500, 1.02, seed);
        let e = engine(p, b, 0.2);
        let mut state = e.state();
        let params = *e.params();
        drop(e);
        // Reference positions shifted by at most d (within half the skin, so
        // the restore does not rebuild), in a fixed pseudo-random pattern.
        let d = 0.095;
        let c = d / 3f64.sqrt();
        let mut h = 0x9e37_79b9_7f4a_7c15u64 ^ seed;
        let mut shift = || {
            h = h
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            c * (2.0 * (h >> 11) as f64 / (1u64 << 53) as f64 - 1.0)
        };
        let pos = [&state.particles.x, &state.particles.y, &state.particles.z];
        state.x_ref = pos.map(|a| a.iter().map(|&x| b.wrap(x + shift())).collect());
        state.disp_bound = d;
        let mut e = grancool_md::Engine::from_state(state, b, params).unwrap();
        compare(&e);
        for _ in 0..20 {
            e.step_once().unwrap();
            compare(&e);
        }
    }
}

#[test]
fn list_forces_equal_all_pairs_forces_across_chunks() {
    // 6000 particles make three chunks of the step's passes, so contacts
    // whose two particles lie in different chunks reach their upper particle
    // through the cross-chunk gather.
    let (p, b) = dense(6000, 1.02, 7);
    let mut e = engine(p, b, 0.2);
    // Vacuous unless some contact crosses a chunk boundary.
    assert!(e.n_cross_chunk_contacts() > 0, "no cross-chunk contact");
    compare(&e);
    for _ in 0..120 {
        e.step_once().unwrap();
    }
    assert!(e.n_cross_chunk_contacts() > 0, "no cross-chunk contact");
    compare(&e);
}

#[test]
fn momentum_is_conserved_with_friction() {
    let (p, b) = dense(3000, 1.02, 5);
    let mut e = engine(p, b, 0.3);
    let p0 = e.momentum();
    let mut max_contacts = 0;
    for _ in 0..3000 {
        e.step_once().unwrap();
        max_contacts = max_contacts.max(e.n_contacts());
    }
    assert!(max_contacts > 100);
    let p1 = e.momentum();
    for k in 0..3 {
        // Round-off of sums of O(1) velocities over 3000 particles and steps.
        assert!(
            (p1[k] - p0[k]).abs() < 1e-10,
            "P_{k}: {} -> {}",
            p0[k],
            p1[k]
        );
    }
    assert!(e.w_friction() > 0.0);
}

#[test]
fn friction_never_adds_energy_and_energy_balances() {
    // The physical start (no pair inside the shell, T = 1); a large mu so that
    // the stick cap is hit often.
    let (p, b) = dense(2000, 1.1, 8);
    let mut e = engine(p, b, 1.0);
    let mut w_prev = e.w_friction();
    let e0 = e.e0();
    let mut worst: f64 = 0.0;
    for _ in 0..4000 {
        e.step_once().unwrap();
        assert!(e.w_friction() >= w_prev, "friction added energy");
        w_prev = e.w_friction();
        let res = e.kinetic_energy() + e.potential_energy() + e.w_friction() - e0;
        worst = worst.max(res.abs() / e0);
    }
    assert!(
        e.w_friction() > 0.1 * e0,
        "mu = 1 should dissipate: W = {}",
        e.w_friction()
    );
    // Measured 1.6e-4 here, falling 4x when dt is halved (Verlet's dt²).
    assert!(worst < 1e-3, "energy-balance residual {worst}");
}

#[test]
fn stick_cap_never_reverses_relative_velocity() {
    // Two particles inside the shell, sliding tangentially so slowly that
    // mu |F_n| dt is far more than the relative momentum.
    let (p, b) = two(
        10.0,
        [[5.0, 5.0, 5.0], [6.02, 5.0, 5.0]],
        [[0.0, 1e-4, 0.0], [0.0, -1e-4, 0.0]],
    );
    let mut e = engine(p, b, 0.5);
    let f = Model::default().force(1.02);
    assert!(
        0.5 * f * 0.0005 > 1e-3,
        "impulse must exceed the relative momentum"
    );
    let ke0 = e.kinetic_energy();
    e.step_once().unwrap();
    let rel = vel_of(&e, 0)[1] - vel_of(&e, 1)[1];
    assert!(rel >= 0.0, "tangential relative velocity reversed: {rel}");
    assert!(rel < 2e-4);
    assert!(e.w_friction() > 0.0 && e.w_friction() <= ke0 + e.potential_energy());
}

#[test]
fn overlap_is_a_clear_error() {
    let (p, b) = two(
        10.0,
        [[4.0, 5.0, 5.0], [5.2, 5.0, 5.0]],
        [[2000.0, 0.0, 0.0], [-2000.0, 0.0, 0.0]],
    );
    let mut e = engine(p, b, 0.0);
    let err = (0..100)
        .find_map(|_| e.step_once().err())
        .expect("must overlap");
    let msg = err.to_string();
    assert!(
        msg.contains("particles 0 and 1") && msg.contains("step"),
        "{msg}"
    );
}

#[test]
fn too_small_a_box_is_a_clear_error() {
    // L = 2.5 < 2 (r2 + skin) = 2.6: the nearest image of a pair is not
    // unique within the list's reach.
    let (p, b) = two(2.5, [[0.5, 0.5, 0.5], [1.8, 0.5, 0.5]], [[0.0; 3]; 2]);
    let e = grancool_md::Engine::new(p, b, grancool_md::MdParams::new(Model::default(), 0.0005));
    match e {
        Err(grancool_md::MdError::Input(e @ grancool_md::StateError::BoxTooSmall { .. })) => {
            assert!(e.to_string().contains("minimum-image"), "{e}");
        }
        Err(other) => panic!("wrong error: {other}"),
        Ok(_) => panic!("a 2.5 box was accepted"),
    }
}

/// The thermo row's one-pass velocity statistics against plain serial sums
/// (and E_kin bit for bit against the single sum), and the smallest pair
/// distance (taken from the contacts when there are any) against a
/// brute-force minimum over all pairs.
#[test]
fn thermo_statistics_match_their_references() {
    let (p, b) = dense(2000, 1.02, 11);
    let mut e = engine(p, b, 0.1);
    for _ in 0..50 {
        e.step_once().unwrap();
    }
    let m = e.velocity_moments();
    assert_eq!(m.e_kin, e.kinetic_energy());
    let p = e.particles();
    let n = p.len() as f64;
    let mass = Model::default().mass;
    let comps = [&p.vx, &p.vy, &p.vz];
    let e_kin: f64 = 0.5
        * mass
        * comps
            .iter()
            .flat_map(|c| c.iter())
            .map(|v| v * v)
            .sum::<f64>();
    assert!(
        (m.e_kin - e_kin).abs() <= 1e-12 * e_kin,
        "{} vs {e_kin}",
        m.e_kin
    );
    let mut kurtosis = 0.0;
    for (k, c) in comps.iter().enumerate() {
        let pk: f64 = mass * c.iter().sum::<f64>();
        assert!(
            (m.momentum[k] - pk).abs() <= 1e-12 * e_kin.sqrt(),
            "momentum {k}"
        );
        let m2 = c.iter().map(|v| v * v).sum::<f64>() / n;
        let m4 = c.iter().map(|v| v.powi(4)).sum::<f64>() / n;
        kurtosis += m4 / (m2 * m2) / 3.0;
    }
    assert!((m.kurtosis - kurtosis).abs() <= 1e-12 * kurtosis);
    assert!(e.n_contacts() > 0, "the test needs contacts");
    let mut best = f64::INFINITY;
    for i in 0..p.len() {
        for j in i + 1..p.len() {
            let d = [
                b.min_image(p.x[j] - p.x[i]),
                b.min_image(p.y[j] - p.y[i]),
                b.min_image(p.z[j] - p.z[i]),
            ];
            best = best.min(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        }
    }
    assert_eq!(e.min_pair_distance(), best.sqrt());
}
