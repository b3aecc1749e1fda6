//! Many-body dynamics: energy, determinism, resumption, relaxation, schemes.

mod common;
use common::*;

use grancool_core::Model;
use grancool_md::{DtRule, Engine, EngineState, MdParams, Scheme};

#[test]
fn energy_is_conserved_at_mu_zero_and_balanced_with_friction() {
    // Paper density, T = 1, no pair inside the shell at the start.
    for (mu, bound) in [(0.0, 1e-4), (0.1, 5e-4)] {
        let (p, b) = dense(4000, 1.1, 21);
        let mut e = engine(p, b, mu);
        let e0 = e.e0();
        let mut worst: f64 = 0.0;
        for s in 1..=20_000 {
            e.step_once().unwrap();
            if s % 100 == 0 {
                let res = e.kinetic_energy() + e.potential_energy() + e.w_friction() - e0;
                worst = worst.max(res.abs() / e0);
            }
        }
        // Measured 3.1e-5 at mu = 0 and 1.6e-4 at mu = 0.1 (2026-12-18),
        // both Verlet's O(dt²) error (4x smaller at dt / 2); the bounds
        // leave a factor 3.
        eprintln!("mu {mu}: worst relative energy residual over 20000 steps {worst:.3e}");
        assert!(
            worst < bound,
            "mu {mu}: relative energy residual {worst:.3e}"
        );
        if mu > 0.0 {
            assert!(
                e.w_friction() > 0.3 * e0,
                "W = {} of E0 = {e0}",
                e.w_friction()
            );
        }
    }
}

#[test]
fn bit_identical_for_one_and_two_threads() {
    let run = |threads: usize| {
        on_threads(threads, || {
            let (p, b) = dense(9000, 1.1, 3);
            let mut e = engine(p, b, 0.1);
            for _ in 0..1500 {
                e.step_once().unwrap();
            }
            assert!(e.n_rebuilds() > 2);
            bits(&e)
        })
    };
    assert_eq!(run(1), run(2));
}

#[test]
fn adaptive_step_bit_identical_for_one_and_two_threads() {
    // Cold, so that the strides exceed 1 and the corrections of the
    // engine's module `turn` (kinks gathered per chunk) take part.
    let run = |threads: usize| {
        on_threads(threads, || {
            let (mut p, b) = dense(9000, 1.1, 3);
            for v in [&mut p.vx, &mut p.vy, &mut p.vz] {
                for x in v.iter_mut() {
                    *x *= 0.05;
                }
            }
            let params = MdParams {
                dt_rule: Some(DtRule::new(0.0005, 0.004, 12.0).unwrap()),
                ..MdParams::new(
                    Model {
                        mu: 0.1,
                        ..Model::default()
                    },
                    0.0005,
                )
            };
            let mut e = Engine::new(p, b, params).unwrap();
            let mut longest = 0;
            while e.step() < 6000 {
                let s = e.dt_level();
                longest = longest.max(s);
                e.step_by(s).unwrap();
            }
            assert!(longest > 1, "the rule never lengthened the step");
            bits(&e)
        })
    };
    assert_eq!(run(1), run(2));
}

#[test]
fn restored_state_continues_bit_identically() {
    let (p, b) = dense(6000, 1.1, 4);
    let params = MdParams::new(
        Model {
            mu: 0.15,
            ..Model::default()
        },
        0.0005,
    );
    let mut a = Engine::new(p.clone(), b, params).unwrap();
    for _ in 0..2000 {
        a.step_once().unwrap();
    }
    let mut c = Engine::new(p, b, params).unwrap();
    for _ in 0..1037 {
        c.step_once().unwrap();
    }
    let state: EngineState = c.state();
    drop(c);
    let mut d = Engine::from_state(state, b, params).unwrap();
    for _ in 1037..2000 {
        d.step_once().unwrap();
    }
    assert_eq!(d.step(), 2000);
    assert_eq!(d.n_rebuilds(), a.n_rebuilds());
    assert_eq!(bits(&a), bits(&d));
}

/// Kolmogorov-Smirnov distance of `x` against the standard normal.
fn ks_normal(mut x: Vec<f64>) -> f64 {
    x.sort_by(f64::total_cmp);
    let n = x.len() as f64;
    // Phi by the Abramowitz-Stegun 7.1.26 erf approximation (|err| < 1.5e-7).
    let phi = |z: f64| {
        let t = 1.0 / (1.0 + 0.3275911 * z.abs() / 2f64.sqrt());
        let y = 1.0
            - (((((1.061405429 * t - 1.453152027) * t) + 1.421413741) * t - 0.284496736) * t
                + 0.254829592)
                * t
                * (-(z * z) / 2.0).exp();
        0.5 * (1.0 + z.signum() * y)
    };
    x.iter()
        .enumerate()
        .map(|(k, &z)| {
            let f = phi(z);
            (f - k as f64 / n).abs().max(((k + 1) as f64 / n - f).abs())
        })
        .fold(0.0, f64::max)
}

#[test]
fn relaxation_makes_velocities_maxwell_boltzmann() {
    let n = 20_000;
    let (p, b) = dense(n, 1.1, 12);
    let mut e = engine(p, b, 0.0);
    let comps = |e: &Engine| {
        let p = e.particles();
        let t = 2.0 * e.kinetic_energy() / (3.0 * n as f64);
        let s = t.sqrt();
        [&p.vx, &p.vy, &p.vz].map(|c| c.iter().map(|v| v / s).collect::<Vec<f64>>())
    };
    // At the start (equal speeds) a component is uniform on [-v0, v0]: the
    // test must reject it.
    let d0 = ks_normal(comps(&e)[0].clone());
    let crit = 1.95 / (n as f64).sqrt(); // alpha = 0.001
    assert!(
        d0 > crit,
        "equal-speed start passed as Maxwellian: D = {d0}"
    );
    // t = 5 is about 15 collisions per particle at this density.
    for _ in 0..10_000 {
        e.step_once().unwrap();
    }
    for c in comps(&e) {
        let d = ks_normal(c.clone());
        assert!(d < crit, "KS D = {d} >= {crit}");
        let m = c.len() as f64;
        let kurt = c.iter().map(|z| z.powi(4)).sum::<f64>() / m;
        // Gaussian kurtosis 3, standard error sqrt(96 / n) ≈ 0.07.
        assert!((kurt - 3.0).abs() < 0.25, "kurtosis {kurt}");
    }
}

#[test]
fn schemes_and_time_steps_agree_on_observables() {
    // Cooling from the same relaxed state with Split, HalfStep and dt / 2:
    // T(t) must agree while T falls 3x. Measured: at most 0.4 % between the
    // schemes and 0.08 % between dt and dt / 2; chaos alone allows more, so
    // the bound is 1.5 %.
    let (p, b) = dense(12_000, 1.1, 30);
    let mut relax = engine(p, b, 0.0);
    for _ in 0..4000 {
        relax.step_once().unwrap();
    }
    let state = relax.state();
    let t0 = 2.0 * relax.kinetic_energy() / (3.0 * 12_000.0);
    let cool = |scheme: Scheme, dt: f64| {
        let params = MdParams {
            scheme,
            ..MdParams::new(
                Model {
                    mu: 0.1,
                    ..Model::default()
                },
                dt,
            )
        };
        let mut e = Engine::from_state(state.clone(), b, params).unwrap();
        let mut temps = Vec::new();
        for s in 1..=(2.0 / dt).round() as usize {
            e.step_once().unwrap();
            if s % (0.5 / dt).round() as usize == 0 {
                temps.push(2.0 * e.kinetic_energy() / (3.0 * 12_000.0));
            }
        }
        temps
    };
    let a = cool(Scheme::Split, 0.0005);
    let h = cool(Scheme::HalfStep, 0.0005);
    let s = cool(Scheme::Split, 0.00025);
    assert!(a[3] < 0.5 * t0, "must cool: {t0} -> {}", a[3]);
    for k in 0..a.len() {
        for (name, other) in [("half-step", &h), ("dt/2", &s)] {
            let rel = (other[k] - a[k]).abs() / a[k];
            eprintln!(
                "{name}: T at sample {k}: {:.5} vs {:.5} ({rel:.4})",
                other[k], a[k]
            );
            assert!(
                rel < 0.015,
                "{name}: T at sample {k}: {} vs {} ({rel:.3})",
                other[k],
                a[k]
            );
        }
    }
}

#[test]
fn adaptive_step_balances_energy_and_follows_the_fixed_step_in_a_cold_gas() {
    // A relaxed gas with its velocities scaled to T ≈ 0.01 (where the rule
    // lengthens the step), cooled for t = 20 with mu = 0.1 at the fixed
    // step and with the rule (dt_max = 4 dt), sampled at the same times.
    let n = 4000;
    let (p, b) = dense(n, 1.1, 41);
    let mut relax = engine(p, b, 0.0);
    for _ in 0..2000 {
        relax.step_once().unwrap();
    }
    let mut cold = relax.particles().into_owned();
    for c in [&mut cold.vx, &mut cold.vy, &mut cold.vz] {
        for v in c.iter_mut() {
            *v *= 0.1;
        }
    }
    let dt = 0.0005;
    let model = Model {
        mu: 0.1,
        ..Model::default()
    };
    let sample = 2000u64;
    let total = 40_000u64;
    let run = |rule: Option<DtRule>| {
        let params = MdParams {
            dt_rule: rule,
            ..MdParams::new(model, dt)
        };
        let mut e = Engine::new(cold.clone(), b, params).unwrap();
        let e0 = e.e0();
        let (mut temps, mut worst) = (Vec::new(), 0.0f64);
        while e.step() < total {
            let next = (e.step() / sample + 1) * sample;
            e.step_by(e.dt_level().min(next - e.step())).unwrap();
            if e.step().is_multiple_of(sample) {
                let res = e.kinetic_energy() + e.potential_energy() + e.w_friction() - e0;
                worst = worst.max(res.abs() / e0);
                temps.push(2.0 * e.kinetic_energy() / (3.0 * n as f64));
            }
        }
        (temps, worst, e.n_steps())
    };
    let (tf, wf, nf) = run(None);
    let (ta, wa, na) = run(Some(
        DtRule::new(dt, 4.0 * dt, grancool_md::DEFAULT_STEPS_PER_CONTACT).unwrap(),
    ));
    eprintln!(
        "fixed: {nf} steps, worst residual {wf:.3e}; rule: {na} steps, worst residual {wa:.3e}"
    );
    assert_eq!(nf, total);
    // Measured 2026-12-18 with n_c = 12 and the corrections of the engine's
    // module `turn` (the rule's alone): 10695 steps against 40000 (the
    // stride reaches dt_max = 4 dt), worst residual 1.1e-3 of E0 against
    // the fixed step's 3.4e-4, both a drift that grows with the energy
    // dissipated (W = 0.96 E0 at the end): 0.12 % and 0.04 % of it. n_c = 24
    // without the corrections gave 4.2e-4 in 21155 steps.
    assert!(na * 10 < nf * 4, "the rule took {na} steps of {nf}");
    assert!(tf[tf.len() - 1] < 0.5 * tf[0], "must cool: {tf:?}");
    assert!(
        wa < 2e-3 && wf < 1e-3,
        "residuals: rule {wa:.3e}, fixed step {wf:.3e}"
    );
    for (k, (a, f)) in ta.iter().zip(&tf).enumerate() {
        let rel = (a - f).abs() / f;
        eprintln!("sample {k}: T {a:.5e} (rule) vs {f:.5e} (fixed), {rel:.4}");
        assert!(rel < 0.03, "sample {k}: T {a} vs {f}");
    }
}

#[test]
fn steps_of_the_base_length_are_plain_verlet_with_the_rule_or_without() {
    // A hot gas (T = 1), where a strict rule keeps every stride at 1: the
    // corrections of the engine's module `turn` apply only to longer steps,
    // so the rule's run is bit for bit the fixed step's.
    let (p, b) = dense(3000, 1.1, 9);
    let model = Model {
        mu: 0.1,
        ..Model::default()
    };
    let dt = 0.0005;
    let run = |rule: Option<DtRule>| {
        let params = MdParams {
            dt_rule: rule,
            ..MdParams::new(model, dt)
        };
        let mut e = Engine::new(p.clone(), b, params).unwrap();
        let mut longest = 0;
        while e.step() < 400 {
            let s = e.dt_level();
            longest = longest.max(s);
            e.step_by(s).unwrap();
        }
        (e.state().particles, longest)
    };
    let (fixed, _) = run(None);
    // n_c = 48: at n_c = 12 a hot gas already takes strides of 2.
    let (ruled, longest) = run(Some(DtRule::new(dt, 8.0 * dt, 48.0).unwrap()));
    assert_eq!(longest, 1, "the rule lengthened a hot gas's step");
    assert!(
        fixed == ruled,
        "the rule's base steps differ from the fixed step's"
    );
}

#[test]
fn adaptive_step_restores_bit_identically() {
    let (p, b) = dense(3000, 1.1, 5);
    let mut cold = p.clone();
    for c in [&mut cold.vx, &mut cold.vy, &mut cold.vz] {
        for v in c.iter_mut() {
            *v *= 0.05;
        }
    }
    let params = MdParams {
        dt_rule: Some(DtRule::new(0.0005, 0.002, 24.0).unwrap()),
        ..MdParams::new(
            Model {
                mu: 0.1,
                ..Model::default()
            },
            0.0005,
        )
    };
    let mut a = Engine::new(cold, b, params).unwrap();
    for _ in 0..500 {
        a.step_by(a.dt_level()).unwrap();
    }
    assert!(a.dt_level() > 1, "the rule never lengthened the step");
    let mut c = Engine::from_state(a.state(), b, params).unwrap();
    for _ in 0..500 {
        a.step_by(a.dt_level()).unwrap();
        c.step_by(c.dt_level()).unwrap();
    }
    assert_eq!(bits(&a), bits(&c));
    assert_eq!((a.step(), a.n_steps()), (c.step(), c.n_steps()));
}

#[test]
fn velocity_kurtosis_of_known_distributions() {
    use rand::{RngExt, SeedableRng};
    // A dilute state (no pair in contact), its velocities replaced by draws
    // from a Gaussian (kurtosis 3) and a uniform distribution (9/5).
    let (p0, b) = dense(30_000, 1.1, 11);
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(4);
    let gauss = |rng: &mut rand_xoshiro::Xoshiro256PlusPlus| {
        let u: f64 = rng.random_range(1e-12..1.0);
        let v: f64 = rng.random_range(0.0..1.0);
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    };
    for (draw, want, tol) in [(0, 3.0, 0.12), (1, 1.8, 0.03)] {
        let mut p = p0.clone();
        for v in [&mut p.vx, &mut p.vy, &mut p.vz] {
            for x in v.iter_mut() {
                *x = if draw == 0 {
                    gauss(&mut rng)
                } else {
                    rng.random_range(-1.0..1.0)
                };
            }
        }
        let k = engine(p, b, 0.0).velocity_kurtosis();
        assert!((k - want).abs() < tol, "kurtosis {k}, expected {want}");
    }
}
