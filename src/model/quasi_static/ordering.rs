//! A nested-dissection elimination order of the block graph (one node per free particle,
//! an edge per coupled pair) for the LDL^T of the large-block method (module `sparse`):
//! recursive coordinate bisection (George and Liu, "Computer Solution of Large Sparse
//! Positive Definite Systems", 1981, ch. 8, on geometric nested dissection): a part is cut
//! at the median of its particles' coordinate along its longest extent, the particles of
//! the smaller side that couple to the other side form the vertex separator, the two
//! halves are ordered first (recursively) and the separator last. On a three-dimensional
//! lattice the separators are then planar cuts through the block, where faer's minimum
//! degree order grows its fill greedily, and a breadth-first level structure cuts along
//! diagonal planes (measured in `sparse::ORDERING`).

/// Parts of at most this many blocks are not cut further (their fill is small against that
/// of the separators above them).
pub const LEAF_BLOCKS: usize = 16;

/// The elimination order of the blocks: `order[k]` is the block eliminated k-th. Block `v`
/// sits at `positions[v]` (m) and couples to the blocks `neighbours(v)` (a self loop is
/// ignored; the coupling must be symmetric).
pub fn nested_dissection<'a>(
    positions: &[[f64; 3]],
    neighbours: impl Fn(usize) -> &'a [usize],
) -> Vec<usize> {
    let n = positions.len();
    let mut nd = Dissection {
        positions,
        neighbours,
        side: vec![0; n],
        stamp: 0,
        order: Vec::with_capacity(n),
    };
    nd.dissect((0..n).collect());
    nd.order
}

struct Dissection<'p, F> {
    positions: &'p [[f64; 3]],
    neighbours: F,
    /// side[v] == stamp: v is in the first half of the part being cut, stamp + 1: in the
    /// second, 0: in its separator.
    side: Vec<u32>,
    stamp: u32,
    order: Vec<usize>,
}

impl<'a, F: Fn(usize) -> &'a [usize]> Dissection<'_, F> {
    fn dissect(&mut self, mut nodes: Vec<usize>) {
        if nodes.len() <= LEAF_BLOCKS {
            self.order.extend(nodes);
            return;
        }
        // The longest extent of the part's bounding box.
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for &v in &nodes {
            for d in 0..3 {
                lo[d] = lo[d].min(self.positions[v][d]);
                hi[d] = hi[d].max(self.positions[v][d]);
            }
        }
        let axis = (0..3)
            .max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b])))
            .unwrap_or(0);
        let mid = nodes.len() / 2;
        let pos = self.positions;
        // Ties (a lattice plane at the median) broken by the other coordinates, so that the
        // cut through that plane is a straight line, not a scatter.
        let key = |v: usize| {
            let p = pos[v];
            [p[axis], p[(axis + 1) % 3], p[(axis + 2) % 3]]
        };
        nodes.select_nth_unstable_by(mid, |&a, &b| {
            let (ka, kb) = (key(a), key(b));
            ka[0]
                .total_cmp(&kb[0])
                .then(ka[1].total_cmp(&kb[1]))
                .then(ka[2].total_cmp(&kb[2]))
        });
        self.stamp += 2;
        let (first, second) = (self.stamp, self.stamp + 1);
        for (k, &v) in nodes.iter().enumerate() {
            self.side[v] = if k < mid { first } else { second };
        }
        // Vertex separators from the cut edges: each half's nodes coupled across.
        let crosses =
            |s: &Self, v: usize, other: u32| (s.neighbours)(v).iter().any(|&w| s.side[w] == other);
        let (a, b) = nodes.split_at(mid);
        let sep_a: Vec<usize> = a
            .iter()
            .copied()
            .filter(|&v| crosses(self, v, second))
            .collect();
        let sep_b: Vec<usize> = b
            .iter()
            .copied()
            .filter(|&v| crosses(self, v, first))
            .collect();
        let sep = if sep_a.len() <= sep_b.len() {
            sep_a
        } else {
            sep_b
        };
        // Stamps start at 2: 0 marks the separator.
        for &v in &sep {
            self.side[v] = 0;
        }
        let (mut part_a, mut part_b) = (Vec::new(), Vec::new());
        for &v in &nodes {
            if self.side[v] == first {
                part_a.push(v);
            } else if self.side[v] == second {
                part_b.push(v);
            }
        }
        self.dissect(part_a);
        self.dissect(part_b);
        self.order.extend(sep);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The adjacency of a k x k x k grid graph (6 neighbours).
    fn grid(k: usize) -> Vec<Vec<usize>> {
        let id = |x: usize, y: usize, z: usize| x + k * (y + k * z);
        let mut adj = vec![Vec::new(); k * k * k];
        for z in 0..k {
            for y in 0..k {
                for x in 0..k {
                    let v = id(x, y, z);
                    if x + 1 < k {
                        adj[v].push(id(x + 1, y, z));
                        adj[id(x + 1, y, z)].push(v);
                    }
                    if y + 1 < k {
                        adj[v].push(id(x, y + 1, z));
                        adj[id(x, y + 1, z)].push(v);
                    }
                    if z + 1 < k {
                        adj[v].push(id(x, y, z + 1));
                        adj[id(x, y, z + 1)].push(v);
                    }
                }
            }
        }
        adj
    }

    /// Stored values of faer's Cholesky factor of the grid's pattern under `order`.
    fn fill(adj: &[Vec<usize>], order: &[usize]) -> usize {
        use sparse_faer::{LdltOrdering, LdltSymbolic, Pattern};
        let n = adj.len();
        // Lower triangle with the diagonal, rows sorted.
        let (mut col_ptr, mut row_idx) = (vec![0], Vec::new());
        for (c, nb) in adj.iter().enumerate() {
            let mut rows: Vec<usize> = nb.iter().copied().filter(|&r| r > c).collect();
            rows.push(c);
            rows.sort_unstable();
            row_idx.extend(rows);
            col_ptr.push(row_idx.len());
        }
        let mut inv = vec![0; order.len()];
        for (i, &v) in order.iter().enumerate() {
            inv[v] = i;
        }
        // An empty order: faer's AMD.
        let ordering = if order.is_empty() {
            LdltOrdering::Amd
        } else {
            LdltOrdering::Custom {
                forward: order,
                inverse: &inv,
            }
        };
        LdltSymbolic::try_new(Pattern::new(n, &col_ptr, &row_idx), ordering)
            .unwrap()
            .len_val()
    }

    /// On a 14^3 grid at its integer coordinates (x fastest, z slowest): every node is
    /// ordered exactly once; the first cut is across z (the three extents are equal and
    /// `max_by` takes the last) at the median, between the planes z = 6 and z = 7 (7 planes
    /// of 196 nodes on each side), the two one-sided separators are those planes, of equal
    /// size, and the first is taken, so the last 196 nodes eliminated are the plane z = 6,
    /// nodes 1176 to 1371; and the Cholesky factor under the order has less fill than the natural order's
    /// band, n k^2 = 537,824 (closed form: rows of k^2 values; faer's counts printed, with
    /// AMD's, which on this small scalar grid has less fill than either: on the 6x6 blocks
    /// of the diamond block it is the other way round, `sparse::ORDERING`). Catches lost or
    /// repeated nodes, a separator not eliminated last or taken from the wrong side, and a
    /// dissection that does not cut.
    #[test]
    fn orders_every_node_once_separator_last() {
        let k = 14;
        let adj = grid(k);
        let positions: Vec<[f64; 3]> = (0..adj.len())
            .map(|v| [(v % k) as f64, ((v / k) % k) as f64, (v / (k * k)) as f64])
            .collect();
        let order = nested_dissection(&positions, |v| &adj[v]);
        let mut sorted = order.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..adj.len()).collect::<Vec<_>>());
        let plane: Vec<usize> = (6 * k * k..7 * k * k).collect();
        let mut last = order[order.len() - k * k..].to_vec();
        last.sort_unstable();
        assert_eq!(last, plane);
        let natural: Vec<usize> = (0..adj.len()).collect();
        let (nd, band) = (fill(&adj, &order), fill(&adj, &natural));
        println!(
            "fill: nested dissection {nd}, natural order {band}, AMD {}",
            fill(&adj, &[])
        );
        assert!(nd < k * k * k * k * k, "{nd}");
    }
}
