// Probability edges, colour part (GbC of Leordeanu, Sukthankar & Sminchisescu,
// ECCV 2012), and the DC-mask window filter.  See pvgcl/vectorization/edges.py.
//
// Pipeline (one work-item per pixel, or per VX pixels of a row on CPUs, see
// VX below; sizes as arguments):
//   lab_layers   interleaved RGB -> three planar layers L, 1.9·a, 1.9·b
//   step_rows    each layer convolved along x with the 2·RANK row factors
//   step_tensor  column factors, summed into Jx, Jy per layer, and the colour
//                structure tensor M = sum_i J_i^T J_i = [[a, b], [b, d]]
//   tensor_eigen largest eigenvalue -> strength sqrt(lambda), edge orientation
//                and the unit normal
//   edge_nms     non-maximum suppression across the edge, and the strength
//                and NMS normalised to [0, 1]
//   rank_drop    the DC-mask 5x5 "drop the bottom 20 %" window step
//
// The large step filters G_x, G_y are not separable; the host factors G_x by
// an SVD into RANK separable terms, G_x ~ sum_k u_k(y) v_k(x) (singular value
// folded into u_k); G_y is G_x transposed, so G_y ~ sum_k v_k(y) u_k(x).
// Rank 3 keeps the L1 error of the filter below 2 %.
//
// Borders are symmetric (... c b a | a b c ...), the layout planar:
// plane p of pixel (y, x) at (p * height + y) * width + x.

#ifndef RANK
#error "build with -DRANK=<separable terms>"
#endif

#define NFACTORS (2 * RANK)

// Symmetric reflection of index i into [0, n), valid for any i and n >= 1.
inline int mirror(int i, const int n)
{
    const int period = 2 * n;
    i %= period;
    if (i < 0) i += period;
    return i < n ? i : period - 1 - i;
}

// Plain comparisons, not fabs/fmin/fmax/clamp/min: PoCL implements those as
// NaN-aware library calls that its vectoriser does not see through (the
// atan2 below: 9.6 -> 1.7 ms at 1 Mpx; cf. CE in median.cl).  They agree
// for the finite values these kernels see.
inline float abs_f(const float v) { return v < 0.0f ? -v : v; }
inline float max_f(const float a, const float b) { return a > b ? a : b; }
inline float min_f(const float a, const float b) { return a < b ? a : b; }
inline float clamp_f(const float v, const float lo, const float hi)
{
    return min_f(max_f(v, lo), hi);
}
inline int min_i(const int a, const int b) { return a < b ? a : b; }

// PoCL's sqrt() is an out-of-line call into its kernel library, and a call
// keeps its vectoriser from running a kernel across work-items (tensor_eigen
// 20 -> 5.5 ms at 1 Mpx).  __builtin_sqrtf is LLVM's sqrt intrinsic, the
// same correctly rounded instruction inline.  -DINLINE_VECTOR_OPS is the
// host's switch for PoCL (pvgcl.device); GPUs keep the built-in.
#ifdef INLINE_VECTOR_OPS
#define sqrt_f(v) __builtin_sqrtf(v)
#else
#define sqrt_f(v) sqrt(v)
#endif

// Vectors of VX consecutive pixels of a row (-DVX from the host: 16 on CPUs,
// 1 on the GPU code paths, where every kernel is the plain one-pixel one).
// PoCL vectorises across work-items only kernels without loops and without
// gathers; the row and column passes (loops over the taps: 26 + 15 ms at
// 342² one pixel at a time), the Lab conversion (its Newton loop) and the NMS
// (bilinear gathers) compute VX outputs per work-item instead, 3-8x faster.
// Every lane does the same operations in the same order as one pixel alone,
// so the results are equal.
#ifndef VX
#define VX 1
#endif
#if VX == 1
typedef float floatv;
typedef int intv;
#define AS_FLOATV(v) as_float(v)
#define AS_INTV(v) as_int(v)
#define VLOAD(p) (*(p))
#define VSTORE(v, p) (*(p) = (v))
#define PVLOAD(p) (*(p))
#define PVSTORE(v, p) (*(p) = (v))
#elif VX == 16 && defined(INLINE_VECTOR_OPS)
// PoCL calls vload16/vstore16 out of line; a vector type of float alignment
// makes them plain unaligned vector moves (cf. flip.cl).
typedef float16 floatv;
typedef int16 intv;
typedef float16 floatv_any __attribute__((aligned(4)));
#define AS_FLOATV(v) as_float16(v)
#define AS_INTV(v) as_int16(v)
#define VLOAD(p) (*(__global const floatv_any *)(p))
#define VSTORE(v, p) (*(__global floatv_any *)(p) = (v))
#define PVLOAD(p) (*(const floatv_any *)(p))
#define PVSTORE(v, p) (*(floatv_any *)(p) = (v))
#elif VX == 16
typedef float16 floatv;
typedef int16 intv;
#define AS_FLOATV(v) as_float16(v)
#define AS_INTV(v) as_int16(v)
#define VLOAD(p) vload16(0, (p))
#define VSTORE(v, p) vstore16((v), 0, (p))
#define PVLOAD(p) vload16(0, (p))
#define PVSTORE(v, p) vstore16((v), 0, (p))
#else
#error "VX must be 1 or 16"
#endif

// clamp_f for a vector (same comparisons).
inline floatv clamp_v(floatv v, const float lo, const float hi)
{
    v = v > lo ? v : (floatv)(lo);
    return v < hi ? v : (floatv)(hi);
}

// PoCL's CPU libm calls (pow, cbrt, atan2, sin, cos) are scalar and cost
// 30-120 ns each, more than everything else in these kernels together.  The
// three functions needed here are computed with plain arithmetic instead,
// which vectorises: Newton iterations from a bit-level first guess for the
// roots, a polynomial for atan.  All agree with libm to ~1e-7 (relative for
// the roots, absolute in radians for atan2).

// t^(1/3) for t > 0: exponent/3 guess (~5 %), three Newton steps.
inline floatv cbrt_pos(const floatv t)
{
    floatv c = AS_FLOATV(AS_INTV(t) / 3 + 709921077);
    c = c - (c * c * c - t) / (3.0f * c * c);
    c = c - (c * c * c - t) / (3.0f * c * c);
    c = c - (c * c * c - t) / (3.0f * c * c);
    return c;
}

// x^2.4 = x^2 · (x^2)^(1/5) for x in (0, 1]: fifth root by Newton.
inline floatv pow_2_4(const floatv x)
{
    const floatv z = x * x;
    floatv y = AS_FLOATV(AS_INTV(z) / 5 + 852282573);
    for (int k = 0; k < 4; ++k) {
        const floatv y2 = y * y;
        y = 0.8f * y + 0.2f * z / (y2 * y2);
    }
    return z * y;
}

// atan2(y, x) in [-pi, pi]: octant reduction and an odd polynomial of
// degree 17 (max error 6e-9 on [0, 1] before float rounding).
inline float atan2_fast(const float y, const float x)
{
    const float ax = abs_f(x), ay = abs_f(y);
    const float hi = max_f(ax, ay), lo = min_f(ax, ay);
    const float t = hi > 0.0f ? lo / hi : 0.0f;
    const float z = t * t;
    float p = 0.0024567030f;
    p = p * z - 0.014401278f;
    p = p * z + 0.039781112f;
    p = p * z - 0.072348498f;
    p = p * z + 0.10498944f;
    p = p * z - 0.14161229f;
    p = p * z + 0.19985907f;
    p = p * z - 0.33332598f;
    p = p * z + 0.99999988f;
    float a = p * t;
    if (ay > ax) a = 1.5707963268f - a;
    if (x < 0.0f) a = 3.1415926536f - a;
    return y < 0.0f ? -a : a;
}

inline floatv lab_f(const floatv t)
{
    // CIE f(t): cube root above (6/29)^3, linear below.
    return t > 0.008856452f ? cbrt_pos(t) : t * 7.787037f + 0.137931034f;
}

inline floatv srgb_to_linear(const floatv c)
{
    return c <= 0.04045f ? c / 12.92f : pow_2_4((c + 0.055f) / 1.055f);
}

// rgb: H×W×3 interleaved in [0, 1]; each channel is first min-max normalised
// with (c - offset) * scale, then converted to CIE Lab (sRGB, D65) like
// skimage.color.rgb2lab; a and b are multiplied by chroma_gain.  The layers
// are written with a symmetric border of `pad` pixels on every side, so the
// convolutions below index without reflecting: planes of (H+2p)×(W+2p).
__kernel void lab_layers(__global const float *rgb, __global float *layers,
                         const int width, const int height, const int pad,
                         const float off_r, const float off_g, const float off_b,
                         const float scale_r, const float scale_g, const float scale_b,
                         const float chroma_gain)
{
    const int px0 = get_global_id(0) * VX;
    const int py = get_global_id(1);
    const int pw = width + 2 * pad, ph = height + 2 * pad;
    if (px0 >= pw || py >= ph) return;
    // The VX source pixels, channel by channel (lanes past the padded row's
    // end repeat its last pixel); no reflection inside the image.
    const size_t row = (size_t)mirror(py - pad, height) * width;
    const int sx0 = px0 - pad;
    const int inside = sx0 >= 0 && sx0 + VX <= width;
    float src[3][VX];
    for (int k = 0; k < VX; ++k) {
        const size_t s = row + (inside ? sx0 + k : mirror(min_i(px0 + k, pw - 1) - pad, width));
        for (int c = 0; c < 3; ++c) src[c][k] = rgb[3 * s + c];
    }
    const floatv r = srgb_to_linear(clamp_v((PVLOAD(src[0]) - off_r) * scale_r, 0.0f, 1.0f));
    const floatv g = srgb_to_linear(clamp_v((PVLOAD(src[1]) - off_g) * scale_g, 0.0f, 1.0f));
    const floatv b = srgb_to_linear(clamp_v((PVLOAD(src[2]) - off_b) * scale_b, 0.0f, 1.0f));
    const floatv X = (0.412453f * r + 0.357580f * g + 0.180423f * b) / 0.95047f;
    const floatv Y = 0.212671f * r + 0.715160f * g + 0.072169f * b;
    const floatv Z = (0.019334f * r + 0.119193f * g + 0.950227f * b) / 1.08883f;
    const floatv fx = lab_f(X), fy = lab_f(Y), fz = lab_f(Z);
    const floatv lab[3] = {116.0f * fy - 16.0f, chroma_gain * 500.0f * (fx - fy),
                           chroma_gain * 200.0f * (fy - fz)};
    const size_t i = (size_t)py * pw + px0;
    const size_t plane = (size_t)pw * ph;
    if (px0 + VX <= pw) {
        for (int c = 0; c < 3; ++c) VSTORE(lab[c], layers + c * plane + i);
        return;
    }
    float out[VX];                              // the row's last, partial group
    for (int c = 0; c < 3; ++c) {
        PVSTORE(lab[c], out);
        for (int k = 0; px0 + k < pw; ++k) layers[c * plane + i + k] = out[k];
    }
}

// One row output (VX lanes, or one pixel: the _1 forms) of every factor.
#define STEP_ROW(T, LOAD, STORE)                                               \
    {                                                                           \
        T acc[NFACTORS];                                                        \
        for (int f = 0; f < NFACTORS; ++f) acc[f] = (T)(0.0f);                  \
        for (int t = 0; t < taps; ++t) {                                        \
            const T v = LOAD(row + t);                                          \
            for (int f = 0; f < NFACTORS; ++f) acc[f] += factors[f * taps + t] * v; \
        }                                                                       \
        for (int f = 0; f < NFACTORS; ++f) STORE(acc[f], out + f * plane);      \
    }
#define LOAD_1(p) (*(p))
#define STORE_1(v, p) (*(p) = (v))

// Row pass over the padded layers (radius = pad): rows plane (l, f) of size
// (H+2r)×W = layer l correlated along x with factor f.  factors:
// NFACTORS × (2r+1); 0..RANK-1 are the x-factors v_k of G_x, RANK..2·RANK-1
// the x-factors u_k of G_y.  Work-items: (ceil(W / VX), H+2r, layers).
__kernel void step_rows(__global const float *layers, __constant float *factors,
                        __global float *rows, const int width, const int height,
                        const int radius)
{
    const int x0 = get_global_id(0) * VX;
    const int py = get_global_id(1);
    const int l = get_global_id(2);
    const int pw = width + 2 * radius, ph = height + 2 * radius;
    if (x0 >= width || py >= ph) return;
    const int taps = 2 * radius + 1;
    const size_t plane = (size_t)width * ph;
    if (x0 + VX <= width) {
        __global const float *row = layers + ((size_t)l * ph + py) * pw + x0;
        __global float *out = rows + (size_t)l * NFACTORS * plane + (size_t)py * width + x0;
        STEP_ROW(floatv, VLOAD, VSTORE)
        return;
    }
    for (int x = x0; x < width; ++x) {          // the row's last, partial group
        __global const float *row = layers + ((size_t)l * ph + py) * pw + x;
        __global float *out = rows + (size_t)l * NFACTORS * plane + (size_t)py * width + x;
        STEP_ROW(float, LOAD_1, STORE_1)
    }
}

// The column sums of one output (VX lanes or one pixel) into a, b, d.
#define STEP_TENSOR(T, LOAD)                                                   \
    for (int l = 0; l < nlayers; ++l) {                                         \
        __global const float *base = rows + (size_t)l * NFACTORS * rplane + i;  \
        T jx = (T)(0.0f), jy = (T)(0.0f);                                       \
        for (int t = 0; t < taps; ++t) {                                        \
            __global const float *p = base + (size_t)t * width;                 \
            for (int k = 0; k < RANK; ++k) {                                    \
                jx += factors[k * taps + t] * LOAD(p + k * rplane);             \
                jy += factors[(RANK + k) * taps + t] * LOAD(p + (RANK + k) * rplane); \
            }                                                                   \
        }                                                                       \
        a += jx * jx;                                                           \
        b += jx * jy;                                                           \
        d += jy * jy;                                                           \
    }

// Column pass and tensor.  factors as in step_rows but holding the y-factors
// (u_k of G_x first, then v_k of G_y).  tensor: planes a, b, d of H×W.
// Work-items: (ceil(W / VX), H).
__kernel void step_tensor(__global const float *rows, __constant float *factors,
                          __global float *tensor, const int width, const int height,
                          const int nlayers, const int radius)
{
    const int x0 = get_global_id(0) * VX;
    const int y = get_global_id(1);
    if (x0 >= width || y >= height) return;
    const int taps = 2 * radius + 1;
    const size_t rplane = (size_t)width * (height + 2 * radius);
    const size_t plane = (size_t)width * height;
    if (x0 + VX <= width) {
        const size_t i = (size_t)y * width + x0;
        floatv a = (floatv)(0.0f), b = (floatv)(0.0f), d = (floatv)(0.0f);
        STEP_TENSOR(floatv, VLOAD)
        VSTORE(a, tensor + i);
        VSTORE(b, tensor + plane + i);
        VSTORE(d, tensor + 2 * plane + i);
        return;
    }
    for (int x = x0; x < width; ++x) {          // the row's last, partial group
        const size_t i = (size_t)y * width + x;
        float a = 0.0f, b = 0.0f, d = 0.0f;
        STEP_TENSOR(float, LOAD_1)
        tensor[i] = a;
        tensor[plane + i] = b;
        tensor[2 * plane + i] = d;
    }
}

// strength = sqrt(lambda_max); orientation = angle of the edge tangent
// (cos, sin) in (x, y) image coordinates, in [0, pi).  The tangent is the
// eigenvector of the small eigenvalue; the formula 0.5·atan2(2b, a - d) for the
// normal is the doc's atan2(-b, lambda - a) but stays defined when b = 0.
// normal: two planes (nx, ny) = (sin theta, -cos theta), the unit normal the
// NMS walks along, from the half-angle formulas (no trigonometric calls).
__kernel void tensor_eigen(__global const float *tensor, __global float *strength,
                           __global float *orientation, __global float *normal,
                           const int width, const int height)
{
    const int x = get_global_id(0);
    const int y = get_global_id(1);
    if (x >= width || y >= height) return;
    const size_t i = (size_t)y * width + x;
    const size_t plane = (size_t)width * height;
    const float a = max_f(tensor[i], 0.0f);
    const float b = tensor[plane + i];
    const float d = max_f(tensor[2 * plane + i], 0.0f);
    const float half_trace = 0.5f * (a + d);
    const float det = a * d - b * b;
    const float lambda = half_trace + sqrt_f(max_f(half_trace * half_trace - det, 0.0f));
    strength[i] = sqrt_f(max_f(lambda, 0.0f));
    const float pi = 3.14159265358979f;
    float theta = 0.5f * atan2_fast(2.0f * b, a - d) + 0.5f * pi;
    if (theta >= pi) theta -= pi;
    if (theta < 0.0f) theta += pi;
    orientation[i] = theta;
    // theta = phi + pi/2 with phi = 0.5·atan2(2b, a - d) in [-pi/2, pi/2]:
    // (sin theta, -cos theta) = (cos phi, sin phi), cos phi >= 0; phi = ±pi/2
    // wraps to theta = 0, normal (0, -1).
    const float r = sqrt_f(4.0f * b * b + (a - d) * (a - d));
    const float c2 = r > 0.0f ? (a - d) / r : 1.0f;
    float nx = sqrt_f(max_f(0.5f * (1.0f + c2), 0.0f));
    float ny = sqrt_f(max_f(0.5f * (1.0f - c2), 0.0f));
    if (b < 0.0f) ny = -ny;
    if (nx == 0.0f) ny = -1.0f;
    normal[i] = nx;
    normal[plane + i] = ny;
}

inline float bilinear(__global const float *img, float fx, float fy,
                      const int width, const int height)
{
    fx = clamp_f(fx, 0.0f, (float)(width - 1));
    fy = clamp_f(fy, 0.0f, (float)(height - 1));
    const int x0 = min_i((int)fx, width - 1);
    const int y0 = min_i((int)fy, height - 1);
    const int x1 = min_i(x0 + 1, width - 1);
    const int y1 = min_i(y0 + 1, height - 1);
    const float tx = fx - x0, ty = fy - y0;
    const float top = img[y0 * width + x0] * (1.0f - tx) + img[y0 * width + x1] * tx;
    const float bot = img[y1 * width + x0] * (1.0f - tx) + img[y1 * width + x1] * tx;
    return top * (1.0f - ty) + bot * ty;
}

// Keep a pixel whose strength is a maximum along the edge normal within
// NMS_RADIUS pixels (bilinear samples at 1, 2, ... px); ties are broken
// towards the positive normal so a two-pixel plateau keeps exactly one pixel.
// Pixels weaker than `floor` are dropped (hysteresis would drop them anyway).
// Outputs, normalised as (strength - lo) / span: `unit` everywhere, `nms` on
// the kept pixels, zero elsewhere.
// The radius is a build option, so the loop unrolls and the function has no
// branch left: PoCL vectorises the one-pixel kernel across work-items.
#ifndef NMS_RADIUS
#error "build with -DNMS_RADIUS=<pixels>"
#endif
inline int nms_keep(__global const float *strength, __global const float *normal,
                    const int x, const int y, const int width, const int height,
                    const float floor)
{
    const size_t i = (size_t)y * width + x;
    const float s = strength[i];
    const float nx = normal[i], ny = normal[(size_t)width * height + i];
    int keep = s > 0.0f && s >= floor;
    for (int r = 1; r <= NMS_RADIUS; ++r) {
        const float fwd = bilinear(strength, x + r * nx, y + r * ny, width, height);
        const float bwd = bilinear(strength, x - r * nx, y - r * ny, width, height);
        keep = keep & (s > fwd) & (s >= bwd);
    }
    return keep;
}

inline void nms_pixel(__global const float *strength, __global const float *normal,
                      __global float *nms, __global float *unit, const int x, const int y,
                      const int width, const int height, const float floor,
                      const float lo, const float span)
{
    const size_t i = (size_t)y * width + x;
    const float u = (strength[i] - lo) / span;
    nms[i] = nms_keep(strength, normal, x, y, width, height, floor) ? u : 0.0f;
    unit[i] = u;
}

#if VX == 1
__kernel void edge_nms(__global const float *strength, __global const float *normal,
                       __global float *nms, __global float *unit, const int width,
                       const int height, const float floor, const float lo, const float span)
{
    const int x = get_global_id(0);
    const int y = get_global_id(1);
    if (x >= width || y >= height) return;
    nms_pixel(strength, normal, nms, unit, x, y, width, height, floor, lo, span);
}
#else
// CPUs: VX consecutive pixels of a row per work-item.  The one-pixel kernel
// vectorises with its 4·NMS_RADIUS bilinear samples as gathers of single
// floats (20 ms at 1 Mpx).  With |nx| <= 1, |ny| <= 1 (tensor_eigen's unit
// normals, nx >= 0) a sample r pixels along the normal falls in a cell
// whose corner (x0, y0) is at x0 - x in [0, r] forwards, [-r, 0] backwards,
// y0 - y in [-r, r]: each corner is picked from those few candidates, rows
// of VX consecutive strengths, by comparing offsets, and every lane computes
// the bilinear sums of the one-pixel kernel, so that for finite strengths
// >= 0 (tensor_eigen's square roots) the results are equal.  Work-items near
// the border (where the samples clamp) or with another normal take the
// one-pixel code.
#define LANE_INDEX ((intv)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15))
#ifdef INLINE_VECTOR_OPS
#define TO_INTV(v) __builtin_convertvector((v), intv)
#define TO_FLOATV(v) __builtin_convertvector((v), floatv)
#else
#define TO_INTV(v) convert_int16(v)     /* rounds towards zero, as (int) */
#define TO_FLOATV(v) convert_float16(v)
#endif

// Whether every lane of a comparison result (-1 or 0 per lane) is set.
inline int all_lanes(const intv m)
{
    const int8 a = m.lo & m.hi;
    const int4 b = a.lo & a.hi;
    const int2 c = b.lo & b.hi;
    return (c.x & c.y) != 0;
}

// bilinear() at (fx, fy) for the VX lanes of the pixels (xi, y), row0 at
// the first of them, when every sample lies in [xi + ox_lo, xi + ox_lo + r]
// × [y - r, y + r] and no coordinate clamps.  A sample on the last column
// (row) of that range is interpolated from the cell before it with weight 1
// instead of from its own with weight 0: for finite strengths >= 0 both give
// the same value exactly (v·1 + w·0 = v = u·0 + v·1), and the corners come
// from r columns and 2r rows of candidates.
inline floatv bilinear_near(__global const float *row0, const int width,
                            const floatv fx, const floatv fy, const intv xi,
                            const int y, const int ox_lo, const int r)
{
    intv x0 = TO_INTV(fx), y0 = TO_INTV(fy);
    const intv x_last = xi + (ox_lo + r - 1), y_last = (intv)(y + r - 1);
    x0 = x0 < x_last ? x0 : x_last;
    y0 = y0 < y_last ? y0 : y_last;
    const floatv tx = fx - TO_FLOATV(x0), ty = fy - TO_FLOATV(y0);
    const intv ox = x0 - xi, oy = y0 - (intv)(y);
    floatv top = (floatv)(0.0f), bot = (floatv)(0.0f);
    for (int dy = -r; dy <= r; ++dy) {              // rows y0 and y0 + 1
        __global const float *p = row0 + dy * width + ox_lo;
        floatv a = VLOAD(p), b = VLOAD(p + 1);      // columns x0 and x0 + 1
        for (int k = 1; k < r; ++k) {
            const intv at = ox == (intv)(ox_lo + k);
            a = at ? VLOAD(p + k) : a;
            b = at ? VLOAD(p + k + 1) : b;
        }
        const floatv v = a * (1.0f - tx) + b * tx;
        if (dy < r) top = oy == (intv)(dy) ? v : top;
        if (dy > -r) bot = oy == (intv)(dy - 1) ? v : bot;
    }
    return top * (1.0f - ty) + bot * ty;
}

__kernel void edge_nms(__global const float *strength, __global const float *normal,
                       __global float *nms, __global float *unit, const int width,
                       const int height, const float floor, const float lo, const float span)
{
    const int x0 = get_global_id(0) * VX;
    const int y = get_global_id(1);
    if (x0 >= width || y >= height) return;
    const size_t i = (size_t)y * width + x0;
    // Samples at x0 - R .. x0 + VX - 1 + R and their cells' right and lower
    // corners inside the image: no clamping, no read outside.
    if (x0 >= NMS_RADIUS && x0 + VX + NMS_RADIUS < width
        && y >= NMS_RADIUS && y + NMS_RADIUS + 1 < height) {
        const floatv nx = VLOAD(normal + i);
        const floatv ny = VLOAD(normal + (size_t)width * height + i);
        if (all_lanes((nx >= 0.0f) & (nx <= 1.0f) & (ny >= -1.0f) & (ny <= 1.0f))) {
            const floatv s = VLOAD(strength + i);
            const intv xi = (intv)(x0) + LANE_INDEX;
            const floatv xs = TO_FLOATV(xi), ys = (floatv)((float)y);
            intv keep = (s > 0.0f) & (s >= floor);
            for (int r = 1; r <= NMS_RADIUS; ++r) {
                const floatv fwd = bilinear_near(strength + i, width, xs + r * nx,
                                                 ys + r * ny, xi, y, 0, r);
                const floatv bwd = bilinear_near(strength + i, width, xs - r * nx,
                                                 ys - r * ny, xi, y, -r, r);
                keep = keep & (s > fwd) & (s >= bwd);
            }
            const floatv u = (s - lo) / span;
            VSTORE(keep ? u : (floatv)(0.0f), nms + i);
            VSTORE(u, unit + i);
            return;
        }
    }
    for (int x = x0; x < min_i(x0 + VX, width); ++x)
        nms_pixel(strength, normal, nms, unit, x, y, width, height, floor, lo, span);
}
#endif

// DC mask window step: a pixel is zeroed when it is among the bottom
// `drop` values of the (2·radius+1)² window centred on it, i.e. when at most
// `drop` window values (itself included) are <= it.  Ties at the cut are
// kept, so a flat plateau survives.  Symmetric borders.
__kernel void rank_drop(__global const float *src, __global float *dst,
                        const int width, const int height, const int radius,
                        const int drop)
{
    const int x = get_global_id(0);
    const int y = get_global_id(1);
    if (x >= width || y >= height) return;
    const float v = src[(size_t)y * width + x];
    if (v == 0.0f) {  // zero either way; most of a thresholded map
        dst[(size_t)y * width + x] = 0.0f;
        return;
    }
    int below = 0;
    if (x >= radius && x + radius < width && y >= radius && y + radius < height) {
        // inside: the window without reflections (mirror's divisions per tap
        // were most of the kernel's time)
        for (int dy = -radius; dy <= radius; ++dy) {
            __global const float *row = src + (size_t)(y + dy) * width + x;
            for (int dx = -radius; dx <= radius; ++dx) below += row[dx] <= v;
        }
    } else {
        for (int dy = -radius; dy <= radius; ++dy) {
            const int yy = mirror(y + dy, height);
            for (int dx = -radius; dx <= radius; ++dx)
                below += src[(size_t)yy * width + mirror(x + dx, width)] <= v;
        }
    }
    dst[(size_t)y * width + x] = below > drop ? v : 0.0f;
}
