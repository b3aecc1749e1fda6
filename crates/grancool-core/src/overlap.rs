//! A check that no two centres are closer than a distance (a state with
//! overlapping hard cores cannot be integrated or trusted).

use crate::{Particles, SimBox};

/// The first pair (in index order of the lower particle) closer than `r`,
/// with its distance, or None. A cell list of side ≥ r: O(N) for a fluid.
pub fn pair_closer_than(p: &Particles, b: SimBox, r: f64) -> Option<(usize, usize, f64)> {
    let n = p.len();
    let r2 = r * r;
    // Cells of side >= r, but no more than about 8 a particle: a sparse
    // box (10 particles, L = 1100) would otherwise ask for 1e9 cells.
    let most = ((8 * n).max(27) as f64).cbrt().ceil() as usize;
    let nc = ((b.l / r).floor() as usize).clamp(1, most.min(1 << 10));
    if nc < 3 {
        // Few cells: all pairs.
        for i in 0..n {
            for j in i + 1..n {
                let d2 = b.dist2(p.pos(i), p.pos(j));
                if d2 < r2 {
                    return Some((i, j, d2.sqrt()));
                }
            }
        }
        return None;
    }
    let side = b.l / nc as f64;
    let cell_of = |x: f64| ((b.wrap(x) / side) as usize).min(nc - 1);
    let idx = |c: [usize; 3]| (c[0] * nc + c[1]) * nc + c[2];
    let mut head = vec![usize::MAX; nc * nc * nc];
    let mut next = vec![usize::MAX; n];
    let cells: Vec<[usize; 3]> = (0..n)
        .map(|i| [cell_of(p.x[i]), cell_of(p.y[i]), cell_of(p.z[i])])
        .collect();
    for i in (0..n).rev() {
        let c = idx(cells[i]);
        next[i] = head[c];
        head[c] = i;
    }
    let mut best: Option<(usize, usize, f64)> = None;
    for (i, &c) in cells.iter().enumerate() {
        for dx in [nc - 1, 0, 1] {
            for dy in [nc - 1, 0, 1] {
                for dz in [nc - 1, 0, 1] {
                    let k = idx([(c[0] + dx) % nc, (c[1] + dy) % nc, (c[2] + dz) % nc]);
                    let mut j = head[k];
                    while j != usize::MAX {
                        if j > i {
                            let d2 = b.dist2(p.pos(i), p.pos(j));
                            if d2 < r2 && best.is_none_or(|(bi, bj, _)| (i, j) < (bi, bj)) {
                                best = Some((i, j, d2.sqrt()));
                            }
                        }
                        j = next[j];
                    }
                }
            }
        }
        if best.is_some_and(|(bi, _, _)| bi == i) {
            break;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lattice(n_side: usize, a: f64) -> (Particles, SimBox) {
        let mut p = Particles::default();
        let mut id = 0;
        for i in 0..n_side {
            for j in 0..n_side {
                for k in 0..n_side {
                    p.push(id, [i as f64 * a, j as f64 * a, k as f64 * a], [0.0; 3]);
                    id += 1;
                }
            }
        }
        (p, SimBox::new(n_side as f64 * a).unwrap())
    }

    #[test]
    fn finds_the_same_pair_as_all_pairs() {
        let (mut p, b) = lattice(8, 1.5);
        assert_eq!(pair_closer_than(&p, b, 1.0), None);
        // Move one particle next to another, across the periodic boundary.
        p.x[5] = b.l - 0.2;
        p.y[5] = p.y[0];
        p.z[5] = p.z[0];
        let got = pair_closer_than(&p, b, 1.0).unwrap();
        let mut brute = None;
        'o: for i in 0..p.len() {
            for j in i + 1..p.len() {
                let d = b.dist2(p.pos(i), p.pos(j)).sqrt();
                if d < 1.0 {
                    brute = Some((i, j, d));
                    break 'o;
                }
            }
        }
        let brute = brute.unwrap();
        assert_eq!((got.0, got.1), (brute.0, brute.1));
        assert!((got.2 - 0.2).abs() < 1e-12 && (brute.2 - got.2).abs() < 1e-15);
    }

    #[test]
    fn a_sparse_box_needs_no_more_cells_than_particles() {
        // 10 particles in a box of side 1100: all pairs found as before,
        // with at most a few hundred cells (the clamp), not 1e9.
        let b = SimBox::new(1100.0).unwrap();
        let mut p = Particles::default();
        for i in 0..10u32 {
            let x = 100.0 * f64::from(i);
            p.push(i, [x, 550.0, 550.0], [0.0; 3]);
        }
        assert_eq!(pair_closer_than(&p, b, 1.0), None);
        p.push(10, [300.5, 550.0, 550.0], [0.0; 3]);
        let (i, j, d) = pair_closer_than(&p, b, 1.0).unwrap();
        assert_eq!((i.min(j), i.max(j)), (3, 10));
        assert!((d - 0.5).abs() < 1e-9);
    }
}
