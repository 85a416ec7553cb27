// The wide-BVH kernels, written once and included by wide_kernels.cpp inside one namespace per
// instruction set (CT_WIDE_AVX2 = 1: AVX2 intrinsics for min/max/movemask, the rest the compiler's
// vector extensions, which it lowers to the target's registers). No file-level includes: every
// header is read once by wide_kernels.cpp, before the target pragma, so that inline functions of
// shared headers are never compiled for a wider instruction set than the baseline.
//
// Exactness: the box test evaluates box.h's expressions lane by lane (same operands, same order,
// max/min with box.h's NaN rule), the triangle test geometry/triangle.h's watertight expressions
// lane by lane; lanes where an edge function is exactly 0 are handed to the scalar test itself (its
// double-precision fallback), so every lane's t, u, v equal the scalar test's bit for bit. The
// project compiles with -ffp-contract=off and the target strings enable no FMA.

typedef float F4 __attribute__((vector_size(16)));
typedef int32_t I4 __attribute__((vector_size(16)));
typedef float F8 __attribute__((vector_size(32)));
typedef int32_t I8 __attribute__((vector_size(32)));

#define CT_WIDE_INLINE inline __attribute__((always_inline))

CT_WIDE_INLINE F4 splat4(float x) { return F4{x, x, x, x}; }
CT_WIDE_INLINE F8 splat8(float x) { return F8{x, x, x, x, x, x, x, x}; }
CT_WIDE_INLINE F4 load4(const float* p) { return *reinterpret_cast<const F4*>(p); }
CT_WIDE_INLINE F8 load8(const float* p) { return *reinterpret_cast<const F8*>(p); }

#if CT_WIDE_AVX2
/// max/min as box.h's fmaxf(a, b)/fminf(a, b) with a possibly NaN: the second operand then
CT_WIDE_INLINE F8 vmax(const F8& a, const F8& b) { return _mm256_max_ps(a, b); }
CT_WIDE_INLINE F8 vmin(const F8& a, const F8& b) { return _mm256_min_ps(a, b); }
CT_WIDE_INLINE unsigned lanes8(const I8& m) { return unsigned(_mm256_movemask_ps(reinterpret_cast<__m256>(m))); }
CT_WIDE_INLINE unsigned lanes4(const I4& m) { return unsigned(_mm_movemask_ps(reinterpret_cast<__m128>(m))); }
#else
CT_WIDE_INLINE F8 vmax(const F8& a, const F8& b) { return a > b ? a : b; }
CT_WIDE_INLINE F8 vmin(const F8& a, const F8& b) { return a < b ? a : b; }
CT_WIDE_INLINE unsigned lanes8(const I8& m) {
  unsigned r = 0;
  for (int i = 0; i < 8; ++i) r |= unsigned(m[i] != 0) << i;
  return r;
}
CT_WIDE_INLINE unsigned lanes4(const I4& m) {
  unsigned r = 0;
  for (int i = 0; i < 4; ++i) r |= unsigned(m[i] != 0) << i;
  return r;
}
#endif

/// Per-ray data of both tests, broadcast to the lanes once.
struct RayLanes {
  F8 org[3], inv[3], inv_far[3];  // box test (BoxRay)
  bool neg[3];                    // near plane is hi on this axis
  float tmin;
  TriangleIntersector<TriangleAlgo::Watertight> wt;  // the scalar test's per-ray part
  F4 o[3], sx, sy, sz;

  explicit RayLanes(const Ray& ray) : wt(ray) {
    const BoxRay br(ray);
    for (int a = 0; a < 3; ++a) {
      org[a] = splat8(br.org[a]);
      inv[a] = splat8(br.inv[a]);
      inv_far[a] = splat8(br.inv_far[a]);
      neg[a] = br.inv[a] < 0.f;
      o[a] = splat4(wt.o[a]);
    }
    tmin = ray.tmin;
    sx = splat4(wt.sx);
    sy = splat4(wt.sy);
    sz = splat4(wt.sz);
  }
};

/// Slab test of the eight child boxes (box.h's intersect_box per lane); the hit slots' bits, and
/// their entry distances in `t_enter`.
CT_WIDE_INLINE unsigned hit_children(const WideNode& n, const RayLanes& r, float tmax, F8* t_enter) {
  F8 t0 = splat8(r.tmin), t1 = splat8(tmax);
  for (int a = 0; a < 3; ++a) {
    const F8 tn = (load8(r.neg[a] ? n.hi[a] : n.lo[a]) - r.org[a]) * r.inv[a];
    const F8 tf = (load8(r.neg[a] ? n.lo[a] : n.hi[a]) - r.org[a]) * r.inv_far[a];
    t0 = vmax(tn, t0);
    t1 = vmin(tf, t1);
  }
  *t_enter = t0;
  return lanes8(t0 <= t1);
}

/// The watertight test of geometry/triangle.h on four triangles: bits of the lanes hit within
/// [tmin, tmax], and in `*exact` the bits of valid lanes with an edge function exactly 0, which the
/// caller decides with the scalar test (they are never in the returned bits).
CT_WIDE_INLINE unsigned hit_block(const TriBlock& b, const RayLanes& r, float tmax, F4* t_out, F4* u_out, F4* v_out,
                                  unsigned* exact, unsigned* valid_out) {
  const int kx = r.wt.kx, ky = r.wt.ky, kz = r.wt.kz;
  const F4 az = load4(b.v[0][kz]) - r.o[kz], bz = load4(b.v[1][kz]) - r.o[kz], cz = load4(b.v[2][kz]) - r.o[kz];
  const F4 ax = (load4(b.v[0][kx]) - r.o[kx]) - r.sx * az, ay = (load4(b.v[0][ky]) - r.o[ky]) - r.sy * az;
  const F4 bx = (load4(b.v[1][kx]) - r.o[kx]) - r.sx * bz, by = (load4(b.v[1][ky]) - r.o[ky]) - r.sy * bz;
  const F4 cx = (load4(b.v[2][kx]) - r.o[kx]) - r.sx * cz, cy = (load4(b.v[2][ky]) - r.o[ky]) - r.sy * cz;
  const F4 e0 = cx * by - cy * bx, e1 = ax * cy - ay * cx, e2 = bx * ay - by * ax;
  const F4 zero = splat4(0.f);
  const I4 ids = *reinterpret_cast<const I4*>(b.id);
  const unsigned valid = lanes4(ids != I4{-1, -1, -1, -1});
  *valid_out = valid;
  const I4 on_edge = (e0 == zero) | (e1 == zero) | (e2 == zero);
  const I4 outside = ((e0 < zero) | (e1 < zero) | (e2 < zero)) & ((e0 > zero) | (e1 > zero) | (e2 > zero));
  if (!(lanes4(~outside | on_edge) & valid)) {  // every triangle missed by its edge signs alone (most
    *exact = 0;                                 // blocks): no determinant, distance or division
    return 0;
  }
  const F4 det = e0 + e1 + e2;
  const F4 tz = e0 * (r.sz * az) + e1 * (r.sz * bz) + e2 * (r.sz * cz);
  const F4 inv = splat4(1.f) / det;
  const F4 t = tz * inv;
  const I4 ok = ~on_edge & ~outside & (det != zero) & (t >= splat4(r.tmin)) & (t <= splat4(tmax));
  *t_out = t;
  *u_out = e1 * inv;
  *v_out = e2 * inv;
  *exact = lanes4(on_edge) & valid;
  return lanes4(ok) & valid;
}

/// Tests blocks [first, first + count), shrinking `hit` (hit_is_closer); true when something was hit.
template <bool AnyHit, bool Stats>
CT_WIDE_INLINE bool test_blocks(const TriBlock* first, uint32_t count, const RayLanes& r, const Ray& ray, Hit& hit,
                                TraversalStats& st) {
  bool found = false;
  for (const TriBlock* bp = first; bp != first + count; ++bp) {
    const TriBlock& b = *bp;
    F4 t, u, w;
    unsigned exact, valid;
    unsigned m = hit_block(b, r, hit.t, &t, &u, &w, &exact, &valid);
    if (Stats) st.prims += uint32_t(__builtin_popcount(valid));
    for (; m; m &= m - 1) {
      const int lane = __builtin_ctz(m);
      if (hit_is_closer(t[lane], b.id[lane], hit)) {
        hit = Hit{t[lane], b.id[lane], u[lane], w[lane]};
        if (AnyHit) return true;
        found = true;
      }
    }
    for (; exact; exact &= exact - 1) {
      const int lane = __builtin_ctz(exact);
      const Vec3f p0(b.v[0][0][lane], b.v[0][1][lane], b.v[0][2][lane]);
      const Vec3f p1(b.v[1][0][lane], b.v[1][1][lane], b.v[1][2][lane]);
      const Vec3f p2(b.v[2][0][lane], b.v[2][1][lane], b.v[2][2][lane]);
      float ts, us, vs;
      if (r.wt.intersect(p0, p1, p2, ray.tmin, hit.t, &ts, &us, &vs) && hit_is_closer(ts, b.id[lane], hit)) {
        hit = Hit{ts, b.id[lane], us, vs};
        if (AnyHit) return true;
        found = true;
      }
    }
  }
  return found;
}

/// Tests the leaf of reference `ref` (kWideLeafBit set; accel/bvh_wide_cpu.h's wide_leaf_ref):
/// its blocks, or its primitives one by one when it has no blocks (spheres among them).
template <bool AnyHit, bool Stats>
CT_WIDE_INLINE bool test_leaf(const WideBvhView& v, uint32_t ref, const RayLanes& r, const Ray& ray, Hit& hit,
                              TraversalStats& st) {
  const uint32_t blocks = (ref >> kWideBlockCountShift) & kWideMaxRefBlocks, index = ref & kWideLeafIndexMask;
  if (blocks) return test_blocks<AnyHit, Stats>(v.blocks + index, blocks, r, ray, hit, st);
  const WideLeaf& l = v.leaves[index];
  if (l.block_count) return test_blocks<AnyHit, Stats>(v.blocks + l.block_begin, l.block_count, r, ray, hit, st);
  bool found = false;
  for (uint32_t i = l.prim_begin; i < l.prim_begin + l.prim_count; ++i) {
    const PackedPrim& p = v.prims[i];
    if (Stats) ++st.prims;
    float t, u, w;
    if (intersect_prim(p, r.wt, ray, ray.tmin, hit.t, &t, &u, &w) && hit_is_closer(t, p.id, hit)) {
      hit = Hit{t, p.id, u, w};
      if (AnyHit) return true;
      found = true;
    }
  }
  return found;
}

/// Asks for the memory of child `ref` (its node, or its blocks) ahead of its visit: the hit
/// children of a node are fetched side by side instead of one miss after another.
CT_WIDE_INLINE void prefetch_child(const WideBvhView& v, uint32_t ref) {
  const char* p;
  size_t bytes;
  if (!(ref & kWideLeafBit)) {
    p = reinterpret_cast<const char*>(v.nodes + ref);
    bytes = sizeof(WideNode);
  } else {
    const uint32_t blocks = (ref >> kWideBlockCountShift) & kWideMaxRefBlocks;
    if (!blocks) return;
    p = reinterpret_cast<const char*>(v.blocks + (ref & kWideLeafIndexMask));
    bytes = blocks * sizeof(TriBlock);
  }
  for (size_t i = 0; i < bytes; i += 64) __builtin_prefetch(p + i);
  __builtin_prefetch(p + bytes - 1);
}

/// Single-ray traversal of the subtree `start` (v.root: the whole tree): all eight child boxes at once. Closest hit: the hit children visited
/// nearest first (the others pushed far to near with their entry distances; a popped entry beyond
/// the current hit, with kWideCullMargin, is skipped). Any hit: the hit children in slot order,
/// unsorted, and not tested again when popped (the interval does not shrink before the ray ends),
/// as Embree's occlusion traversal. Leaves are tested as they are reached.
template <bool AnyHit, bool Stats>
CT_WIDE_INLINE void traverse(const WideBvhView& v, const RayLanes& r, const Ray& ray, Hit& hit, TraversalStats& st,
                             uint32_t start) {
  struct Entry {
    uint32_t ref;
    float t;
  };
  Entry stack[kWideMaxDepth * (kWideWidth - 1) + 1];
  uint32_t sp = 0;
  uint32_t ref = start;
  if (ref == kWideNone) return;
  for (;;) {
    if (!(ref & kWideLeafBit)) {
      const WideNode& n = v.nodes[ref];
      if (Stats) ++st.nodes;
      F8 tv;
      unsigned m = hit_children(n, r, hit.t * kWideCullMargin, &tv);
      if (m) {
        if ((m & (m - 1)) == 0) {
          ref = n.child[__builtin_ctz(m)];
          continue;
        }
        for (unsigned q = m; q; q &= q - 1) prefetch_child(v, n.child[__builtin_ctz(q)]);
        if (AnyHit) {
          for (; m & (m - 1); m &= m - 1) stack[sp++] = Entry{n.child[__builtin_ctz(m)], 0.f};
          ref = n.child[__builtin_ctz(m)];
          continue;
        }
        float d[kWideWidth];
        uint32_t c[kWideWidth];
        int k = 0;
        for (; m; m &= m - 1) {  // insertion, farthest first
          const int s = __builtin_ctz(m);
          const float t = tv[s];
          int j = k++;
          for (; j > 0 && d[j - 1] < t; --j) {
            d[j] = d[j - 1];
            c[j] = c[j - 1];
          }
          d[j] = t;
          c[j] = n.child[s];
        }
        for (int j = 0; j < k - 1; ++j) stack[sp++] = Entry{c[j], d[j]};
        ref = c[k - 1];
        continue;
      }
    } else if (test_leaf<AnyHit, Stats>(v, ref, r, ray, hit, st) && AnyHit) {
      return;
    }
    if (AnyHit) {
      if (sp == 0) return;
      ref = stack[--sp].ref;
      continue;
    }
    for (;;) {
      if (sp == 0) return;
      const Entry e = stack[--sp];
      if (e.t <= hit.t * kWideCullMargin) {
        ref = e.ref;
        break;
      }
    }
  }
}

/// One ray as trace_ray (leaf.h) runs it: validity, re-basing, running tmax, miss convention.
template <bool AnyHit, bool Stats>
inline Hit trace_one(const WideBvhView& v, const RebaseFrame& frame, const Ray& given, TraversalStats* stats) {
  Hit hit = miss_hit();
  TraversalStats st;
  if (ray_is_valid(given)) {
    Ray ray = given;
    const float shift = rebase_ray(frame, ray);
    hit.t = ray.tmax;
    const RayLanes r(ray);
    traverse<AnyHit, Stats>(v, r, ray, hit, st, v.root);
    hit.t = hit.valid() ? unrebase_t(hit.t, shift) : INFINITY;
  }
  if (Stats) *stats = st;
  return hit;
}

constexpr int kPacket = 8;               // rays per packet (the AVX2 lanes)
constexpr unsigned kPacketMinRays = 4;   // fewer valid rays in a group of eight: traced one by one
constexpr unsigned kPacketSplitRays = 2; // a subtree entered by at most this many rays: one by one

/// Storage for eight RayLanes, constructed only for the valid rays of a group.
struct alignas(alignof(RayLanes)) PacketRays {
  unsigned char raw[kPacket][sizeof(RayLanes)];
  RayLanes& operator[](int l) { return *reinterpret_cast<RayLanes*>(raw[l]); }
};

/// Packet traversal of the rays in `active` (at least two) of eight re-based rays (Wald et al.,
/// "Interactive Rendering with Coherent Ray Tracing", EG 2001; Embree's hybrid packet kernels): a
/// node is read once for all of them and each child box is tested against the eight rays at once;
/// a child is entered with the rays that hit it. Every lane evaluates the single-ray box test's
/// expressions (the same operands in the same order, its own near planes, the same culling
/// distance hit.t × kWideCullMargin) and its leaves are tested by the single-ray leaf test: a box
/// is skipped for a ray only where the ray's own test would skip it, so each ray gets the
/// single-ray traversal's answer bit for bit (only the order of the visits differs). Closest hit:
/// children are entered nearest first by their nearest entry over the packet's rays. Any hit: slot
/// order, and a ray leaves the packet at its first hit.
template <bool AnyHit, bool Stats>
CT_WIDE_INLINE void traverse_packet(const WideBvhView& v, PacketRays& r, const Ray* ray, Hit* hit, TraversalStats* st,
                                    unsigned active) {
  F8 org[3], inv[3], inv_far[3], tmin, tfar;
  for (int l = 0; l < kPacket; ++l) {
    const bool on = active >> l & 1;
    for (int a = 0; a < 3; ++a) {
      org[a][l] = on ? r[l].org[a][0] : 0.f;
      inv[a][l] = on ? r[l].inv[a][0] : 0.f;
      inv_far[a][l] = on ? r[l].inv_far[a][0] : 0.f;
    }
    tmin[l] = on ? r[l].tmin : 0.f;
    tfar[l] = on ? hit[l].t * kWideCullMargin : 0.f;
  }
  I8 neg[3];  // per ray: the near plane is hi on this axis
  for (int a = 0; a < 3; ++a)
    for (int l = 0; l < kPacket; ++l) neg[a][l] = (active >> l & 1) && r[l].neg[a] ? -1 : 0;
  struct Entry {
    uint32_t ref;
    unsigned mask;
    float t;
  };
  Entry stack[kWideMaxDepth * (kWideWidth - 1) + 1];
  uint32_t sp = 0;
  uint32_t ref = v.root;
  unsigned mask = active;
  if (ref == kWideNone) return;
  for (;;) {
    if (unsigned(__builtin_popcount(mask)) <= kPacketSplitRays) {
      // too few rays left here for a packet to pay (Benthin et al., "Combining Single and Packet-Ray
      // Tracing for Arbitrary Ray Distributions on the Intel MIC Architecture", TVCG 2012)
      for (unsigned q = mask; q; q &= q - 1) {
        const int l = __builtin_ctz(q);
        traverse<AnyHit, Stats>(v, r[l], ray[l], hit[l], st[l], ref);
        if (AnyHit && hit[l].valid()) active &= ~(1u << l);
        if (!AnyHit) tfar[l] = hit[l].t * kWideCullMargin;
      }
      if (AnyHit && !active) return;
    } else if (!(ref & kWideLeafBit)) {
      const WideNode& n = v.nodes[ref];
      if (Stats)
        for (unsigned q = mask; q; q &= q - 1) ++st[__builtin_ctz(q)].nodes;
      uint32_t c[kWideWidth];
      unsigned cm[kWideWidth];
      float d[kWideWidth];
      int k = 0;
      for (int s = 0; s < kWideWidth && n.child[s] != kWideNone; ++s) {
        F8 t0 = tmin, t1 = tfar;
        for (int a = 0; a < 3; ++a) {
          const F8 lo = splat8(n.lo[a][s]), hi = splat8(n.hi[a][s]);
          const F8 tn = ((neg[a] ? hi : lo) - org[a]) * inv[a];
          const F8 tf = ((neg[a] ? lo : hi) - org[a]) * inv_far[a];
          t0 = vmax(tn, t0);
          t1 = vmin(tf, t1);
        }
        const unsigned m = lanes8(t0 <= t1) & mask;
        if (!m) continue;
        float near = INFINITY;
        if (!AnyHit)
          for (unsigned q = m; q; q &= q - 1) near = std::min(near, t0[__builtin_ctz(q)]);
        int j = k++;  // insertion, farthest first (any hit: slot order)
        for (; !AnyHit && j > 0 && d[j - 1] < near; --j) {
          d[j] = d[j - 1];
          c[j] = c[j - 1];
          cm[j] = cm[j - 1];
        }
        d[j] = near;
        c[j] = n.child[s];
        cm[j] = m;
      }
      if (k) {
        for (int j = 0; j < k; ++j) prefetch_child(v, c[j]);
        for (int j = 0; j < k - 1; ++j) stack[sp++] = Entry{c[j], cm[j], d[j]};
        ref = c[k - 1];
        mask = cm[k - 1];
        continue;
      }
    } else {
      for (unsigned q = mask; q; q &= q - 1) {
        const int l = __builtin_ctz(q);
        if (test_leaf<AnyHit, Stats>(v, ref, r[l], ray[l], hit[l], st[l])) {
          if (AnyHit) active &= ~(1u << l);
          else tfar[l] = hit[l].t * kWideCullMargin;
        }
      }
      if (AnyHit && !active) return;
    }
    for (;;) {  // the next entry with rays left (closest hit: and one of them not past its nearest entry)
      if (sp == 0) return;
      const Entry e = stack[--sp];
      mask = e.mask & active;
      float far = 0.f;  // closest hit: the farthest culling distance of the entry's rays
      if (!AnyHit)
        for (unsigned q = mask; q; q &= q - 1) far = std::max(far, tfar[__builtin_ctz(q)]);
      if (mask && (AnyHit || e.t <= far)) {
        ref = e.ref;
        break;
      }
    }
  }
}

/// Rays [0, kPacket) of `given`: re-based, then traced as a packet when at least kPacketMinRays
/// are valid, else one by one; answers as trace_one. Packets pay for neighbouring rays (a camera's
/// tile, a point light's shadow rays, short AO rays from nearby points: measured in
/// docs/benchmarks.md); rays that part ways continue one by one (kPacketSplitRays).
template <bool AnyHit, bool Stats>
CT_WIDE_INLINE void trace_group(const WideBvhView& v, const RebaseFrame& frame, const Ray* given, Hit* out,
                                TraversalStats* stats) {
  Ray ray[kPacket];
  float shift[kPacket];
  Hit hit[kPacket];
  TraversalStats st[kPacket];
  PacketRays lanes;
  unsigned valid = 0;
  for (int l = 0; l < kPacket; ++l) {
    hit[l] = miss_hit();
    if (!ray_is_valid(given[l])) continue;
    ray[l] = given[l];
    shift[l] = rebase_ray(frame, ray[l]);
    hit[l].t = ray[l].tmax;
    new (&lanes[l]) RayLanes(ray[l]);
    valid |= 1u << l;
  }
  if (unsigned(__builtin_popcount(valid)) >= kPacketMinRays) {
    traverse_packet<AnyHit, Stats>(v, lanes, ray, hit, st, valid);
  } else {
    for (unsigned q = valid; q; q &= q - 1) {
      const int l = __builtin_ctz(q);
      traverse<AnyHit, Stats>(v, lanes[l], ray[l], hit[l], st[l], v.root);
    }
  }
  for (int l = 0; l < kPacket; ++l) {
    out[l] = hit[l];
    if (valid >> l & 1) out[l].t = hit[l].valid() ? unrebase_t(hit[l].t, shift[l]) : INFINITY;
    if (Stats) stats[l] = st[l];
  }
}

template <bool AnyHit, bool Stats>
void trace_batch(const WideBvhView& v, const RebaseFrame& frame, const Ray* rays, size_t n, Hit* hits, uint8_t* occ,
                 TraversalStats* stats) {
  size_t i = 0;
  for (; i + kPacket <= n; i += kPacket) {
    Hit h[kPacket];
    trace_group<AnyHit, Stats>(v, frame, rays + i, h, Stats ? stats + i : nullptr);
    for (int l = 0; l < kPacket; ++l) {
      if (AnyHit) occ[i + l] = h[l].valid();
      else hits[i + l] = h[l];
    }
  }
  for (; i < n; ++i) {
    const Hit h = trace_one<AnyHit, Stats>(v, frame, rays[i], Stats ? stats + i : nullptr);
    if (AnyHit) occ[i] = h.valid();
    else hits[i] = h;
  }
}

void trace(const WideBvhView& v, const RebaseFrame& frame, bool any_hit, const Ray* rays, size_t n, Hit* hits,
           uint8_t* occ, TraversalStats* stats) {
  if (any_hit) stats ? trace_batch<true, true>(v, frame, rays, n, hits, occ, stats) : trace_batch<true, false>(v, frame, rays, n, hits, occ, stats);
  else stats ? trace_batch<false, true>(v, frame, rays, n, hits, occ, stats) : trace_batch<false, false>(v, frame, rays, n, hits, occ, stats);
}

Hit trace_ray(const WideBvhView& v, const RebaseFrame& frame, bool any_hit, const Ray& ray) {
  return any_hit ? trace_one<true, false>(v, frame, ray, nullptr) : trace_one<false, false>(v, frame, ray, nullptr);
}

#undef CT_WIDE_INLINE
