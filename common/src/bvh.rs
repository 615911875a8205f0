//! The bounding volume hierarchy over every primitive of a scene: a binned
//! SAH build (parallel with rayon), flattened into compact 32-byte nodes in
//! depth-first order, and its front-to-back traversal.
//!
//! Node bounds are f32, rounded outward from the f64 primitive bounds, so a
//! box never clips the primitive it holds; rays and hits stay f64.

use crate::ray::Ray;
use glam::DVec3;

/// One primitive: which object, and which of its primitives (a mesh's triangle).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PrimitiveRef {
    pub object: u32,
    pub index: u32,
}

/// A flattened node. Interior: `count == 0`, the first child follows the
/// node, the second is at `offset`, `axis` is the split axis. Leaf: the
/// primitives `offset .. offset + count` of the ordered primitive list.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
struct Node {
    lo: [f32; 3],
    hi: [f32; 3],
    offset: u32,
    count: u16,
    axis: u16,
}

/// Bytes per node (the memory figure the benchmark reports).
pub const NODE_BYTES: usize = std::mem::size_of::<Node>();

#[derive(Debug, Clone, PartialEq, Default)]
pub struct Bvh {
    nodes: Vec<Node>,
    primitives: Vec<PrimitiveRef>,
}

#[derive(Debug, Clone, Copy)]
struct BuildPrim {
    lo: [f32; 3],
    hi: [f32; 3],
    prim: PrimitiveRef,
}

impl BuildPrim {
    fn centroid(&self, axis: usize) -> f32 {
        0.5 * (self.lo[axis] + self.hi[axis])
    }
}

const BINS: usize = 16;
/// Below this depth the SAH chooses splits; from it on, splits are at the
/// median, so no tree is deeper than this plus log2 of the primitive count
/// (the traversal stack's size).
const SAH_DEPTH: usize = 56;
const MAX_DEPTH: usize = SAH_DEPTH + 32;
const MAX_LEAF: usize = 4;
/// Primitives with coincident centroids are split by count above this many.
const FORCE_SPLIT: usize = 64;
/// Subtrees this large are built on their own rayon task.
const PARALLEL_MIN: usize = 8 * 1024;
/// Traversal cost relative to one primitive test, for the SAH.
const TRAVERSAL_COST: f32 = 0.5;

/// The largest f32 ≤ x (x finite; an f32 overflow becomes infinite, still a bound).
fn round_down(x: f64) -> f32 {
    let f = x as f32;
    if (f as f64) > x { step_toward_negative(f) } else { f }
}
/// The smallest f32 ≥ x.
fn round_up(x: f64) -> f32 {
    -round_down(-x)
}
/// The next f32 below a finite `f` (f32::next_down is newer than this crate's MSRV).
fn step_toward_negative(f: f32) -> f32 {
    if f == 0.0 {
        -f32::from_bits(1)
    } else if f > 0.0 {
        f32::from_bits(f.to_bits() - 1)
    } else {
        f32::from_bits(f.to_bits() + 1)
    }
}

#[derive(Debug, Clone, Copy)]
struct Bounds {
    lo: [f32; 3],
    hi: [f32; 3],
}

impl Bounds {
    const EMPTY: Bounds = Bounds { lo: [f32::INFINITY; 3], hi: [f32::NEG_INFINITY; 3] };
    fn grow(&mut self, lo: [f32; 3], hi: [f32; 3]) {
        for a in 0..3 {
            self.lo[a] = self.lo[a].min(lo[a]);
            self.hi[a] = self.hi[a].max(hi[a]);
        }
    }
    fn half_area(&self) -> f32 {
        let d = [self.hi[0] - self.lo[0], self.hi[1] - self.lo[1], self.hi[2] - self.lo[2]];
        if d[0] < 0.0 { 0.0 } else { d[0] * d[1] + d[1] * d[2] + d[2] * d[0] }
    }
}

impl Bvh {
    /// Builds over `primitives`, each with its f64 bounds.
    pub fn build(primitives: Vec<(PrimitiveRef, (DVec3, DVec3))>) -> Bvh {
        let mut build: Vec<BuildPrim> = primitives
            .into_iter()
            .map(|(prim, (lo, hi))| BuildPrim {
                lo: lo.to_array().map(round_down),
                hi: hi.to_array().map(round_up),
                prim,
            })
            .collect();
        if build.is_empty() {
            return Bvh::default();
        }
        let nodes = build_subtree(&mut build, 0, 0);
        Bvh { nodes, primitives: build.into_iter().map(|b| b.prim).collect() }
    }

    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Bytes held by the nodes and the primitive list.
    pub fn memory_bytes(&self) -> usize {
        self.nodes.len() * NODE_BYTES + self.primitives.len() * std::mem::size_of::<PrimitiveRef>()
    }

    /// Visits the leaves the ray may reach within (0, t_max_m), nearest
    /// first; `test` answers a primitive's hit distance below the current
    /// bound. With `any`, stops at the first hit. Returns the nearest hit.
    #[inline(always)] // in `Aggregate`'s copies of the traversal (crate::isa::Isa::run_apart)
    pub fn traverse(
        &self,
        ray: &Ray,
        t_max_m: f64,
        any: bool,
        mut test: impl FnMut(PrimitiveRef, f64) -> Option<f64>,
    ) -> Option<(PrimitiveRef, f64)> {
        if self.nodes.is_empty() {
            return None;
        }
        let inv = DVec3::ONE / ray.dir;
        let negative = [inv.x < 0.0, inv.y < 0.0, inv.z < 0.0];
        let mut best: Option<(PrimitiveRef, f64)> = None;
        let mut t_max = t_max_m;
        let mut stack = [0u32; MAX_DEPTH + 8];
        let mut top = 0usize;
        let mut current = 0u32;
        loop {
            let node = &self.nodes[current as usize];
            if hits_box(node, ray.origin, inv, t_max) {
                if node.count > 0 {
                    let first = node.offset as usize;
                    for &prim in &self.primitives[first..first + node.count as usize] {
                        if let Some(t) = test(prim, t_max) {
                            t_max = t;
                            best = Some((prim, t));
                            if any {
                                return best;
                            }
                        }
                    }
                } else {
                    // Near child first: the first child holds the lower half on `axis`.
                    let (near, far) = if negative[node.axis as usize] {
                        (node.offset, current + 1)
                    } else {
                        (current + 1, node.offset)
                    };
                    stack[top] = far;
                    top += 1;
                    current = near;
                    continue;
                }
            }
            if top == 0 {
                return best;
            }
            top -= 1;
            current = stack[top];
        }
    }
}

/// Slab test against the node's box within (0, t_max). A primitive's own
/// hit distance carries an error of a few ulps of the coordinates'
/// magnitudes (not of the distance), so a box nearer than `t_max` by less
/// than that could still hold a hit below `t_max`: each slab is widened by
/// `BOX_SLACK` × those magnitudes, in distance, so no such box is culled.
#[inline(always)]
fn hits_box(node: &Node, origin: DVec3, inv: DVec3, t_max: f64) -> bool {
    let mut t0 = 0.0f64;
    let mut t1 = t_max;
    for a in 0..3 {
        let (lo, hi) = (node.lo[a] as f64, node.hi[a] as f64);
        let near_plane = (lo - origin[a]) * inv[a];
        let far_plane = (hi - origin[a]) * inv[a];
        let (near, far) = if near_plane <= far_plane { (near_plane, far_plane) } else { (far_plane, near_plane) };
        let slack = if inv[a].is_finite() {
            BOX_SLACK * (lo.abs().max(hi.abs()) + origin[a].abs()) * inv[a].abs()
        } else {
            0.0 // a ray parallel to the slab: inside it or not, exactly
        };
        // NaN (0 · ∞ on a slab boundary) leaves the interval as it is.
        let near = near - slack;
        let far = far + slack;
        t0 = if near > t0 { near } else { t0 };
        t1 = if far < t1 { far } else { t1 };
        if t0 > t1 {
            return false;
        }
    }
    true
}

/// See [`hits_box`]: 64 ulps of the coordinates' magnitude.
const BOX_SLACK: f64 = 64.0 * f64::EPSILON;

fn leaf(bounds: Bounds, offset: usize, count: usize) -> Node {
    Node { lo: bounds.lo, hi: bounds.hi, offset: offset as u32, count: count as u16, axis: 0 }
}

/// The subtree over `prims` (whose first primitive is number `offset` in
/// the final order), root first, child indices relative to the root.
fn build_subtree(prims: &mut [BuildPrim], offset: usize, depth: usize) -> Vec<Node> {
    let mut bounds = Bounds::EMPTY;
    let mut centroids = Bounds::EMPTY;
    for p in prims.iter() {
        bounds.grow(p.lo, p.hi);
        let c = [p.centroid(0), p.centroid(1), p.centroid(2)];
        centroids.grow(c, c);
    }
    let n = prims.len();
    let Some((axis, mid)) = split(prims, &bounds, &centroids, depth) else {
        return vec![leaf(bounds, offset, n)];
    };
    let (left, right) = prims.split_at_mut(mid);
    let (left_nodes, right_nodes) = if n >= PARALLEL_MIN {
        rayon::join(|| build_subtree(left, offset, depth + 1), || build_subtree(right, offset + mid, depth + 1))
    } else {
        (build_subtree(left, offset, depth + 1), build_subtree(right, offset + mid, depth + 1))
    };
    let right_root = 1 + left_nodes.len();
    let mut nodes = Vec::with_capacity(right_root + right_nodes.len());
    nodes.push(Node { lo: bounds.lo, hi: bounds.hi, offset: right_root as u32, count: 0, axis: axis as u16 });
    for mut node in left_nodes {
        if node.count == 0 {
            node.offset += 1;
        }
        nodes.push(node);
    }
    for mut node in right_nodes {
        if node.count == 0 {
            node.offset += right_root as u32;
        }
        nodes.push(node);
    }
    nodes
}

/// Chooses a split by the binned surface-area heuristic on the axis of
/// largest centroid extent and partitions `prims` by it: the split axis and
/// the size of the first half, or `None` for a leaf.
fn split(prims: &mut [BuildPrim], bounds: &Bounds, centroids: &Bounds, depth: usize) -> Option<(usize, usize)> {
    let n = prims.len();
    if n <= 1 {
        return None;
    }
    let extent = [0, 1, 2].map(|a| centroids.hi[a] - centroids.lo[a]);
    let axis = (0..3).fold(0, |best, a| if extent[a] > extent[best] { a } else { best });
    if !(extent[axis] > 0.0) {
        // Every centroid coincides: no plane separates them.
        return if n <= FORCE_SPLIT { None } else { Some((axis, n / 2)) };
    }
    if depth >= SAH_DEPTH {
        if n <= MAX_LEAF {
            return None;
        }
        prims.select_nth_unstable_by(n / 2, |a, b| a.centroid(axis).total_cmp(&b.centroid(axis)));
        return Some((axis, n / 2));
    }
    let scale = BINS as f32 / extent[axis];
    let bin_of = |p: &BuildPrim| (((p.centroid(axis) - centroids.lo[axis]) * scale) as usize).min(BINS - 1);
    let mut bin_bounds = [Bounds::EMPTY; BINS];
    let mut bin_counts = [0usize; BINS];
    for p in prims.iter() {
        let b = bin_of(p);
        bin_counts[b] += 1;
        bin_bounds[b].grow(p.lo, p.hi);
    }
    // Sweep from the right for the right-hand areas, then from the left.
    let mut right_area = [0f32; BINS];
    let mut acc = Bounds::EMPTY;
    let mut count = 0;
    let mut right_count = [0usize; BINS];
    for b in (1..BINS).rev() {
        acc.grow(bin_bounds[b].lo, bin_bounds[b].hi);
        count += bin_counts[b];
        right_area[b] = acc.half_area();
        right_count[b] = count;
    }
    let mut acc = Bounds::EMPTY;
    let mut count = 0;
    let mut best = (f32::INFINITY, 0);
    for b in 0..BINS - 1 {
        acc.grow(bin_bounds[b].lo, bin_bounds[b].hi);
        count += bin_counts[b];
        let cost = count as f32 * acc.half_area() + right_count[b + 1] as f32 * right_area[b + 1];
        if count > 0 && right_count[b + 1] > 0 && cost < best.0 {
            best = (cost, b + 1);
        }
    }
    let area = bounds.half_area().max(f32::MIN_POSITIVE);
    let split_cost = TRAVERSAL_COST + best.0 / area;
    if n <= MAX_LEAF && n as f32 <= split_cost {
        return None;
    }
    if best.0 == f32::INFINITY {
        return Some((axis, n / 2));
    }
    let mut mid = 0;
    for i in 0..n {
        if bin_of(&prims[i]) < best.1 {
            prims.swap(i, mid);
            mid += 1;
        }
    }
    Some((axis, mid))
}
