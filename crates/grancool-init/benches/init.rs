//! `cargo bench -p grancool-init`: time of the initial state at the paper's
//! size, against plain random sequential insertion (RSA) measured in the same
//! run at a size where RSA still finishes. Prints seconds and the ratio of
//! time per particle.

use std::time::Instant;

use grancool_core::SimBox;
use grancool_init::{InitParams, Placed, Placement, initial_state_with_progress};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Plain RSA with a cell grid: try uniform points until one is free.
fn rsa(n: usize, b: SimBox, d: f64, seed: u64) -> (usize, f64) {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let nc = (b.l / d).floor() as usize;
    let side = b.l / nc as f64;
    let mut cells: Vec<Vec<[f64; 3]>> = vec![Vec::new(); nc * nc * nc];
    let mut attempts = 0usize;
    let t = Instant::now();
    let mut placed = 0;
    while placed < n {
        attempts += 1;
        let r = [
            rng.random::<f64>() * b.l,
            rng.random::<f64>() * b.l,
            rng.random::<f64>() * b.l,
        ];
        let c = r.map(|x| ((x / side) as usize).min(nc - 1));
        let mut free = true;
        'outer: for dx in 0..3 {
            for dy in 0..3 {
                for dz in 0..3 {
                    let q = [
                        (c[0] + nc + dx - 1) % nc,
                        (c[1] + nc + dy - 1) % nc,
                        (c[2] + nc + dz - 1) % nc,
                    ];
                    for &s in &cells[(q[0] * nc + q[1]) * nc + q[2]] {
                        if b.dist2(r, s) < d * d {
                            free = false;
                            break 'outer;
                        }
                    }
                }
            }
        }
        if free {
            cells[(c[0] * nc + c[1]) * nc + c[2]].push(r);
            placed += 1;
        }
    }
    (attempts, t.elapsed().as_secs_f64())
}

fn main() {
    let density = 0.514;
    let n_rsa = 20_000;
    let b = SimBox::for_density(n_rsa, density).unwrap();
    let (attempts, t_rsa) = rsa(n_rsa, b, 1.1, 1);
    println!(
        "plain RSA N = {n_rsa:>6}: {t_rsa:7.2} s, {:.0} attempts per particle, {:.2} us per particle",
        attempts as f64 / n_rsa as f64,
        1e6 * t_rsa / n_rsa as f64
    );
    for n in [n_rsa, 400_000] {
        for placement in [Placement::Random, Placement::Melted] {
            let p = InitParams {
                n,
                density,
                placement,
                ..InitParams::default()
            };
            let t = Instant::now();
            let (_, _, placed) = initial_state_with_progress(&p, &mut |_| {}).unwrap();
            let el = t.elapsed().as_secs_f64();
            let how = match placed {
                Placed::Inserted(i) => format!(
                    "{:.1} darts a particle, {} splits",
                    i.attempts as f64 / n as f64,
                    i.refinements
                ),
                Placed::Melted(m) => format!("{} sweeps, Bragg {:.2}", m.sweeps, m.bragg),
            };
            println!(
                "{placement:<7} N = {n:>6}: {el:7.2} s, {how}, {:.2} us per particle, \
                 {:.2}x faster per particle than plain RSA",
                1e6 * el / n as f64,
                (t_rsa / n_rsa as f64) / (el / n as f64)
            );
        }
    }
}
