//! `cargo bench -p grancool-md`: particle-steps per second of the engine on 1
//! and 2 threads at N = 50000 and 400000 (number density 0.514, T ≈ 1,
//! mu = 0.1), against a plain cell-list MD written here as the baseline and
//! measured in the same run; the time breakdown; memory per particle; the
//! steady state at μ = 0; a gas cooled by a real run (N = 50000: μ = 0.1
//! with the adaptive step down to T = 0.01, then timed at the fixed step)
//! and the warm gas with its velocities scaled by 0.1. Each figure is the
//! median of three runs, engine and baseline interleaved. `-- --thermo`:
//! a late thermo row's velocity moments in the event engine (running sums)
//! against the pass over every velocity (md 0.5.1's), at N = 4000, 50000
//! and 400000, in the same run. `-- --solve`: the exact contact solve
//! (module `exact`) over late-stage collisions (relative speed 0.02-0.2,
//! impact parameter 0-0.95 r2, μ = 0.1): solves per second, right-hand
//! sides a solve, against one right-hand side's cost. `-- --rebuild`: the
//! list build alone (`Engine::rebuild`) in the hot gas at N = 50000 and
//! 400000 on 1 and 2 threads, µs a build and ns a particle.

use std::time::Instant;

use grancool_core::{Model, Particles, SimBox};
use grancool_init::{InitParams, initial_state};
use grancool_md::{Engine, EngineState, MdParams, Timings};

/// Plain single-threaded MD: cells rebuilt every step, all 27 cells searched,
/// forces and friction evaluated per particle (no Newton's third law, no
/// Verlet list), velocity Verlet with friction from the half-step velocity.
fn baseline_steps(p: &Particles, b: SimBox, mu: f64, steps: usize) -> f64 {
    let m = Model::default();
    let n = p.len();
    let (mut x, mut v) = (vec![[0.0; 3]; n], vec![[0.0; 3]; n]);
    for i in 0..n {
        x[i] = p.pos(i);
        v[i] = p.vel(i);
    }
    let nc = (b.l / m.r2).floor() as usize;
    let side = b.l / nc as f64;
    let mut a = vec![[0.0; 3]; n];
    let dt = 0.0005;
    let t = Instant::now();
    for _ in 0..steps {
        for i in 0..n {
            for k in 0..3 {
                v[i][k] += 0.5 * dt * a[i][k];
                x[i][k] = b.wrap(x[i][k] + dt * v[i][k]);
            }
        }
        let mut head = vec![u32::MAX; nc * nc * nc];
        let mut next = vec![u32::MAX; n];
        let cell = |r: [f64; 3]| r.map(|c| ((c / side) as usize).min(nc - 1));
        for i in 0..n {
            let c = cell(x[i]);
            let ci = (c[0] * nc + c[1]) * nc + c[2];
            next[i] = head[ci];
            head[ci] = i as u32;
        }
        for i in 0..n {
            let c = cell(x[i]);
            let mut f = [0.0; 3];
            for dx in 0..3 {
                for dy in 0..3 {
                    for dz in 0..3 {
                        let q = [
                            (c[0] + nc + dx - 1) % nc,
                            (c[1] + nc + dy - 1) % nc,
                            (c[2] + nc + dz - 1) % nc,
                        ];
                        let mut j = head[(q[0] * nc + q[1]) * nc + q[2]];
                        while j != u32::MAX {
                            let ju = j as usize;
                            if ju != i {
                                let d = [0, 1, 2].map(|k| b.min_image(x[i][k] - x[ju][k]));
                                let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                                if r2 < m.r2 * m.r2 {
                                    let r = r2.sqrt();
                                    let fm = m.force(r);
                                    let w = [0, 1, 2].map(|k| v[ju][k] - v[i][k]);
                                    let s = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
                                        .sqrt()
                                        .max(1e-300);
                                    for k in 0..3 {
                                        f[k] += fm * d[k] / r + mu * fm * w[k] / s;
                                    }
                                }
                            }
                            j = next[ju];
                        }
                    }
                }
            }
            a[i] = f;
        }
        for i in 0..n {
            for k in 0..3 {
                v[i][k] += 0.5 * dt * a[i][k];
            }
        }
    }
    (n * steps) as f64 / t.elapsed().as_secs_f64()
}

fn rss_bytes() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb * 1024.0)
}

/// Wall time of one empty parallel pass over `chunks` chunks on a pool of
/// `threads`, after `gap_us` µs of serial work on the calling thread (the
/// step's serial work between passes, during which idle workers may park),
/// beyond the gap itself, in µs; with `warm`, the other workers kept
/// polling ([`grancool_md::with_warm_pool`]).
fn fork_join_us(threads: usize, chunks: usize, gap_us: f64, warm: bool) -> f64 {
    use rayon::prelude::*;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let passes = 4000;
    let run = || {
        let mut in_pass = 0.0;
        for k in 0..passes {
            let t0 = Instant::now();
            while t0.elapsed().as_secs_f64() * 1e6 < gap_us {
                std::hint::spin_loop();
            }
            let t1 = Instant::now();
            (0..chunks).into_par_iter().for_each(|c| {
                std::hint::black_box(c + k);
            });
            in_pass += t1.elapsed().as_secs_f64();
        }
        in_pass / passes as f64 * 1e6
    };
    pool.install(|| {
        if warm {
            grancool_md::with_warm_pool(chunks, run)
        } else {
            run()
        }
    })
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    // What a parallel pass costs before any work: at N = 50000 a step of
    // about 1 ms runs six of them (kick-drift, contact search, force
    // gather, friction impulses, friction gather, the step rule's energy).
    for gap in [0.0, 20.0, 100.0, 500.0] {
        println!(
            "empty parallel pass over 7 chunks after {gap} µs of serial work: {:.1} µs on 1 \
             thread, {:.1} µs on 2 threads, {:.1} µs on 2 threads kept polling",
            fork_join_us(1, 7, gap, false),
            fork_join_us(2, 7, gap, false),
            fork_join_us(2, 7, gap, true)
        );
    }
    if std::env::args().any(|a| a == "--fork-join") {
        return;
    }
    if std::env::args().any(|a| a == "--solve") {
        bench_solve();
        return;
    }
    if std::env::args().any(|a| a == "--rebuild") {
        for n in [50_000usize, 400_000] {
            bench_rebuild(n);
        }
        return;
    }
    if std::env::args().any(|a| a == "--thermo") {
        for n in [4_000usize, 50_000, 400_000] {
            bench_thermo(n);
        }
        return;
    }
    let stream = stream_bandwidth();
    println!(
        "memory bandwidth (STREAM-like, arrays of {} MiB, best of {STREAM_REPS}): copy {:.1} GB/s \
         on 1 thread, {:.1} on 2; triad {:.1} and {:.1} GB/s",
        (STREAM_LEN * 8) >> 20,
        stream[0][0] / 1e9,
        stream[0][1] / 1e9,
        stream[1][0] / 1e9,
        stream[1][1] / 1e9
    );
    for &(n, steps) in &[(50_000usize, 2000usize), (400_000, 600)] {
        bench_size(n, steps, quick, &stream);
    }
}

/// The list build alone (`Engine::rebuild`) in the hot gas at μ = 0 (as
/// [`bench_size`] makes it), on 1 and 2 threads: each timed build follows
/// 20 steps, so the particles' cell order has moved as in a run. Prints the
/// median and range of 30 builds a pool, in µs a build and ns a particle.
fn bench_rebuild(n: usize) {
    let mut e = hot_gas(n, 300);
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut us: Vec<f64> = pool.install(|| {
            (0..30)
                .map(|_| {
                    for _ in 0..20 {
                        e.step_once().unwrap();
                    }
                    let t = Instant::now();
                    e.rebuild();
                    t.elapsed().as_secs_f64() * 1e6
                })
                .collect()
        });
        us.sort_by(f64::total_cmp);
        println!(
            "list build, N = {n}, {threads} thread(s): {:.0} µs a build (median of 30, range {:.0}-{:.0}), {:.1} ns a particle",
            us[15],
            us[0],
            us[29],
            us[15] * 1e3 / n as f64
        );
    }
}

/// The exact solve over a grid of late-stage collisions, three rounds.
fn bench_solve() {
    use grancool_md::exact;
    let m = Model {
        mu: 0.1,
        ..Model::default()
    };
    let mut cases = Vec::new();
    for a in 0..16 {
        let s = 0.02 * 10f64.powf(f64::from(a) / 15.0);
        for k in 0..20 {
            let b = 0.95 * m.r2 * (f64::from(k) + 0.5) / 20.0;
            let d0 = [-(m.r2 * m.r2 - b * b).sqrt(), b, 0.0];
            cases.push((d0, [s, 0.0, 0.0]));
        }
    }
    for round in 1..=3 {
        let t = Instant::now();
        let (mut evals, mut w) = (0u64, 0.0);
        let mut steps = [0u64; 3];
        for &(d0, u0) in &cases {
            let r = exact::contact(&m, d0, u0).expect("a late contact solves");
            evals += u64::from(r.evals);
            w += r.w_friction;
            for (s, &k) in steps.iter_mut().zip(&r.steps) {
                *s += u64::from(k);
            }
        }
        let secs = t.elapsed().as_secs_f64();
        let n = cases.len() as f64;
        println!(
            "exact solve, round {round}: {n} contacts in {:.2} ms, {:.2} µs a contact, {:.0} \
             right-hand sides a contact, {:.1} ns a right-hand side; steps accepted {:.1}, \
             rejected {:.1}, root iterations {:.1} a contact (friction sum {w:.6e})",
            secs * 1e3,
            secs / n * 1e6,
            evals as f64 / n,
            secs / evals as f64 * 1e9,
            steps[0] as f64 / n,
            steps[1] as f64 / n,
            steps[2] as f64 / n,
        );
    }
}

/// Elements of each STREAM array: 256 MiB of f64, eight times this
/// machine's 32 MiB L3, so the loops run from memory.
const STREAM_LEN: usize = 1 << 25;
const STREAM_REPS: usize = 5;

/// Bytes per second of `c = a` (copy: 16 B an element, read and write, as
/// STREAM counts them) and `a = b + s c` (triad: 24 B), on 1 and 2 threads
/// (rayon, each thread its half of the arrays): `[copy, triad][threads]`.
fn stream_bandwidth() -> [[f64; 2]; 2] {
    use rayon::prelude::*;
    let mut a = vec![1.0f64; STREAM_LEN];
    let b = vec![2.0f64; STREAM_LEN];
    let mut c = vec![0.5f64; STREAM_LEN];
    let mut out = [[0.0f64; 2]; 2];
    for (k, threads) in [1usize, 2].into_iter().enumerate() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let part = STREAM_LEN / threads;
        pool.install(|| {
            for _ in 0..STREAM_REPS {
                let t = Instant::now();
                c.par_chunks_mut(part)
                    .zip(a.par_chunks(part))
                    .for_each(|(c, a)| c.copy_from_slice(a));
                let copy = 16.0 * STREAM_LEN as f64 / t.elapsed().as_secs_f64();
                let t = Instant::now();
                a.par_chunks_mut(part)
                    .zip(b.par_chunks(part).zip(c.par_chunks(part)))
                    .for_each(|(a, (b, c))| {
                        for ((a, b), c) in a.iter_mut().zip(b).zip(c) {
                            *a = b + 3.0 * c;
                        }
                    });
                let triad = 24.0 * STREAM_LEN as f64 / t.elapsed().as_secs_f64();
                out[0][k] = out[0][k].max(copy);
                out[1][k] = out[1][k].max(triad);
            }
        });
        std::hint::black_box(&a);
    }
    out
}

/// Bytes a stepped step streams per particle at μ = 0, counted from the
/// arrays its passes read and write once each (a model: what the caches
/// hold is not subtracted, so at N = 50000, whose arrays fit the L3, it is
/// an upper bound on memory traffic): the fused half-kick and drift (x and
/// v read and written, 96 B, and the force records of the particles in
/// contact), the contact search (each list pair's indices and wake, 12 B,
/// the positions it reads, 24 B a particle, the contacts it writes), the
/// force gather with the second half-kick (contacts read, v read and
/// written, 48 B, force records written).
fn streamed_bytes(list_pairs_per_n: f64, contacts_per_n: f64) -> f64 {
    let contact = std::mem::size_of::<grancool_md::Contact>() as f64;
    // (u32, [f64; 3]) per particle in contact, two particles a contact.
    let force_rec = std::mem::size_of::<(u32, [f64; 3])>() as f64 * 2.0 * contacts_per_n;
    let kick_drift = 96.0 + force_rec;
    let search = 12.0 * list_pairs_per_n + 24.0 + contact * contacts_per_n;
    let gather = contact * contacts_per_n + 48.0 + force_rec;
    kick_drift + search + gather
}

/// The hot gas the benches time: a lattice melted only briefly (enough for
/// timing), then `warm` MD steps at μ = 0 and the paper's dt, which bring
/// the contact count to its T = 1 level (1000 do).
fn hot_gas(n: usize, warm: usize) -> Engine {
    let (p, b) = initial_state(&InitParams {
        n,
        density: 0.514,
        max_sweeps: 10,
        melt_bragg: 0.0,
        ..InitParams::default()
    })
    .unwrap_or_else(|_| {
        initial_state(&InitParams {
            n,
            ..InitParams::default()
        })
        .unwrap()
    });
    let params = MdParams::new(
        Model {
            mu: 0.0,
            ..Model::default()
        },
        0.0005,
    );
    let mut e = Engine::new(p, b, params).unwrap();
    for _ in 0..warm {
        e.step_once().unwrap();
    }
    e
}

/// One size's figures: the baseline, 1 and 2 threads hot and cold, the
/// steady state and a really cooled gas.
fn bench_size(n: usize, steps: usize, quick: bool, stream: &[[f64; 2]; 2]) {
    let (n, steps) = if quick {
        (n / 10, steps / 4)
    } else {
        (n, steps)
    };
    let warm = hot_gas(n, 1000);
    let b = warm.simbox();
    let state = warm.state();
    let t_warm = 2.0 * warm.kinetic_energy() / (3.0 * n as f64);
    drop(warm);
    let base_steps = (steps / 10).max(5);
    // The machine is shared: every figure is the median of REPS runs,
    // engine and baseline interleaved, with the spread beside it.
    let pools: Vec<_> = [1usize, 2]
        .iter()
        .map(|&t| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(t)
                .build()
                .unwrap()
        })
        .collect();
    let mut base = Vec::new();
    let mut runs: [Vec<Run>; 2] = [Vec::new(), Vec::new()];
    for _ in 0..REPS {
        base.push(baseline_steps(&state.particles, b, 0.1, base_steps));
        for (k, pool) in pools.iter().enumerate() {
            runs[k].push(pool.install(|| measure(&state, b, steps)));
        }
    }
    // The same gas with every velocity scaled by 0.1 (T = 0.01): what a
    // cooled gas costs per step (fewer list rebuilds, a narrower filter).
    let mut cold = state.clone();
    for v in [
        &mut cold.particles.vx,
        &mut cold.particles.vy,
        &mut cold.particles.vz,
    ] {
        for c in v.iter_mut() {
            *c *= 0.1;
        }
    }
    let cold_runs: Vec<Run> = (0..REPS)
        .map(|_| pools[1].install(|| measure(&cold, b, steps)))
        .collect();
    let base_med = median(&base);
    println!(
        "N = {n}: T = {t_warm:.3}; baseline (plain cell list, 1 thread): {:.2} M particle-steps/s \
         (median of {REPS}, {:.2}-{:.2})",
        base_med / 1e6,
        base.iter().copied().fold(f64::INFINITY, f64::min) / 1e6,
        base.iter().copied().fold(0.0, f64::max) / 1e6,
    );
    print_threads(&runs, base_med, n, steps, stream);
    // Steady state: mu = 0 at T = 1 (no cooling), 1 and 2 threads.
    let steady: Vec<f64> = pools
        .iter()
        .map(|pool| {
            let rs: Vec<f64> = (0..REPS)
                .map(|_| pool.install(|| measure_with(&state, b, steps, 0.0, None).rate))
                .collect();
            median(&rs)
        })
        .collect();
    println!(
        "  mu = 0 at T = {t_warm:.2} (steady): 1 thread {:.2}, 2 threads {:.2} M particle-steps/s \
         (medians of {REPS}); the mu = 0.1 runs above end at T = {:.3}",
        steady[0] / 1e6,
        steady[1] / 1e6,
        runs[0][0].t_end
    );
    // A gas cooled by a real run (μ = 0.1 with the adaptive step from
    // the warm state until T <= 0.01), then timed at the fixed step: at
    // N = 50000 only (cooling 400000 particles takes minutes here).
    if n <= 50_000 {
        let (cooled, t_cool, t_reached) = cool(&state, b, 0.01);
        let rates: Vec<f64> = pools
            .iter()
            .map(|pool| {
                let rs: Vec<f64> = (0..REPS)
                    .map(|_| pool.install(|| measure(&cooled, b, steps).rate))
                    .collect();
                median(&rs)
            })
            .collect();
        println!(
            "  cooled by a real run to T = {t_reached:.4} (t = {t_cool:.1}), mu = 0.1: 1 thread \
             {:.2}, 2 threads {:.2} M particle-steps/s (medians of {REPS})",
            rates[0] / 1e6,
            rates[1] / 1e6
        );
    }
    let rates: Vec<f64> = cold_runs.iter().map(|r| r.rate).collect();
    let r = &cold_runs[0];
    println!(
        "  velocities scaled by 0.1 (T = 0.01), 2 threads: {:7.2} M particle-steps/s (median of {REPS}); contacts/N {:.3}, \
         {} rebuilds in {steps} steps; list pairs checked {:.0}%",
        median(&rates) / 1e6,
        r.contacts as f64 / n as f64,
        r.rebuilds,
        100.0 * r.checked as f64 / r.listed as f64
    );
}

/// Each thread count's rate, its ratio to the baseline and where its time
/// went.
fn print_threads(
    runs: &[Vec<Run>; 2],
    base_med: f64,
    n: usize,
    steps: usize,
    stream: &[[f64; 2]; 2],
) {
    for (k, rs) in runs.iter().enumerate() {
        let rates: Vec<f64> = rs.iter().map(|r| r.rate).collect();
        let med = median(&rates);
        let r = &rs[0];
        let tm = rs.iter().fold(Timings::default(), |a, r| Timings {
            drift: a.drift + r.timings.drift,
            rebuild: a.rebuild + r.timings.rebuild,
            forces: a.forces + r.timings.forces,
            gather: a.gather + r.timings.gather,
            friction: a.friction + r.timings.friction,
        });
        let total = tm.drift + tm.rebuild + tm.forces + tm.friction;
        println!(
            "  {} thread(s): {:7.2} M particle-steps/s (median of {REPS}, {:.2}-{:.2}) = {:5.2}x baseline; \
             contacts/N {:.3}, {} rebuilds in {steps} steps; list pairs/N {:.2}, of which checked {:.0}%",
            k + 1,
            med / 1e6,
            rates.iter().copied().fold(f64::INFINITY, f64::min) / 1e6,
            rates.iter().copied().fold(0.0, f64::max) / 1e6,
            med / base_med,
            r.contacts as f64 / n as f64,
            r.rebuilds,
            r.listed as f64 / (steps * n) as f64,
            100.0 * r.checked as f64 / r.listed as f64
        );
        println!(
            "     time: kick+drift {:.0}%, contact search {:.0}%, force gather+kick {:.0}%, \
             rebuild {:.0}%, friction {:.0}%; memory {:.0} B/particle (arrays), RSS growth {:.0} B/particle",
            100.0 * tm.drift / total,
            100.0 * (tm.forces - tm.gather) / total,
            100.0 * tm.gather / total,
            100.0 * tm.rebuild / total,
            100.0 * tm.friction / total,
            r.bytes,
            r.rss_growth / n as f64
        );
        let bytes = streamed_bytes(
            r.listed as f64 / (steps * n) as f64,
            r.contacts as f64 / n as f64,
        );
        println!(
            "     streamed: {bytes:.0} B a particle-step (counted from the passes' arrays), {:.1} GB/s \
             at this rate = {:.2} of the STREAM copy on {} thread(s); {:.1} M particle-steps/s a core",
            bytes * med / 1e9,
            bytes * med / stream[0][k],
            k + 1,
            med / 1e6 / (k + 1) as f64
        );
    }
}

const REPS: usize = 3;

/// Cools `state` with μ = 0.1 and the adaptive step (dt_max = 0.0015)
/// until T <= `t_target`; returns the state at the base step again, the
/// time it took and the temperature reached.
fn cool(state: &EngineState, b: SimBox, t_target: f64) -> (EngineState, f64, f64) {
    let n = state.particles.len() as f64;
    let mut params = MdParams::new(
        Model {
            mu: 0.1,
            ..Model::default()
        },
        0.0005,
    );
    params.dt_rule = Some(
        grancool_md::DtRule::new(0.0005, 0.0015, grancool_md::DEFAULT_STEPS_PER_CONTACT).unwrap(),
    );
    let mut e = Engine::from_state(state.clone(), b, params).unwrap();
    let temperature = |e: &Engine| 2.0 * e.kinetic_energy() / (3.0 * n);
    let width = e.n_chunks();
    grancool_md::with_warm_pool(width, || {
        while temperature(&e) > t_target {
            for _ in 0..100 {
                e.step_by(e.dt_level()).unwrap();
            }
        }
    });
    let t = (e.step() - state.step) as f64 * 0.0005;
    let reached = temperature(&e);
    let mut s = e.state();
    // Timed at the fixed step, where only stride 1 is valid.
    s.dt_level = 1;
    (s, t, reached)
}

struct Run {
    rate: f64,
    /// Temperature at the end.
    t_end: f64,
    timings: Timings,
    contacts: usize,
    rebuilds: u64,
    checked: usize,
    listed: usize,
    bytes: f64,
    rss_growth: f64,
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[s.len() / 2]
}

/// `steps` steps at mu = 0.1 from `state`, on the current rayon pool.
fn measure(state: &EngineState, b: SimBox, steps: usize) -> Run {
    measure_with(state, b, steps, 0.1, None)
}

/// `steps` steps at `mu` (with the adaptive step `rule`, if any) from
/// `state`, on the current rayon pool.
fn measure_with(
    state: &EngineState,
    b: SimBox,
    steps: usize,
    mu: f64,
    rule: Option<grancool_md::DtRule>,
) -> Run {
    let n = state.particles.len();
    let rss0 = rss_bytes();
    let mut params = MdParams::new(
        Model {
            mu,
            ..Model::default()
        },
        0.0005,
    );
    params.dt_rule = rule;
    if let Some(skin) = std::env::var("GRANCOOL_SKIN")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        params.skin = skin;
    }
    let mut e = Engine::from_state(state.clone(), b, params).unwrap();
    let rss_growth = rss_bytes() - rss0;
    let contacts = e.n_contacts();
    let r0 = e.n_rebuilds();
    let (mut checked, mut listed) = (0usize, 0usize);
    // As `grancool md` runs it: the other workers kept polling.
    let t = Instant::now();
    let width = e.n_chunks();
    grancool_md::with_warm_pool(width, || {
        for _ in 0..steps {
            e.step_by(e.dt_level()).unwrap();
            let c = e.last_cost();
            checked += c.pairs_checked;
            listed += c.list_pairs;
        }
    });
    let el = t.elapsed().as_secs_f64();
    Run {
        rate: (n * steps) as f64 / el,
        t_end: 2.0 * e.kinetic_energy() / (3.0 * n as f64),
        timings: e.timings(),
        contacts,
        rebuilds: e.n_rebuilds() - r0,
        checked,
        listed,
        bytes: e.bytes_per_particle(),
        rss_growth,
    }
}

/// A thermo row's velocity moments in the event engine on a cold gas
/// (T = 1e-4, μ = 0.1, 2000 steps in): the running sums against the pass
/// over every velocity, interleaved, 200 rows each, one thread.
fn bench_thermo(n: usize) {
    let (mut p, b) = initial_state(&InitParams {
        n,
        density: 0.514,
        max_sweeps: 10,
        melt_bragg: 0.0,
        ..InitParams::default()
    })
    .unwrap();
    let s = (1e-4 / p.temperature(1.0)).sqrt();
    for v in [&mut p.vx, &mut p.vy, &mut p.vz] {
        for x in v.iter_mut() {
            *x *= s;
        }
    }
    let mut params = MdParams::new(
        Model {
            mu: 0.1,
            ..Model::default()
        },
        0.0005,
    );
    params.engine = grancool_md::EngineMode::Event;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    pool.install(|| {
        let mut e = Engine::new(p, b, params).unwrap();
        for _ in 0..2000 {
            e.step_once().unwrap();
        }
        let (mut fast, mut pass) = (Vec::new(), Vec::new());
        let mut sink = 0.0;
        for _ in 0..REPS {
            let t = Instant::now();
            for _ in 0..200 {
                sink += std::hint::black_box(e.velocity_moments()).e_kin;
            }
            fast.push(t.elapsed().as_secs_f64() / 200.0);
            let t = Instant::now();
            for _ in 0..200 {
                sink += std::hint::black_box(e.velocity_moments_pass()).e_kin;
            }
            pass.push(t.elapsed().as_secs_f64() / 200.0);
        }
        let (f, q) = (median(&fast), median(&pass));
        let (a, z) = (e.velocity_moments(), e.velocity_moments_pass());
        println!(
            "thermo row, N = {n}, event engine {}, {} contacts: running sums {:.2} µs, pass over every velocity \
             {:.2} µs ({:.1}x); E_kin {:.15e} against {:.15e} (checksum {sink:.3e})",
            e.in_event(),
            e.n_contacts(),
            1e6 * f,
            1e6 * q,
            q / f,
            a.e_kin,
            z.e_kin
        );
    });
}
