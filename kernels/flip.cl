/*
 * FLIP (LDR) error map, following NVIDIA's reference implementation
 * (Andersson et al. 2020, "FLIP: A Difference Evaluator for Alternating
 * Images"; shared/docs/flip.md lists every constant used below).
 *
 * Three launches per image pair:
 *
 *   flip_horizontal  sRGB -> linear RGB -> XYZ -> YCxCz for both images,
 *                    into a local-memory row tile with a clamp-to-edge halo;
 *                    then the horizontal 1-D passes of
 *                      - the contrast sensitivity filters (Y, Cx, and the two
 *                        Gaussians of Cz), and
 *                      - the feature filters g, dg, ddg on the unfiltered
 *                        luminance y = Y' * (1/116) + 16/116.
 *                    Writes 14 planes (7 per image) of row pitch `pitch`.
 *   flip_vertical    The vertical passes, then the colour pipeline (YCxCz ->
 *                    linear RGB, clamp, CIELAB, Hunt, HyAB, re-mapping), the
 *                    feature difference and FLIP = dEc^(1 - dEf).  Writes the
 *                    map and one partial sum per work-group for the mean.
 *   flip_reduce      One work-group adds the partial sums.
 *
 * Every work-item handles VW horizontally adjacent pixels with floatVW
 * arithmetic (VW = 8 on CPUs, where the vector lanes are the SIMD lanes;
 * VW = 1 on GPUs).  Row padding: the planes and the work grid cover
 * `pitch` >= W columns (a multiple of LOCAL_X * VW); the columns past W hold
 * finite filler and are never written to the map or counted in the mean.
 *
 * Build options (set by pvgcl/metrics/_flip.py):
 *   CSF_RADIUS      radius of the CSF filters, ceil(3 sqrt(0.04 / 2 pi^2) ppd)
 *   FEATURE_RADIUS  radius of the feature filters, ceil(3 * 0.5 * 0.082 ppd)
 *   LOCAL_X         work-group width (work-items) of the first two kernels,
 *                   a power of two
 *   VW              pixels per work-item in a row: 1, 4, 8 or 16
 *   ROWS            rows per work-item in flip_vertical (register blocking)
 *   REDUCE_X        work-group size of flip_reduce, a power of two
 *
 *   CSF_WEIGHTS, FEATURE_WEIGHTS  the filter weights (see below)
 *   HAVE_FP64       the device has doubles: powers rounded like powf
 *   INLINE_VECTOR_OPS  load vectors by pointer casts (set by the host on CPU devices)
 *
 * Exactness: every operation is the reference's, in its order, in float32,
 * contraction off and no relaxed math, so most pixels agree bit for bit
 * with NVIDIA's flip-evaluator (measured: >= 98.9% on portraits).
 */

/* The reference is plain float arithmetic, one rounding per operation:
   no fused multiply-adds, so that filtered flat regions, where the feature
   detectors return rounding noise that the sqrt in dEf amplifies, round
   alike. */
#pragma OPENCL FP_CONTRACT OFF

#ifdef HAVE_FP64
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#endif

#define CSF_TAPS (2 * CSF_RADIUS + 1)

/* The filter weights, as hexadecimal float literals (exact), so that the
   unrolled loops multiply by immediates:
     CSF_WEIGHTS      4 x CSF_TAPS: Y, Cx, Cz (first), Cz (second)
     FEATURE_WEIGHTS  3 x FEATURE_TAPS: g, dg, ddg */
__constant float csf[4 * (2 * CSF_RADIUS + 1)] = { CSF_WEIGHTS };
__constant float feat[3 * (2 * FEATURE_RADIUS + 1)] = { FEATURE_WEIGHTS };
#define FEATURE_TAPS (2 * FEATURE_RADIUS + 1)
#define HALO (CSF_RADIUS > FEATURE_RADIUS ? CSF_RADIUS : FEATURE_RADIUS)
#define SPAN (LOCAL_X * VW)                       /* pixels per work-group row */
#define TILE (((SPAN + 2 * HALO) + VW - 1) / VW * VW)

/* Planes of the intermediate buffer, per image k at 7k + PLANE_*. */
#define PLANE_Y 0      /* Y'  (*) csf_Y            */
#define PLANE_CX 1     /* Cx  (*) csf_Cx           */
#define PLANE_CZ1 2    /* Cz  (*) csf_Cz, first    */
#define PLANE_CZ2 3    /* Cz  (*) csf_Cz, second   */
#define PLANE_G 4      /* y   (*) g                */
#define PLANE_DG 5     /* y   (*) dg               */
#define PLANE_DDG 6    /* y   (*) ddg              */
#define PLANES_PER_IMAGE 7

/* ---------------------------------------------------------------------- */
/* floatV: VW pixels of one row                                            */
/* ---------------------------------------------------------------------- */

#if VW == 1
#define floatV float
#define intV int
#define doubleV double
#define CONVERT_DOUBLEV convert_double
#define CONVERT_FLOATV convert_float
#define LANE_INDEX 0
#define HSUM(v) (v)
#elif VW == 4
#define floatV float4
#define intV int4
#define doubleV double4
#define CONVERT_DOUBLEV convert_double4
#define CONVERT_FLOATV convert_float4
#define VLOAD vload4
#define VSTORE vstore4
#define LANE_INDEX ((int4)(0, 1, 2, 3))
#define HSUM(v) (((v).s0 + (v).s1) + ((v).s2 + (v).s3))
#elif VW == 8
#define floatV float8
#define intV int8
#define doubleV double8
#define CONVERT_DOUBLEV convert_double8
#define CONVERT_FLOATV convert_float8
#define VLOAD vload8
#define VSTORE vstore8
#define LANE_INDEX ((int8)(0, 1, 2, 3, 4, 5, 6, 7))
#define HSUM(v) ((((v).s0 + (v).s1) + ((v).s2 + (v).s3)) + (((v).s4 + (v).s5) + ((v).s6 + (v).s7)))
#elif VW == 16
#define floatV float16
#define intV int16
#define doubleV double16
#define CONVERT_DOUBLEV convert_double16
#define CONVERT_FLOATV convert_float16
#define VLOAD vload16
#define VSTORE vstore16
#define LANE_INDEX ((int16)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15))
#define HSUM8(v) ((((v).s0 + (v).s1) + ((v).s2 + (v).s3)) + (((v).s4 + (v).s5) + ((v).s6 + (v).s7)))
#define HSUM(v) (HSUM8((v).lo) + HSUM8((v).hi))
#else
#error "VW must be 1, 4, 8 or 16"
#endif

/* LOADV(AS, p) / STOREV(AS, v, p): VW floats at any float-aligned address p
   in address space AS.  With -DINLINE_VECTOR_OPS (set by the host for CPU
   devices, where unaligned vector moves are native, and where PoCL does not
   inline vloadN) through a vector type of float alignment, which compiles to
   plain vector moves; otherwise through vloadN/vstoreN. */
#if VW == 1
#define LOADV(AS, p) (*(p))
#define STOREV(AS, v, p) (*(p) = (v))
#elif defined(INLINE_VECTOR_OPS)
typedef floatV floatV_unaligned __attribute__((aligned(4)));
#define LOADV(AS, p) (*(AS const floatV_unaligned *)(p))
#define STOREV(AS, v, p) (*(AS floatV_unaligned *)(p) = (v))
#else
#define LOADV(AS, p) VLOAD(0, (p))
#define STOREV(AS, v, p) VSTORE((v), 0, (p))
#endif

#define SPLAT(c) ((floatV)(c))

inline int clamp_index(int i, int lo, int hi)
{
    return i < lo ? lo : (i > hi ? hi : i);
}

inline floatV clamp01(floatV v)
{
    v = (v < SPLAT(0.0f)) ? SPLAT(0.0f) : v;
    return (v > SPLAT(1.0f)) ? SPLAT(1.0f) : v;
}

/* ---------------------------------------------------------------------- */
/* Colour spaces                                                           */
/* ---------------------------------------------------------------------- */

/* D65 reference white and its inverse. */
#define WHITE_X 0.950428545f
#define WHITE_Z 1.088900371f
#define INV_WHITE_X 1.052156925f
#define INV_WHITE_Z 0.918357670f

/* Linear RGB -> XYZ (rows of the reference's matrix). */
#define M11 (10135552.0f / 24577794.0f)
#define M12 (8788810.0f / 24577794.0f)
#define M13 (4435075.0f / 24577794.0f)
#define M21 (2613072.0f / 12288897.0f)
#define M22 (8788810.0f / 12288897.0f)
#define M23 (887015.0f / 12288897.0f)
#define M31 (1425312.0f / 73733382.0f)
#define M32 (8788810.0f / 73733382.0f)
#define M33 (70074185.0f / 73733382.0f)

/* The reference's powf(x, e), x >= 0.  Where the result feeds a
   difference of nearly equal values (the luminance of flat regions before
   the feature detectors, CIELAB of nearly equal colours), it must round like
   powf: with fp64 it is evaluated in double and rounded once, which agrees
   with a correctly rounded powf; without fp64 it is exp(e log x) in float,
   a few ulp.  0^0 = 1 as in powf.  (PoCL's vector pow() is also a few ulp,
   and slow.) */
inline floatV pow_ref(floatV x, float e)
{
#ifdef HAVE_FP64
    const floatV r = CONVERT_FLOATV(exp((double)e * log(CONVERT_DOUBLEV(x))));
#else
    const floatV r = exp(e * log(x));
#endif
    return (e == 0.0f) ? SPLAT(1.0f) : r;
}

/* As pow_ref, for a per-pixel exponent. */
inline floatV pow_ref_v(floatV x, floatV e)
{
#ifdef HAVE_FP64
    const floatV r = CONVERT_FLOATV(exp(CONVERT_DOUBLEV(e) * log(CONVERT_DOUBLEV(x))));
#else
    const floatV r = exp(e * log(x));
#endif
    return (e == SPLAT(0.0f)) ? SPLAT(1.0f) : r;
}

inline floatV srgb_to_linear(floatV c)
{
    floatV v = (c <= SPLAT(0.04045f)) ? c / 12.92f : pow_ref((c + 0.055f) / 1.055f, 2.4f);
    return clamp01(v);
}

/* sRGB triple -> YCxCz (Y' = 116 Y - 16, white-normalised). */
inline void srgb_to_ycxcz(floatV r, floatV g, floatV b, floatV *yy, floatV *cx, floatV *cz)
{
    r = srgb_to_linear(r);
    g = srgb_to_linear(g);
    b = srgb_to_linear(b);
    floatV x = (M11 * r + M12 * g + M13 * b) * INV_WHITE_X;
    floatV y = M21 * r + M22 * g + M23 * b;
    floatV z = (M31 * r + M32 * g + M33 * b) * INV_WHITE_Z;
    *yy = 116.0f * y - 16.0f;
    *cx = 500.0f * (x - y);
    *cz = 200.0f * (y - z);
}

inline floatV lab_f(floatV t)
{
    const float delta = 6.0f / 29.0f;
    const float delta_cube = delta * delta * delta;
    const float factor = 1.0f / (3.0f * delta * delta);
    const float term = 4.0f / 29.0f;
    return (t > SPLAT(delta_cube)) ? pow_ref(t, 1.0f / 3.0f) : factor * t + term;
}

/* Filtered YCxCz -> XYZ -> linear RGB, clamped -> XYZ -> CIELAB -> Hunt. */
inline void filtered_to_hunt_lab(floatV fy, floatV fcx, floatV fcz,
                                 floatV *l, floatV *a, floatV *b)
{
    floatV yn = (fy + 16.0f) / 116.0f;
    floatV x = (yn + fcx / 500.0f) * WHITE_X;
    floatV y = yn;
    floatV z = (yn - fcz / 200.0f) * WHITE_Z;

    floatV r = clamp01( 3.241003275f * x - 1.537398934f * y - 0.498615861f * z);
    floatV g = clamp01(-0.969224334f * x + 1.875930071f * y + 0.041554224f * z);
    floatV bl = clamp01(0.055639423f * x - 0.204011202f * y + 1.057148933f * z);

    floatV fx = lab_f((M11 * r + M12 * g + M13 * bl) * INV_WHITE_X);
    floatV fyy = lab_f(M21 * r + M22 * g + M23 * bl);
    floatV fz = lab_f((M31 * r + M32 * g + M33 * bl) * INV_WHITE_Z);

    floatV lightness = 116.0f * fyy - 16.0f;
    *l = lightness;
    *a = 0.01f * lightness * (500.0f * (fx - fyy));   /* Hunt adjustment */
    *b = 0.01f * lightness * (200.0f * (fyy - fz));
}

/* ---------------------------------------------------------------------- */
/* FLIP parameters                                                         */
/* ---------------------------------------------------------------------- */

#define QC 0.7f          /* exponent of the colour difference               */
#define PT 0.95f         /* share of [0, 1] for differences below pc * cmax  */
/* The feature difference exponent qf = 1/2 is a sqrt() below. */
#define INV_SQRT2 0.70710678118654752f

/* ---------------------------------------------------------------------- */
/* Pass 1: colour transform + horizontal filters                           */
/* ---------------------------------------------------------------------- */

/* Load VW interleaved RGB pixels starting at column xs (clamped per lane). */
__attribute__((always_inline)) inline void load_rgb(__global const float *row, int xs, int width,
                     floatV *r, floatV *g, floatV *b)
{
    float pr[VW], pg[VW], pb[VW];
#pragma unroll
    for (int j = 0; j < VW; j++) {
        const int x = clamp_index(xs + j, 0, width - 1);
        pr[j] = row[3 * x];
        pg[j] = row[3 * x + 1];
        pb[j] = row[3 * x + 2];
    }
#if VW == 1
    *r = pr[0]; *g = pg[0]; *b = pb[0];
#else
    *r = LOADV(__private, pr); *g = LOADV(__private, pg); *b = LOADV(__private, pb);
#endif
}

__kernel __attribute__((reqd_work_group_size(LOCAL_X, 1, 1)))
void flip_horizontal(__global const float *reference,   /* H x W x 3 sRGB */
                     __global const float *test,        /* H x W x 3 sRGB */
                     __global float *planes,            /* 14 x H x pitch */
                     const int width, const int height, const int pitch)
{
    /* Per image: Y', Cx, Cz and y = Y' / 116 + 16 / 116 of the row segment
       [x0 - HALO, x0 + SPAN + HALO), clamped to the image. */
    __local float tile[2][4][TILE];

    const int lx = get_local_id(0);
    const int x0 = get_group_id(0) * SPAN;
    const int y = get_global_id(1);
    const size_t in_row = (size_t)y * width * 3;

    for (int i = lx * VW; i < TILE; i += LOCAL_X * VW) {
        for (int k = 0; k < 2; k++) {
            floatV r, g, b, yy, cx, cz;
            load_rgb(((k == 0) ? reference : test) + in_row, x0 - HALO + i, width, &r, &g, &b);
            srgb_to_ycxcz(r, g, b, &yy, &cx, &cz);
            STOREV(__local, yy, &tile[k][0][i]);
            STOREV(__local, cx, &tile[k][1][i]);
            STOREV(__local, cz, &tile[k][2][i]);
            STOREV(__local, yy * (1.0f / 116.0f) + (16.0f / 116.0f), &tile[k][3][i]);
        }
    }
    barrier(CLK_LOCAL_MEM_FENCE);

    const size_t plane_stride = (size_t)height * pitch;
    const int t0 = lx * VW + HALO;                 /* tile index of this item's first pixel */
    __global float *out = planes + (size_t)y * pitch + x0 + lx * VW;

    for (int k = 0; k < 2; k++) {
        floatV s_y = 0.0f, s_cx = 0.0f, s_cz1 = 0.0f, s_cz2 = 0.0f;
#pragma unroll
        for (int i = 0; i < CSF_TAPS; i++) {
            const int t = t0 - CSF_RADIUS + i;
            const floatV cz = LOADV(__local, &tile[k][2][t]);
            s_y += csf[i] * LOADV(__local, &tile[k][0][t]);
            s_cx += csf[CSF_TAPS + i] * LOADV(__local, &tile[k][1][t]);
            s_cz1 += csf[2 * CSF_TAPS + i] * cz;
            s_cz2 += csf[3 * CSF_TAPS + i] * cz;
        }
        floatV s_g = 0.0f, s_dg = 0.0f, s_ddg = 0.0f;
#pragma unroll
        for (int i = 0; i < FEATURE_TAPS; i++) {
            const floatV v = LOADV(__local, &tile[k][3][t0 - FEATURE_RADIUS + i]);
            s_g += feat[i] * v;
            s_dg += feat[FEATURE_TAPS + i] * v;
            s_ddg += feat[2 * FEATURE_TAPS + i] * v;
        }
        __global float *p = out + (size_t)(PLANES_PER_IMAGE * k) * plane_stride;
        STOREV(__global, s_y, p + PLANE_Y * plane_stride);
        STOREV(__global, s_cx, p + PLANE_CX * plane_stride);
        STOREV(__global, s_cz1, p + PLANE_CZ1 * plane_stride);
        STOREV(__global, s_cz2, p + PLANE_CZ2 * plane_stride);
        STOREV(__global, s_g, p + PLANE_G * plane_stride);
        STOREV(__global, s_dg, p + PLANE_DG * plane_stride);
        STOREV(__global, s_ddg, p + PLANE_DDG * plane_stride);
    }
}

/* ---------------------------------------------------------------------- */
/* Pass 2: vertical filters, colour and feature differences, FLIP          */
/* ---------------------------------------------------------------------- */

/* FLIP of one floatV of pixels from the two images' filtered values. */
inline floatV flip_value(floatV l0, floatV a0, floatV b0, floatV l1, floatV a1, floatV b1,
                         floatV edge0, floatV point0, floatV edge1, floatV point1,
                         float cmax, float pccmax)
{
    /* Colour difference: HyAB^qc re-mapped to [0, 1]. */
    const floatV da = a0 - a1;
    const floatV db = b0 - b1;
    const floatV hyab = fabs(l0 - l1) + sqrt(da * da + db * db);
    const floatV dec0 = pow_ref(hyab, QC);
    const floatV dec = (dec0 < SPLAT(pccmax))
        ? dec0 * (PT / pccmax)
        : PT + ((dec0 - pccmax) / (cmax - pccmax)) * (1.0f - PT);

    /* Feature difference: (max(|d edge|, |d point|) / sqrt 2)^qf, qf = 1/2. */
    const floatV fdiff = fmax(fabs(edge0 - edge1), fabs(point0 - point1));
    const floatV def = sqrt(fdiff * INV_SQRT2);

    return pow_ref_v(dec, 1.0f - def);
}

/*
 * Each work-item computes ROWS vertically adjacent floatVs (register
 * blocking: every plane row it loads feeds up to ROWS outputs).
 */
__kernel __attribute__((reqd_work_group_size(LOCAL_X, 1, 1)))
void flip_vertical(__global const float *planes,        /* 14 x H x pitch */
                   __global float *error_map,           /* H x W          */
                   __global const uchar *mask,          /* H x W, or dummy */
                   const int use_mask,
                   __global float *partial,             /* one per group  */
                   const float cmax, const float pccmax,
                   const int width, const int height, const int pitch)
{
    __local float sum_scratch[LOCAL_X];

    const int lx = get_local_id(0);
    const int x = get_global_id(0) * VW;
    const int y0 = get_global_id(1) * ROWS;
    const size_t plane_stride = (size_t)height * pitch;

    floatV lab_l[2][ROWS], lab_a[2][ROWS], lab_b[2][ROWS], edge[2][ROWS], point[2][ROWS];

#pragma unroll
    for (int k = 0; k < 2; k++) {
        __global const float *p = planes + (size_t)(PLANES_PER_IMAGE * k) * plane_stride + x;

        /* CSF, vertical pass: input row y0 - CSF_RADIUS + j feeds output
           row o with tap j - o. */
        floatV s_y[ROWS], s_cx[ROWS], s_cz1[ROWS], s_cz2[ROWS];
#pragma unroll
        for (int o = 0; o < ROWS; o++)
            s_y[o] = s_cx[o] = s_cz1[o] = s_cz2[o] = 0.0f;
#pragma unroll
        for (int j = 0; j < ROWS + 2 * CSF_RADIUS; j++) {
            __global const float *q = p + (size_t)clamp_index(y0 - CSF_RADIUS + j, 0, height - 1) * pitch;
            const floatV v_y = LOADV(__global, q + PLANE_Y * plane_stride);
            const floatV v_cx = LOADV(__global, q + PLANE_CX * plane_stride);
            const floatV v_cz1 = LOADV(__global, q + PLANE_CZ1 * plane_stride);
            const floatV v_cz2 = LOADV(__global, q + PLANE_CZ2 * plane_stride);
#pragma unroll
            for (int o = 0; o < ROWS; o++) {
                const int i = j - o;
                if (i >= 0 && i < CSF_TAPS) {
                    s_y[o] += csf[i] * v_y;
                    s_cx[o] += csf[CSF_TAPS + i] * v_cx;
                    s_cz1[o] += csf[2 * CSF_TAPS + i] * v_cz1;
                    s_cz2[o] += csf[3 * CSF_TAPS + i] * v_cz2;
                }
            }
        }
#pragma unroll
        for (int o = 0; o < ROWS; o++)
            filtered_to_hunt_lab(s_y[o], s_cx[o], s_cz1[o] + s_cz2[o],
                                 &lab_l[k][o], &lab_a[k][o], &lab_b[k][o]);

        /* Features, vertical pass. */
        floatV dx[ROWS], dy[ROWS], ddx[ROWS], ddy[ROWS];
#pragma unroll
        for (int o = 0; o < ROWS; o++)
            dx[o] = dy[o] = ddx[o] = ddy[o] = 0.0f;
#pragma unroll
        for (int j = 0; j < ROWS + 2 * FEATURE_RADIUS; j++) {
            __global const float *q = p + (size_t)clamp_index(y0 - FEATURE_RADIUS + j, 0, height - 1) * pitch;
            const floatV v_g = LOADV(__global, q + PLANE_G * plane_stride);
            const floatV v_dg = LOADV(__global, q + PLANE_DG * plane_stride);
            const floatV v_ddg = LOADV(__global, q + PLANE_DDG * plane_stride);
#pragma unroll
            for (int o = 0; o < ROWS; o++) {
                const int i = j - o;
                if (i >= 0 && i < FEATURE_TAPS) {
                    const float g = feat[i];
                    dx[o] += g * v_dg;
                    ddx[o] += g * v_ddg;
                    dy[o] += feat[FEATURE_TAPS + i] * v_g;
                    ddy[o] += feat[2 * FEATURE_TAPS + i] * v_g;
                }
            }
        }
#pragma unroll
        for (int o = 0; o < ROWS; o++) {
            edge[k][o] = sqrt(dx[o] * dx[o] + dy[o] * dy[o]);
            point[k][o] = sqrt(ddx[o] * ddx[o] + ddy[o] * ddy[o]);
        }
    }

    /* Lanes inside the image (and the mask) count towards the mean. */
    const floatV in_row = (x + VW <= width) ? SPLAT(1.0f)
        : ((LANE_INDEX < (intV)(width - x)) ? SPLAT(1.0f) : SPLAT(0.0f));
    floatV kept = 0.0f;
#pragma unroll
    for (int o = 0; o < ROWS; o++) {
        const int y = y0 + o;
        const floatV flip = flip_value(lab_l[0][o], lab_a[0][o], lab_b[0][o],
                                       lab_l[1][o], lab_a[1][o], lab_b[1][o],
                                       edge[0][o], point[0][o], edge[1][o], point[1][o],
                                       cmax, pccmax);
        if (y < height) {
            const size_t out = (size_t)y * width + x;
            if (x + VW <= width) {
                STOREV(__global, flip, error_map + out);
            } else {
                float lanes[VW];
                STOREV(__private, flip, lanes);
                for (int j = 0; j < VW && x + j < width; j++)
                    error_map[out + j] = lanes[j];
            }
            floatV keep = in_row;
            if (use_mask) {
                float m[VW];
                for (int j = 0; j < VW; j++)
                    m[j] = (x + j < width && mask[out + j]) ? 1.0f : 0.0f;
#if VW == 1
                keep = m[0];
#else
                keep = LOADV(__private, m);
#endif
            }
            kept += (keep > SPLAT(0.0f)) ? flip : SPLAT(0.0f);
        }
    }

    /* Work-group partial sum for the mean; the host knows the count. */
    sum_scratch[lx] = HSUM(kept);
    barrier(CLK_LOCAL_MEM_FENCE);
    for (int step = LOCAL_X / 2; step > 0; step >>= 1) {
        if (lx < step)
            sum_scratch[lx] += sum_scratch[lx + step];
        barrier(CLK_LOCAL_MEM_FENCE);
    }
    if (lx == 0)
        partial[(size_t)get_group_id(1) * get_num_groups(0) + get_group_id(0)] = sum_scratch[0];
}

/* ---------------------------------------------------------------------- */
/* Pass 3: add the partial sums (one work-group of REDUCE_X items)         */
/* ---------------------------------------------------------------------- */

__kernel __attribute__((reqd_work_group_size(REDUCE_X, 1, 1)))
void flip_reduce(__global const float *partial, const int n_partial,
                 __global float *result)                 /* one float: the sum */
{
    __local float sum_scratch[REDUCE_X];
    const int lx = get_local_id(0);
    float s = 0.0f;
    for (int i = lx; i < n_partial; i += REDUCE_X)
        s += partial[i];
    sum_scratch[lx] = s;
    barrier(CLK_LOCAL_MEM_FENCE);
    for (int step = REDUCE_X / 2; step > 0; step >>= 1) {
        if (lx < step)
            sum_scratch[lx] += sum_scratch[lx + step];
        barrier(CLK_LOCAL_MEM_FENCE);
    }
    if (lx == 0)
        result[0] = sum_scratch[0];
}
