/* Masked geometric multigrid, used as a preconditioner for conjugate gradient.
 *
 * Problem, per channel: on free pixels   deg*u - sum(inside neighbours) = -f,
 * u fixed on Dirichlet pixels (Neumann image border: deg counts only the
 * neighbours inside the image).  Corrections solve A e = r with
 * A = deg - adjacency(free), symmetric positive definite on the free pixels.
 *
 * Layout of every per-pixel field (x, r, z, p, q, level corrections): NCH
 * planes, channel slowest; a plane is H + 2 rows of pitch P floats, pixel
 * (x, y) at (y + 1) * P + PADL + x.  The padding (PADT = 1 row above and
 * below, PADL = VW columns left, at least VW right) is zero and only ever
 * written with zeros, so stencils read their four neighbours unconditionally: an
 * outside neighbour adds 0, which with deg = number of inside neighbours is
 * the Neumann border.  Corrections are 0 on Dirichlet pixels, so the same
 * stencil drops Dirichlet neighbours.
 *
 * `sd` (one float per padded pixel and level) is free / deg: the Gauss-
 * Seidel scale on free pixels, 0 on Dirichlet pixels and padding; "free" is
 * sd > 0.  Coarse levels are cell-centred (cell I covers fine 2I, 2I+1); a
 * coarse cell is Dirichlet if any child is.
 *
 * Vectorisation: each work-item of the per-pixel kernels handles VW
 * consecutive pixels of a row with floatVW arithmetic (explicit vectors, so
 * CPU drivers emit SIMD code; GPUs take VW = 4).  Lanes that fall in the
 * right padding compute 0 (sd = 0 there) and so keep the padding zero.
 *
 * Colour: red pixels have (x + y) even; x0 of every vector is even, so the
 * colour of a lane only depends on lane + y.  The V-cycle pre-smooths red then
 * black and post-smooths black then red, so it is a symmetric operator.
 *
 * Kernels of the CG loop take `ctl` and return at once when ctl[CTL_DONE] is
 * set: the host may enqueue more iterations than needed and only look at the
 * flag every few iterations.
 *
 * Build options (pvgcl/solver/contract.py, the one declaration of the
 * layout and of the kernels' argument lists): the layout constants NCH,
 * PADT, NPART, PART_MAX, TAIL_LEVELS, CG_* (the CG scalar block `cg`) and
 * CTL_* (the control block `ctl`); -DVW=4|8|16; -DRED_WG=.. (size of the
 * 1-D reduction and coarsest-level work-groups).
 */

#if !defined(NCH) || !defined(PADT) || !defined(NPART) || !defined(PART_MAX) \
    || !defined(TAIL_LEVELS) || !defined(CG_SIZE) || !defined(CTL_SIZE) || !defined(VW) \
    || !defined(RED_WG)
#error "build with the options of pvgcl.solver.contract.build_options"
#endif
#if TAIL_LEVELS != 4
#error "mg_tail takes four level slots"
#endif
#define PADL VW

#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#define VF CAT(float, VW)
#define VI CAT(int, VW)
#define HF CAT(float, VH)
#define HI CAT(int, VH)

#if VW == 4
#define VH 2
#define IOTA ((VI)(0, 1, 2, 3))
#define IOTA_H ((HI)(0, 1))
#define INTERLEAVE_INDICES 0, 2, 1, 3
#elif VW == 8
#define VH 4
#define IOTA ((VI)(0, 1, 2, 3, 4, 5, 6, 7))
#define IOTA_H ((HI)(0, 1, 2, 3))
#define INTERLEAVE_INDICES 0, 4, 1, 5, 2, 6, 3, 7
#elif VW == 16
#define VH 8
#define IOTA ((VI)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15))
#define IOTA_H ((HI)(0, 1, 2, 3, 4, 5, 6, 7))
#define INTERLEAVE_INDICES 0, 8, 1, 9, 2, 10, 3, 11, 4, 12, 5, 13, 6, 14, 7, 15
#else
#error "VW must be 4, 8 or 16"
#endif

/* Vector loads and stores at any float offset (VLOAD / VSTORE of VW floats,
 * HLOAD / HSTORE of VH; P-prefixed for private memory), lane interleaving
 * and conversion.  With -DINLINE_VECTOR_OPS (set by the host for PoCL) they
 * and the built-ins select, fmax, fmin, fabs, min, clamp are written as
 * clang vector expressions: PoCL 3.0 calls its built-in library out of line,
 * vectors passing through memory, which made these memory-bound kernels
 * instruction-bound at several times their memory time.  Otherwise the
 * standard built-ins are used. */
#ifdef INLINE_VECTOR_OPS
typedef VF __attribute__((aligned(4))) VF_ANY;
typedef HF __attribute__((aligned(4))) HF_ANY;
#define VLOAD(p, o) (*(__global const VF_ANY *)((p) + (o)))
#define VSTORE(v, p, o) (*(__global VF_ANY *)((p) + (o)) = (v))
#define HLOAD(p, o) (*(__global const HF_ANY *)((p) + (o)))
#define HSTORE(v, p, o) (*(__global HF_ANY *)((p) + (o)) = (v))
#define PVLOAD(p, o) (*(const VF_ANY *)((p) + (o)))
#define PVSTORE(v, p, o) (*(VF_ANY *)((p) + (o)) = (v))
#define INTERLEAVE(a, b) __builtin_shufflevector((a), (b), INTERLEAVE_INDICES)
#define TOF(v) __builtin_convertvector((v), VF)
#undef select
#define select(a, b, c) ((c) ? (b) : (a))
#undef fmax
#define fmax(a, b) ((a) > (b) ? (a) : (b))
#undef fmin
#define fmin(a, b) ((a) < (b) ? (a) : (b))
#undef fabs
#define fabs(a) ((a) < 0.0f ? -(a) : (a))
#undef min
#define min(a, b) ((a) < (b) ? (a) : (b))
#undef clamp
#define clamp(v, lo, hi) min(fmax((v), (lo)), (hi))
#else
#define VLOAD(p, o) CAT(vload, VW)(0, (p) + (o))
#define VSTORE(v, p, o) CAT(vstore, VW)((v), 0, (p) + (o))
#define HLOAD(p, o) CAT(vload, VH)(0, (p) + (o))
#define HSTORE(v, p, o) CAT(vstore, VH)((v), 0, (p) + (o))
#define PVLOAD VLOAD
#define PVSTORE VSTORE
#define INTERLEAVE(a, b) shuffle2((a), (b), (CAT(uint, VW))(INTERLEAVE_INDICES))
#define TOF(v) CAT(convert_float, VW)(v)
#endif

/* Pixel (x, y) of a padded plane of pitch P, and a plane's size. */
#define IDX(x, y, P) (((y) + PADT) * (P) + PADL + (x))
#define PLANE(H, P) ((P) * ((H) + 2 * PADT))

/* ------------------------------------------------------------------------ */
/* Helpers                                                                   */

inline VF vsum4(__global const float *a, int o, int P)
{
    return VLOAD(a, o - 1) + VLOAD(a, o + 1) + VLOAD(a, o - P) + VLOAD(a, o + P);
}

/* Lanes whose pixel has colour `colour` (0 red, 1 black) in row y. */
inline VI colour_lanes(int y, int colour)
{
    return ((IOTA + (VI)(y + colour)) & 1) == (VI)(0);
}

inline VF freemask(VF sd)
{
    return select((VF)(0.0f), (VF)(1.0f), sd > (VF)(0.0f));
}

/* Number of inside neighbours of the lanes x0 .. x0+VW-1 of row y. */
inline VF degree(int x0, int y, int W, int H)
{
    VI xs = (VI)(x0) + IOTA;
    /* vector comparisons give -1 for true */
    VI d = (VI)(4 - (y == 0) - (y == H - 1)) + (xs == (VI)(0)) + (xs == (VI)(W - 1));
    return TOF(d);
}

/* Horizontal sum / maximum of a vector by halving (stays in registers). */
inline float hsum2(float2 v) { return v.x + v.y; }
inline float hsum4(float4 v) { return hsum2(v.lo + v.hi); }
inline float hsum8(float8 v) { return hsum4(v.lo + v.hi); }
inline float hsum16(float16 v) { return hsum8(v.lo + v.hi); }
inline float hmax2(float2 v) { return fmax(v.x, v.y); }
inline float hmax4(float4 v) { return hmax2(fmax(v.lo, v.hi)); }
inline float hmax8(float8 v) { return hmax4(fmax(v.lo, v.hi)); }
inline float hmax16(float16 v) { return hmax8(fmax(v.lo, v.hi)); }
#define hsum CAT(hsum, VW)
#define hmax CAT(hmax, VW)

/* 1-D weight of fine index i in the cell-centred bilinear prolongation from
 * coarse index I: 3/4 from its own parent, 1/4 from the parent's neighbour on
 * its side; at the border that neighbour is the parent itself (mirror, the
 * Neumann ghost cell), so the weights of a fine index always sum to 1. */
inline float pweight(int i, int I, int Nc)
{
    int own = i >> 1;
    int nb = clamp(own + ((i & 1) ? 1 : -1), 0, Nc - 1);
    return (own == I ? 0.75f : 0.0f) + (nb == I ? 0.25f : 0.0f);
}

/* Store a work-item's NPART partial values (sums, then maxima from
 * PART_MAX) at part[k * n + item], n = the number of work-items; the tiny
 * mg_cg_* kernels reduce them.  No work-group reduction: on CPU drivers a
 * barrier splits the work-group loop and keeps every work-item's live
 * values in memory across it, which cost more than these 32 bytes a
 * work-item (a fine-level vector of VW pixels). */
inline void store_partials(float v[NPART], __global float *part)
{
    size_t n = get_global_size(0) * get_global_size(1);
    size_t item = get_global_id(1) * get_global_size(0) + get_global_id(0);
    for (int k = 0; k < NPART; ++k)
        part[k * n + item] = v[k];
}

/* First stage of the reduction of the partials of n work-items (layout of
 * store_partials): each of the m launched work-items folds the items
 * i ≡ its id (mod m) of the first nvalues values into part2 (the same
 * layout, m items), without barriers; the mg_cg_* kernels then reduce the m
 * items in one work-group.  The pads (k = NCH, PART_MAX + NCH) are skipped. */
__kernel void mg_reduce_partials(__global const float *restrict part, int n, int nvalues,
                                 __global float *restrict part2, __global const int *restrict ctl)
{
    if (ctl[CTL_DONE])
        return;
    int m = get_global_size(0), gid = get_global_id(0);
    for (int k = 0; k < nvalues; ++k) {
        if (k == NCH || k == PART_MAX + NCH)
            continue;
        __global const float *pk = part + (size_t)k * n;
        float a = 0.0f;
        if (k >= PART_MAX)
            for (int i = gid; i < n; i += m)
                a = fmax(a, pk[i]);
        else
            for (int i = gid; i < n; i += m)
                a += pk[i];
        part2[(size_t)k * m + gid] = a;
    }
}

/* Reduce the partials of n work-items (layout of store_partials) by one
 * work-group of RED_WG: v[k] = sum (or max) over items, valid in work-item
 * 0 only (the others' v is left unset; callers return unless lid == 0). */
inline void reduce_partials(__global const float *part, int n, int nvalues, __local float *scratch,
                            float v[NPART])
{
    int lid = get_local_id(0);
    /* strided so that neighbouring work-items read neighbouring values
     * (coalesced on GPUs, vectorised across work-items on CPUs) */
    for (int k = 0; k < nvalues; ++k) {
        __global const float *pk = part + (size_t)k * n;
        float a = 0.0f;
        if (k == NCH || k == PART_MAX + NCH)
            ;   /* pads */
        else if (k >= PART_MAX)
            for (int i = lid; i < n; i += RED_WG)
                a = fmax(a, pk[i]);
        else
            for (int i = lid; i < n; i += RED_WG)
                a += pk[i];
        scratch[k * RED_WG + lid] = a;
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    if (lid != 0)
        return;
    for (int k = 0; k < nvalues; ++k) {
        float a = 0.0f;
        for (int i = 0; i < RED_WG; ++i)
            a = k >= PART_MAX ? fmax(a, scratch[k * RED_WG + i]) : a + scratch[k * RED_WG + i];
        v[k] = a;
    }
}

/* Cell-centred bilinear prolongation of a coarse plane `cc` at the VW fine
 * pixels from x0 = 2 X0 in fine row y: o0, o1 index coarse rows Y0 = y/2 and
 * its neighbour Y1 on y's side (mirrored at the border), `right` marks the
 * lanes of coarse column Wc - 1 (mirrored right neighbour). */
inline VF prolongate(__global const float *cc, int X0, int o0, int o1, HI right)
{
    HF col = 0.75f * HLOAD(cc, o0) + 0.25f * HLOAD(cc, o1);
    HF colm = 0.75f * HLOAD(cc, o0 - 1) + 0.25f * HLOAD(cc, o1 - 1);
    HF colp = 0.75f * HLOAD(cc, o0 + 1) + 0.25f * HLOAD(cc, o1 + 1);
    if (X0 == 0)
        colm.s0 = col.s0;
    colp = select(colp, col, right);
    HF even = 0.75f * col + 0.25f * colm, odd = 0.75f * col + 0.25f * colp;
    return INTERLEAVE(even, odd);
}

/* Work-item position of the vector kernels; false if wholly outside. */
#define VECTOR_POSITION(W, H, P)                                   \
    int x0 = get_global_id(0) * VW, y = get_global_id(1);          \
    bool inside = x0 < (W) && y < (H);                              \
    int o = IDX(x0, y, P), PL = PLANE(H, P);

/* ------------------------------------------------------------------------ */
/* Set-up and output kernels (once per solve)                                */

/* sd = free / deg of a level from its Dirichlet flags `dm` (H x W bytes);
 * the padding of sd stays 0. */
__kernel void mg_setup_sd(__global const uchar *restrict dm, __global float *restrict sd,
                          int W, int H, int P)
{
    int x = get_global_id(0), y = get_global_id(1);
    if (x >= W || y >= H)
        return;
    int d = (x > 0) + (x < W - 1) + (y > 0) + (y < H - 1);
    sd[IDX(x, y, P)] = (dm[(size_t)y * W + x] || d == 0) ? 0.0f : 1.0f / (float)d;
}

/* Coarse Dirichlet flags: a coarse cell is Dirichlet if any of its (up to
 * 2 x 2) children is. */
__kernel void mg_coarsen(__global const uchar *restrict dm, int W, int H,
                         __global uchar *restrict dmc, int Wc, int Hc)
{
    int X = get_global_id(0), Y = get_global_id(1);
    if (X >= Wc || Y >= Hc)
        return;
    uchar any = 0;
    for (int j = 2 * Y; j <= min(2 * Y + 1, H - 1); ++j)
        for (int i = 2 * X; i <= min(2 * X + 1, W - 1); ++i)
            any |= dm[(size_t)j * W + i];
    dmc[(size_t)Y * Wc + X] = any;
}

/* The NCH channels of the VW pixels from interleaved H x W x NCH float data
 * at pixel index `base`; lanes from `nvalid` on (past the row) read 0.
 * Whole vectors of 16 with inlined vector operations (the CPU default) go
 * through two shuffles a channel; otherwise through private memory. */
#if defined(INLINE_VECTOR_OPS) && VW == 16 && NCH == 3
#define SHUFFLE_IN_REGISTERS
#define DEINTERLEAVE0_AB 0, 3, 6, 9, 12, 15, 18, 21, 24, 27, 30, -1, -1, -1, -1, -1
#define DEINTERLEAVE0_C 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 17, 20, 23, 26, 29
#define DEINTERLEAVE1_AB 1, 4, 7, 10, 13, 16, 19, 22, 25, 28, 31, -1, -1, -1, -1, -1
#define DEINTERLEAVE1_C 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 18, 21, 24, 27, 30
#define DEINTERLEAVE2_AB 2, 5, 8, 11, 14, 17, 20, 23, 26, 29, -1, -1, -1, -1, -1, -1
#define DEINTERLEAVE2_C 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 16, 19, 22, 25, 28, 31
#define INTERLEAVE0_01 0, 16, -1, 1, 17, -1, 2, 18, -1, 3, 19, -1, 4, 20, -1, 5
#define INTERLEAVE0_2 0, 1, 16, 3, 4, 17, 6, 7, 18, 9, 10, 19, 12, 13, 20, 15
#define INTERLEAVE1_01 21, -1, 6, 22, -1, 7, 23, -1, 8, 24, -1, 9, 25, -1, 10, 26
#define INTERLEAVE1_2 0, 21, 2, 3, 22, 5, 6, 23, 8, 9, 24, 11, 12, 25, 14, 15
#define INTERLEAVE2_01 -1, 11, 27, -1, 12, 28, -1, 13, 29, -1, 14, 30, -1, 15, 31, -1
#define INTERLEAVE2_2 26, 1, 2, 27, 4, 5, 28, 7, 8, 29, 10, 11, 30, 13, 14, 31
#define PICK(a, b, c, K)                                                              \
    __builtin_shufflevector(__builtin_shufflevector((a), (b), CAT(CAT(DEINTERLEAVE, K), _AB)), \
                            (c), CAT(CAT(DEINTERLEAVE, K), _C))
#define PLACE(c0, c1, c2, M)                                                          \
    __builtin_shufflevector(__builtin_shufflevector((c0), (c1), CAT(CAT(INTERLEAVE, M), _01)), \
                            (c2), CAT(CAT(INTERLEAVE, M), _2))
#endif

inline void load_interleaved(__global const float *src, size_t base, int nvalid, VF out[NCH])
{
    __global const float *p = src + NCH * base;
#ifdef SHUFFLE_IN_REGISTERS
    if (nvalid >= VW) {
        VF a = VLOAD(p, 0), b = VLOAD(p, VW), c = VLOAD(p, 2 * VW);
        out[0] = PICK(a, b, c, 0);
        out[1] = PICK(a, b, c, 1);
        out[2] = PICK(a, b, c, 2);
        return;
    }
#endif
    float flat[NCH * VW], tmp[NCH][VW];
    if (nvalid >= VW) {
        for (int i = 0; i < NCH; ++i)
            PVSTORE(VLOAD(p, i * VW), flat, i * VW);
    } else {
        for (int i = 0; i < NCH * VW; ++i)
            flat[i] = i < NCH * nvalid ? p[i] : 0.0f;
    }
    for (int k = 0; k < VW; ++k)
        for (int c = 0; c < NCH; ++c)
            tmp[c][k] = flat[NCH * k + c];
    for (int c = 0; c < NCH; ++c)
        out[c] = PVLOAD(tmp[c], 0);
}

inline void store_interleaved(__global float *dst, size_t base, int nvalid, VF in[NCH])
{
#ifdef SHUFFLE_IN_REGISTERS
    if (nvalid >= VW) {
        __global float *p = dst + NCH * base;
        VSTORE(PLACE(in[0], in[1], in[2], 0), p, 0);
        VSTORE(PLACE(in[0], in[1], in[2], 1), p, VW);
        VSTORE(PLACE(in[0], in[1], in[2], 2), p, 2 * VW);
        return;
    }
#endif
    float tmp[NCH][VW];
    for (int c = 0; c < NCH; ++c)
        PVSTORE(in[c], tmp[c], 0);
    for (int k = 0; k < min(nvalid, VW); ++k)
        vstore3((float3)(tmp[0][k], tmp[1][k], tmp[2][k]), base + k, dst);
}

#define INTERLEAVED_POSITION(W)                                     \
    size_t base = (size_t)y * (W) + x0;                              \
    int nvalid = (W) - x0;

/* x = an interleaved H x W x 3 guess, every pixel (the Dirichlet ones are
 * then set by mg_scatter_dirichlet). */
__kernel void mg_load_guess(__global float *restrict x, __global const float *restrict guess,
                            int W, int H, int P)
{
    VECTOR_POSITION(W, H, P)
    if (!inside)
        return;
    INTERLEAVED_POSITION(W)
    VF g[NCH];
    load_interleaved(guess, base, nvalid, g);
    for (int c = 0; c < NCH; ++c)
        VSTORE(g[c], x + c * PL, o);
}

/* The Dirichlet values into x: pixel index[i] (row-major) takes
 * values[3 i .. 3 i + 2], i < n.  The values of the Dirichlet pixels alone
 * are kept on the device (~4 % of an image's). */
__kernel void mg_scatter_dirichlet(__global float *restrict x, __global const int *restrict index,
                                   __global const float *restrict values, int n,
                                   int W, int H, int P)
{
    int i = get_global_id(0);
    if (i >= n)
        return;
    int p = index[i], o = IDX(p % W, p / W, P), PL = PLANE(H, P);
    for (int c = 0; c < NCH; ++c)
        x[c * PL + o] = values[NCH * i + c];
}

/* r = -f - A x on free pixels (f interleaved H x W x 3), 0 elsewhere. */
__kernel void mg_init_residual(__global const float *restrict x, __global const float *restrict f,
                               __global const float *restrict sd, __global float *restrict r,
                               int W, int H, int P)
{
    VECTOR_POSITION(W, H, P)
    if (!inside)
        return;
    INTERLEAVED_POSITION(W)
    VF fr = freemask(VLOAD(sd, o));
    VF d = degree(x0, y, W, H);
    VF fv[NCH];
    load_interleaved(f, base, nvalid, fv);
    for (int c = 0; c < NCH; ++c) {
        __global const float *xc = x + c * PL;
        VSTORE(fr * (vsum4(xc, o, P) - d * VLOAD(xc, o) - fv[c]), r + c * PL, o);
    }
}

/* Interleaved H x W x 3 copy of a planar field, clamped to [lo, hi]. */
__kernel void mg_unpack(__global const float *restrict x, __global float *restrict out,
                        int W, int H, int P, float lo, float hi)
{
    VECTOR_POSITION(W, H, P)
    if (!inside)
        return;
    INTERLEAVED_POSITION(W)
    VF v[NCH];
    for (int c = 0; c < NCH; ++c)
        v[c] = fmin(fmax(VLOAD(x + c * PL, o), (VF)(lo)), (VF)(hi));
    store_interleaved(out, base, nvalid, v);
}

/* Pull-push initial guess for cold starts.  Pull: a coarse cell's colour is
 * the mean of its children's known colours, its weight min(1, number of
 * known children's weights).  At the finest level the known pixels are the
 * Dirichlet ones (inside the image with sd == 0); `w_a` is then sd.  A
 * work-item makes VH coarse cells from two fine rows of VW pixels; children
 * outside the image weigh 0. */
__kernel void mg_pull(__global const float *restrict c_a, __global const float *restrict w_a,
                      int finest, int Wa, int Ha, int Pa,
                      __global float *restrict c_b, __global float *restrict w_b,
                      int Wb, int Hb, int Pb)
{
    int X0 = get_global_id(0) * VH, Y = get_global_id(1);
    if (X0 >= Wb || Y >= Hb)
        return;
    int x0 = 2 * X0, PLa = PLANE(Ha, Pa), PLb = PLANE(Hb, Pb), ob = IDX(X0, Y, Pb);
    VI inside_x = (x0 + IOTA) < (VI)(Wa);
    VF w[2];
    int oa[2];
    for (int k = 0; k < 2; ++k) {
        int j = 2 * Y + k;   /* at most Ha: the zero padding row */
        oa[k] = IDX(x0, j, Pa);
        VF wk = VLOAD(w_a, oa[k]);
        if (finest)
            wk = select((VF)(0.0f), (VF)(1.0f), inside_x & (wk <= (VF)(0.0f)));
        w[k] = j < Ha ? wk : (VF)(0.0f);
    }
    HF ws = (w[0].even + w[0].odd) + (w[1].even + w[1].odd);
    for (int c = 0; c < NCH; ++c) {
        VF t = w[0] * VLOAD(c_a + c * PLa, oa[0]) + w[1] * VLOAD(c_a + c * PLa, oa[1]);
        HF cs = t.even + t.odd;
        HSTORE(select((HF)(0.0f), cs / ws, ws > (HF)(0.0f)), c_b + c * PLb, ob);
    }
    HSTORE(fmin(ws, (HF)(1.0f)), w_b, ob);
}

/* Right-hand side of the half-resolution problem (interleaved): 4 x the mean
 * of the children's f (the unit 5-point stencil on cells twice as wide). */
__kernel void mg_restrict_f(__global const float *restrict f, int W, int H,
                            __global float *restrict fc, int Wc, int Hc)
{
    int X = get_global_id(0), Y = get_global_id(1);
    if (X >= Wc || Y >= Hc)
        return;
    /* children 2X, 2X+1 and rows 2Y, 2Y+1; a missing one (odd size) is
     * clamped onto an existing one and weighs 0 */
    int i0 = 2 * X, i1 = min(2 * X + 1, W - 1), j0 = 2 * Y, j1 = min(2 * Y + 1, H - 1);
    float wi = i1 != i0, wj = j1 != j0;
    float scale = 4.0f / ((1.0f + wi) * (1.0f + wj));
    size_t a = ((size_t)j0 * W + i0) * NCH, b = ((size_t)j0 * W + i1) * NCH;
    size_t c = ((size_t)j1 * W + i0) * NCH, d = ((size_t)j1 * W + i1) * NCH;
    size_t oc = ((size_t)Y * Wc + X) * NCH;
    for (int k = 0; k < NCH; ++k)
        fc[oc + k] = scale * (f[a + k] + wi * f[b + k] + wj * (f[c + k] + wi * f[d + k]));
}

/* Push: c_a = w c_a + (1 - w) P c_b (the prolongation of mg_prolong_red):
 * known colours stay, holes take the coarser estimate.  With `add`, holes
 * get c_a + P c_b instead (a coarse-grid correction of a warm start). */
__kernel void mg_push(__global float *restrict c_a, __global const float *restrict w_a,
                      int finest, int W, int H, int P,
                      __global const float *restrict c_b, int Wc, int Hc, int Pc, int add)
{
    VECTOR_POSITION(W, H, P)
    if (!inside)
        return;
    VF wv = VLOAD(w_a, o);
    if (finest)
        wv = select((VF)(1.0f), (VF)(0.0f), wv > (VF)(0.0f));
    int X0 = x0 / 2, Y0 = min(y >> 1, Hc - 1);
    int Y1 = clamp(Y0 + ((y & 1) ? 1 : -1), 0, Hc - 1);
    int o0 = IDX(X0, Y0, Pc), o1 = IDX(X0, Y1, Pc), PLc = PLANE(Hc, Pc);
    HI right = (X0 + IOTA_H) == (HI)(Wc - 1);
    for (int c = 0; c < NCH; ++c) {
        VF ip = prolongate(c_b + c * PLc, X0, o0, o1, right);
        VF v = VLOAD(c_a + c * PL, o);
        VSTORE(wv * v + (1.0f - wv) * (add ? v + ip : ip), c_a + c * PL, o);
    }
}

/* ------------------------------------------------------------------------ */
/* V-cycle kernels (any level)                                               */

/* Each V-cycle operation is written once, for the VW pixels of a vector
 * from (x0, y) (or the VH coarse cells from (X0, Y)), and used both by its
 * NDRange kernel (one vector a work-item) and by mg_tail (a work-group
 * looping over the vectors of the small levels). */

/* Pre-smoothing from a zero guess in one pass: red e = r / deg, then black
 * e = (r + sum of red e) / deg, the red neighbours recomputed from r. */
inline void smooth_pre_at(int x0, int y, __global const float *r, __global float *e,
                          __global const float *sd, int W, int H, int P)
{
    int o = IDX(x0, y, P), PL = PLANE(H, P);
    VF s = VLOAD(sd, o);
    VF sl = VLOAD(sd, o - 1), sr = VLOAD(sd, o + 1), su = VLOAD(sd, o - P), sdn = VLOAD(sd, o + P);
    VI black = colour_lanes(y, 1);
    for (int c = 0; c < NCH; ++c) {
        __global const float *rc = r + c * PL;
        VF nb = sl * VLOAD(rc, o - 1) + sr * VLOAD(rc, o + 1) + su * VLOAD(rc, o - P)
              + sdn * VLOAD(rc, o + P);
        VF v = VLOAD(rc, o) + select((VF)(0.0f), nb, black);
        VSTORE(s * v, e + c * PL, o);
    }
}

/* One Gauss-Seidel half-sweep of colour `colour`, out of place:
 * e_out = (r + sum e_in) / deg on that colour, e_in on the other. */
inline void sweep_at(int x0, int y, __global const float *r, __global const float *e_in,
                     __global float *e_out, __global const float *sd, int W, int H, int P,
                     int colour)
{
    int o = IDX(x0, y, P), PL = PLANE(H, P);
    VF s = VLOAD(sd, o);
    VI mine = colour_lanes(y, colour);
    for (int c = 0; c < NCH; ++c) {
        __global const float *ec = e_in + c * PL;
        VF v = s * (VLOAD(r + c * PL, o) + vsum4(ec, o, P));
        VSTORE(select(VLOAD(ec, o), v, mine), e_out + c * PL, o);
    }
}

/* Residual left by pre-smoothing: s = r - A e is 0 on black pixels (just
 * relaxed) and, on red ones where e = r / deg, the sum of the neighbours' e.
 * Written to its own buffer so that the restriction reads it with plain loads
 * (recomputing it there is slower: docs/performance.md). */
inline void residual_at(int x0, int y, __global const float *e, __global float *s,
                        __global const float *sd, int W, int H, int P)
{
    int o = IDX(x0, y, P), PL = PLANE(H, P);
    VI red_free = colour_lanes(y, 0) & (VLOAD(sd, o) > (VF)(0.0f));
    for (int c = 0; c < NCH; ++c)
        VSTORE(select((VF)(0.0f), vsum4(e + c * PL, o, P), red_free), s + c * PL, o);
}

/* Weights and fine-row offsets of the restriction to coarse row Y: fine rows
 * 2Y-1 .. 2Y+2 (weights pweight); rows outside the image, only -1 and H,
 * weigh 0 and are read from row offset row0 + min(j, H) * P (zero padding or
 * a zeroed row).  row0 is the offset of row 0, column 0 of the plane. */
inline void restriction_rows(int Y, int H, int Hc, int row0, int P, float wy[4], int orow[4])
{
    for (int k = 0; k < 4; ++k) {
        int j = 2 * Y - 1 + k;
        wy[k] = (j >= 0 && j < H) ? pweight(j, Y, Hc) : 0.0f;
        orow[k] = row0 + min(j, H) * P;
    }
}

/* P^T s at the VH coarse cells X0 .. X0+VH-1 of one coarse row from the fine
 * rows orow (restriction_rows) of plane sc.  Along x, coarse k takes
 * 1/4 s(2k-1) + 3/4 s(2k) + 3/4 s(2k+1) + 1/4 s(2k+2), with the Neumann
 * mirror (an edge fine pixel gives its 1/4 to its own parent).  The vertical
 * half first, on whole fine vectors at x0 - 1, x0, x0 + 1, then the
 * horizontal half once: fewer even/odd shuffles than restricting row by row. */
inline HF restrict_vector(__global const float *sc, const int orow[4], const float wy[4],
                          int X0, int Wc)
{
    int x0 = 2 * X0;
    VF tm = (VF)(0.0f), t0 = (VF)(0.0f), tp = (VF)(0.0f);
    for (int k = 0; k < 4; ++k) {
        tm += wy[k] * VLOAD(sc, orow[k] + x0 - 1);
        t0 += wy[k] * VLOAD(sc, orow[k] + x0);
        tp += wy[k] * VLOAD(sc, orow[k] + x0 + 1);
    }
    HF right_edge = select((HF)(0.0f), (HF)(0.25f), (X0 + IOTA_H) == (HI)(Wc - 1));
    HF row = 0.75f * (t0.even + t0.odd) + 0.25f * (tm.even + tp.odd) + right_edge * t0.odd;
    if (X0 == 0)
        row.s0 += 0.25f * t0.s0;
    return row;
}

/* rc = P^T s on the free cells of the VH coarse cells from (X0, Y). */
inline void restrict_at(int X0, int Y, __global const float *s, int W, int H, int P,
                        __global float *rc, __global const float *sdc, int Wc, int Hc, int Pc)
{
    int PL = PLANE(H, P), oc = IDX(X0, Y, Pc), PLc = PLANE(Hc, Pc);
    float wy[4];
    int orow[4];
    restriction_rows(Y, H, Hc, IDX(0, 0, P), P, wy, orow);
    HF fc = select((HF)(0.0f), (HF)(1.0f), HLOAD(sdc, oc) > (HF)(0.0f));
    for (int c = 0; c < NCH; ++c)
        HSTORE(fc * restrict_vector(s + c * PL, orow, wy, X0, Wc), rc + c * PLc, oc);
}

/* Coarse-grid correction on the red pixels: e = r/deg + P ec (the
 * pre-smoothed red value plus the correction); black pixels get 0, as the
 * next (black) half-sweep rewrites them from their red neighbours alone
 * (fusing it in here is slower: docs/performance.md). */
inline void prolong_red_at(int x0, int y, __global const float *r, __global const float *ec,
                           __global float *e, __global const float *sd, int W, int H, int P,
                           int Wc, int Hc, int Pc)
{
    int o = IDX(x0, y, P), PL = PLANE(H, P);
    int X0 = x0 / 2, Y0 = min(y >> 1, Hc - 1);
    int Y1 = clamp(Y0 + ((y & 1) ? 1 : -1), 0, Hc - 1);
    int o0 = IDX(X0, Y0, Pc), o1 = IDX(X0, Y1, Pc), PLc = PLANE(Hc, Pc);
    VF s = VLOAD(sd, o);
    VF fr = freemask(s);
    VI red = colour_lanes(y, 0);
    HI right = (X0 + IOTA_H) == (HI)(Wc - 1);
    for (int c = 0; c < NCH; ++c) {
        VF interp = prolongate(ec + c * PLc, X0, o0, o1, right);
        VF v = s * VLOAD(r + c * PL, o) + fr * interp;
        VSTORE(select((VF)(0.0f), v, red), e + c * PL, o);
    }
}

/* Coarsest level: a fixed number of symmetric red-black Gauss-Seidel sweeps
 * from zero, (red, black)^n red, by one work-group of RED_WG (barriers order
 * the half-sweeps).  A fixed count keeps the preconditioner linear and
 * symmetric. */
inline void coarsest_sweeps(__global const float *r, __global float *e, __global const float *sd,
                            int W, int H, int P, int sweeps)
{
    int lid = get_local_id(0);
    int n = W * H, PL = PLANE(H, P);
    for (int i = lid; i < n; i += RED_WG) {
        int o = IDX(i % W, i / W, P);
        for (int c = 0; c < NCH; ++c)
            e[c * PL + o] = 0.0f;
    }
    barrier(CLK_GLOBAL_MEM_FENCE);
    for (int step = 0; step < 2 * sweeps + 1; ++step) {
        int colour = step & 1; /* 0: red, 1: black */
        for (int i = lid; i < n; i += RED_WG) {
            int px = i % W, py = i / W;
            if (((px + py) & 1) != colour)
                continue;
            int o = IDX(px, py, P);
            for (int c = 0; c < NCH; ++c) {
                __global float *ecc = e + c * PL;
                ecc[o] = sd[o] * (r[c * PL + o] + ecc[o - 1] + ecc[o + 1] + ecc[o - P] + ecc[o + P]);
            }
        }
        barrier(CLK_GLOBAL_MEM_FENCE);
    }
}

/* NDRange kernels of the V-cycle operations: one vector a work-item. */
#define VCYCLE_KERNEL_POSITION(W, H)                                \
    if (ctl[CTL_DONE])                                              \
        return;                                                     \
    int x0 = get_global_id(0) * VW, y = get_global_id(1);          \
    if (x0 >= (W) || y >= (H))                                      \
        return;

__kernel void mg_smooth_pre(__global const float *restrict r, __global float *restrict e,
                            __global const float *restrict sd, int W, int H, int P,
                            __global const int *restrict ctl)
{
    VCYCLE_KERNEL_POSITION(W, H)
    smooth_pre_at(x0, y, r, e, sd, W, H, P);
}

__kernel void mg_sweep(__global const float *restrict r, __global const float *restrict e_in,
                       __global float *restrict e_out, __global const float *restrict sd,
                       int W, int H, int P, int colour, __global const int *restrict ctl)
{
    VCYCLE_KERNEL_POSITION(W, H)
    sweep_at(x0, y, r, e_in, e_out, sd, W, H, P, colour);
}

__kernel void mg_residual(__global const float *restrict e, __global float *restrict s,
                          __global const float *restrict sd, int W, int H, int P,
                          __global const int *restrict ctl)
{
    VCYCLE_KERNEL_POSITION(W, H)
    residual_at(x0, y, e, s, sd, W, H, P);
}

/* A work-item makes VH coarse cells of one coarse row. */
__kernel void mg_restrict(__global const float *restrict s, int W, int H, int P,
                          __global float *restrict rc, __global const float *restrict sdc,
                          int Wc, int Hc, int Pc, __global const int *restrict ctl)
{
    if (ctl[CTL_DONE])
        return;
    int X0 = get_global_id(0) * VH, Y = get_global_id(1);
    if (X0 >= Wc || Y >= Hc)
        return;
    restrict_at(X0, Y, s, W, H, P, rc, sdc, Wc, Hc, Pc);
}

__kernel void mg_prolong_red(__global const float *restrict r, __global const float *restrict ec,
                             __global float *restrict e, __global const float *restrict sd,
                             int W, int H, int P, int Wc, int Hc, int Pc,
                             __global const int *restrict ctl)
{
    VCYCLE_KERNEL_POSITION(W, H)
    prolong_red_at(x0, y, r, ec, e, sd, W, H, P, Wc, Hc, Pc);
}

/* The last (red) half-sweep at the finest level, with the CG partial sums
 * r.z and max |z| per channel. */
__kernel void mg_sweep_dot(__global const float *restrict r, __global const float *restrict e_in,
                           __global float *restrict e_out, __global const float *restrict sd,
                           int W, int H, int P, __global float *restrict part,
                           __global const int *restrict ctl)
{
    if (ctl[CTL_DONE])
        return;
    VECTOR_POSITION(W, H, P)
    float v[NPART] = {0.0f};
    if (inside) {
        VF s = VLOAD(sd, o);
        VI red = colour_lanes(y, 0);
        for (int c = 0; c < NCH; ++c) {
            __global const float *ec = e_in + c * PL;
            VF rv = VLOAD(r + c * PL, o);
            VF z = select(VLOAD(ec, o), s * (rv + vsum4(ec, o, P)), red);
            VSTORE(z, e_out + c * PL, o);
            v[c] = hsum(rv * z);
            v[PART_MAX + c] = hmax(fabs(z));
        }
    }
    store_partials(v, part);
}

/* The whole V-cycle of the last `nlev` (≤ TAIL_LEVELS) levels, from the
 * residual restricted into the first one's r to its correction e, by one
 * work-group of RED_WG: the operations of the kernels above, level after
 * level, barriers between them.  Small levels are mostly launch overhead as
 * separate kernels (CPU drivers), or too few work-items to fill a GPU.
 * Level k's buffers are r, e, t (half-sweep / residual scratch) and sd of
 * slot k, its size (w[k], h[k], p[k]). */
#define FOR_VECTORS(W, H)                                                           \
    for (int i = get_local_id(0), nvx = ((W) + VW - 1) / VW; i < nvx * (H); i += RED_WG)
#define FOR_HALF_VECTORS(W, H)                                                      \
    for (int i = get_local_id(0), nvx = ((W) + VH - 1) / VH; i < nvx * (H); i += RED_WG)

__kernel void mg_tail(__global float *r0, __global float *e0, __global float *t0,
                      __global const float *sd0, __global float *r1, __global float *e1,
                      __global float *t1, __global const float *sd1, __global float *r2,
                      __global float *e2, __global float *t2, __global const float *sd2,
                      __global float *r3, __global float *e3, __global float *t3,
                      __global const float *sd3, int4 w, int4 h, int4 p, int nlev, int sweeps,
                      __global const int *restrict ctl)
{
    if (ctl[CTL_DONE])
        return;
    __global float *R[TAIL_LEVELS] = {r0, r1, r2, r3}, *E[TAIL_LEVELS] = {e0, e1, e2, e3};
    __global float *T[TAIL_LEVELS] = {t0, t1, t2, t3};
    __global const float *SD[TAIL_LEVELS] = {sd0, sd1, sd2, sd3};
    int Ws[TAIL_LEVELS] = {w.s0, w.s1, w.s2, w.s3}, Hs[TAIL_LEVELS] = {h.s0, h.s1, h.s2, h.s3};
    int Ps[TAIL_LEVELS] = {p.s0, p.s1, p.s2, p.s3};
    for (int l = 0; l < nlev - 1; ++l) {
        int W = Ws[l], H = Hs[l], P = Ps[l];
        FOR_VECTORS(W, H)
            smooth_pre_at(i % nvx * VW, i / nvx, R[l], E[l], SD[l], W, H, P);
        barrier(CLK_GLOBAL_MEM_FENCE);
        FOR_VECTORS(W, H)
            residual_at(i % nvx * VW, i / nvx, E[l], T[l], SD[l], W, H, P);
        barrier(CLK_GLOBAL_MEM_FENCE);
        FOR_HALF_VECTORS(Ws[l + 1], Hs[l + 1])
            restrict_at(i % nvx * VH, i / nvx, T[l], W, H, P, R[l + 1], SD[l + 1], Ws[l + 1],
                        Hs[l + 1], Ps[l + 1]);
        barrier(CLK_GLOBAL_MEM_FENCE);
    }
    int c = nlev - 1;
    coarsest_sweeps(R[c], E[c], SD[c], Ws[c], Hs[c], Ps[c], sweeps);
    for (int l = nlev - 2; l >= 0; --l) {
        int W = Ws[l], H = Hs[l], P = Ps[l];
        FOR_VECTORS(W, H)
            prolong_red_at(i % nvx * VW, i / nvx, R[l], E[l + 1], E[l], SD[l], W, H, P,
                           Ws[l + 1], Hs[l + 1], Ps[l + 1]);
        barrier(CLK_GLOBAL_MEM_FENCE);
        FOR_VECTORS(W, H)
            sweep_at(i % nvx * VW, i / nvx, R[l], E[l], T[l], SD[l], W, H, P, 1);
        barrier(CLK_GLOBAL_MEM_FENCE);
        FOR_VECTORS(W, H)
            sweep_at(i % nvx * VW, i / nvx, R[l], T[l], E[l], SD[l], W, H, P, 0);
        barrier(CLK_GLOBAL_MEM_FENCE);
    }
}

/* ------------------------------------------------------------------------ */
/* Conjugate-gradient kernels (finest level)                                 */

/* p_out = z + beta p_in, q = A p_out, partial sums of p.q; and
 * x += alpha p_in, the previous iteration's update, deferred to here so that
 * p_in is read once. */
__kernel void mg_cg_direction(__global const float *restrict z, __global const float *restrict p_in,
                              __global float *restrict p_out, __global float *restrict q,
                              __global float *restrict x, __global const float *restrict sd,
                              int W, int H, int P, __global const float *restrict cg,
                              __global float *restrict part, __global const int *restrict ctl)
{
    if (ctl[CTL_DONE])
        return;
    VECTOR_POSITION(W, H, P)
    float v[NPART] = {0.0f};
    if (inside) {
        VF fr = freemask(VLOAD(sd, o));
        VF d = degree(x0, y, W, H);
        for (int c = 0; c < NCH; ++c) {
            __global const float *zc = z + c * PL, *pc = p_in + c * PL;
            float beta = cg[CG_BETA + c];
            VF pold = VLOAD(pc, o);
            VF pv = VLOAD(zc, o) + beta * pold;
            VF pn = vsum4(zc, o, P) + beta * vsum4(pc, o, P);
            VF qv = fr * (d * pv - pn);
            VSTORE(pv, p_out + c * PL, o);
            VSTORE(qv, q + c * PL, o);
            VSTORE(VLOAD(x + c * PL, o) + cg[CG_ALPHA + c] * pold, x + c * PL, o);
            v[c] = hsum(pv * qv);
        }
    }
    store_partials(v, part);
}

/* r_out = r_in - alpha q, then the next V-cycle's pre-smoothing from r_out
 * (as mg_smooth_pre, the neighbours' r_out recomputed on the fly).  Further
 * fusions were slower or saved nothing (docs/performance.md). */
__kernel void mg_cg_update(__global const float *restrict r_in, __global const float *restrict q,
                           __global float *restrict r_out, __global float *restrict z,
                           __global const float *restrict sd, int W, int H, int P,
                           __global const float *restrict cg, __global const int *restrict ctl)
{
    if (ctl[CTL_DONE])
        return;
    VECTOR_POSITION(W, H, P)
    if (!inside)
        return;
    VF s = VLOAD(sd, o);
    VF sl = VLOAD(sd, o - 1), sr = VLOAD(sd, o + 1), su = VLOAD(sd, o - P), sdn = VLOAD(sd, o + P);
    VI black = colour_lanes(y, 1);
    for (int c = 0; c < NCH; ++c) {
        __global const float *rc = r_in + c * PL, *qc = q + c * PL;
        float a = cg[CG_ALPHA + c];
        VF v = VLOAD(rc, o) - a * VLOAD(qc, o);
        VSTORE(v, r_out + c * PL, o);
        VF nb = sl * (VLOAD(rc, o - 1) - a * VLOAD(qc, o - 1))
              + sr * (VLOAD(rc, o + 1) - a * VLOAD(qc, o + 1))
              + su * (VLOAD(rc, o - P) - a * VLOAD(qc, o - P))
              + sdn * (VLOAD(rc, o + P) - a * VLOAD(qc, o + P));
        VSTORE(s * (v + select((VF)(0.0f), nb, black)), z + c * PL, o);
    }
}

/* x += alpha p: the last iteration's update, which mg_cg_direction would
 * have applied had the loop gone on; p is the direction that iteration
 * wrote, p1 after an odd number of iterations, else p0 (read from ctl, so
 * that the host need not wait for the count). */
__kernel void mg_cg_finish(__global float *x, __global const float *p0,
                           __global const float *p1, int W, int H, int P,
                           __global const float *restrict cg, __global const int *restrict ctl)
{
    VECTOR_POSITION(W, H, P)
    if (!inside)
        return;
    __global const float *p = (ctl[CTL_ITER] & 1) ? p1 : p0;
    for (int c = 0; c < NCH; ++c)
        VSTORE(VLOAD(x + c * PL, o) + cg[CG_ALPHA + c] * VLOAD(p + c * PL, o), x + c * PL, o);
}

/* Sum the partials of mg_sweep_dot; decide convergence; set beta.  One
 * work-group of RED_WG. */
__kernel void mg_cg_beta(__global const float *restrict part, int ngroups,
                         __global float *restrict cg, __global int *restrict ctl,
                         float tol, int max_iter)
{
    __local float scratch[NPART * RED_WG];
    if (ctl[CTL_DONE])
        return;
    float v[NPART];
    reduce_partials(part, ngroups, NPART, scratch, v);
    if (get_local_id(0) != 0)
        return;
    int iter = ctl[CTL_ITER];
    ctl[CTL_VCYCLES] += 1;
    float err = 0.0f;
    for (int c = 0; c < NCH; ++c) {
        cg[CG_ERR + c] = v[PART_MAX + c];
        err = fmax(err, v[PART_MAX + c]);
    }
    if (err <= tol || iter >= max_iter || !isfinite(err)) {
        ctl[CTL_CONVERGED] = err <= tol;
        ctl[CTL_DONE] = 1;
        return;
    }
    for (int c = 0; c < NCH; ++c) {
        float old = cg[CG_RZ + c];
        cg[CG_BETA + c] = (iter == 0 || old == 0.0f) ? 0.0f : v[c] / old;
        cg[CG_RZ + c] = v[c];
    }
}

/* Sum p.q; alpha = r.z / p.q (0 for a channel that has converged exactly,
 * where both vanish). */
__kernel void mg_cg_alpha(__global const float *restrict part, int ngroups,
                          __global float *restrict cg, __global int *restrict ctl)
{
    __local float scratch[NPART * RED_WG];
    if (ctl[CTL_DONE])
        return;
    float v[NPART];
    reduce_partials(part, ngroups, NCH, scratch, v);
    if (get_local_id(0) != 0)
        return;
    for (int c = 0; c < NCH; ++c) {
        cg[CG_PQ + c] = v[c];
        cg[CG_ALPHA + c] = v[c] > 0.0f ? cg[CG_RZ + c] / v[c] : 0.0f;
    }
    ctl[CTL_ITER] += 1;
}
