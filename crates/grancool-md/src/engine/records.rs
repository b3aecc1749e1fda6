//! Contacts and the per-chunk records of a force pass.

/// A pair inside the shell at the current positions, held once, from its
/// lower index `i` (i < j in the engine's current particle order).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    pub i: u32,
    pub j: u32,
    /// Unit vector from i to j (minimum image).
    pub n: [f64; 3],
    pub r: f64,
    /// |F_n| = −dV/dr at r.
    pub f: f64,
}

impl Contact {
    /// Whether the contact began in the last drift of length `h`: the pair
    /// was at r2 or beyond at x − h u (u the relative velocity j − i the
    /// drift used). Both engines count collisions by it.
    pub(super) fn entered(&self, u: [f64; 3], h: f64, r2: f64) -> bool {
        let d: [f64; 3] = std::array::from_fn(|k| self.n[k] * self.r - h * u[k]);
        d[0] * d[0] + d[1] * d[1] + d[2] * d[2] >= r2 * r2
    }

    pub(super) const ZERO: Contact = Contact {
        i: 0,
        j: 0,
        n: [0.0; 3],
        r: 0.0,
        f: 0.0,
    };
}

/// Per-chunk records of the last force pass. Chunk c holds the contacts
/// whose lower index lies in c; `foreign` indexes those whose upper index
/// lies in another chunk, and `sources[c]` says where the contacts reaching
/// into c from other chunks are, so each chunk can gather its particles'
/// sums itself, in a fixed order, without a scatter.
pub(super) struct Records {
    pub(super) chunk: usize,
    pub(super) contacts: Vec<Vec<Contact>>,
    /// (chunk of j, index into `contacts[c]`), sorted.
    pub(super) foreign: Vec<Vec<(u32, u32)>>,
    /// (source chunk, range of its `foreign`) for the contacts reaching in.
    pub(super) sources: Vec<Vec<(u32, u32, u32)>>,
    /// Total normal force on each contacted particle of the chunk.
    pub(super) force: Vec<Vec<(u32, [f64; 3])>>,
    /// Friction velocity change of j per contact (i gets the opposite).
    pub(super) impulse: Vec<Vec<[f64; 3]>>,
}

impl Records {
    pub(super) fn new(n: usize, chunk: usize) -> Self {
        let nchunks = n.div_ceil(chunk);
        fn v<T>(n: usize) -> Vec<Vec<T>> {
            (0..n).map(|_| Vec::new()).collect()
        }
        Self {
            chunk,
            contacts: v(nchunks),
            foreign: v(nchunks),
            sources: v(nchunks),
            force: v(nchunks),
            impulse: v(nchunks),
        }
    }

    pub(super) fn bytes(&self) -> usize {
        fn cap<T>(v: &[Vec<T>]) -> usize {
            v.iter()
                .map(|x| x.capacity() * std::mem::size_of::<T>())
                .sum()
        }
        cap(&self.contacts)
            + cap(&self.foreign)
            + cap(&self.sources)
            + cap(&self.force)
            + cap(&self.impulse)
    }

    /// Rebuilds `sources` from `foreign` (cheap: one entry per pair of
    /// chunks that share contacts).
    pub(super) fn link(&mut self) {
        for s in &mut self.sources {
            s.clear();
        }
        for (src, f) in self.foreign.iter().enumerate() {
            let mut a = 0;
            while a < f.len() {
                let jc = f[a].0;
                let b = a + f[a..].partition_point(|e| e.0 == jc);
                self.sources[jc as usize].push((src as u32, a as u32, b as u32));
                a = b;
            }
        }
    }

    /// Adds, for every contact touching chunk `c`, `−w` to particle i and
    /// `+w` to particle j in `acc` (the chunk's slice, starting at particle
    /// `lo`); with `bits`, also sets each touched particle's bit in the
    /// touched mask (bit k % 64 of word k / 64), and with `counts` counts
    /// each particle's contacts as well.
    /// The order of the terms is fixed by the records, not by the threads.
    pub(super) fn gather<W: Fn(usize, usize) -> [f64; 3]>(
        &self,
        c: usize,
        acc: &mut [[f64; 3]],
        mut bits: Option<&mut [u64]>,
        mut counts: Option<&mut [u32]>,
        w: W,
    ) {
        let lo = c * self.chunk;
        let hi = lo + acc.len();
        for (k, ct) in self.contacts[c].iter().enumerate() {
            let wv = w(c, k);
            let a = ct.i as usize - lo;
            for q in 0..3 {
                acc[a][q] -= wv[q];
            }
            let jb = ct.j as usize;
            let inside = jb < hi;
            if inside {
                for q in 0..3 {
                    acc[jb - lo][q] += wv[q];
                }
            }
            if let Some(bits) = bits.as_mut() {
                bits[a >> 6] |= 1 << (a & 63);
                if inside {
                    let b = jb - lo;
                    bits[b >> 6] |= 1 << (b & 63);
                }
            }
            if let Some(n) = counts.as_mut() {
                n[a] += 1;
                if inside {
                    n[jb - lo] += 1;
                }
            }
        }
        for &(src, a, b) in &self.sources[c] {
            let src = src as usize;
            for &(_, k) in &self.foreign[src][a as usize..b as usize] {
                let k = k as usize;
                let wv = w(src, k);
                let jb = self.contacts[src][k].j as usize - lo;
                for q in 0..3 {
                    acc[jb][q] += wv[q];
                }
                if let Some(bits) = bits.as_mut() {
                    bits[jb >> 6] |= 1 << (jb & 63);
                }
                if let Some(n) = counts.as_mut() {
                    n[jb] += 1;
                }
            }
        }
    }
}
