//! A calendar queue (Brown 1988): events in buckets of a fixed width of
//! time, the near future in a ring of buckets and the far future in a
//! binary heap that feeds the ring as time comes to it. Pushing is O(1)
//! and popping scans one small bucket, where a binary heap of a few events
//! a particle (millions at N = 400000) pays a cache miss a level. The order
//! is the items' own total order (`Ord`, greatest first, as
//! [`std::collections::BinaryHeap`]), so the queue pops exactly the
//! sequence a heap would.

use std::collections::BinaryHeap;

/// What the queue needs of an item: its time (finite, never before the
/// last popped item's bucket) and a total order, greatest first.
pub(super) trait Timed: Ord + Copy {
    fn time(&self) -> f64;
}

pub(super) struct Calendar<T: Timed> {
    width: f64,
    /// Ring of `mask + 1` buckets; bucket k of time holds items with
    /// floor(t / width) = k, for k in [cur, cur + mask].
    ring: Vec<Vec<T>>,
    mask: u64,
    cur: u64,
    in_ring: usize,
    far: BinaryHeap<FarItem<T>>,
}

/// An item of the far heap, ordered by its bucket first (earliest on top).
#[derive(Clone, Copy, PartialEq, Eq)]
struct FarItem<T: Timed>(u64, T);

impl<T: Timed> PartialOrd for FarItem<T> {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}

impl<T: Timed> Ord for FarItem<T> {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        o.0.cmp(&self.0).then_with(|| self.1.cmp(&o.1))
    }
}

impl<T: Timed> Calendar<T> {
    /// Buckets of `width` time units, a ring of 2^`log2_buckets` of them.
    pub(super) fn new(width: f64, log2_buckets: u32) -> Self {
        let n = 1usize << log2_buckets;
        Self {
            width,
            ring: (0..n).map(|_| Vec::new()).collect(),
            mask: n as u64 - 1,
            cur: 0,
            in_ring: 0,
            far: BinaryHeap::new(),
        }
    }

    #[inline]
    fn bucket(&self, t: f64) -> u64 {
        let k = (t / self.width).floor();
        if k > 0.0 { k as u64 } else { 0 }
    }

    pub(super) fn len(&self) -> usize {
        self.in_ring + self.far.len()
    }

    pub(super) fn push(&mut self, item: T) {
        let k = self.bucket(item.time()).max(self.cur);
        if k - self.cur <= self.mask {
            self.ring[(k & self.mask) as usize].push(item);
            self.in_ring += 1;
        } else {
            self.far.push(FarItem(k, item));
        }
    }

    /// Moves the far items whose bucket the ring now covers into it.
    fn feed(&mut self) {
        while let Some(&FarItem(k, item)) = self.far.peek() {
            if k - self.cur.min(k) > self.mask {
                break;
            }
            self.far.pop();
            self.ring[(k.max(self.cur) & self.mask) as usize].push(item);
            self.in_ring += 1;
        }
    }

    /// Removes and returns the greatest item if its time is at most
    /// `until`; the queue is left as it was otherwise.
    pub(super) fn pop_until(&mut self, until: f64) -> Option<T> {
        let last = self.bucket(until);
        loop {
            if self.in_ring == 0 {
                let &FarItem(k, _) = self.far.peek()?;
                if k > last {
                    return None;
                }
                self.cur = k;
                self.feed();
            }
            let b = &mut self.ring[(self.cur & self.mask) as usize];
            if let Some((at, best)) = b.iter().enumerate().max_by(|a, b| a.1.cmp(b.1)) {
                let best = *best;
                if best.time() > until {
                    return None;
                }
                b.swap_remove(at);
                self.in_ring -= 1;
                return Some(best);
            }
            if self.cur >= last {
                return None;
            }
            self.cur += 1;
            self.feed();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
    struct It(std::cmp::Reverse<u64>, u32);

    impl Timed for It {
        fn time(&self) -> f64 {
            (self.0).0 as f64 * 1e-3
        }
    }

    #[test]
    fn pops_what_a_binary_heap_pops_pushes_interleaved() {
        // Random times near and far (past the ring), ties included, items
        // pushed while popping, never before the last popped time.
        let mut x: u64 = 7;
        let mut rnd = || {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            x >> 33
        };
        let mut cal = Calendar::new(0.01, 6);
        let mut heap = BinaryHeap::new();
        let mut now = 0u64;
        let mut id = 0;
        for round in 0..20000 {
            for _ in 0..(rnd() % 3) {
                let dt = if rnd() % 10 == 0 {
                    rnd() % 5_000_000
                } else {
                    rnd() % 300
                };
                let it = It(std::cmp::Reverse(now + dt), id);
                id += 1;
                cal.push(it);
                heap.push(it);
            }
            let until = (now + rnd() % 200) as f64 * 1e-3;
            let a = cal.pop_until(until);
            let b = match heap.peek() {
                Some(h) if h.time() <= until => heap.pop(),
                _ => None,
            };
            assert_eq!(a, b, "round {round}");
            if let Some(it) = a {
                now = (it.0).0;
            }
            assert_eq!(cal.len(), heap.len());
        }
        while let Some(b) = heap.pop() {
            assert_eq!(cal.pop_until(f64::INFINITY), Some(b));
        }
        assert_eq!(cal.pop_until(f64::INFINITY), None);
    }
}
