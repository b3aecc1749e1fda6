//! One isolated binary contact of physics §1, solved whole: the exact-event
//! building block of the late stage (issue "Each collision one exact
//! event"). Pure: two particles' relative state at the moment their shells
//! start to touch in, the state at the moment they part out.
//!
//! The pair's centre of mass flies freely (equal masses, no other force),
//! so the contact is the relative motion alone, d = x_j − x_i, u = v_j − v_i:
//!
//! ```text
//! d' = u,   u' = (2 F(|d|) / m) (d̂ − μ û),   W' = μ F(|d|) |u|
//! ```
//!
//! with F the shell's normal force and W the kinetic energy friction has
//! removed (the friction on the relative motion is μ F along −û, twice over
//! for the reduced mass m / 2). The motion stays in the plane of d and u,
//! so it is integrated in two dimensions (polar coordinates of that
//! plane, r, θ, u_r, u_θ: θ does not enter the flow), from |d| = r2 going in to
//! |d| = r2 going out, by Gragg-Bulirsch-Stoer extrapolation (the modified
//! midpoint rule extrapolated in h², step and order adaptive) to a relative
//! accuracy of about 1e-11 a step. The force is written with its analytic
//! continuation past r2, so the solution is smooth up to the crossing, which
//! is then found by Newton's method on the step's length.
//!
//! Friction's direction û turns fast only where |u| is small, which happens
//! near head-on at the turning point: the solve is cut there (ṙ = 0), and a
//! contact whose sideways speed is below 1e-12 of its speed is solved on
//! the line, with û = ∓d̂ before and after the turn (Coulomb friction at a
//! stop with μ < 1 cannot hold the pair: the shell pushes it apart with
//! (1 − μ) F). μ ≥ 1 can hold a pair inside the shell for good, and is
//! refused.

use grancool_core::Model;

/// The relative state at the end of a contact, or at a time inside it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Relative {
    /// Steps accepted, rejected, and Newton iterations (diagnostics).
    pub steps: [u32; 3],
    /// Time since the contact began.
    pub t: f64,
    /// d = x_j − x_i.
    pub d: [f64; 3],
    /// u = v_j − v_i.
    pub u: [f64; 3],
    /// Kinetic energy removed by friction since the contact began.
    pub w_friction: f64,
    /// Right-hand-side evaluations spent (the solve's cost).
    pub evals: u32,
}

/// Why a contact cannot be solved as one event.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refused {
    /// The pair does not start on the shell's edge going in.
    NotEntering,
    /// μ ≥ 1: friction may hold the pair at rest inside the shell.
    Sticky,
    /// The step control gave up (a non-finite state, or steps below 1e-300
    /// of the contact): the stepped engine takes it.
    Diverged,
}

/// Relative accuracy asked of each extrapolated step.
const TOL: f64 = 1e-11;
/// The step sequence of the extrapolation (Deuflhard's even numbers).
const SEQ: [u32; 8] = [2, 4, 6, 8, 10, 12, 14, 16];
/// Sideways speed, as a fraction of the speed, below which a contact is
/// solved on the line.
const HEAD_ON: f64 = 1e-12;

/// The planar state: d (2), u (2), W.
type Y = [f64; 5];

#[derive(Debug, Clone, Copy)]
struct Rhs {
    r1: f64,
    r2: f64,
    /// 2 v0_shell (r2 − r1): F(r) = k (r2 − r) / (r − r1)³.
    k: f64,
    two_over_m: f64,
    mu: f64,
    /// On the line: the motion's direction û = sign · d̂ (−1 going in, +1
    /// after the turn); None in the plane (û from u).
    line: Option<f64>,
}

impl Rhs {
    #[inline]
    fn force(&self, r: f64) -> f64 {
        let b = r - self.r1;
        self.k * (self.r2 - r) / (b * b * b)
    }

    /// The flow in polar coordinates of the plane, y = (r, θ, u_r, u_θ,
    /// W): θ does not enter it, and r and the friction's direction take
    /// one square root between them.
    #[inline]
    fn eval(&self, y: &Y) -> Y {
        let (r, ur, ut) = (y[0], y[2], y[3]);
        let inv_r = 1.0 / r;
        let f = self.force(r);
        let a = self.two_over_m * f;
        let (s, fr, ft) = if let Some(sign) = self.line {
            (ur.abs(), sign, 0.0)
        } else {
            let s = (ur * ur + ut * ut).sqrt();
            if s > 0.0 {
                let inv = 1.0 / s;
                (s, ur * inv, ut * inv)
            } else {
                (0.0, 0.0, 0.0)
            }
        };
        [
            ur,
            ut * inv_r,
            ut * ut * inv_r + a * (1.0 - self.mu * fr),
            -ur * ut * inv_r - a * self.mu * ft,
            self.mu * f * s,
        ]
    }
}

fn axpy(y: &Y, h: f64, f: &Y) -> Y {
    std::array::from_fn(|k| y[k] + h * f[k])
}

/// The column of the extrapolation the step control aims at (0-based: the
/// sequence's first five, 30 evaluations a step, order 10).
const K_AIM: usize = 4;

/// The columns whose midpoint sequences run side by side: those up to the
/// aimed one, which nearly every accepted step needs.
const LOCK: usize = K_AIM + 1;

/// Gragg's modified midpoint rule over `h` in `n` substeps, with the
/// smoothing step: T(j, 0) of the extrapolation.
fn midpoint(rhs: &Rhs, y: &Y, f0: &Y, h: f64, n: u32, evals: &mut u32) -> Y {
    let hs = h / f64::from(n);
    let mut z0 = *y;
    let mut z1 = axpy(y, hs, f0);
    for _ in 1..n {
        let f = rhs.eval(&z1);
        *evals += 1;
        let z2 = axpy(&z0, 2.0 * hs, &f);
        z0 = z1;
        z1 = z2;
    }
    let f = rhs.eval(&z1);
    *evals += 1;
    std::array::from_fn(|k| 0.5 * (z1[k] + z0[k] + hs * f[k]))
}

/// [`midpoint`] for the first [`LOCK`] columns at once, bit for bit: each
/// sequence is a chain of dependent right-hand sides, so one sequence at a
/// time waits on every evaluation's latency (a square root and a
/// division), while the sequences side by side overlap.
fn midpoint_columns(rhs: &Rhs, y: &Y, f0: &Y, h: f64, evals: &mut u32) -> [Y; LOCK] {
    let hs: [f64; LOCK] = std::array::from_fn(|c| h / f64::from(SEQ[c]));
    let mut z0 = [*y; LOCK];
    let mut z1: [Y; LOCK] = std::array::from_fn(|c| axpy(y, hs[c], f0));
    let mut out = [[0.0; 5]; LOCK];
    for i in 1..=SEQ[LOCK - 1] {
        for c in 0..LOCK {
            let n = SEQ[c];
            if i < n {
                let f = rhs.eval(&z1[c]);
                let z2 = axpy(&z0[c], 2.0 * hs[c], &f);
                z0[c] = z1[c];
                z1[c] = z2;
            } else if i == n {
                let f = rhs.eval(&z1[c]);
                out[c] = std::array::from_fn(|k| 0.5 * (z1[c][k] + z0[c][k] + hs[c] * f[k]));
            }
        }
    }
    *evals += SEQ[..LOCK].iter().sum::<u32>();
    out
}

/// One extrapolated step of length `h` from `y` (its derivative `f0`): the
/// state with the scaled error estimate and the column accepted, or the
/// scaled error of the aimed column when no column up to the one past it
/// converged (the step is then rejected).
fn gbs_step(
    rhs: &Rhs,
    y: &Y,
    f0: &Y,
    h: f64,
    scale: &Y,
    evals: &mut u32,
) -> Result<(Y, f64, usize), f64> {
    let first = midpoint_columns(rhs, y, f0, h, evals);
    // Neville's scheme in h², one row kept: before row j, t[k] = T(j − 1, k).
    let mut t: [Y; SEQ.len()] = [[0.0; 5]; SEQ.len()];
    let mut err_aim = f64::INFINITY;
    for (j, &n) in SEQ.iter().enumerate().take(K_AIM + 2) {
        let mut carry = if j < LOCK {
            first[j]
        } else {
            midpoint(rhs, y, f0, h, n, evals)
        };
        let mut below = carry;
        for k in 1..=j {
            let ratio = f64::from(n) / f64::from(SEQ[j - k]);
            let den = ratio * ratio - 1.0;
            let old = t[k - 1];
            t[k - 1] = carry;
            below = carry;
            carry = std::array::from_fn(|q| carry[q] + (carry[q] - old[q]) / den);
        }
        t[j] = carry;
        if j >= 2 {
            let err = (0..5)
                .map(|q| ((carry[q] - below[q]) / scale[q]).abs())
                .fold(0.0, f64::max);
            if !err.is_finite() {
                return Err(f64::INFINITY);
            }
            if j == K_AIM {
                err_aim = err;
            }
            if err <= 1.0 {
                return Ok((carry, err, j));
            }
        }
    }
    Err(err_aim)
}

/// The next step's length after a step of `h` accepted at column `j` with
/// scaled error `err`, or rejected with the aimed column's error.
fn next_h(h: f64, step: &Result<(Y, f64, usize), f64>) -> f64 {
    match *step {
        Ok((_, err, j)) => {
            let order = (2 * j + 1) as f64;
            let f = 0.9 * err.max(1e-30).powf(-1.0 / order);
            let f = match j.cmp(&K_AIM) {
                std::cmp::Ordering::Less => f.clamp(1.0, 2.5),
                std::cmp::Ordering::Equal => f.clamp(0.6, 1.5),
                std::cmp::Ordering::Greater => 0.7,
            };
            h * f
        }
        Err(err) if err.is_finite() => {
            let order = (2 * K_AIM + 1) as f64;
            h * (0.9 * err.powf(-1.0 / order)).clamp(0.1, 0.7)
        }
        Err(_) => 0.25 * h,
    }
}

/// The adaptive integration's state: the equations, the error scale, the
/// next step's length and the evaluations spent.
struct Driver<'a> {
    rhs: &'a Rhs,
    scale: Y,
    h: f64,
    evals: u32,
    steps: [u32; 3],
    /// The accepted steps' ends, when a path is kept.
    points: Option<Vec<(f64, Y, Option<f64>)>>,
}

/// A step over exactly `h`, subdivided until every part converges.
fn advance(d: &mut Driver<'_>, y: &Y, h: f64) -> Option<Y> {
    let mut y = *y;
    let mut left = h;
    let mut sub = h;
    let mut guard = 0;
    while left > 0.0 {
        guard += 1;
        if guard > 10_000 || sub <= h.abs() * 1e-300 {
            return None;
        }
        let step = sub.min(left);
        let f0 = d.rhs.eval(&y);
        d.evals += 1;
        let out = gbs_step(d.rhs, &y, &f0, step, &d.scale, &mut d.evals);
        match out {
            Ok((next, _, _)) => {
                y = next;
                left -= step;
                if left < h * 1e-15 {
                    left = 0.0;
                }
            }
            Err(_) => sub = next_h(step, &out),
        }
    }
    Some(y)
}

/// What a phase ends at.
#[derive(Clone, Copy)]
enum Stop {
    /// ṙ = 0 (the turning point).
    Turn,
    /// |d| = r2 going out (the contact's end).
    Exit,
}

fn g_of(stop: Stop, rhs: &Rhs, y: &Y) -> (f64, f64) {
    match stop {
        Stop::Exit => (y[0] - rhs.r2, y[2]),
        Stop::Turn => (y[2], rhs.eval(y)[2]),
    }
}

/// Runs one phase from `y` (time `t`): returns the state where `stop`'s
/// function crosses zero, or the state at `t_until` if that comes first
/// (then the bool is true).
fn phase(d: &mut Driver<'_>, y: &Y, t: f64, stop: Stop, t_until: f64) -> Option<(Y, f64, bool)> {
    let (mut y, mut t) = (*y, t);
    let mut f0 = d.rhs.eval(&y);
    d.evals += 1;
    for _ in 0..100_000 {
        if d.h.is_nan() || d.h <= 1e-300 {
            return None;
        }
        let h = d.h;
        let out = gbs_step(d.rhs, &y, &f0, h, &d.scale, &mut d.evals);
        d.h = next_h(h, &out);
        let Ok((next, _, _)) = out else {
            d.steps[1] += 1;
            continue;
        };
        d.steps[0] += 1;
        let f1 = d.rhs.eval(&next);
        d.evals += 1;
        if g_of(stop, d.rhs, &next).0 >= 0.0 {
            let guess = hermite_root(stop, d.rhs, [&y, &f0, &next, &f1], h);
            let (yc, tc) = locate(d, &y, t, h, guess, stop)?;
            if tc <= t_until {
                return Some((yc, tc, false));
            }
        }
        if t + h >= t_until {
            let yu = advance(d, &y, t_until - t)?;
            return Some((yu, t_until, true));
        }
        y = next;
        f0 = f1;
        t += h;
        let line = d.rhs.line;
        if let Some(p) = d.points.as_mut() {
            p.push((t, y, line));
        }
    }
    None
}

/// The zero of `stop`'s function on the cubic Hermite interpolant of a step
/// (states and derivatives at both ends), by bisection: a first guess for
/// [`locate`], costing no evaluations.
fn hermite_root(stop: Stop, rhs: &Rhs, [y0, f0, y1, f1]: [&Y; 4], h: f64) -> f64 {
    let at = |s: f64| -> Y {
        let x = s / h;
        let (h00, h10) = (
            (1.0 + 2.0 * x) * (1.0 - x) * (1.0 - x),
            x * (1.0 - x) * (1.0 - x),
        );
        let (h01, h11) = (x * x * (3.0 - 2.0 * x), x * x * (x - 1.0));
        std::array::from_fn(|k| h00 * y0[k] + h10 * h * f0[k] + h01 * y1[k] + h11 * h * f1[k])
    };
    let g = |s: f64| -> f64 {
        let y = at(s);
        match stop {
            Stop::Exit => y[0] - rhs.r2,
            Stop::Turn => y[2],
        }
    };
    let (mut lo, mut hi) = (0.0, h);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if g(mid) < 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The zero of `stop`'s function in (t, t + h] from the state `y` at t
/// (g(y) < 0 there), by safeguarded Newton on the sub-step's length.
fn locate(d: &mut Driver<'_>, y: &Y, t: f64, h: f64, guess: f64, stop: Stop) -> Option<(Y, f64)> {
    let (mut lo, mut hi) = (0.0, h);
    let mut s = guess;
    if !(s > 0.0 && s < h) {
        s = 0.5 * h;
    }
    for _ in 0..200 {
        d.steps[2] += 1;
        let ys = advance(d, y, s)?;
        let (g, dg) = g_of(stop, d.rhs, &ys);
        // Below a tenth of the integration's own error the zero is found
        // (Newton would chase the step control's noise).
        let g_tol = 0.1
            * match stop {
                Stop::Exit => d.scale[0],
                Stop::Turn => d.scale[2],
            };
        if g.abs() <= g_tol {
            return Some((ys, t + s));
        }
        if g < 0.0 {
            lo = s;
        } else {
            hi = s;
        }
        let mut next = if dg > 0.0 { s - g / dg } else { f64::NAN };
        if !(next > lo && next < hi) {
            next = 0.5 * (lo + hi);
        }
        if (next - s).abs() <= 1e-13 * h || hi - lo <= 1e-13 * h {
            return Some((ys, t + s));
        }
        s = next;
    }
    None
}

/// The planar frame of a contact: e1 along d0, e2 along u0's part across it.
#[derive(Debug, Clone, Copy)]
struct Frame {
    e1: [f64; 3],
    e2: [f64; 3],
}

impl Frame {
    fn to3(&self, a: f64, b: f64) -> [f64; 3] {
        std::array::from_fn(|k| a * self.e1[k] + b * self.e2[k])
    }

    /// A polar state's d and u in three dimensions.
    fn cart(&self, y: &Y) -> ([f64; 3], [f64; 3]) {
        let (sn, cs) = y[1].sin_cos();
        let d = self.to3(y[0] * cs, y[0] * sn);
        let u = self.to3(y[2] * cs - y[3] * sn, y[2] * sn + y[3] * cs);
        (d, u)
    }
}

fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Solves the contact that begins with the relative state (`d0`, `u0`)
/// (|d0| = r2, d0 · u0 < 0), up to its end (`t_until` = ∞) or up to the
/// time `t_until` since its start if that comes first.
///
/// # Errors
/// [`Refused`] when the contact is not one this solve takes.
pub fn solve(model: &Model, d0: [f64; 3], u0: [f64; 3], t_until: f64) -> Result<Relative, Refused> {
    solve_inner(model, d0, u0, t_until, false, false).map(|(r, _)| r)
}

/// A solved contact's path: the accepted steps' states, from which the
/// state at any time inside the contact is one short step away.
#[derive(Debug, Clone)]
pub struct Path {
    rhs: Rhs,
    frame: Frame,
    scale: Y,
    points: Vec<(f64, Y, Option<f64>)>,
}

impl Path {
    /// The relative state at time `t` since the contact's start (clamped
    /// to the contact): the nearest stored step before it, advanced to it.
    pub fn at(&self, t: f64) -> Relative {
        let k = self.points.partition_point(|p| p.0 <= t).max(1) - 1;
        let (t0, y0, line) = self.points[k];
        let last = self.points.len() - 1;
        let (t, y) = if k == last {
            (t0, y0)
        } else {
            let rhs = Rhs { line, ..self.rhs };
            let mut drv = Driver {
                rhs: &rhs,
                scale: self.scale,
                h: t - t0,
                evals: 0,
                steps: [0; 3],
                points: None,
            };
            match advance(&mut drv, &y0, t - t0) {
                Some(y) => (t, y),
                None => (t0, y0),
            }
        };
        let (d, u) = self.frame.cart(&y);
        Relative {
            t,
            d,
            u,
            w_friction: y[4],
            evals: 0,
            steps: [0; 3],
        }
    }
}

/// The whole contact with its path ([`Path::at`]).
///
/// # Errors
/// As [`solve`].
pub fn contact_path(
    model: &Model,
    d0: [f64; 3],
    u0: [f64; 3],
) -> Result<(Relative, Path), Refused> {
    solve_inner(model, d0, u0, f64::INFINITY, true, false).map(|(r, p)| (r, p.expect("recorded")))
}

/// [`contact_path`] from a state inside the shell (|d0| < r2, going in or
/// out): the rest of a contact that began elsewhere (a hold a list build
/// ended, held again from its solved state). Time and friction work count
/// from this state.
///
/// # Errors
/// [`Refused::NotEntering`] if |d0| ≥ r2; otherwise as [`solve`].
pub fn contact_path_inside(
    model: &Model,
    d0: [f64; 3],
    u0: [f64; 3],
) -> Result<(Relative, Path), Refused> {
    solve_inner(model, d0, u0, f64::INFINITY, true, true).map(|(r, p)| (r, p.expect("recorded")))
}

/// The largest relative speed a contact from (`d0`, `u0`) can reach: the
/// shell's energy at |d0| turned into relative motion (friction only takes
/// energy away). |u0| at the shell's edge.
pub fn speed_bound(model: &Model, d0: [f64; 3], u0: [f64; 3]) -> f64 {
    let r0 = dot(&d0, &d0).sqrt();
    let e = if r0 < model.r2 { model.energy(r0) } else { 0.0 };
    // ½ (m / 2) u² + V(r) never grows.
    (dot(&u0, &u0) + 4.0 * e / model.mass).sqrt()
}

fn solve_inner(
    model: &Model,
    d0: [f64; 3],
    u0: [f64; 3],
    t_until: f64,
    record: bool,
    inside: bool,
) -> Result<(Relative, Option<Path>), Refused> {
    if model.mu >= 1.0 {
        return Err(Refused::Sticky);
    }
    let r0 = dot(&d0, &d0).sqrt();
    let udotd = dot(&u0, &d0);
    let starts = if inside {
        r0 < model.r2 && !udotd.is_nan()
    } else {
        udotd < 0.0
    };
    if !starts || !r0.is_finite() {
        return Err(Refused::NotEntering);
    }
    // Going out already (from inside): the turn is behind.
    let past_turn = inside && udotd >= 0.0;
    let s0 = dot(&u0, &u0).sqrt();
    // The scales follow the fastest the relative motion can get (|u0| at
    // the edge; more from inside, where the shell's energy is still to come
    // out).
    let s_scale = if inside {
        speed_bound(model, d0, u0)
    } else {
        s0
    };
    let e1 = d0.map(|c| c / r0);
    let un = dot(&u0, &e1);
    let perp: [f64; 3] = std::array::from_fn(|k| u0[k] - un * e1[k]);
    let sp = dot(&perp, &perp).sqrt();
    let on_line = sp <= HEAD_ON * s0;
    let e2 = if on_line {
        // Any unit vector across e1; unused on the line.
        let a = if e1[0].abs() < 0.9 {
            [1.0, 0.0, 0.0]
        } else {
            [0.0, 1.0, 0.0]
        };
        let c = [
            e1[1] * a[2] - e1[2] * a[1],
            e1[2] * a[0] - e1[0] * a[2],
            e1[0] * a[1] - e1[1] * a[0],
        ];
        let l = dot(&c, &c).sqrt();
        c.map(|x| x / l)
    } else {
        perp.map(|c| c / sp)
    };
    let frame = Frame { e1, e2 };
    let y0: Y = [r0, 0.0, un, if on_line { 0.0 } else { sp }, 0.0];
    let mut rhs = Rhs {
        r1: model.r1,
        r2: model.r2,
        k: 2.0 * model.v0_shell * (model.r2 - model.r1),
        two_over_m: 2.0 / model.mass,
        mu: model.mu,
        line: on_line.then_some(if past_turn { 1.0 } else { -1.0 }),
    };
    let e0 = 0.25 * model.mass * s_scale * s_scale;
    let scale: Y = [
        TOL * model.r2,
        TOL,
        TOL * s_scale,
        TOL * s_scale,
        TOL * e0.max(f64::MIN_POSITIVE),
    ];
    // A first step of a sixteenth of the period of the shell's edge (the
    // force grows as k_s (r2 − r), k_s = 2 v0_shell / (r2 − r1)², on the
    // reduced mass), or half the time to fly across the shell, if shorter
    // (measured: the fewest evaluations over speeds 0.02-1 and impact
    // parameters 0.05-0.9 r2, 521 on average against 548 at an eighth).
    let k_s = 2.0 * model.v0_shell / ((model.r2 - model.r1) * (model.r2 - model.r1));
    let omega = (2.0 * k_s / model.mass).sqrt();
    let h0 = (std::f64::consts::PI / (8.0 * omega)).min(0.5 * (model.r2 - model.r1) / s_scale);
    let mut drv = Driver {
        rhs: &rhs,
        scale,
        h: h0,
        evals: 0,
        steps: [0; 3],
        // A late contact takes about 15 steps: no regrowth on the way.
        points: record.then(|| {
            let mut p = Vec::with_capacity(32);
            p.push((0.0, y0, rhs.line));
            p
        }),
    };
    let finish = |y: &Y, t: f64, drv: &Driver<'_>, frame: &Frame| {
        let (d, u) = frame.cart(y);
        Relative {
            t,
            d,
            u,
            w_friction: y[4],
            evals: drv.evals,
            steps: drv.steps,
        }
    };
    // In the plane the flow is smooth through the turn; on the line the
    // friction's direction flips there, so the solve stops at it.
    let mut y1 = y0;
    let mut t1 = 0.0;
    if on_line && !past_turn {
        let (y, t, stopped) =
            phase(&mut drv, &y0, 0.0, Stop::Turn, t_until).ok_or(Refused::Diverged)?;
        if stopped {
            return Ok((finish(&y, t, &drv, &frame), None));
        }
        // The relative velocity passes through rest.
        (y1, t1) = ([y[0], y[1], 0.0, 0.0, y[4]], t);
    }
    let (h, evals, steps) = (drv.h, drv.evals, drv.steps);
    let mut points = drv.points.take();
    rhs.line = rhs.line.map(|_| 1.0);
    if on_line
        && !past_turn
        && let Some(p) = points.as_mut()
    {
        p.push((t1, y1, rhs.line));
    }
    let mut drv = Driver {
        rhs: &rhs,
        scale,
        h,
        evals,
        steps,
        points,
    };
    let (y2, t2, _) = phase(&mut drv, &y1, t1, Stop::Exit, t_until).ok_or(Refused::Diverged)?;
    let out = finish(&y2, t2, &drv, &frame);
    let path = drv.points.take().map(|mut points| {
        points.push((t2, y2, rhs.line));
        Path {
            rhs,
            frame,
            scale,
            points,
        }
    });
    Ok((out, path))
}

/// The whole contact: [`solve`] to its end.
///
/// # Errors
/// As [`solve`].
pub fn contact(model: &Model, d0: [f64; 3], u0: [f64; 3]) -> Result<Relative, Refused> {
    solve(model, d0, u0, f64::INFINITY)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// From inside the shell, the rest of a contact: the state a whole
    /// solve passes through at some time, solved again from there, leaves
    /// with the whole solve's velocity at its end time (going in, going
    /// out, head on through the turn), and the friction work adds up.
    #[test]
    fn a_contact_solved_from_inside_ends_as_the_whole_solve() {
        let model = Model {
            mu: 0.15,
            ..Model::default()
        };
        for (s, b) in [
            (0.05, 0.3),
            (0.2, 0.0),
            (0.1, 0.85),
            (2.0, 0.5),
            (0.02, 1e-3),
        ] {
            let bb = b * model.r2;
            let d0 = [(model.r2 * model.r2 - bb * bb).sqrt(), bb, 0.0];
            let u0 = [-s, 0.0, 0.0];
            let (whole, path) = contact_path(&model, d0, u0).unwrap();
            for frac in [0.1, 0.5, 0.9] {
                let mid = path.at(frac * whole.t);
                let (rest, _) = contact_path_inside(&model, mid.d, mid.u).unwrap();
                let err = (0..3)
                    .map(|k| (rest.u[k] - whole.u[k]).powi(2))
                    .sum::<f64>()
                    .sqrt()
                    / dot(&whole.u, &whole.u).sqrt();
                assert!(err < 1e-9, "s {s} b {b} at {frac}: {err:e}");
                let dt = (mid.t + rest.t - whole.t).abs() / whole.t;
                assert!(dt < 1e-9, "s {s} b {b} at {frac}: end time off by {dt:e}");
                let dw = (mid.w_friction + rest.w_friction - whole.w_friction).abs();
                assert!(
                    dw < 1e-9 * whole.w_friction,
                    "s {s} b {b} at {frac}: {dw:e}"
                );
                // The speed bound holds on the whole rest of the path.
                assert!(dot(&rest.u, &rest.u).sqrt() <= speed_bound(&model, mid.d, mid.u));
            }
        }
        // Not inside: refused.
        let out = contact_path_inside(&model, [model.r2, 0.0, 0.0], [-0.1, 0.0, 0.0]);
        assert_eq!(out.err(), Some(Refused::NotEntering));
    }

    /// The side-by-side sequences are the one-at-a-time ones, bit for bit
    /// (so the solve's results do not depend on how they are scheduled).
    #[test]
    fn midpoint_columns_equal_one_sequence_at_a_time() {
        let rhs = Rhs {
            r1: 1.0,
            r2: 1.1,
            k: 2.0,
            two_over_m: 2.0,
            mu: 0.15,
            line: None,
        };
        for (i, y) in [
            [1.099, 0.0, -0.2, 0.05, 0.0],
            [1.05, 0.3, 0.01, 0.7, 1e-3],
            [1.02, -1.0, 1e-9, -3.0, 0.2],
        ]
        .iter()
        .enumerate()
        {
            let f0 = rhs.eval(y);
            let h = 1e-3 * (i + 1) as f64;
            let mut evals = 0;
            let all = midpoint_columns(&rhs, y, &f0, h, &mut evals);
            let mut one_by_one = 0;
            for (c, col) in all.iter().enumerate() {
                let alone = midpoint(&rhs, y, &f0, h, SEQ[c], &mut one_by_one);
                assert_eq!(
                    col.map(f64::to_bits),
                    alone.map(f64::to_bits),
                    "state {i}, column {c}"
                );
            }
            assert_eq!(evals, one_by_one);
        }
    }
}
