//! A bounding volume hierarchy: binary, built top-down by the surface area
//! heuristic over binned centroids, then collapsed to nodes of four
//! children; nearest hits are searched nearest child first.
//!
//! Written here rather than taken from the `bvh` crate: its traversal
//! returns the candidate shapes in a `Vec` (an allocation per ray) or in no
//! particular order, and it has no segment queries; ours tests the
//! triangles in its leaves with the same watertight test as every other
//! accelerator, so it gives brute force's answers bit for bit.
//!
//! Each triangle is in exactly one leaf, so no query needs a mailbox, and
//! `crossings` reports each crossing once without span bookkeeping. Node
//! boxes are the bounds of their triangles grown by the grids' epsilon, and
//! the slab test widens its interval by a few ulps (Ize, "Robust BVH Ray
//! Traversal", JCGT 2013), so rounding never drops a triangle the
//! watertight test would hit.

use geometry::{Aabb, PackedTriangle, Ray, Triangles, Vec3, WatertightRay};
use glam::{Vec3A, Vec4};

use crate::cells::{check_input, grid_bounds};
use crate::{with_holes, AccelError, AccelStats, Accelerator, Crossing, Hit, Holes};

/// Centroid bins per axis of the SAH split search.
const BINS: usize = 16;
/// A node of more triangles is always split.
const MAX_LEAF: usize = 8;
/// Below this many triangles a node is built on the calling thread.
const PARALLEL_MIN: usize = 4096;
/// Depth after which nodes are split at the median of their centroids
/// instead of by the SAH: every level then halves the triangles, so with
/// fewer than 2^32 triangles no path is longer than 64 levels.
const SAH_DEPTH: usize = 32;
/// Entries of the traversal stack kept on the stack; a deeper path (only
/// a pathological tree has one) spills into a vector.
const STACK: usize = 48;
/// Cost of visiting a node's children, in triangle tests (the SAH's
/// C_t / C_i). The render's instructions hardly depend on it: on the child
/// park and the garden (RT, every ray through the BVH) 0.2 to 2.0 and
/// leaves of 4 to 16 came within 2 % of each other; 1.0 was lowest.
const TRAVERSAL_COST: f32 = 1.0;
/// Relative widening of a slab interval: 2 gamma(3) of Ize's robust test.
const SLAB_WIDEN: f32 = 6.0 * f32::EPSILON / 2.0 / (1.0 - 3.0 * f32::EPSILON / 2.0);

/// A node of up to four children, their boxes side by side so that one
/// SIMD operation tests all four (128 bytes, two cache lines).
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
struct Node {
    /// Lane i of `bounds[2 k]` / `bounds[2 k + 1]`: the low / high
    /// coordinate k of child i's box (an empty lane's box is empty).
    bounds: [[f32; 4]; 6],
    /// A leaf child's first triangle in `packed`, or an interior child's
    /// node.
    child: [u32; 4],
    /// A leaf child's triangle count; 0 for an interior child.
    count: [u32; 4],
}

impl Node {
    const EMPTY: Node = Node {
        bounds: [
            [f32::INFINITY; 4],
            [f32::NEG_INFINITY; 4],
            [f32::INFINITY; 4],
            [f32::NEG_INFINITY; 4],
            [f32::INFINITY; 4],
            [f32::NEG_INFINITY; 4],
        ],
        child: [0; 4],
        count: [0; 4],
    };
}

/// A child to visit: a node (`count` 0) or a leaf's triangles.
#[derive(Clone, Copy, Debug, Default)]
struct ChildRef {
    child: u32,
    count: u32,
    /// Where the ray enters its box.
    t: f32,
}

/// The traversal stack: fixed entries, then a vector for deeper paths.
struct Stack {
    fixed: [ChildRef; STACK],
    len: usize,
    spill: Vec<ChildRef>,
}

impl Stack {
    #[inline(always)]
    fn new() -> Self {
        Stack {
            fixed: [ChildRef::default(); STACK],
            len: 0,
            spill: Vec::new(),
        }
    }

    #[inline(always)]
    fn push(&mut self, c: ChildRef) {
        if let Some(slot) = self.fixed.get_mut(self.len) {
            *slot = c;
            self.len += 1;
        } else {
            self.spill.push(c);
        }
    }

    #[inline(always)]
    fn pop(&mut self) -> Option<ChildRef> {
        if let Some(c) = self.spill.pop() {
            return Some(c);
        }
        self.len = self.len.checked_sub(1)?;
        Some(self.fixed[self.len])
    }
}

/// A BVH over triangles, with brute force's answers.
#[derive(Debug)]
pub struct Bvh {
    tris: Triangles,
    /// The root first; empty when there are no triangles.
    nodes: Vec<Node>,
    /// The triangles in leaf order, in the layout of the vectorised test.
    packed: Vec<PackedTriangle>,
    /// Per entry of `packed`, its triangle's id.
    ids: Vec<u32>,
}

impl Bvh {
    pub fn new(tris: Triangles) -> Result<Self, AccelError> {
        check_input(&tris, None)?;
        let (_, eps) = grid_bounds(&tris)?;
        let mut items: Vec<Item> = tris
            .as_slice()
            .iter()
            .enumerate()
            .map(|(id, tri)| Item {
                bounds: tri.iter().fold(Bounds::default(), |b, &v| b.grow(v.into())),
                id: id as u32,
            })
            .collect();
        let mut tree = Vec::with_capacity(2 * items.len());
        if !items.is_empty() {
            let extent = Extent::of(&items);
            build(&mut items, 0, 0, extent, &mut tree);
        }
        let nodes = collapse(&tree, eps);
        let packed = items
            .iter()
            .map(|it| PackedTriangle::new(tris.get(it.id)))
            .collect();
        let order = items.iter().map(|it| it.id).collect();
        Ok(Bvh {
            tris,
            nodes,
            packed,
            ids: order,
        })
    }

    /// Calls `leaf(first, count)` for the leaves whose boxes the ray meets
    /// in `[t_min, bound()]`, until it breaks: nearer boxes first when
    /// `ORDERED` (a nearest-hit query, which narrows `bound` as it finds
    /// hits; `bound` is read before each box test), else in no particular
    /// order. Unordered, an any-hit or crossings query spends nothing on
    /// sorting: 9 % fewer of the garden's render instructions with every
    /// shadow ray through the BVH, 5 % on the child park.
    #[inline(always)]
    fn walk<const ORDERED: bool>(
        &self,
        ray: &Ray,
        t_min: f32,
        bound: impl Fn() -> f32,
        mut leaf: impl FnMut(usize, usize) -> std::ops::ControlFlow<()>,
    ) {
        // A non-finite ray could pass the test of a node's empty lanes
        // (NaN terms are dropped); the watertight test hits nothing with
        // it anyway.
        if self.nodes.is_empty() || !(ray.origin.is_finite() && ray.dir.is_finite()) {
            return;
        }
        let b = BoxRay::new(ray);
        let mut stack = Stack::new();
        let mut next = ChildRef::default();
        loop {
            if next.count > 0 {
                if leaf(next.child as usize, next.count as usize).is_break() {
                    return;
                }
            } else {
                let node = &self.nodes[next.child as usize];
                let (mut hits, near) = b.test(node, t_min, bound());
                if hits != 0 {
                    // The nearest hit child is visited next, the others
                    // pushed farthest first.
                    let at = |lane: usize| ChildRef {
                        child: node.child[lane],
                        count: node.count[lane],
                        t: near[lane],
                    };
                    let mut nearest = at(hits.trailing_zeros() as usize);
                    hits &= hits - 1;
                    if hits == 0 {
                        next = nearest;
                        continue;
                    }
                    if !ORDERED {
                        while hits != 0 {
                            stack.push(at(hits.trailing_zeros() as usize));
                            hits &= hits - 1;
                        }
                        next = nearest;
                        continue;
                    }
                    let mut others = [ChildRef::default(); 3];
                    let mut n = 0;
                    while hits != 0 {
                        let mut c = at(hits.trailing_zeros() as usize);
                        hits &= hits - 1;
                        if c.t < nearest.t {
                            std::mem::swap(&mut c, &mut nearest);
                        }
                        others[n] = c;
                        n += 1;
                    }
                    // Farthest first, by hand: a library sort of at most
                    // three entries cost more than the box test.
                    if n == 3 && others[1].t < others[2].t {
                        others.swap(1, 2);
                    }
                    if others[0].t < others[1].t {
                        others.swap(0, 1);
                    }
                    if n == 3 && others[1].t < others[2].t {
                        others.swap(1, 2);
                    }
                    for &c in &others[..n] {
                        stack.push(c);
                    }
                    next = nearest;
                    continue;
                }
            }
            // The next pushed child that still starts within the bound.
            loop {
                let Some(c) = stack.pop() else {
                    return;
                };
                if c.t <= bound() {
                    next = c;
                    break;
                }
            }
        }
    }
}

impl Bvh {
    /// [`Accelerator::intersect`] with the hole test `holes`.
    #[inline(always)]
    fn nearest<H: Holes>(&self, ray: &Ray, t_min: f32, t_max: f32, holes: H) -> Option<Hit> {
        let w = WatertightRay::new(ray);
        let best = std::cell::Cell::new(None::<Hit>);
        // Inclusive of the best t: a tie with a smaller id must still be
        // found, as brute force (which tests in id order) finds it.
        let bound = || best.get().map_or(t_max, |b| b.t);
        self.walk::<true>(ray, t_min, bound, |first, count| {
            let mut b = best.get();
            for i in first..first + count {
                // The full range, as in the grids: the test rejects a
                // farther t only after its edge functions anyway.
                let hit = w.intersect_packed(&self.packed[i], t_min, t_max);
                if let Some(h) = hit.filter(|h| holes.keeps(self.ids[i], h)) {
                    Hit::keep_nearest(&mut b, h, self.ids[i]);
                }
            }
            best.set(b);
            std::ops::ControlFlow::Continue(())
        });
        best.get()
    }

    /// [`Accelerator::occluded`] with the hole test `holes`.
    #[inline(always)]
    fn any_hit<H: Holes>(&self, ray: &Ray, t_min: f32, t_max: f32, holes: H) -> bool {
        let w = WatertightRay::new(ray);
        let mut found = false;
        self.walk::<false>(
            ray,
            t_min,
            || t_max,
            |first, count| {
                found = (first..first + count)
                    .any(|i| holes.blocks(&w, &self.packed[i], self.ids[i], t_min, t_max));
                if found {
                    std::ops::ControlFlow::Break(())
                } else {
                    std::ops::ControlFlow::Continue(())
                }
            },
        );
        found
    }
}

impl Accelerator for Bvh {
    fn triangles(&self) -> &Triangles {
        &self.tris
    }

    fn intersect(&self, ray: &Ray, t_min: f32, t_max: f32) -> Option<Hit> {
        with_holes!(self.tris.cutouts(), |holes| self
            .nearest(ray, t_min, t_max, holes))
    }

    fn occluded(&self, ray: &Ray, t_min: f32, t_max: f32) -> bool {
        with_holes!(self.tris.cutouts(), |holes| self
            .any_hit(ray, t_min, t_max, holes))
    }

    fn crossings(&self, ray: &Ray, t_min: f32, t_max: f32, visit: &mut dyn FnMut(u32, Crossing)) {
        let w = WatertightRay::new(ray);
        self.walk::<false>(
            ray,
            t_min,
            || t_max,
            |first, count| {
                for i in first..first + count {
                    if let Some(c) = w.crossing_packed(&self.packed[i], t_min, t_max) {
                        visit(self.ids[i], c);
                    }
                }
                std::ops::ControlFlow::Continue(())
            },
        );
    }

    fn stats(&self) -> AccelStats {
        AccelStats {
            kind: "bvh",
            triangles: self.tris.len(),
            nodes: self.nodes.len(),
            references: self.ids.len(),
            memory_bytes: self.nodes.capacity() * std::mem::size_of::<Node>()
                + self.packed.capacity() * std::mem::size_of::<PackedTriangle>()
                + self.ids.capacity() * std::mem::size_of::<u32>()
                + self.tris.len() * std::mem::size_of::<[Vec3; 3]>(),
            ..AccelStats::default()
        }
    }
}

/// The ray as the slab test needs it, splatted over the four lanes, and
/// which bound of each axis it meets first.
struct BoxRay {
    origin: [Vec4; 3],
    inv_dir: [Vec4; 3],
    /// Per axis, the rows of `Node::bounds` of the near and the far plane.
    rows: [(usize, usize); 3],
}

impl BoxRay {
    fn new(ray: &Ray) -> Self {
        let d = ray.dir;
        BoxRay {
            origin: [0, 1, 2].map(|k| Vec4::splat(ray.origin[k])),
            // A zero component gives an infinite inverse: the slab then
            // spans every t or none. Where the product is NaN (an origin
            // exactly on a box's plane, or a non-finite ray), the lane
            // operations below drop that axis's term, which can only
            // widen the interval: a wasted test, never a missed triangle.
            inv_dir: [0, 1, 2].map(|k| Vec4::splat(1.0 / d[k])),
            rows: [0, 1, 2].map(|k| {
                if d[k].is_sign_negative() {
                    (2 * k + 1, 2 * k)
                } else {
                    (2 * k, 2 * k + 1)
                }
            }),
        }
    }

    /// The children of `node` whose boxes the ray meets within
    /// `[t_min, t_max]` (a bit per lane), and where it enters each.
    #[inline(always)]
    fn test(&self, node: &Node, t_min: f32, t_max: f32) -> (u32, [f32; 4]) {
        let plane = |row: usize, k: usize| {
            (Vec4::from_array(node.bounds[row]) - self.origin[k]) * self.inv_dir[k]
        };
        let [(nx, fx), (ny, fy), (nz, fz)] = self.rows;
        // The last operand of each chain is never NaN, so a NaN term is
        // dropped, not propagated (see `max_or_second`).
        let near = max_or_second(plane(nx, 0), plane(ny, 1));
        let near = max_or_second(max_or_second(near, plane(nz, 2)), Vec4::splat(t_min));
        let far = min_or_second(min_or_second(plane(fx, 0), plane(fy, 1)), plane(fz, 2));
        // Widened away from zero on either side; an empty lane's -inf
        // stays -inf (far + |far| w would make it NaN, then t_max).
        let far = max_or_second(far * (1.0 + SLAB_WIDEN), far * (1.0 - SLAB_WIDEN));
        let far = min_or_second(far, Vec4::splat(t_max));
        (near.cmple(far).bitmask(), near.to_array())
    }
}

/// Lanewise `a` where `a > b`, else `b`: so `b` whenever either is NaN, on
/// every target; the slab test relies on a NaN term being dropped. With
/// SSE that is exactly `maxps`, which glam's `max` is. Elsewhere glam's
/// `max` may return the NaN (`vmaxq_f32` on ARM), so the comparison is
/// spelt out; written that way with SSE too, LLVM does not fold it back
/// into `maxps` and the garden's render took 23 % more instructions.
#[inline(always)]
fn max_or_second(a: Vec4, b: Vec4) -> Vec4 {
    if cfg!(target_feature = "sse2") {
        a.max(b)
    } else {
        spelt_max(a, b)
    }
}

/// Lanewise `a` where `a < b`, else `b` (see [`max_or_second`]).
#[inline(always)]
fn min_or_second(a: Vec4, b: Vec4) -> Vec4 {
    if cfg!(target_feature = "sse2") {
        a.min(b)
    } else {
        spelt_min(a, b)
    }
}

#[inline(always)]
fn spelt_max(a: Vec4, b: Vec4) -> Vec4 {
    Vec4::select(a.cmpgt(b), a, b)
}

#[inline(always)]
fn spelt_min(a: Vec4, b: Vec4) -> Vec4 {
    Vec4::select(a.cmplt(b), a, b)
}

/// A box in SIMD registers, for the build (empty: `lo > hi`).
#[derive(Clone, Copy, Debug)]
struct Bounds {
    lo: Vec3A,
    hi: Vec3A,
}

impl Default for Bounds {
    fn default() -> Self {
        Bounds {
            lo: Vec3A::INFINITY,
            hi: Vec3A::NEG_INFINITY,
        }
    }
}

impl Bounds {
    #[inline]
    fn union(self, o: Bounds) -> Bounds {
        Bounds {
            lo: self.lo.min(o.lo),
            hi: self.hi.max(o.hi),
        }
    }

    #[inline]
    fn grow(self, p: Vec3A) -> Bounds {
        Bounds {
            lo: self.lo.min(p),
            hi: self.hi.max(p),
        }
    }

    fn half_area(&self) -> f32 {
        if self.lo.cmpgt(self.hi).any() {
            return 0.0;
        }
        let e = self.hi - self.lo;
        e.x * e.y + e.y * e.z + e.z * e.x
    }

    fn aabb(&self) -> Aabb {
        Aabb::new(self.lo.into(), self.hi.into())
    }
}

/// A triangle as the build moves it around: its bounds and id.
#[derive(Clone, Copy, Debug)]
struct Item {
    bounds: Bounds,
    id: u32,
}

impl Item {
    #[inline]
    fn centroid(&self) -> Vec3A {
        0.5 * (self.bounds.lo + self.bounds.hi)
    }
}

/// The bounds of some items and of their centroids.
#[derive(Clone, Copy, Debug, Default)]
struct Extent {
    bounds: Bounds,
    centroids: Bounds,
}

impl Extent {
    fn of(items: &[Item]) -> Extent {
        items.iter().fold(Extent::default(), |e, it| e.with(it))
    }

    #[inline]
    fn with(self, it: &Item) -> Extent {
        Extent {
            bounds: self.bounds.union(it.bounds),
            centroids: self.centroids.grow(it.centroid()),
        }
    }
}

/// A node of the binary tree, depth first: an inner node's first child
/// follows it, and `first` is its second child; a leaf's `first` is its
/// first triangle in the final order.
#[derive(Clone, Copy, Debug)]
struct Binary {
    bounds: Bounds,
    first: u32,
    /// A leaf's triangle count; 0 for an inner node.
    count: u32,
}

/// Builds the binary tree of `items` (which start at `offset` in the final
/// order, and reorders them into leaf order) onto the end of `out`; node
/// indices are relative to the start of `out`.
fn build(items: &mut [Item], offset: usize, depth: usize, extent: Extent, out: &mut Vec<Binary>) {
    let at = out.len();
    let n = items.len();
    out.push(Binary {
        bounds: extent.bounds,
        first: offset as u32,
        count: n as u32,
    });
    let left = match choose_split(items, extent, depth) {
        Split::Leaf => return,
        Split::Plane {
            axis,
            bin,
            scale,
            top,
        } => {
            let lo = extent.centroids.lo[axis];
            match partition(items, |it| {
                bin_of(it.centroid()[axis], lo, scale, top) <= bin
            }) {
                // The bins counted both sides non-empty; should rounding
                // ever disagree, a median split keeps every node non-empty.
                0 => n / 2,
                k if k == n => n / 2,
                k => k,
            }
        }
        Split::Median => n / 2,
    };
    let (el, er) = (Extent::of(&items[..left]), Extent::of(&items[left..]));
    let (a, b) = items.split_at_mut(left);
    if n >= PARALLEL_MIN {
        let (mut l, mut r) = rayon::join(
            || subtree(a, offset, depth + 1, el),
            || subtree(b, offset + left, depth + 1, er),
        );
        let second = at + 1 + l.len();
        for (v, base) in [(&mut l, at + 1), (&mut r, second)] {
            for node in v.iter_mut().filter(|n| n.count == 0) {
                node.first += base as u32;
            }
        }
        out[at].first = second as u32;
        out.append(&mut l);
        out.append(&mut r);
    } else {
        build(a, offset, depth + 1, el, out);
        out[at].first = out.len() as u32;
        build(b, offset + left, depth + 1, er, out);
    }
    out[at].count = 0;
}

/// [`build`] into a vector of its own.
fn subtree(items: &mut [Item], offset: usize, depth: usize, extent: Extent) -> Vec<Binary> {
    let mut out = Vec::with_capacity(items.len());
    build(items, offset, depth, extent, &mut out);
    out
}

enum Split {
    Leaf,
    /// Centroids in bins `..= bin` of `axis` go left.
    Plane {
        axis: usize,
        bin: usize,
        scale: f32,
        /// The last bin, as f32.
        top: f32,
    },
    /// The first half of the items goes left, as they stand.
    Median,
}

/// The SAH's choice for a node; reorders the items for a median split.
fn choose_split(items: &mut [Item], extent: Extent, depth: usize) -> Split {
    let n = items.len();
    if n <= 1 {
        return Split::Leaf;
    }
    if depth >= SAH_DEPTH {
        return median(items, &extent.centroids);
    }
    let c = &extent.centroids;
    // A small node gets fewer bins: the sweeps cost per bin, and a node
    // of n triangles fills at most n of them.
    let bins = n.clamp(4, BINS);
    let scale = Vec3A::splat(bins as f32) / (c.hi - c.lo);
    // An axis of one bin, or of an extent so small that its inverse
    // overflows, gets scale 0 and is not searched.
    let usable = (c.hi - c.lo).cmpgt(Vec3A::ZERO) & scale.is_finite_mask();
    if !usable.any() {
        // Every centroid in one point: nothing separates them.
        return if n > MAX_LEAF {
            Split::Median
        } else {
            Split::Leaf
        };
    }
    let scale = Vec3A::select(usable, scale, Vec3A::ZERO);
    // One pass bins every axis.
    let mut count = [[0u32; BINS]; 3];
    let mut boxes = [[Bounds::default(); BINS]; 3];
    let top = Vec3A::splat((bins - 1) as f32);
    for it in items.iter() {
        // In [0, BINS - 1]: the maximum lands in the last bin.
        let at = ((it.centroid() - c.lo) * scale).min(top).to_array();
        for k in 0..3 {
            let bin = at[k] as usize;
            count[k][bin] += 1;
            boxes[k][bin] = boxes[k][bin].union(it.bounds);
        }
    }
    let mut best: Option<(f32, usize, usize)> = None;
    for k in (0..3).filter(|&k| usable.test(k)) {
        let (count, boxes) = (&count[k], &boxes[k]);
        // Sweep from the right: the area and count of bins i.. .
        let mut right = [(0.0f32, 0u32); BINS];
        let (mut acc, mut m) = (Bounds::default(), 0);
        for i in (1..bins).rev() {
            acc = acc.union(boxes[i]);
            m += count[i];
            right[i] = (acc.half_area(), m);
        }
        let (mut acc, mut m) = (Bounds::default(), 0);
        for i in 0..bins - 1 {
            acc = acc.union(boxes[i]);
            m += count[i];
            let (area_r, m_r) = right[i + 1];
            if m == 0 || m_r == 0 {
                continue;
            }
            let cost = acc.half_area() * m as f32 + area_r * m_r as f32;
            if best.is_none_or(|b| cost < b.0) {
                best = Some((cost, k, i));
            }
        }
    }
    let Some((cost, axis, bin)) = best else {
        return median(items, c);
    };
    let split_cost = TRAVERSAL_COST + cost / extent.bounds.half_area();
    if n <= MAX_LEAF && split_cost >= n as f32 {
        return Split::Leaf;
    }
    Split::Plane {
        axis,
        bin,
        scale: scale[axis],
        top: (bins - 1) as f32,
    }
}

/// Reorders `items` so that its first half has the smaller centroids on
/// the widest axis of `centroids`.
fn median(items: &mut [Item], centroids: &Bounds) -> Split {
    let e = centroids.hi - centroids.lo;
    let axis = if e.x >= e.y && e.x >= e.z {
        0
    } else if e.y >= e.z {
        1
    } else {
        2
    };
    let mid = items.len() / 2;
    items.select_nth_unstable_by(mid, |a, b| {
        a.centroid()[axis].total_cmp(&b.centroid()[axis])
    });
    Split::Median
}

#[inline]
fn bin_of(c: f32, lo: f32, scale: f32, top: f32) -> usize {
    // As the binning computes it: the same bin for the same centroid.
    ((c - lo) * scale).min(top) as usize
}

/// Moves the items for which `left` holds to the front; returns how many.
fn partition(items: &mut [Item], left: impl Fn(&Item) -> bool) -> usize {
    let mut i = 0;
    for j in 0..items.len() {
        if left(&items[j]) {
            items.swap(i, j);
            i += 1;
        }
    }
    i
}

/// Lays out the 4-wide tree of the binary tree `tree` (root at 0).
fn collapse(tree: &[Binary], eps: f32) -> Vec<Node> {
    let mut nodes = Vec::with_capacity(tree.len() / 2 + 1);
    match tree.first() {
        None => {}
        // The root node always exists: a lone leaf is its one child.
        Some(root) if root.count > 0 => {
            collapse_children(tree, &[0], eps, &mut nodes);
        }
        Some(_) => {
            collapse_inner(tree, 0, eps, &mut nodes);
        }
    }
    nodes
}

/// The children of inner node `i` of `tree`.
fn children(tree: &[Binary], i: usize) -> [usize; 2] {
    [i + 1, tree[i].first as usize]
}

/// Lays out inner node `i` and, depth first, the nodes below it; returns
/// its index.
fn collapse_inner(tree: &[Binary], i: usize, eps: f32, nodes: &mut Vec<Node>) -> u32 {
    // Up to four children: the inner child of the largest box is replaced
    // by its own two while there is room.
    let mut kids = [0usize; 4];
    kids[..2].copy_from_slice(&children(tree, i));
    let mut len = 2;
    while len < 4 {
        let widest = kids[..len]
            .iter()
            .enumerate()
            .filter(|(_, &k)| tree[k].count == 0)
            .max_by(|a, b| {
                tree[*a.1]
                    .bounds
                    .half_area()
                    .total_cmp(&tree[*b.1].bounds.half_area())
            });
        let Some((at, &k)) = widest else {
            break;
        };
        [kids[at], kids[len]] = children(tree, k);
        len += 1;
    }
    collapse_children(tree, &kids[..len], eps, nodes)
}

/// Lays out one node with the children `kids` of `tree` (at most four),
/// then theirs; returns its index.
fn collapse_children(tree: &[Binary], kids: &[usize], eps: f32, nodes: &mut Vec<Node>) -> u32 {
    let at = nodes.len();
    nodes.push(Node::EMPTY);
    let mut node = Node::EMPTY;
    for (lane, &k) in kids.iter().enumerate() {
        let kid = &tree[k];
        let b = kid.bounds.aabb().padded(eps);
        for axis in 0..3 {
            node.bounds[2 * axis][lane] = b.min[axis];
            node.bounds[2 * axis + 1][lane] = b.max[axis];
        }
        (node.child[lane], node.count[lane]) = if kid.count > 0 {
            (kid.first, kid.count)
        } else {
            (collapse_inner(tree, k, eps, nodes), 0)
        };
    }
    nodes[at] = node;
    at as u32
}

#[cfg(test)]
mod tests {
    use geometry::{Ray, Triangles, Vec3};

    use super::*;
    use crate::testutil::{assert_agrees, closed_box, direction, point, rng, soup};
    use crate::BruteForce;

    /// Every child's box holds its children's or its triangles', and each
    /// triangle is in exactly one leaf.
    fn assert_well_formed(b: &Bvh) {
        let mut seen = vec![false; b.tris.len()];
        let mut stack = vec![(0usize, 0usize)];
        while let Some((i, depth)) = stack.pop() {
            assert!(depth < 64, "depth {depth}");
            let n = &b.nodes[i];
            for lane in 0..4 {
                let lo = Vec3::new(n.bounds[0][lane], n.bounds[2][lane], n.bounds[4][lane]);
                let hi = Vec3::new(n.bounds[1][lane], n.bounds[3][lane], n.bounds[5][lane]);
                let outer = Aabb::new(lo, hi);
                if outer.is_empty() {
                    continue;
                }
                let inside = |inner: Aabb| {
                    assert!(
                        outer.contains(inner.min) && outer.contains(inner.max),
                        "{inner:?} not in {outer:?}"
                    );
                };
                let (child, count) = (n.child[lane], n.count[lane]);
                if count > 0 {
                    for k in child..child + count {
                        let id = b.ids[k as usize] as usize;
                        assert!(!seen[id], "triangle {id} in two leaves");
                        seen[id] = true;
                        inside(Aabb::from_points(b.tris.get(id as u32).iter().copied()));
                    }
                    continue;
                }
                let m = &b.nodes[child as usize];
                for l in 0..4 {
                    let lo = Vec3::new(m.bounds[0][l], m.bounds[2][l], m.bounds[4][l]);
                    let hi = Vec3::new(m.bounds[1][l], m.bounds[3][l], m.bounds[5][l]);
                    if !Aabb::new(lo, hi).is_empty() {
                        inside(Aabb::new(lo, hi));
                    }
                }
                stack.push((child as usize, depth + 1));
            }
        }
        assert!(seen.iter().all(|&s| s), "a triangle in no leaf");
    }

    #[test]
    fn a_soup_gives_brute_forces_answers() {
        let tris = soup(7, 3000, 0.05);
        let brute = BruteForce::new(tris.clone());
        let bvh = Bvh::new(tris).expect("builds");
        assert_well_formed(&bvh);
        let mut r = rng(8);
        for _ in 0..3000 {
            let o = point(&mut r, -0.5, 1.5);
            let ray = Ray::new(o, direction(&mut r));
            assert_agrees(&bvh, &brute, &ray, 0.0, f32::INFINITY);
            let seg = Ray::segment(o, point(&mut r, -0.5, 1.5));
            assert_agrees(&bvh, &brute, &seg, 0.0, 1.0);
        }
    }

    #[test]
    fn identical_triangles_split_by_the_median_and_keep_the_smallest_id() {
        // One triangle 40 times: no plane separates the centroids, and
        // every hit ties; brute force reports the smallest id.
        let tri = [Vec3::ZERO, Vec3::X, Vec3::Y];
        let tris = Triangles::new(vec![tri; 40]);
        let bvh = Bvh::new(tris.clone()).expect("builds");
        assert_well_formed(&bvh);
        assert!(bvh.nodes.len() > 1, "40 triangles in one leaf");
        let ray = Ray::new(Vec3::new(0.25, 0.25, 1.0), -Vec3::Z);
        let hit = bvh.intersect(&ray, 0.0, f32::INFINITY).expect("a hit");
        assert_eq!(hit.prim, 0);
        assert_eq!(bvh.count_crossings(&ray, 0.0, f32::INFINITY), 40);
    }

    #[test]
    fn geometric_spacing_stays_shallow_and_agrees_with_brute_force() {
        // Triangles at x = 1.2^-i: every SAH split peels off the few
        // farthest, so the median splits below `SAH_DEPTH` must bound the
        // depth (checked by `assert_well_formed`).
        let tris: Vec<[Vec3; 3]> = (0..400)
            .map(|i| {
                let x = 1.2f32.powi(-i);
                let o = Vec3::new(x, 0.0, 0.0);
                [o, o + 0.1 * x * Vec3::Y, o + 0.1 * x * Vec3::Z]
            })
            .collect();
        let tris = Triangles::new(tris);
        let brute = BruteForce::new(tris.clone());
        let bvh = Bvh::new(tris).expect("builds");
        assert_well_formed(&bvh);
        let mut r = rng(9);
        for _ in 0..2000 {
            let o = point(&mut r, -0.1, 1.1) * Vec3::new(1.0, 0.1, 0.1);
            let ray = Ray::new(o, direction(&mut r));
            assert_agrees(&bvh, &brute, &ray, 0.0, f32::INFINITY);
        }
    }

    #[test]
    fn axis_parallel_rays_on_box_planes_agree_with_brute_force() {
        let mut tris = closed_box(Vec3::ZERO, Vec3::ONE);
        tris.extend(closed_box(Vec3::splat(2.0), Vec3::splat(3.0)));
        let tris = Triangles::new(tris);
        let brute = BruteForce::new(tris.clone());
        let bvh = Bvh::new(tris).expect("builds");
        for &c in &[0.0, 0.5, 1.0, 2.0, 2.5, 3.0] {
            for d in [Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z] {
                let o = Vec3::splat(c) - 5.0 * d;
                assert_agrees(&bvh, &brute, &Ray::new(o, d), 0.0, f32::INFINITY);
                let o = Vec3::splat(c) + 0.5 * d;
                assert_agrees(&bvh, &brute, &Ray::new(o, d), 0.0, f32::INFINITY);
            }
        }
    }

    /// The slab test's max and min take the second operand when either is
    /// NaN, whichever way they are computed on this target: the spelt-out
    /// form (other targets) and the one used here agree bit for bit.
    #[test]
    fn slab_max_and_min_take_the_second_operand_on_nan() {
        let vals = [
            f32::NAN,
            -1.0,
            0.0,
            -0.0,
            2.5,
            f32::INFINITY,
            f32::NEG_INFINITY,
        ];
        for &x in &vals {
            for &y in &vals {
                let (a, b) = (Vec4::splat(x), Vec4::splat(y));
                for (got, spelt) in [
                    (max_or_second(a, b), spelt_max(a, b)),
                    (min_or_second(a, b), spelt_min(a, b)),
                ] {
                    if x.is_nan() || y.is_nan() {
                        assert_eq!(got.x.to_bits(), y.to_bits(), "{x} {y}");
                    }
                    assert_eq!(got.x.to_bits(), spelt.x.to_bits(), "{x} {y}");
                }
            }
        }
    }

    #[test]
    fn no_triangles_never_hit() {
        let bvh = Bvh::new(Triangles::default()).expect("builds");
        let ray = Ray::new(Vec3::ZERO, Vec3::X);
        assert!(bvh.intersect(&ray, 0.0, f32::INFINITY).is_none());
        assert!(!bvh.occluded(&ray, 0.0, f32::INFINITY));
        assert_eq!(bvh.count_crossings(&ray, 0.0, f32::INFINITY), 0);
    }
}
