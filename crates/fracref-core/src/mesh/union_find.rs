//! Union–find (disjoint sets) over `0..n`, with path halving. The root of a class is always its
//! smallest member, so classes and their roots do not depend on the order of the unions.

/// Disjoint sets of `0..n`; see the module documentation.
#[derive(Debug, Clone)]
pub struct UnionFind(Vec<u32>);

impl UnionFind {
    /// `n` singletons. Panics when `n` exceeds the `u32` ids.
    pub fn new(n: usize) -> Self {
        let n = u32::try_from(n).expect("union-find ids are u32");
        UnionFind((0..n).collect())
    }

    /// The root (smallest member) of `x`'s class.
    pub fn find(&mut self, mut x: u32) -> u32 {
        while self.0[x as usize] != x {
            let up = self.0[self.0[x as usize] as usize];
            self.0[x as usize] = up;
            x = up;
        }
        x
    }

    /// Merge the classes of `a` and `b`.
    pub fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        let (lo, hi) = (ra.min(rb), ra.max(rb));
        self.0[hi as usize] = lo;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roots_are_the_smallest_members_whatever_the_union_order() {
        let pairs = [(5, 3), (3, 7), (1, 8), (8, 5), (0, 2)];
        let mut forward = UnionFind::new(10);
        let mut backward = UnionFind::new(10);
        for &(a, b) in &pairs {
            forward.union(a, b);
        }
        for &(a, b) in pairs.iter().rev() {
            backward.union(b, a);
        }
        let want = [0, 1, 0, 1, 4, 1, 6, 1, 1, 9];
        for x in 0..10 {
            assert_eq!(forward.find(x), want[x as usize], "{x}");
            assert_eq!(backward.find(x), want[x as usize], "{x}");
        }
    }
}
