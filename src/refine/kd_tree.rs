//! Exact nearest-neighbour search among points of any dimension: a k-d tree with incremental box distances
//! (Arya & Mount 1993), used on spectral embeddings (rows of a Laplace-Beltrami eigenbasis, 20-200
//! coordinates). The embedded vertices of a mesh lie on a 2-manifold, which keeps the search close to
//! logarithmic although the ambient dimension is high.
//!
//! Points are rows of a row-major `n x dim` slice; distances are Euclidean. Ties are broken towards the
//! smaller index, so answers do not depend on the tree's layout.

use super::squared_distance::squared_distance;

/// Points per leaf.
const LEAF_SIZE: usize = 12;

/// Points of a cell looked at to choose its split coordinate.
const SPREAD_SAMPLE: usize = 64;

#[derive(Debug, Clone, Copy)]
enum Node {
    /// `order[start..end]` are the points of the leaf.
    Leaf { start: u32, end: u32 },
    /// Points with `p[axis] < value` in the left child (`index + 1`), the others in `right`.
    Split { axis: u32, value: f64, right: u32 },
}

/// A k-d tree over the rows of a row-major `n x dim` point array (borrowed, not copied).
#[derive(Debug, Clone)]
pub struct KdTree<'a> {
    points: &'a [f64],
    dim: usize,
    nodes: Vec<Node>,
    order: Vec<u32>,
}

impl<'a> KdTree<'a> {
    /// Builds the tree over `points` (`n x dim`, row-major; `points.len()` a multiple of `dim`). Splits
    /// every cell at the median of its widest coordinate (widest over a sample of the cell's points).
    /// `O(n log n + dim n / 64 log n)`.
    ///
    /// # Panics
    /// If `dim == 0`, `points.len()` is not a multiple of `dim`, or there are more than `u32::MAX` points.
    pub fn new(points: &'a [f64], dim: usize) -> Self {
        assert!(dim > 0 && points.len() % dim == 0, "points must be n x dim");
        let n = points.len() / dim;
        assert!(n <= u32::MAX as usize, "too many points");
        let mut tree = Self { points, dim, nodes: Vec::with_capacity(2 * n / LEAF_SIZE + 2), order: (0..n as u32).collect() };
        if n > 0 {
            tree.build(0, n);
        }
        tree
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.order.len()
    }

    /// True when there are no points.
    pub fn is_empty(&self) -> bool {
        self.order.is_empty()
    }

    fn point(&self, i: u32) -> &[f64] {
        let i = i as usize;
        &self.points[i * self.dim..(i + 1) * self.dim]
    }

    fn build(&mut self, start: usize, end: usize) -> u32 {
        let id = self.nodes.len() as u32;
        if end - start <= LEAF_SIZE {
            self.nodes.push(Node::Leaf { start: start as u32, end: end as u32 });
            return id;
        }
        let (dim, points) = (self.dim, self.points);
        // the widest coordinate of an evenly strided sample (at most SPREAD_SAMPLE points) of the cell: the
        // choice only shapes the tree, the search stays exact
        let stride = ((end - start) / SPREAD_SAMPLE).max(1);
        let (mut axis, mut width) = widest_axis(points, dim, self.order[start..end].iter().step_by(stride));
        if !(width > 0.0) && stride > 1 {
            // the sample was flat: look at every point
            (axis, width) = widest_axis(points, dim, self.order[start..end].iter());
        }
        if !(width > 0.0) {
            // all points equal (or non-finite): one leaf however large
            self.nodes.push(Node::Leaf { start: start as u32, end: end as u32 });
            return id;
        }
        let mid = start + (end - start) / 2;
        let key = |i: &u32| points[*i as usize * dim + axis];
        self.order[start..end].select_nth_unstable_by(mid - start, |a, b| key(a).total_cmp(&key(b)));
        let value = key(&self.order[mid]);
        // points equal to the median on `axis` may sit on both sides of `mid`: move them right so that
        // the left child is exactly `p[axis] < value`
        let mut split = start;
        for j in start..end {
            if key(&self.order[j]) < value {
                self.order.swap(split, j);
                split += 1;
            }
        }
        if split == start {
            // the median is the minimum: put the points equal to it left instead (`<=`), which
            // cannot be all of them since the cell has a positive width on `axis`
            for j in start..end {
                if key(&self.order[j]) <= value {
                    self.order.swap(split, j);
                    split += 1;
                }
            }
            let value = self.order[start..split].iter().map(key).fold(f64::NEG_INFINITY, f64::max);
            let next = self.order[split..end].iter().map(key).fold(f64::INFINITY, f64::min);
            return self.push_split(id, axis, 0.5 * (value + next), start, split, end);
        }
        self.push_split(id, axis, value, start, split, end)
    }

    fn push_split(&mut self, id: u32, axis: usize, value: f64, start: usize, split: usize, end: usize) -> u32 {
        self.nodes.push(Node::Split { axis: axis as u32, value, right: 0 });
        let left = self.build(start, split);
        debug_assert_eq!(left, id + 1);
        let right = self.build(split, end);
        if let Node::Split { right: r, .. } = &mut self.nodes[id as usize] {
            *r = right;
        }
        id
    }

    /// The index of the point nearest to `query` (`dim` entries) and its squared distance; `None` when the
    /// tree is empty. `hint`: a point likely to be near (e.g. the previous answer), searched first so that
    /// more of the tree is pruned; it does not change the answer.
    ///
    /// # Panics
    /// If `query.len() != dim` or `hint` is out of range.
    pub fn nearest(&self, query: &[f64], hint: Option<usize>) -> Option<(usize, f64)> {
        assert_eq!(query.len(), self.dim, "query dimension");
        if self.order.is_empty() {
            return None;
        }
        let mut best = (u32::MAX, f64::INFINITY);
        if let Some(h) = hint {
            best = (h as u32, squared_distance(query, self.point(h as u32), 0.0, f64::INFINITY));
        }
        let mut offsets = vec![0.0; self.dim];
        self.search(0, query, 0.0, &mut offsets, &mut best);
        Some((best.0 as usize, best.1))
    }

    fn search(&self, node: u32, q: &[f64], box_distance: f64, offsets: &mut [f64], best: &mut (u32, f64)) {
        match self.nodes[node as usize] {
            Node::Leaf { start, end } => {
                for &i in &self.order[start as usize..end as usize] {
                    let d = squared_distance(q, self.point(i), 0.0, best.1);
                    if d < best.1 || (d == best.1 && i < best.0) {
                        *best = (i, d);
                    }
                }
            }
            Node::Split { axis, value, right } => {
                let axis = axis as usize;
                let diff = q[axis] - value;
                let (near, far) = if diff < 0.0 { (node + 1, right) } else { (right, node + 1) };
                self.search(near, q, box_distance, offsets, best);
                let old = offsets[axis];
                let far_distance = box_distance - old * old + diff * diff;
                if far_distance <= best.1 {
                    offsets[axis] = diff;
                    self.search(far, q, far_distance, offsets, best);
                    offsets[axis] = old;
                }
            }
        }
    }
}

/// The coordinate along which the points `indices` (rows of the row-major `n x dim` array) spread most,
/// and that spread (max - min; not positive when they all agree or are not finite).
fn widest_axis<'i>(points: &[f64], dim: usize, indices: impl Iterator<Item = &'i u32>) -> (usize, f64) {
    let mut lo = vec![f64::INFINITY; dim];
    let mut hi = vec![f64::NEG_INFINITY; dim];
    for &i in indices {
        let p = &points[i as usize * dim..(i as usize + 1) * dim];
        for d in 0..dim {
            lo[d] = lo[d].min(p[d]);
            hi[d] = hi[d].max(p[d]);
        }
    }
    let axis = (0..dim).max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b]))).unwrap_or(0);
    (axis, hi[axis] - lo[axis])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Seeded xorshift in [-1, 1).
    fn random(state: &mut u64) -> f64 {
        *state ^= *state << 13;
        *state ^= *state >> 7;
        *state ^= *state << 17;
        (*state >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }

    fn brute_force(points: &[f64], dim: usize, q: &[f64]) -> (usize, f64) {
        let mut best = (usize::MAX, f64::INFINITY);
        for (i, p) in points.chunks(dim).enumerate() {
            let d: f64 = p.iter().zip(q).map(|(a, b)| (a - b) * (a - b)).sum();
            if d < best.1 {
                best = (i, d);
            }
        }
        best
    }

    #[test]
    fn nearest_equals_brute_force_in_many_dimensions() {
        let mut s = 0x9e3779b97f4a7c15u64;
        for &(n, dim) in &[(1usize, 3usize), (7, 1), (500, 2), (2000, 40), (600, 100)] {
            let points: Vec<f64> = (0..n * dim).map(|_| random(&mut s)).collect();
            let tree = KdTree::new(&points, dim);
            assert_eq!(tree.len(), n);
            for t in 0..50 {
                let q: Vec<f64> = (0..dim).map(|_| 1.2 * random(&mut s)).collect();
                let hint = if t % 2 == 0 { Some(t % n) } else { None };
                let (i, d) = tree.nearest(&q, hint).unwrap();
                let (bi, bd) = brute_force(&points, dim, &q);
                assert_eq!(i, bi, "n {n} dim {dim}");
                assert!((d - bd).abs() <= 1e-12 * (1.0 + bd));
            }
        }
    }

    #[test]
    fn a_flat_sample_falls_back_to_every_point() {
        // the root cell's strided sample (every 31st point of 2000) is all zeros; the others are not
        let mut s = 77u64;
        let dim = 5;
        let points: Vec<f64> =
            (0..2000 * dim).map(|i| if (i / dim) % 31 == 0 { 0.0 } else { random(&mut s) }).collect();
        let tree = KdTree::new(&points, dim);
        for _ in 0..100 {
            let q: Vec<f64> = (0..dim).map(|_| random(&mut s)).collect();
            assert_eq!(tree.nearest(&q, None).unwrap().0, brute_force(&points, dim, &q).0);
        }
    }

    #[test]
    fn duplicate_points_and_ties_go_to_the_smaller_index() {
        // 40 copies of two points: every query must get the first copy of the nearer one
        let mut points = Vec::new();
        for _ in 0..40 {
            points.extend_from_slice(&[1.0, 0.0]);
            points.extend_from_slice(&[0.0, 1.0]);
        }
        let tree = KdTree::new(&points, 2);
        assert_eq!(tree.nearest(&[0.9, 0.1], None).unwrap().0, 0);
        assert_eq!(tree.nearest(&[0.1, 0.9], Some(77)).unwrap().0, 1);
        // equidistant from both: index 0 wins
        assert_eq!(tree.nearest(&[0.5, 0.5], Some(3)).unwrap().0, 0);
        assert!(KdTree::new(&[], 4).nearest(&[0.0; 4], None).is_none());
    }
}
