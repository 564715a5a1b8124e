// Square-window median filter, clamp-to-edge borders.
//
// Build with -DRADIUS=r (window (2r+1)², r >= 1).  The window is gathered into
// a private array whose size is known at compile time, then the middle element
// is found with Wirth's in-place selection (expected ~2·N comparisons, no
// histogram, works for any float values).  The result is an element of the
// window, so it matches a reference median bit for bit.
//
// Layout: src/dst are H×W×C interleaved float32 (C = channels, 1 for a single
// plane); one work-item per (x, y, c).  Sizes are arguments so the same
// binary serves every image.

#ifndef RADIUS
#error "build with -DRADIUS=<r>"
#endif

#define WINDOW (2 * RADIUS + 1)
#define COUNT (WINDOW * WINDOW)
#define MIDDLE (COUNT / 2)

__kernel void median_filter(__global const float *src,
                            __global float *dst,
                            const int width,
                            const int height,
                            const int channels)
{
    const int x = get_global_id(0);
    const int y = get_global_id(1);
    const int c = get_global_id(2);
    if (x >= width || y >= height || c >= channels)
        return;

    float v[COUNT];
    int n = 0;
    for (int dy = -RADIUS; dy <= RADIUS; ++dy) {
        const int yy = clamp(y + dy, 0, height - 1);
        __global const float *row = src + ((size_t)yy * (size_t)width) * (size_t)channels + c;
        for (int dx = -RADIUS; dx <= RADIUS; ++dx) {
            const int xx = clamp(x + dx, 0, width - 1);
            v[n++] = row[(size_t)xx * (size_t)channels];
        }
    }

    // Wirth's selection: partition around v[MIDDLE] until it holds the element
    // of rank MIDDLE.  The pivot stays inside [lo, hi], so both scans stop.
    int lo = 0;
    int hi = COUNT - 1;
    while (lo < hi) {
        const float pivot = v[MIDDLE];
        int i = lo;
        int j = hi;
        do {
            while (v[i] < pivot) ++i;
            while (pivot < v[j]) --j;
            if (i <= j) {
                const float t = v[i];
                v[i] = v[j];
                v[j] = t;
                ++i;
                --j;
            }
        } while (i <= j);
        if (j < MIDDLE) lo = i;
        if (MIDDLE < i) hi = j;
    }
    dst[((size_t)y * (size_t)width + (size_t)x) * (size_t)channels + c] = v[MIDDLE];
}

// ---------------------------------------------------------------------------
// Branch-free variant for CPU devices (PoCL), used for small radii.
//
// Wirth's selection above branches on the data, so a CPU OpenCL compiler
// cannot run neighbouring work-items in SIMD lanes, and the window lives in
// memory.  Here every step is a fixed sequence of compare-exchanges (min,
// max) on compile-time indices: the window stays in registers and PoCL
// vectorises across work-items.
//
// 1. Sort each column of the window, then each row (Batcher merge-exchange
//    networks; the row networks are pruned to the outputs step 2 keeps).
//    Sorting the rows of a column-sorted matrix keeps the columns
//    sorted, so the element at (row i, column j) has at least (i+1)(j+1)
//    elements <= it and (K-i)(K-j) elements >= it (ties broken by position
//    consistently with both orders).
// 2. An element with more than MIDDLE elements on one side cannot have rank
//    MIDDLE: drop it.  The two dropped sets mirror each other under
//    (i, j) -> (K-1-i, K-1-j), so as many are dropped below as above and the
//    answer is the median of the remaining candidates (13 of 25 at r = 2,
//    73 of 121 at r = 5).
// 3. Run the part of a merge-exchange sorting network on the candidates that
//    decides its middle output (568 of the network's compare-exchanges
//    at r = 5, against ~1370 for a forgetful selection).
//
// Every result is an element of the window: identical to the reference.
// The code is straight-line and grows as r^4, so it is generated (and
// compiled) only up to MAX_NETWORK_RADIUS; larger windows use Wirth above.

#define MAX_NETWORK_RADIUS 5

// Compare-exchange.  A plain comparison, not fmin/fmax: PoCL implements those
// as NaN-aware library calls that the vectoriser does not see through (7x
// slower at r = 2); inputs are checked finite on the host.
#define CE(a, b) { const float lo_ = (b) < (a) ? (b) : (a); b = (b) < (a) ? (a) : (b); a = lo_; }

#if RADIUS <= MAX_NETWORK_RADIUS

// BEGIN GENERATED NETWORKS
// Written by tests/test_filters.py (network_source); do not edit by hand.
#if RADIUS == 1
#define CANDIDATES 3
#define SORT_COLUMN(j) \
CE(v[0][j], v[2][j]) CE(v[0][j], v[1][j]) CE(v[1][j], v[2][j]) \

#define SORT_ROWS \
CE(v[0][0], v[0][2]) CE(v[0][0], v[0][1]) CE(v[0][1], v[0][2]) CE(v[1][0], v[1][2]) CE(v[1][0], v[1][1]) CE(v[1][1], v[1][2]) \
CE(v[2][0], v[2][2]) CE(v[2][0], v[2][1]) \

#define GATHER \
cand[0] = v[0][2]; cand[1] = v[1][1]; cand[2] = v[2][0]; \

#define SELECT \
CE(cand[0], cand[2]) CE(cand[0], cand[1]) CE(cand[1], cand[2]) \

#elif RADIUS == 2
#define CANDIDATES 13
#define SORT_COLUMN(j) \
CE(v[0][j], v[4][j]) CE(v[0][j], v[2][j]) CE(v[1][j], v[3][j]) CE(v[2][j], v[4][j]) CE(v[0][j], v[1][j]) CE(v[2][j], v[3][j]) \
CE(v[1][j], v[4][j]) CE(v[1][j], v[2][j]) CE(v[3][j], v[4][j]) \

#define SORT_ROWS \
CE(v[0][0], v[0][4]) CE(v[0][0], v[0][2]) CE(v[0][1], v[0][3]) CE(v[0][2], v[0][4]) CE(v[0][0], v[0][1]) CE(v[0][2], v[0][3]) \
CE(v[0][1], v[0][4]) CE(v[0][3], v[0][4]) CE(v[1][0], v[1][4]) CE(v[1][0], v[1][2]) CE(v[1][1], v[1][3]) CE(v[1][2], v[1][4]) \
CE(v[1][0], v[1][1]) CE(v[1][2], v[1][3]) CE(v[1][1], v[1][4]) CE(v[1][1], v[1][2]) CE(v[1][3], v[1][4]) CE(v[2][0], v[2][4]) \
CE(v[2][0], v[2][2]) CE(v[2][1], v[2][3]) CE(v[2][2], v[2][4]) CE(v[2][0], v[2][1]) CE(v[2][2], v[2][3]) CE(v[2][1], v[2][4]) \
CE(v[2][1], v[2][2]) CE(v[2][3], v[2][4]) CE(v[3][0], v[3][4]) CE(v[3][0], v[3][2]) CE(v[3][1], v[3][3]) CE(v[3][2], v[3][4]) \
CE(v[3][0], v[3][1]) CE(v[3][2], v[3][3]) CE(v[3][1], v[3][4]) CE(v[3][1], v[3][2]) CE(v[4][0], v[4][4]) CE(v[4][0], v[4][2]) \
CE(v[4][1], v[4][3]) CE(v[4][2], v[4][4]) CE(v[4][0], v[4][1]) CE(v[4][2], v[4][3]) CE(v[4][1], v[4][4]) CE(v[4][1], v[4][2]) \

#define GATHER \
cand[0] = v[0][3]; cand[1] = v[0][4]; cand[2] = v[1][2]; cand[3] = v[1][3]; cand[4] = v[1][4]; cand[5] = v[2][1]; \
cand[6] = v[2][2]; cand[7] = v[2][3]; cand[8] = v[3][0]; cand[9] = v[3][1]; cand[10] = v[3][2]; cand[11] = v[4][0]; \
cand[12] = v[4][1]; \

#define SELECT \
CE(cand[0], cand[8]) CE(cand[1], cand[9]) CE(cand[2], cand[10]) CE(cand[3], cand[11]) CE(cand[4], cand[12]) CE(cand[0], cand[4]) \
CE(cand[1], cand[5]) CE(cand[2], cand[6]) CE(cand[3], cand[7]) CE(cand[8], cand[12]) CE(cand[4], cand[8]) CE(cand[5], cand[9]) \
CE(cand[6], cand[10]) CE(cand[7], cand[11]) CE(cand[0], cand[2]) CE(cand[1], cand[3]) CE(cand[4], cand[6]) CE(cand[5], cand[7]) \
CE(cand[8], cand[10]) CE(cand[9], cand[11]) CE(cand[2], cand[8]) CE(cand[3], cand[9]) CE(cand[6], cand[12]) CE(cand[2], cand[4]) \
CE(cand[3], cand[5]) CE(cand[6], cand[8]) CE(cand[7], cand[9]) CE(cand[10], cand[12]) CE(cand[0], cand[1]) CE(cand[2], cand[3]) \
CE(cand[4], cand[5]) CE(cand[6], cand[7]) CE(cand[8], cand[9]) CE(cand[10], cand[11]) CE(cand[1], cand[8]) CE(cand[3], cand[10]) \
CE(cand[5], cand[12]) CE(cand[3], cand[6]) CE(cand[5], cand[8]) CE(cand[5], cand[6]) \

#elif RADIUS == 3
#define CANDIDATES 29
#define SORT_COLUMN(j) \
CE(v[0][j], v[4][j]) CE(v[1][j], v[5][j]) CE(v[2][j], v[6][j]) CE(v[0][j], v[2][j]) CE(v[1][j], v[3][j]) CE(v[4][j], v[6][j]) \
CE(v[2][j], v[4][j]) CE(v[3][j], v[5][j]) CE(v[0][j], v[1][j]) CE(v[2][j], v[3][j]) CE(v[4][j], v[5][j]) CE(v[1][j], v[4][j]) \
CE(v[3][j], v[6][j]) CE(v[1][j], v[2][j]) CE(v[3][j], v[4][j]) CE(v[5][j], v[6][j]) \

#define SORT_ROWS \
CE(v[0][0], v[0][4]) CE(v[0][1], v[0][5]) CE(v[0][2], v[0][6]) CE(v[0][0], v[0][2]) CE(v[0][1], v[0][3]) CE(v[0][4], v[0][6]) \
CE(v[0][2], v[0][4]) CE(v[0][3], v[0][5]) CE(v[0][0], v[0][1]) CE(v[0][2], v[0][3]) CE(v[0][4], v[0][5]) CE(v[0][1], v[0][4]) \
CE(v[0][3], v[0][6]) CE(v[0][3], v[0][4]) CE(v[0][5], v[0][6]) CE(v[1][0], v[1][4]) CE(v[1][1], v[1][5]) CE(v[1][2], v[1][6]) \
CE(v[1][0], v[1][2]) CE(v[1][1], v[1][3]) CE(v[1][4], v[1][6]) CE(v[1][2], v[1][4]) CE(v[1][3], v[1][5]) CE(v[1][0], v[1][1]) \
CE(v[1][2], v[1][3]) CE(v[1][4], v[1][5]) CE(v[1][1], v[1][4]) CE(v[1][3], v[1][6]) CE(v[1][3], v[1][4]) CE(v[1][5], v[1][6]) \
CE(v[2][0], v[2][4]) CE(v[2][1], v[2][5]) CE(v[2][2], v[2][6]) CE(v[2][0], v[2][2]) CE(v[2][1], v[2][3]) CE(v[2][4], v[2][6]) \
CE(v[2][2], v[2][4]) CE(v[2][3], v[2][5]) CE(v[2][0], v[2][1]) CE(v[2][2], v[2][3]) CE(v[2][4], v[2][5]) CE(v[2][1], v[2][4]) \
CE(v[2][3], v[2][6]) CE(v[2][1], v[2][2]) CE(v[2][3], v[2][4]) CE(v[2][5], v[2][6]) CE(v[3][0], v[3][4]) CE(v[3][1], v[3][5]) \
CE(v[3][2], v[3][6]) CE(v[3][0], v[3][2]) CE(v[3][1], v[3][3]) CE(v[3][4], v[3][6]) CE(v[3][2], v[3][4]) CE(v[3][3], v[3][5]) \
CE(v[3][0], v[3][1]) CE(v[3][2], v[3][3]) CE(v[3][4], v[3][5]) CE(v[3][1], v[3][4]) CE(v[3][3], v[3][6]) CE(v[3][1], v[3][2]) \
CE(v[3][3], v[3][4]) CE(v[3][5], v[3][6]) CE(v[4][0], v[4][4]) CE(v[4][1], v[4][5]) CE(v[4][2], v[4][6]) CE(v[4][0], v[4][2]) \
CE(v[4][1], v[4][3]) CE(v[4][4], v[4][6]) CE(v[4][2], v[4][4]) CE(v[4][3], v[4][5]) CE(v[4][0], v[4][1]) CE(v[4][2], v[4][3]) \
CE(v[4][4], v[4][5]) CE(v[4][1], v[4][4]) CE(v[4][3], v[4][6]) CE(v[4][1], v[4][2]) CE(v[4][3], v[4][4]) CE(v[5][0], v[5][4]) \
CE(v[5][1], v[5][5]) CE(v[5][2], v[5][6]) CE(v[5][0], v[5][2]) CE(v[5][1], v[5][3]) CE(v[5][4], v[5][6]) CE(v[5][2], v[5][4]) \
CE(v[5][3], v[5][5]) CE(v[5][0], v[5][1]) CE(v[5][2], v[5][3]) CE(v[5][4], v[5][5]) CE(v[5][1], v[5][4]) CE(v[5][3], v[5][6]) \
CE(v[5][1], v[5][2]) CE(v[5][3], v[5][4]) CE(v[6][0], v[6][4]) CE(v[6][1], v[6][5]) CE(v[6][2], v[6][6]) CE(v[6][0], v[6][2]) \
CE(v[6][1], v[6][3]) CE(v[6][4], v[6][6]) CE(v[6][2], v[6][4]) CE(v[6][3], v[6][5]) CE(v[6][0], v[6][1]) CE(v[6][2], v[6][3]) \
CE(v[6][4], v[6][5]) CE(v[6][1], v[6][4]) CE(v[6][1], v[6][2]) \

#define GATHER \
cand[0] = v[0][4]; cand[1] = v[0][5]; cand[2] = v[0][6]; cand[3] = v[1][3]; cand[4] = v[1][4]; cand[5] = v[1][5]; \
cand[6] = v[1][6]; cand[7] = v[2][2]; cand[8] = v[2][3]; cand[9] = v[2][4]; cand[10] = v[2][5]; cand[11] = v[2][6]; \
cand[12] = v[3][1]; cand[13] = v[3][2]; cand[14] = v[3][3]; cand[15] = v[3][4]; cand[16] = v[3][5]; cand[17] = v[4][0]; \
cand[18] = v[4][1]; cand[19] = v[4][2]; cand[20] = v[4][3]; cand[21] = v[4][4]; cand[22] = v[5][0]; cand[23] = v[5][1]; \
cand[24] = v[5][2]; cand[25] = v[5][3]; cand[26] = v[6][0]; cand[27] = v[6][1]; cand[28] = v[6][2]; \

#define SELECT \
CE(cand[0], cand[16]) CE(cand[1], cand[17]) CE(cand[2], cand[18]) CE(cand[3], cand[19]) CE(cand[4], cand[20]) CE(cand[5], cand[21]) \
CE(cand[6], cand[22]) CE(cand[7], cand[23]) CE(cand[8], cand[24]) CE(cand[9], cand[25]) CE(cand[10], cand[26]) CE(cand[11], cand[27]) \
CE(cand[12], cand[28]) CE(cand[0], cand[8]) CE(cand[1], cand[9]) CE(cand[2], cand[10]) CE(cand[3], cand[11]) CE(cand[4], cand[12]) \
CE(cand[5], cand[13]) CE(cand[6], cand[14]) CE(cand[7], cand[15]) CE(cand[16], cand[24]) CE(cand[17], cand[25]) CE(cand[18], cand[26]) \
CE(cand[19], cand[27]) CE(cand[20], cand[28]) CE(cand[8], cand[16]) CE(cand[9], cand[17]) CE(cand[10], cand[18]) CE(cand[11], cand[19]) \
CE(cand[12], cand[20]) CE(cand[13], cand[21]) CE(cand[14], cand[22]) CE(cand[15], cand[23]) CE(cand[0], cand[4]) CE(cand[1], cand[5]) \
CE(cand[2], cand[6]) CE(cand[3], cand[7]) CE(cand[8], cand[12]) CE(cand[9], cand[13]) CE(cand[10], cand[14]) CE(cand[11], cand[15]) \
CE(cand[16], cand[20]) CE(cand[17], cand[21]) CE(cand[18], cand[22]) CE(cand[19], cand[23]) CE(cand[24], cand[28]) CE(cand[4], cand[16]) \
CE(cand[5], cand[17]) CE(cand[6], cand[18]) CE(cand[7], cand[19]) CE(cand[12], cand[24]) CE(cand[13], cand[25]) CE(cand[14], cand[26]) \
CE(cand[15], cand[27]) CE(cand[4], cand[8]) CE(cand[5], cand[9]) CE(cand[6], cand[10]) CE(cand[7], cand[11]) CE(cand[12], cand[16]) \
CE(cand[13], cand[17]) CE(cand[14], cand[18]) CE(cand[15], cand[19]) CE(cand[20], cand[24]) CE(cand[21], cand[25]) CE(cand[22], cand[26]) \
CE(cand[23], cand[27]) CE(cand[0], cand[2]) CE(cand[1], cand[3]) CE(cand[4], cand[6]) CE(cand[5], cand[7]) CE(cand[8], cand[10]) \
CE(cand[9], cand[11]) CE(cand[12], cand[14]) CE(cand[13], cand[15]) CE(cand[16], cand[18]) CE(cand[17], cand[19]) CE(cand[20], cand[22]) \
CE(cand[21], cand[23]) CE(cand[24], cand[26]) CE(cand[25], cand[27]) CE(cand[2], cand[16]) CE(cand[3], cand[17]) CE(cand[6], cand[20]) \
CE(cand[7], cand[21]) CE(cand[10], cand[24]) CE(cand[11], cand[25]) CE(cand[14], cand[28]) CE(cand[2], cand[8]) CE(cand[3], cand[9]) \
CE(cand[6], cand[12]) CE(cand[7], cand[13]) CE(cand[10], cand[16]) CE(cand[11], cand[17]) CE(cand[14], cand[20]) CE(cand[15], cand[21]) \
CE(cand[18], cand[24]) CE(cand[19], cand[25]) CE(cand[22], cand[28]) CE(cand[2], cand[4]) CE(cand[3], cand[5]) CE(cand[6], cand[8]) \
CE(cand[7], cand[9]) CE(cand[10], cand[12]) CE(cand[11], cand[13]) CE(cand[14], cand[16]) CE(cand[15], cand[17]) CE(cand[18], cand[20]) \
CE(cand[19], cand[21]) CE(cand[22], cand[24]) CE(cand[23], cand[25]) CE(cand[26], cand[28]) CE(cand[0], cand[1]) CE(cand[2], cand[3]) \
CE(cand[4], cand[5]) CE(cand[6], cand[7]) CE(cand[8], cand[9]) CE(cand[10], cand[11]) CE(cand[12], cand[13]) CE(cand[14], cand[15]) \
CE(cand[16], cand[17]) CE(cand[18], cand[19]) CE(cand[20], cand[21]) CE(cand[22], cand[23]) CE(cand[24], cand[25]) CE(cand[26], cand[27]) \
CE(cand[1], cand[16]) CE(cand[3], cand[18]) CE(cand[5], cand[20]) CE(cand[7], cand[22]) CE(cand[9], cand[24]) CE(cand[11], cand[26]) \
CE(cand[13], cand[28]) CE(cand[7], cand[14]) CE(cand[9], cand[16]) CE(cand[11], cand[18]) CE(cand[13], cand[20]) CE(cand[11], cand[14]) \
CE(cand[13], cand[16]) CE(cand[13], cand[14]) \

#elif RADIUS == 4
#define CANDIDATES 47
#define SORT_COLUMN(j) \
CE(v[0][j], v[8][j]) CE(v[0][j], v[4][j]) CE(v[1][j], v[5][j]) CE(v[2][j], v[6][j]) CE(v[3][j], v[7][j]) CE(v[4][j], v[8][j]) \
CE(v[0][j], v[2][j]) CE(v[1][j], v[3][j]) CE(v[4][j], v[6][j]) CE(v[5][j], v[7][j]) CE(v[2][j], v[8][j]) CE(v[2][j], v[4][j]) \
CE(v[3][j], v[5][j]) CE(v[6][j], v[8][j]) CE(v[0][j], v[1][j]) CE(v[2][j], v[3][j]) CE(v[4][j], v[5][j]) CE(v[6][j], v[7][j]) \
CE(v[1][j], v[8][j]) CE(v[1][j], v[4][j]) CE(v[3][j], v[6][j]) CE(v[5][j], v[8][j]) CE(v[1][j], v[2][j]) CE(v[3][j], v[4][j]) \
CE(v[5][j], v[6][j]) CE(v[7][j], v[8][j]) \

#define SORT_ROWS \
CE(v[0][0], v[0][8]) CE(v[0][0], v[0][4]) CE(v[0][1], v[0][5]) CE(v[0][2], v[0][6]) CE(v[0][3], v[0][7]) CE(v[0][4], v[0][8]) \
CE(v[0][0], v[0][2]) CE(v[0][1], v[0][3]) CE(v[0][4], v[0][6]) CE(v[0][5], v[0][7]) CE(v[0][2], v[0][8]) CE(v[0][2], v[0][4]) \
CE(v[0][3], v[0][5]) CE(v[0][6], v[0][8]) CE(v[0][0], v[0][1]) CE(v[0][2], v[0][3]) CE(v[0][4], v[0][5]) CE(v[0][6], v[0][7]) \
CE(v[0][1], v[0][8]) CE(v[0][3], v[0][6]) CE(v[0][5], v[0][8]) CE(v[0][5], v[0][6]) CE(v[0][7], v[0][8]) CE(v[1][0], v[1][8]) \
CE(v[1][0], v[1][4]) CE(v[1][1], v[1][5]) CE(v[1][2], v[1][6]) CE(v[1][3], v[1][7]) CE(v[1][4], v[1][8]) CE(v[1][0], v[1][2]) \
CE(v[1][1], v[1][3]) CE(v[1][4], v[1][6]) CE(v[1][5], v[1][7]) CE(v[1][2], v[1][8]) CE(v[1][2], v[1][4]) CE(v[1][3], v[1][5]) \
CE(v[1][6], v[1][8]) CE(v[1][0], v[1][1]) CE(v[1][2], v[1][3]) CE(v[1][4], v[1][5]) CE(v[1][6], v[1][7]) CE(v[1][1], v[1][8]) \
CE(v[1][1], v[1][4]) CE(v[1][3], v[1][6]) CE(v[1][5], v[1][8]) CE(v[1][3], v[1][4]) CE(v[1][5], v[1][6]) CE(v[1][7], v[1][8]) \
CE(v[2][0], v[2][8]) CE(v[2][0], v[2][4]) CE(v[2][1], v[2][5]) CE(v[2][2], v[2][6]) CE(v[2][3], v[2][7]) CE(v[2][4], v[2][8]) \
CE(v[2][0], v[2][2]) CE(v[2][1], v[2][3]) CE(v[2][4], v[2][6]) CE(v[2][5], v[2][7]) CE(v[2][2], v[2][8]) CE(v[2][2], v[2][4]) \
CE(v[2][3], v[2][5]) CE(v[2][6], v[2][8]) CE(v[2][0], v[2][1]) CE(v[2][2], v[2][3]) CE(v[2][4], v[2][5]) CE(v[2][6], v[2][7]) \
CE(v[2][1], v[2][8]) CE(v[2][1], v[2][4]) CE(v[2][3], v[2][6]) CE(v[2][5], v[2][8]) CE(v[2][3], v[2][4]) CE(v[2][5], v[2][6]) \
CE(v[2][7], v[2][8]) CE(v[3][0], v[3][8]) CE(v[3][0], v[3][4]) CE(v[3][1], v[3][5]) CE(v[3][2], v[3][6]) CE(v[3][3], v[3][7]) \
CE(v[3][4], v[3][8]) CE(v[3][0], v[3][2]) CE(v[3][1], v[3][3]) CE(v[3][4], v[3][6]) CE(v[3][5], v[3][7]) CE(v[3][2], v[3][8]) \
CE(v[3][2], v[3][4]) CE(v[3][3], v[3][5]) CE(v[3][6], v[3][8]) CE(v[3][0], v[3][1]) CE(v[3][2], v[3][3]) CE(v[3][4], v[3][5]) \
CE(v[3][6], v[3][7]) CE(v[3][1], v[3][8]) CE(v[3][1], v[3][4]) CE(v[3][3], v[3][6]) CE(v[3][5], v[3][8]) CE(v[3][3], v[3][4]) \
CE(v[3][5], v[3][6]) CE(v[3][7], v[3][8]) CE(v[4][0], v[4][8]) CE(v[4][0], v[4][4]) CE(v[4][1], v[4][5]) CE(v[4][2], v[4][6]) \
CE(v[4][3], v[4][7]) CE(v[4][4], v[4][8]) CE(v[4][0], v[4][2]) CE(v[4][1], v[4][3]) CE(v[4][4], v[4][6]) CE(v[4][5], v[4][7]) \
CE(v[4][2], v[4][8]) CE(v[4][2], v[4][4]) CE(v[4][3], v[4][5]) CE(v[4][6], v[4][8]) CE(v[4][0], v[4][1]) CE(v[4][2], v[4][3]) \
CE(v[4][4], v[4][5]) CE(v[4][6], v[4][7]) CE(v[4][1], v[4][8]) CE(v[4][1], v[4][4]) CE(v[4][3], v[4][6]) CE(v[4][5], v[4][8]) \
CE(v[4][1], v[4][2]) CE(v[4][3], v[4][4]) CE(v[4][5], v[4][6]) CE(v[4][7], v[4][8]) CE(v[5][0], v[5][8]) CE(v[5][0], v[5][4]) \
CE(v[5][1], v[5][5]) CE(v[5][2], v[5][6]) CE(v[5][3], v[5][7]) CE(v[5][4], v[5][8]) CE(v[5][0], v[5][2]) CE(v[5][1], v[5][3]) \
CE(v[5][4], v[5][6]) CE(v[5][5], v[5][7]) CE(v[5][2], v[5][8]) CE(v[5][2], v[5][4]) CE(v[5][3], v[5][5]) CE(v[5][6], v[5][8]) \
CE(v[5][0], v[5][1]) CE(v[5][2], v[5][3]) CE(v[5][4], v[5][5]) CE(v[5][6], v[5][7]) CE(v[5][1], v[5][8]) CE(v[5][1], v[5][4]) \
CE(v[5][3], v[5][6]) CE(v[5][5], v[5][8]) CE(v[5][1], v[5][2]) CE(v[5][3], v[5][4]) CE(v[5][5], v[5][6]) CE(v[6][0], v[6][8]) \
CE(v[6][0], v[6][4]) CE(v[6][1], v[6][5]) CE(v[6][2], v[6][6]) CE(v[6][3], v[6][7]) CE(v[6][4], v[6][8]) CE(v[6][0], v[6][2]) \
CE(v[6][1], v[6][3]) CE(v[6][4], v[6][6]) CE(v[6][5], v[6][7]) CE(v[6][2], v[6][8]) CE(v[6][2], v[6][4]) CE(v[6][3], v[6][5]) \
CE(v[6][6], v[6][8]) CE(v[6][0], v[6][1]) CE(v[6][2], v[6][3]) CE(v[6][4], v[6][5]) CE(v[6][6], v[6][7]) CE(v[6][1], v[6][8]) \
CE(v[6][1], v[6][4]) CE(v[6][3], v[6][6]) CE(v[6][1], v[6][2]) CE(v[6][3], v[6][4]) CE(v[7][0], v[7][8]) CE(v[7][0], v[7][4]) \
CE(v[7][1], v[7][5]) CE(v[7][2], v[7][6]) CE(v[7][3], v[7][7]) CE(v[7][4], v[7][8]) CE(v[7][0], v[7][2]) CE(v[7][1], v[7][3]) \
CE(v[7][4], v[7][6]) CE(v[7][5], v[7][7]) CE(v[7][2], v[7][8]) CE(v[7][2], v[7][4]) CE(v[7][3], v[7][5]) CE(v[7][6], v[7][8]) \
CE(v[7][0], v[7][1]) CE(v[7][2], v[7][3]) CE(v[7][4], v[7][5]) CE(v[7][6], v[7][7]) CE(v[7][1], v[7][8]) CE(v[7][1], v[7][4]) \
CE(v[7][3], v[7][6]) CE(v[7][1], v[7][2]) CE(v[7][3], v[7][4]) CE(v[8][0], v[8][8]) CE(v[8][0], v[8][4]) CE(v[8][1], v[8][5]) \
CE(v[8][2], v[8][6]) CE(v[8][3], v[8][7]) CE(v[8][4], v[8][8]) CE(v[8][0], v[8][2]) CE(v[8][1], v[8][3]) CE(v[8][4], v[8][6]) \
CE(v[8][5], v[8][7]) CE(v[8][2], v[8][8]) CE(v[8][2], v[8][4]) CE(v[8][3], v[8][5]) CE(v[8][6], v[8][8]) CE(v[8][0], v[8][1]) \
CE(v[8][2], v[8][3]) CE(v[8][4], v[8][5]) CE(v[8][6], v[8][7]) CE(v[8][1], v[8][8]) CE(v[8][1], v[8][4]) CE(v[8][3], v[8][6]) \
CE(v[8][1], v[8][2]) CE(v[8][3], v[8][4]) \

#define GATHER \
cand[0] = v[0][5]; cand[1] = v[0][6]; cand[2] = v[0][7]; cand[3] = v[0][8]; cand[4] = v[1][4]; cand[5] = v[1][5]; \
cand[6] = v[1][6]; cand[7] = v[1][7]; cand[8] = v[1][8]; cand[9] = v[2][4]; cand[10] = v[2][5]; cand[11] = v[2][6]; \
cand[12] = v[2][7]; cand[13] = v[2][8]; cand[14] = v[3][3]; cand[15] = v[3][4]; cand[16] = v[3][5]; cand[17] = v[3][6]; \
cand[18] = v[3][7]; cand[19] = v[3][8]; cand[20] = v[4][1]; cand[21] = v[4][2]; cand[22] = v[4][3]; cand[23] = v[4][4]; \
cand[24] = v[4][5]; cand[25] = v[4][6]; cand[26] = v[4][7]; cand[27] = v[5][0]; cand[28] = v[5][1]; cand[29] = v[5][2]; \
cand[30] = v[5][3]; cand[31] = v[5][4]; cand[32] = v[5][5]; cand[33] = v[6][0]; cand[34] = v[6][1]; cand[35] = v[6][2]; \
cand[36] = v[6][3]; cand[37] = v[6][4]; cand[38] = v[7][0]; cand[39] = v[7][1]; cand[40] = v[7][2]; cand[41] = v[7][3]; \
cand[42] = v[7][4]; cand[43] = v[8][0]; cand[44] = v[8][1]; cand[45] = v[8][2]; cand[46] = v[8][3]; \

#define SELECT \
CE(cand[0], cand[32]) CE(cand[1], cand[33]) CE(cand[2], cand[34]) CE(cand[3], cand[35]) CE(cand[4], cand[36]) CE(cand[5], cand[37]) \
CE(cand[6], cand[38]) CE(cand[7], cand[39]) CE(cand[8], cand[40]) CE(cand[9], cand[41]) CE(cand[10], cand[42]) CE(cand[11], cand[43]) \
CE(cand[12], cand[44]) CE(cand[13], cand[45]) CE(cand[14], cand[46]) CE(cand[0], cand[16]) CE(cand[1], cand[17]) CE(cand[2], cand[18]) \
CE(cand[3], cand[19]) CE(cand[4], cand[20]) CE(cand[5], cand[21]) CE(cand[6], cand[22]) CE(cand[7], cand[23]) CE(cand[8], cand[24]) \
CE(cand[9], cand[25]) CE(cand[10], cand[26]) CE(cand[11], cand[27]) CE(cand[12], cand[28]) CE(cand[13], cand[29]) CE(cand[14], cand[30]) \
CE(cand[15], cand[31]) CE(cand[16], cand[32]) CE(cand[17], cand[33]) CE(cand[18], cand[34]) CE(cand[19], cand[35]) CE(cand[20], cand[36]) \
CE(cand[21], cand[37]) CE(cand[22], cand[38]) CE(cand[23], cand[39]) CE(cand[24], cand[40]) CE(cand[25], cand[41]) CE(cand[26], cand[42]) \
CE(cand[27], cand[43]) CE(cand[28], cand[44]) CE(cand[29], cand[45]) CE(cand[30], cand[46]) CE(cand[0], cand[8]) CE(cand[1], cand[9]) \
CE(cand[2], cand[10]) CE(cand[3], cand[11]) CE(cand[4], cand[12]) CE(cand[5], cand[13]) CE(cand[6], cand[14]) CE(cand[7], cand[15]) \
CE(cand[16], cand[24]) CE(cand[17], cand[25]) CE(cand[18], cand[26]) CE(cand[19], cand[27]) CE(cand[20], cand[28]) CE(cand[21], cand[29]) \
CE(cand[22], cand[30]) CE(cand[23], cand[31]) CE(cand[32], cand[40]) CE(cand[33], cand[41]) CE(cand[34], cand[42]) CE(cand[35], cand[43]) \
CE(cand[36], cand[44]) CE(cand[37], cand[45]) CE(cand[38], cand[46]) CE(cand[8], cand[32]) CE(cand[9], cand[33]) CE(cand[10], cand[34]) \
CE(cand[11], cand[35]) CE(cand[12], cand[36]) CE(cand[13], cand[37]) CE(cand[14], cand[38]) CE(cand[15], cand[39]) CE(cand[8], cand[16]) \
CE(cand[9], cand[17]) CE(cand[10], cand[18]) CE(cand[11], cand[19]) CE(cand[12], cand[20]) CE(cand[13], cand[21]) CE(cand[14], cand[22]) \
CE(cand[15], cand[23]) CE(cand[24], cand[32]) CE(cand[25], cand[33]) CE(cand[26], cand[34]) CE(cand[27], cand[35]) CE(cand[28], cand[36]) \
CE(cand[29], cand[37]) CE(cand[30], cand[38]) CE(cand[31], cand[39]) CE(cand[0], cand[4]) CE(cand[1], cand[5]) CE(cand[2], cand[6]) \
CE(cand[3], cand[7]) CE(cand[8], cand[12]) CE(cand[9], cand[13]) CE(cand[10], cand[14]) CE(cand[11], cand[15]) CE(cand[16], cand[20]) \
CE(cand[17], cand[21]) CE(cand[18], cand[22]) CE(cand[19], cand[23]) CE(cand[24], cand[28]) CE(cand[25], cand[29]) CE(cand[26], cand[30]) \
CE(cand[27], cand[31]) CE(cand[32], cand[36]) CE(cand[33], cand[37]) CE(cand[34], cand[38]) CE(cand[35], cand[39]) CE(cand[40], cand[44]) \
CE(cand[41], cand[45]) CE(cand[42], cand[46]) CE(cand[4], cand[32]) CE(cand[5], cand[33]) CE(cand[6], cand[34]) CE(cand[7], cand[35]) \
CE(cand[12], cand[40]) CE(cand[13], cand[41]) CE(cand[14], cand[42]) CE(cand[15], cand[43]) CE(cand[4], cand[16]) CE(cand[5], cand[17]) \
CE(cand[6], cand[18]) CE(cand[7], cand[19]) CE(cand[12], cand[24]) CE(cand[13], cand[25]) CE(cand[14], cand[26]) CE(cand[15], cand[27]) \
CE(cand[20], cand[32]) CE(cand[21], cand[33]) CE(cand[22], cand[34]) CE(cand[23], cand[35]) CE(cand[28], cand[40]) CE(cand[29], cand[41]) \
CE(cand[30], cand[42]) CE(cand[31], cand[43]) CE(cand[4], cand[8]) CE(cand[5], cand[9]) CE(cand[6], cand[10]) CE(cand[7], cand[11]) \
CE(cand[12], cand[16]) CE(cand[13], cand[17]) CE(cand[14], cand[18]) CE(cand[15], cand[19]) CE(cand[20], cand[24]) CE(cand[21], cand[25]) \
CE(cand[22], cand[26]) CE(cand[23], cand[27]) CE(cand[28], cand[32]) CE(cand[29], cand[33]) CE(cand[30], cand[34]) CE(cand[31], cand[35]) \
CE(cand[36], cand[40]) CE(cand[37], cand[41]) CE(cand[38], cand[42]) CE(cand[39], cand[43]) CE(cand[0], cand[2]) CE(cand[1], cand[3]) \
CE(cand[4], cand[6]) CE(cand[5], cand[7]) CE(cand[8], cand[10]) CE(cand[9], cand[11]) CE(cand[12], cand[14]) CE(cand[13], cand[15]) \
CE(cand[16], cand[18]) CE(cand[17], cand[19]) CE(cand[20], cand[22]) CE(cand[21], cand[23]) CE(cand[24], cand[26]) CE(cand[25], cand[27]) \
CE(cand[28], cand[30]) CE(cand[29], cand[31]) CE(cand[32], cand[34]) CE(cand[33], cand[35]) CE(cand[36], cand[38]) CE(cand[37], cand[39]) \
CE(cand[40], cand[42]) CE(cand[41], cand[43]) CE(cand[44], cand[46]) CE(cand[2], cand[32]) CE(cand[3], cand[33]) CE(cand[6], cand[36]) \
CE(cand[7], cand[37]) CE(cand[10], cand[40]) CE(cand[11], cand[41]) CE(cand[14], cand[44]) CE(cand[15], cand[45]) CE(cand[2], cand[16]) \
CE(cand[3], cand[17]) CE(cand[6], cand[20]) CE(cand[7], cand[21]) CE(cand[10], cand[24]) CE(cand[11], cand[25]) CE(cand[14], cand[28]) \
CE(cand[15], cand[29]) CE(cand[18], cand[32]) CE(cand[19], cand[33]) CE(cand[22], cand[36]) CE(cand[23], cand[37]) CE(cand[26], cand[40]) \
CE(cand[27], cand[41]) CE(cand[30], cand[44]) CE(cand[31], cand[45]) CE(cand[2], cand[8]) CE(cand[3], cand[9]) CE(cand[6], cand[12]) \
CE(cand[7], cand[13]) CE(cand[10], cand[16]) CE(cand[11], cand[17]) CE(cand[14], cand[20]) CE(cand[15], cand[21]) CE(cand[18], cand[24]) \
CE(cand[19], cand[25]) CE(cand[22], cand[28]) CE(cand[23], cand[29]) CE(cand[26], cand[32]) CE(cand[27], cand[33]) CE(cand[30], cand[36]) \
CE(cand[31], cand[37]) CE(cand[34], cand[40]) CE(cand[35], cand[41]) CE(cand[38], cand[44]) CE(cand[39], cand[45]) CE(cand[2], cand[4]) \
CE(cand[3], cand[5]) CE(cand[6], cand[8]) CE(cand[7], cand[9]) CE(cand[10], cand[12]) CE(cand[11], cand[13]) CE(cand[14], cand[16]) \
CE(cand[15], cand[17]) CE(cand[18], cand[20]) CE(cand[19], cand[21]) CE(cand[22], cand[24]) CE(cand[23], cand[25]) CE(cand[26], cand[28]) \
CE(cand[27], cand[29]) CE(cand[30], cand[32]) CE(cand[31], cand[33]) CE(cand[34], cand[36]) CE(cand[35], cand[37]) CE(cand[38], cand[40]) \
CE(cand[39], cand[41]) CE(cand[42], cand[44]) CE(cand[43], cand[45]) CE(cand[0], cand[1]) CE(cand[2], cand[3]) CE(cand[4], cand[5]) \
CE(cand[6], cand[7]) CE(cand[8], cand[9]) CE(cand[10], cand[11]) CE(cand[12], cand[13]) CE(cand[14], cand[15]) CE(cand[16], cand[17]) \
CE(cand[18], cand[19]) CE(cand[20], cand[21]) CE(cand[22], cand[23]) CE(cand[24], cand[25]) CE(cand[26], cand[27]) CE(cand[28], cand[29]) \
CE(cand[30], cand[31]) CE(cand[32], cand[33]) CE(cand[34], cand[35]) CE(cand[36], cand[37]) CE(cand[38], cand[39]) CE(cand[40], cand[41]) \
CE(cand[42], cand[43]) CE(cand[44], cand[45]) CE(cand[1], cand[32]) CE(cand[3], cand[34]) CE(cand[5], cand[36]) CE(cand[7], cand[38]) \
CE(cand[9], cand[40]) CE(cand[11], cand[42]) CE(cand[13], cand[44]) CE(cand[15], cand[46]) CE(cand[9], cand[24]) CE(cand[11], cand[26]) \
CE(cand[13], cand[28]) CE(cand[15], cand[30]) CE(cand[17], cand[32]) CE(cand[19], cand[34]) CE(cand[21], cand[36]) CE(cand[23], cand[38]) \
CE(cand[17], cand[24]) CE(cand[19], cand[26]) CE(cand[21], cand[28]) CE(cand[23], cand[30]) CE(cand[21], cand[24]) CE(cand[23], cand[26]) \
CE(cand[23], cand[24]) \

#elif RADIUS == 5
#define CANDIDATES 73
#define SORT_COLUMN(j) \
CE(v[0][j], v[8][j]) CE(v[1][j], v[9][j]) CE(v[2][j], v[10][j]) CE(v[0][j], v[4][j]) CE(v[1][j], v[5][j]) CE(v[2][j], v[6][j]) \
CE(v[3][j], v[7][j]) CE(v[4][j], v[8][j]) CE(v[5][j], v[9][j]) CE(v[6][j], v[10][j]) CE(v[0][j], v[2][j]) CE(v[1][j], v[3][j]) \
CE(v[4][j], v[6][j]) CE(v[5][j], v[7][j]) CE(v[8][j], v[10][j]) CE(v[2][j], v[8][j]) CE(v[3][j], v[9][j]) CE(v[2][j], v[4][j]) \
CE(v[3][j], v[5][j]) CE(v[6][j], v[8][j]) CE(v[7][j], v[9][j]) CE(v[0][j], v[1][j]) CE(v[2][j], v[3][j]) CE(v[4][j], v[5][j]) \
CE(v[6][j], v[7][j]) CE(v[8][j], v[9][j]) CE(v[1][j], v[8][j]) CE(v[3][j], v[10][j]) CE(v[1][j], v[4][j]) CE(v[3][j], v[6][j]) \
CE(v[5][j], v[8][j]) CE(v[7][j], v[10][j]) CE(v[1][j], v[2][j]) CE(v[3][j], v[4][j]) CE(v[5][j], v[6][j]) CE(v[7][j], v[8][j]) \
CE(v[9][j], v[10][j]) \

#define SORT_ROWS \
CE(v[0][0], v[0][8]) CE(v[0][1], v[0][9]) CE(v[0][2], v[0][10]) CE(v[0][0], v[0][4]) CE(v[0][1], v[0][5]) CE(v[0][2], v[0][6]) \
CE(v[0][3], v[0][7]) CE(v[0][4], v[0][8]) CE(v[0][5], v[0][9]) CE(v[0][6], v[0][10]) CE(v[0][0], v[0][2]) CE(v[0][1], v[0][3]) \
CE(v[0][4], v[0][6]) CE(v[0][5], v[0][7]) CE(v[0][8], v[0][10]) CE(v[0][2], v[0][8]) CE(v[0][3], v[0][9]) CE(v[0][2], v[0][4]) \
CE(v[0][3], v[0][5]) CE(v[0][6], v[0][8]) CE(v[0][7], v[0][9]) CE(v[0][0], v[0][1]) CE(v[0][2], v[0][3]) CE(v[0][4], v[0][5]) \
CE(v[0][6], v[0][7]) CE(v[0][8], v[0][9]) CE(v[0][1], v[0][8]) CE(v[0][3], v[0][10]) CE(v[0][3], v[0][6]) CE(v[0][5], v[0][8]) \
CE(v[0][7], v[0][10]) CE(v[0][5], v[0][6]) CE(v[0][7], v[0][8]) CE(v[0][9], v[0][10]) CE(v[1][0], v[1][8]) CE(v[1][1], v[1][9]) \
CE(v[1][2], v[1][10]) CE(v[1][0], v[1][4]) CE(v[1][1], v[1][5]) CE(v[1][2], v[1][6]) CE(v[1][3], v[1][7]) CE(v[1][4], v[1][8]) \
CE(v[1][5], v[1][9]) CE(v[1][6], v[1][10]) CE(v[1][0], v[1][2]) CE(v[1][1], v[1][3]) CE(v[1][4], v[1][6]) CE(v[1][5], v[1][7]) \
CE(v[1][8], v[1][10]) CE(v[1][2], v[1][8]) CE(v[1][3], v[1][9]) CE(v[1][2], v[1][4]) CE(v[1][3], v[1][5]) CE(v[1][6], v[1][8]) \
CE(v[1][7], v[1][9]) CE(v[1][0], v[1][1]) CE(v[1][2], v[1][3]) CE(v[1][4], v[1][5]) CE(v[1][6], v[1][7]) CE(v[1][8], v[1][9]) \
CE(v[1][1], v[1][8]) CE(v[1][3], v[1][10]) CE(v[1][3], v[1][6]) CE(v[1][5], v[1][8]) CE(v[1][7], v[1][10]) CE(v[1][5], v[1][6]) \
CE(v[1][7], v[1][8]) CE(v[1][9], v[1][10]) CE(v[2][0], v[2][8]) CE(v[2][1], v[2][9]) CE(v[2][2], v[2][10]) CE(v[2][0], v[2][4]) \
CE(v[2][1], v[2][5]) CE(v[2][2], v[2][6]) CE(v[2][3], v[2][7]) CE(v[2][4], v[2][8]) CE(v[2][5], v[2][9]) CE(v[2][6], v[2][10]) \
CE(v[2][0], v[2][2]) CE(v[2][1], v[2][3]) CE(v[2][4], v[2][6]) CE(v[2][5], v[2][7]) CE(v[2][8], v[2][10]) CE(v[2][2], v[2][8]) \
CE(v[2][3], v[2][9]) CE(v[2][2], v[2][4]) CE(v[2][3], v[2][5]) CE(v[2][6], v[2][8]) CE(v[2][7], v[2][9]) CE(v[2][0], v[2][1]) \
CE(v[2][2], v[2][3]) CE(v[2][4], v[2][5]) CE(v[2][6], v[2][7]) CE(v[2][8], v[2][9]) CE(v[2][1], v[2][8]) CE(v[2][3], v[2][10]) \
CE(v[2][3], v[2][6]) CE(v[2][5], v[2][8]) CE(v[2][7], v[2][10]) CE(v[2][5], v[2][6]) CE(v[2][7], v[2][8]) CE(v[2][9], v[2][10]) \
CE(v[3][0], v[3][8]) CE(v[3][1], v[3][9]) CE(v[3][2], v[3][10]) CE(v[3][0], v[3][4]) CE(v[3][1], v[3][5]) CE(v[3][2], v[3][6]) \
CE(v[3][3], v[3][7]) CE(v[3][4], v[3][8]) CE(v[3][5], v[3][9]) CE(v[3][6], v[3][10]) CE(v[3][0], v[3][2]) CE(v[3][1], v[3][3]) \
CE(v[3][4], v[3][6]) CE(v[3][5], v[3][7]) CE(v[3][8], v[3][10]) CE(v[3][2], v[3][8]) CE(v[3][3], v[3][9]) CE(v[3][2], v[3][4]) \
CE(v[3][3], v[3][5]) CE(v[3][6], v[3][8]) CE(v[3][7], v[3][9]) CE(v[3][0], v[3][1]) CE(v[3][2], v[3][3]) CE(v[3][4], v[3][5]) \
CE(v[3][6], v[3][7]) CE(v[3][8], v[3][9]) CE(v[3][1], v[3][8]) CE(v[3][3], v[3][10]) CE(v[3][1], v[3][4]) CE(v[3][3], v[3][6]) \
CE(v[3][5], v[3][8]) CE(v[3][7], v[3][10]) CE(v[3][3], v[3][4]) CE(v[3][5], v[3][6]) CE(v[3][7], v[3][8]) CE(v[3][9], v[3][10]) \
CE(v[4][0], v[4][8]) CE(v[4][1], v[4][9]) CE(v[4][2], v[4][10]) CE(v[4][0], v[4][4]) CE(v[4][1], v[4][5]) CE(v[4][2], v[4][6]) \
CE(v[4][3], v[4][7]) CE(v[4][4], v[4][8]) CE(v[4][5], v[4][9]) CE(v[4][6], v[4][10]) CE(v[4][0], v[4][2]) CE(v[4][1], v[4][3]) \
CE(v[4][4], v[4][6]) CE(v[4][5], v[4][7]) CE(v[4][8], v[4][10]) CE(v[4][2], v[4][8]) CE(v[4][3], v[4][9]) CE(v[4][2], v[4][4]) \
CE(v[4][3], v[4][5]) CE(v[4][6], v[4][8]) CE(v[4][7], v[4][9]) CE(v[4][0], v[4][1]) CE(v[4][2], v[4][3]) CE(v[4][4], v[4][5]) \
CE(v[4][6], v[4][7]) CE(v[4][8], v[4][9]) CE(v[4][1], v[4][8]) CE(v[4][3], v[4][10]) CE(v[4][1], v[4][4]) CE(v[4][3], v[4][6]) \
CE(v[4][5], v[4][8]) CE(v[4][7], v[4][10]) CE(v[4][3], v[4][4]) CE(v[4][5], v[4][6]) CE(v[4][7], v[4][8]) CE(v[4][9], v[4][10]) \
CE(v[5][0], v[5][8]) CE(v[5][1], v[5][9]) CE(v[5][2], v[5][10]) CE(v[5][0], v[5][4]) CE(v[5][1], v[5][5]) CE(v[5][2], v[5][6]) \
CE(v[5][3], v[5][7]) CE(v[5][4], v[5][8]) CE(v[5][5], v[5][9]) CE(v[5][6], v[5][10]) CE(v[5][0], v[5][2]) CE(v[5][1], v[5][3]) \
CE(v[5][4], v[5][6]) CE(v[5][5], v[5][7]) CE(v[5][8], v[5][10]) CE(v[5][2], v[5][8]) CE(v[5][3], v[5][9]) CE(v[5][2], v[5][4]) \
CE(v[5][3], v[5][5]) CE(v[5][6], v[5][8]) CE(v[5][7], v[5][9]) CE(v[5][0], v[5][1]) CE(v[5][2], v[5][3]) CE(v[5][4], v[5][5]) \
CE(v[5][6], v[5][7]) CE(v[5][8], v[5][9]) CE(v[5][1], v[5][8]) CE(v[5][3], v[5][10]) CE(v[5][1], v[5][4]) CE(v[5][3], v[5][6]) \
CE(v[5][5], v[5][8]) CE(v[5][7], v[5][10]) CE(v[5][1], v[5][2]) CE(v[5][3], v[5][4]) CE(v[5][5], v[5][6]) CE(v[5][7], v[5][8]) \
CE(v[5][9], v[5][10]) CE(v[6][0], v[6][8]) CE(v[6][1], v[6][9]) CE(v[6][2], v[6][10]) CE(v[6][0], v[6][4]) CE(v[6][1], v[6][5]) \
CE(v[6][2], v[6][6]) CE(v[6][3], v[6][7]) CE(v[6][4], v[6][8]) CE(v[6][5], v[6][9]) CE(v[6][6], v[6][10]) CE(v[6][0], v[6][2]) \
CE(v[6][1], v[6][3]) CE(v[6][4], v[6][6]) CE(v[6][5], v[6][7]) CE(v[6][8], v[6][10]) CE(v[6][2], v[6][8]) CE(v[6][3], v[6][9]) \
CE(v[6][2], v[6][4]) CE(v[6][3], v[6][5]) CE(v[6][6], v[6][8]) CE(v[6][7], v[6][9]) CE(v[6][0], v[6][1]) CE(v[6][2], v[6][3]) \
CE(v[6][4], v[6][5]) CE(v[6][6], v[6][7]) CE(v[6][8], v[6][9]) CE(v[6][1], v[6][8]) CE(v[6][3], v[6][10]) CE(v[6][1], v[6][4]) \
CE(v[6][3], v[6][6]) CE(v[6][5], v[6][8]) CE(v[6][7], v[6][10]) CE(v[6][1], v[6][2]) CE(v[6][3], v[6][4]) CE(v[6][5], v[6][6]) \
CE(v[6][7], v[6][8]) CE(v[7][0], v[7][8]) CE(v[7][1], v[7][9]) CE(v[7][2], v[7][10]) CE(v[7][0], v[7][4]) CE(v[7][1], v[7][5]) \
CE(v[7][2], v[7][6]) CE(v[7][3], v[7][7]) CE(v[7][4], v[7][8]) CE(v[7][5], v[7][9]) CE(v[7][6], v[7][10]) CE(v[7][0], v[7][2]) \
CE(v[7][1], v[7][3]) CE(v[7][4], v[7][6]) CE(v[7][5], v[7][7]) CE(v[7][8], v[7][10]) CE(v[7][2], v[7][8]) CE(v[7][3], v[7][9]) \
CE(v[7][2], v[7][4]) CE(v[7][3], v[7][5]) CE(v[7][6], v[7][8]) CE(v[7][7], v[7][9]) CE(v[7][0], v[7][1]) CE(v[7][2], v[7][3]) \
CE(v[7][4], v[7][5]) CE(v[7][6], v[7][7]) CE(v[7][8], v[7][9]) CE(v[7][1], v[7][8]) CE(v[7][3], v[7][10]) CE(v[7][1], v[7][4]) \
CE(v[7][3], v[7][6]) CE(v[7][5], v[7][8]) CE(v[7][1], v[7][2]) CE(v[7][3], v[7][4]) CE(v[7][5], v[7][6]) CE(v[8][0], v[8][8]) \
CE(v[8][1], v[8][9]) CE(v[8][2], v[8][10]) CE(v[8][0], v[8][4]) CE(v[8][1], v[8][5]) CE(v[8][2], v[8][6]) CE(v[8][3], v[8][7]) \
CE(v[8][4], v[8][8]) CE(v[8][5], v[8][9]) CE(v[8][6], v[8][10]) CE(v[8][0], v[8][2]) CE(v[8][1], v[8][3]) CE(v[8][4], v[8][6]) \
CE(v[8][5], v[8][7]) CE(v[8][8], v[8][10]) CE(v[8][2], v[8][8]) CE(v[8][3], v[8][9]) CE(v[8][2], v[8][4]) CE(v[8][3], v[8][5]) \
CE(v[8][6], v[8][8]) CE(v[8][7], v[8][9]) CE(v[8][0], v[8][1]) CE(v[8][2], v[8][3]) CE(v[8][4], v[8][5]) CE(v[8][6], v[8][7]) \
CE(v[8][8], v[8][9]) CE(v[8][1], v[8][8]) CE(v[8][3], v[8][10]) CE(v[8][1], v[8][4]) CE(v[8][3], v[8][6]) CE(v[8][5], v[8][8]) \
CE(v[8][1], v[8][2]) CE(v[8][3], v[8][4]) CE(v[8][5], v[8][6]) CE(v[9][0], v[9][8]) CE(v[9][1], v[9][9]) CE(v[9][2], v[9][10]) \
CE(v[9][0], v[9][4]) CE(v[9][1], v[9][5]) CE(v[9][2], v[9][6]) CE(v[9][3], v[9][7]) CE(v[9][4], v[9][8]) CE(v[9][5], v[9][9]) \
CE(v[9][6], v[9][10]) CE(v[9][0], v[9][2]) CE(v[9][1], v[9][3]) CE(v[9][4], v[9][6]) CE(v[9][5], v[9][7]) CE(v[9][8], v[9][10]) \
CE(v[9][2], v[9][8]) CE(v[9][3], v[9][9]) CE(v[9][2], v[9][4]) CE(v[9][3], v[9][5]) CE(v[9][6], v[9][8]) CE(v[9][7], v[9][9]) \
CE(v[9][0], v[9][1]) CE(v[9][2], v[9][3]) CE(v[9][4], v[9][5]) CE(v[9][6], v[9][7]) CE(v[9][8], v[9][9]) CE(v[9][1], v[9][8]) \
CE(v[9][3], v[9][10]) CE(v[9][1], v[9][4]) CE(v[9][3], v[9][6]) CE(v[9][5], v[9][8]) CE(v[9][1], v[9][2]) CE(v[9][3], v[9][4]) \
CE(v[9][5], v[9][6]) CE(v[10][0], v[10][8]) CE(v[10][1], v[10][9]) CE(v[10][2], v[10][10]) CE(v[10][0], v[10][4]) CE(v[10][1], v[10][5]) \
CE(v[10][2], v[10][6]) CE(v[10][3], v[10][7]) CE(v[10][4], v[10][8]) CE(v[10][5], v[10][9]) CE(v[10][6], v[10][10]) CE(v[10][0], v[10][2]) \
CE(v[10][1], v[10][3]) CE(v[10][4], v[10][6]) CE(v[10][5], v[10][7]) CE(v[10][8], v[10][10]) CE(v[10][2], v[10][8]) CE(v[10][3], v[10][9]) \
CE(v[10][2], v[10][4]) CE(v[10][3], v[10][5]) CE(v[10][6], v[10][8]) CE(v[10][7], v[10][9]) CE(v[10][0], v[10][1]) CE(v[10][2], v[10][3]) \
CE(v[10][4], v[10][5]) CE(v[10][6], v[10][7]) CE(v[10][8], v[10][9]) CE(v[10][1], v[10][8]) CE(v[10][3], v[10][10]) CE(v[10][1], v[10][4]) \
CE(v[10][3], v[10][6]) CE(v[10][1], v[10][2]) CE(v[10][3], v[10][4]) \

#define GATHER \
cand[0] = v[0][6]; cand[1] = v[0][7]; cand[2] = v[0][8]; cand[3] = v[0][9]; cand[4] = v[0][10]; cand[5] = v[1][5]; \
cand[6] = v[1][6]; cand[7] = v[1][7]; cand[8] = v[1][8]; cand[9] = v[1][9]; cand[10] = v[1][10]; cand[11] = v[2][5]; \
cand[12] = v[2][6]; cand[13] = v[2][7]; cand[14] = v[2][8]; cand[15] = v[2][9]; cand[16] = v[2][10]; cand[17] = v[3][4]; \
cand[18] = v[3][5]; cand[19] = v[3][6]; cand[20] = v[3][7]; cand[21] = v[3][8]; cand[22] = v[3][9]; cand[23] = v[3][10]; \
cand[24] = v[4][3]; cand[25] = v[4][4]; cand[26] = v[4][5]; cand[27] = v[4][6]; cand[28] = v[4][7]; cand[29] = v[4][8]; \
cand[30] = v[4][9]; cand[31] = v[4][10]; cand[32] = v[5][1]; cand[33] = v[5][2]; cand[34] = v[5][3]; cand[35] = v[5][4]; \
cand[36] = v[5][5]; cand[37] = v[5][6]; cand[38] = v[5][7]; cand[39] = v[5][8]; cand[40] = v[5][9]; cand[41] = v[6][0]; \
cand[42] = v[6][1]; cand[43] = v[6][2]; cand[44] = v[6][3]; cand[45] = v[6][4]; cand[46] = v[6][5]; cand[47] = v[6][6]; \
cand[48] = v[6][7]; cand[49] = v[7][0]; cand[50] = v[7][1]; cand[51] = v[7][2]; cand[52] = v[7][3]; cand[53] = v[7][4]; \
cand[54] = v[7][5]; cand[55] = v[7][6]; cand[56] = v[8][0]; cand[57] = v[8][1]; cand[58] = v[8][2]; cand[59] = v[8][3]; \
cand[60] = v[8][4]; cand[61] = v[8][5]; cand[62] = v[9][0]; cand[63] = v[9][1]; cand[64] = v[9][2]; cand[65] = v[9][3]; \
cand[66] = v[9][4]; cand[67] = v[9][5]; cand[68] = v[10][0]; cand[69] = v[10][1]; cand[70] = v[10][2]; cand[71] = v[10][3]; \
cand[72] = v[10][4]; \

#define SELECT \
CE(cand[0], cand[64]) CE(cand[1], cand[65]) CE(cand[2], cand[66]) CE(cand[3], cand[67]) CE(cand[4], cand[68]) CE(cand[5], cand[69]) \
CE(cand[6], cand[70]) CE(cand[7], cand[71]) CE(cand[8], cand[72]) CE(cand[0], cand[32]) CE(cand[1], cand[33]) CE(cand[2], cand[34]) \
CE(cand[3], cand[35]) CE(cand[4], cand[36]) CE(cand[5], cand[37]) CE(cand[6], cand[38]) CE(cand[7], cand[39]) CE(cand[8], cand[40]) \
CE(cand[9], cand[41]) CE(cand[10], cand[42]) CE(cand[11], cand[43]) CE(cand[12], cand[44]) CE(cand[13], cand[45]) CE(cand[14], cand[46]) \
CE(cand[15], cand[47]) CE(cand[16], cand[48]) CE(cand[17], cand[49]) CE(cand[18], cand[50]) CE(cand[19], cand[51]) CE(cand[20], cand[52]) \
CE(cand[21], cand[53]) CE(cand[22], cand[54]) CE(cand[23], cand[55]) CE(cand[24], cand[56]) CE(cand[25], cand[57]) CE(cand[26], cand[58]) \
CE(cand[27], cand[59]) CE(cand[28], cand[60]) CE(cand[29], cand[61]) CE(cand[30], cand[62]) CE(cand[31], cand[63]) CE(cand[32], cand[64]) \
CE(cand[33], cand[65]) CE(cand[34], cand[66]) CE(cand[35], cand[67]) CE(cand[36], cand[68]) CE(cand[37], cand[69]) CE(cand[38], cand[70]) \
CE(cand[39], cand[71]) CE(cand[40], cand[72]) CE(cand[0], cand[16]) CE(cand[1], cand[17]) CE(cand[2], cand[18]) CE(cand[3], cand[19]) \
CE(cand[4], cand[20]) CE(cand[5], cand[21]) CE(cand[6], cand[22]) CE(cand[7], cand[23]) CE(cand[8], cand[24]) CE(cand[9], cand[25]) \
CE(cand[10], cand[26]) CE(cand[11], cand[27]) CE(cand[12], cand[28]) CE(cand[13], cand[29]) CE(cand[14], cand[30]) CE(cand[15], cand[31]) \
CE(cand[32], cand[48]) CE(cand[33], cand[49]) CE(cand[34], cand[50]) CE(cand[35], cand[51]) CE(cand[36], cand[52]) CE(cand[37], cand[53]) \
CE(cand[38], cand[54]) CE(cand[39], cand[55]) CE(cand[40], cand[56]) CE(cand[41], cand[57]) CE(cand[42], cand[58]) CE(cand[43], cand[59]) \
CE(cand[44], cand[60]) CE(cand[45], cand[61]) CE(cand[46], cand[62]) CE(cand[47], cand[63]) CE(cand[16], cand[64]) CE(cand[17], cand[65]) \
CE(cand[18], cand[66]) CE(cand[19], cand[67]) CE(cand[20], cand[68]) CE(cand[21], cand[69]) CE(cand[22], cand[70]) CE(cand[23], cand[71]) \
CE(cand[24], cand[72]) CE(cand[16], cand[32]) CE(cand[17], cand[33]) CE(cand[18], cand[34]) CE(cand[19], cand[35]) CE(cand[20], cand[36]) \
CE(cand[21], cand[37]) CE(cand[22], cand[38]) CE(cand[23], cand[39]) CE(cand[24], cand[40]) CE(cand[25], cand[41]) CE(cand[26], cand[42]) \
CE(cand[27], cand[43]) CE(cand[28], cand[44]) CE(cand[29], cand[45]) CE(cand[30], cand[46]) CE(cand[31], cand[47]) CE(cand[48], cand[64]) \
CE(cand[49], cand[65]) CE(cand[50], cand[66]) CE(cand[51], cand[67]) CE(cand[52], cand[68]) CE(cand[53], cand[69]) CE(cand[54], cand[70]) \
CE(cand[55], cand[71]) CE(cand[56], cand[72]) CE(cand[0], cand[8]) CE(cand[1], cand[9]) CE(cand[2], cand[10]) CE(cand[3], cand[11]) \
CE(cand[4], cand[12]) CE(cand[5], cand[13]) CE(cand[6], cand[14]) CE(cand[7], cand[15]) CE(cand[16], cand[24]) CE(cand[17], cand[25]) \
CE(cand[18], cand[26]) CE(cand[19], cand[27]) CE(cand[20], cand[28]) CE(cand[21], cand[29]) CE(cand[22], cand[30]) CE(cand[23], cand[31]) \
CE(cand[32], cand[40]) CE(cand[33], cand[41]) CE(cand[34], cand[42]) CE(cand[35], cand[43]) CE(cand[36], cand[44]) CE(cand[37], cand[45]) \
CE(cand[38], cand[46]) CE(cand[39], cand[47]) CE(cand[48], cand[56]) CE(cand[49], cand[57]) CE(cand[50], cand[58]) CE(cand[51], cand[59]) \
CE(cand[52], cand[60]) CE(cand[53], cand[61]) CE(cand[54], cand[62]) CE(cand[55], cand[63]) CE(cand[64], cand[72]) CE(cand[8], cand[64]) \
CE(cand[9], cand[65]) CE(cand[10], cand[66]) CE(cand[11], cand[67]) CE(cand[12], cand[68]) CE(cand[13], cand[69]) CE(cand[14], cand[70]) \
CE(cand[15], cand[71]) CE(cand[8], cand[32]) CE(cand[9], cand[33]) CE(cand[10], cand[34]) CE(cand[11], cand[35]) CE(cand[12], cand[36]) \
CE(cand[13], cand[37]) CE(cand[14], cand[38]) CE(cand[15], cand[39]) CE(cand[24], cand[48]) CE(cand[25], cand[49]) CE(cand[26], cand[50]) \
CE(cand[27], cand[51]) CE(cand[28], cand[52]) CE(cand[29], cand[53]) CE(cand[30], cand[54]) CE(cand[31], cand[55]) CE(cand[40], cand[64]) \
CE(cand[41], cand[65]) CE(cand[42], cand[66]) CE(cand[43], cand[67]) CE(cand[44], cand[68]) CE(cand[45], cand[69]) CE(cand[46], cand[70]) \
CE(cand[47], cand[71]) CE(cand[8], cand[16]) CE(cand[9], cand[17]) CE(cand[10], cand[18]) CE(cand[11], cand[19]) CE(cand[12], cand[20]) \
CE(cand[13], cand[21]) CE(cand[14], cand[22]) CE(cand[15], cand[23]) CE(cand[24], cand[32]) CE(cand[25], cand[33]) CE(cand[26], cand[34]) \
CE(cand[27], cand[35]) CE(cand[28], cand[36]) CE(cand[29], cand[37]) CE(cand[30], cand[38]) CE(cand[31], cand[39]) CE(cand[40], cand[48]) \
CE(cand[41], cand[49]) CE(cand[42], cand[50]) CE(cand[43], cand[51]) CE(cand[44], cand[52]) CE(cand[45], cand[53]) CE(cand[46], cand[54]) \
CE(cand[47], cand[55]) CE(cand[56], cand[64]) CE(cand[57], cand[65]) CE(cand[58], cand[66]) CE(cand[59], cand[67]) CE(cand[60], cand[68]) \
CE(cand[61], cand[69]) CE(cand[62], cand[70]) CE(cand[63], cand[71]) CE(cand[0], cand[4]) CE(cand[1], cand[5]) CE(cand[2], cand[6]) \
CE(cand[3], cand[7]) CE(cand[8], cand[12]) CE(cand[9], cand[13]) CE(cand[10], cand[14]) CE(cand[11], cand[15]) CE(cand[16], cand[20]) \
CE(cand[17], cand[21]) CE(cand[18], cand[22]) CE(cand[19], cand[23]) CE(cand[24], cand[28]) CE(cand[25], cand[29]) CE(cand[26], cand[30]) \
CE(cand[27], cand[31]) CE(cand[32], cand[36]) CE(cand[33], cand[37]) CE(cand[34], cand[38]) CE(cand[35], cand[39]) CE(cand[40], cand[44]) \
CE(cand[41], cand[45]) CE(cand[42], cand[46]) CE(cand[43], cand[47]) CE(cand[48], cand[52]) CE(cand[49], cand[53]) CE(cand[50], cand[54]) \
CE(cand[51], cand[55]) CE(cand[56], cand[60]) CE(cand[57], cand[61]) CE(cand[58], cand[62]) CE(cand[59], cand[63]) CE(cand[64], cand[68]) \
CE(cand[65], cand[69]) CE(cand[66], cand[70]) CE(cand[67], cand[71]) CE(cand[4], cand[64]) CE(cand[5], cand[65]) CE(cand[6], cand[66]) \
CE(cand[7], cand[67]) CE(cand[12], cand[72]) CE(cand[4], cand[32]) CE(cand[5], cand[33]) CE(cand[6], cand[34]) CE(cand[7], cand[35]) \
CE(cand[12], cand[40]) CE(cand[13], cand[41]) CE(cand[14], cand[42]) CE(cand[15], cand[43]) CE(cand[20], cand[48]) CE(cand[21], cand[49]) \
CE(cand[22], cand[50]) CE(cand[23], cand[51]) CE(cand[28], cand[56]) CE(cand[29], cand[57]) CE(cand[30], cand[58]) CE(cand[31], cand[59]) \
CE(cand[36], cand[64]) CE(cand[37], cand[65]) CE(cand[38], cand[66]) CE(cand[39], cand[67]) CE(cand[44], cand[72]) CE(cand[4], cand[16]) \
CE(cand[5], cand[17]) CE(cand[6], cand[18]) CE(cand[7], cand[19]) CE(cand[12], cand[24]) CE(cand[13], cand[25]) CE(cand[14], cand[26]) \
CE(cand[15], cand[27]) CE(cand[20], cand[32]) CE(cand[21], cand[33]) CE(cand[22], cand[34]) CE(cand[23], cand[35]) CE(cand[28], cand[40]) \
CE(cand[29], cand[41]) CE(cand[30], cand[42]) CE(cand[31], cand[43]) CE(cand[36], cand[48]) CE(cand[37], cand[49]) CE(cand[38], cand[50]) \
CE(cand[39], cand[51]) CE(cand[44], cand[56]) CE(cand[45], cand[57]) CE(cand[46], cand[58]) CE(cand[47], cand[59]) CE(cand[52], cand[64]) \
CE(cand[53], cand[65]) CE(cand[54], cand[66]) CE(cand[55], cand[67]) CE(cand[60], cand[72]) CE(cand[4], cand[8]) CE(cand[5], cand[9]) \
CE(cand[6], cand[10]) CE(cand[7], cand[11]) CE(cand[12], cand[16]) CE(cand[13], cand[17]) CE(cand[14], cand[18]) CE(cand[15], cand[19]) \
CE(cand[20], cand[24]) CE(cand[21], cand[25]) CE(cand[22], cand[26]) CE(cand[23], cand[27]) CE(cand[28], cand[32]) CE(cand[29], cand[33]) \
CE(cand[30], cand[34]) CE(cand[31], cand[35]) CE(cand[36], cand[40]) CE(cand[37], cand[41]) CE(cand[38], cand[42]) CE(cand[39], cand[43]) \
CE(cand[44], cand[48]) CE(cand[45], cand[49]) CE(cand[46], cand[50]) CE(cand[47], cand[51]) CE(cand[52], cand[56]) CE(cand[53], cand[57]) \
CE(cand[54], cand[58]) CE(cand[55], cand[59]) CE(cand[60], cand[64]) CE(cand[61], cand[65]) CE(cand[62], cand[66]) CE(cand[63], cand[67]) \
CE(cand[68], cand[72]) CE(cand[0], cand[2]) CE(cand[1], cand[3]) CE(cand[4], cand[6]) CE(cand[5], cand[7]) CE(cand[8], cand[10]) \
CE(cand[9], cand[11]) CE(cand[12], cand[14]) CE(cand[13], cand[15]) CE(cand[16], cand[18]) CE(cand[17], cand[19]) CE(cand[20], cand[22]) \
CE(cand[21], cand[23]) CE(cand[24], cand[26]) CE(cand[25], cand[27]) CE(cand[28], cand[30]) CE(cand[29], cand[31]) CE(cand[32], cand[34]) \
CE(cand[33], cand[35]) CE(cand[36], cand[38]) CE(cand[37], cand[39]) CE(cand[40], cand[42]) CE(cand[41], cand[43]) CE(cand[44], cand[46]) \
CE(cand[45], cand[47]) CE(cand[48], cand[50]) CE(cand[49], cand[51]) CE(cand[52], cand[54]) CE(cand[53], cand[55]) CE(cand[56], cand[58]) \
CE(cand[57], cand[59]) CE(cand[60], cand[62]) CE(cand[61], cand[63]) CE(cand[64], cand[66]) CE(cand[65], cand[67]) CE(cand[68], cand[70]) \
CE(cand[69], cand[71]) CE(cand[2], cand[64]) CE(cand[3], cand[65]) CE(cand[6], cand[68]) CE(cand[7], cand[69]) CE(cand[10], cand[72]) \
CE(cand[2], cand[32]) CE(cand[3], cand[33]) CE(cand[6], cand[36]) CE(cand[7], cand[37]) CE(cand[10], cand[40]) CE(cand[11], cand[41]) \
CE(cand[14], cand[44]) CE(cand[15], cand[45]) CE(cand[18], cand[48]) CE(cand[19], cand[49]) CE(cand[22], cand[52]) CE(cand[23], cand[53]) \
CE(cand[26], cand[56]) CE(cand[27], cand[57]) CE(cand[30], cand[60]) CE(cand[31], cand[61]) CE(cand[34], cand[64]) CE(cand[35], cand[65]) \
CE(cand[38], cand[68]) CE(cand[39], cand[69]) CE(cand[42], cand[72]) CE(cand[2], cand[16]) CE(cand[3], cand[17]) CE(cand[6], cand[20]) \
CE(cand[7], cand[21]) CE(cand[10], cand[24]) CE(cand[11], cand[25]) CE(cand[14], cand[28]) CE(cand[15], cand[29]) CE(cand[18], cand[32]) \
CE(cand[19], cand[33]) CE(cand[22], cand[36]) CE(cand[23], cand[37]) CE(cand[26], cand[40]) CE(cand[27], cand[41]) CE(cand[30], cand[44]) \
CE(cand[31], cand[45]) CE(cand[34], cand[48]) CE(cand[35], cand[49]) CE(cand[38], cand[52]) CE(cand[39], cand[53]) CE(cand[42], cand[56]) \
CE(cand[43], cand[57]) CE(cand[46], cand[60]) CE(cand[47], cand[61]) CE(cand[50], cand[64]) CE(cand[51], cand[65]) CE(cand[54], cand[68]) \
CE(cand[55], cand[69]) CE(cand[58], cand[72]) CE(cand[2], cand[8]) CE(cand[3], cand[9]) CE(cand[6], cand[12]) CE(cand[7], cand[13]) \
CE(cand[10], cand[16]) CE(cand[11], cand[17]) CE(cand[14], cand[20]) CE(cand[15], cand[21]) CE(cand[18], cand[24]) CE(cand[19], cand[25]) \
CE(cand[22], cand[28]) CE(cand[23], cand[29]) CE(cand[26], cand[32]) CE(cand[27], cand[33]) CE(cand[30], cand[36]) CE(cand[31], cand[37]) \
CE(cand[34], cand[40]) CE(cand[35], cand[41]) CE(cand[38], cand[44]) CE(cand[39], cand[45]) CE(cand[42], cand[48]) CE(cand[43], cand[49]) \
CE(cand[46], cand[52]) CE(cand[47], cand[53]) CE(cand[50], cand[56]) CE(cand[51], cand[57]) CE(cand[54], cand[60]) CE(cand[55], cand[61]) \
CE(cand[58], cand[64]) CE(cand[59], cand[65]) CE(cand[62], cand[68]) CE(cand[63], cand[69]) CE(cand[66], cand[72]) CE(cand[2], cand[4]) \
CE(cand[3], cand[5]) CE(cand[6], cand[8]) CE(cand[7], cand[9]) CE(cand[10], cand[12]) CE(cand[11], cand[13]) CE(cand[14], cand[16]) \
CE(cand[15], cand[17]) CE(cand[18], cand[20]) CE(cand[19], cand[21]) CE(cand[22], cand[24]) CE(cand[23], cand[25]) CE(cand[26], cand[28]) \
CE(cand[27], cand[29]) CE(cand[30], cand[32]) CE(cand[31], cand[33]) CE(cand[34], cand[36]) CE(cand[35], cand[37]) CE(cand[38], cand[40]) \
CE(cand[39], cand[41]) CE(cand[42], cand[44]) CE(cand[43], cand[45]) CE(cand[46], cand[48]) CE(cand[47], cand[49]) CE(cand[50], cand[52]) \
CE(cand[51], cand[53]) CE(cand[54], cand[56]) CE(cand[55], cand[57]) CE(cand[58], cand[60]) CE(cand[59], cand[61]) CE(cand[62], cand[64]) \
CE(cand[63], cand[65]) CE(cand[66], cand[68]) CE(cand[67], cand[69]) CE(cand[70], cand[72]) CE(cand[0], cand[1]) CE(cand[2], cand[3]) \
CE(cand[4], cand[5]) CE(cand[6], cand[7]) CE(cand[8], cand[9]) CE(cand[10], cand[11]) CE(cand[12], cand[13]) CE(cand[14], cand[15]) \
CE(cand[16], cand[17]) CE(cand[18], cand[19]) CE(cand[20], cand[21]) CE(cand[22], cand[23]) CE(cand[24], cand[25]) CE(cand[26], cand[27]) \
CE(cand[28], cand[29]) CE(cand[30], cand[31]) CE(cand[32], cand[33]) CE(cand[34], cand[35]) CE(cand[36], cand[37]) CE(cand[38], cand[39]) \
CE(cand[40], cand[41]) CE(cand[42], cand[43]) CE(cand[44], cand[45]) CE(cand[46], cand[47]) CE(cand[48], cand[49]) CE(cand[50], cand[51]) \
CE(cand[52], cand[53]) CE(cand[54], cand[55]) CE(cand[56], cand[57]) CE(cand[58], cand[59]) CE(cand[60], cand[61]) CE(cand[62], cand[63]) \
CE(cand[64], cand[65]) CE(cand[66], cand[67]) CE(cand[68], cand[69]) CE(cand[70], cand[71]) CE(cand[1], cand[64]) CE(cand[3], cand[66]) \
CE(cand[5], cand[68]) CE(cand[7], cand[70]) CE(cand[9], cand[72]) CE(cand[5], cand[36]) CE(cand[7], cand[38]) CE(cand[9], cand[40]) \
CE(cand[11], cand[42]) CE(cand[13], cand[44]) CE(cand[15], cand[46]) CE(cand[17], cand[48]) CE(cand[19], cand[50]) CE(cand[21], cand[52]) \
CE(cand[23], cand[54]) CE(cand[25], cand[56]) CE(cand[27], cand[58]) CE(cand[29], cand[60]) CE(cand[31], cand[62]) CE(cand[33], cand[64]) \
CE(cand[35], cand[66]) CE(cand[21], cand[36]) CE(cand[23], cand[38]) CE(cand[25], cand[40]) CE(cand[27], cand[42]) CE(cand[29], cand[44]) \
CE(cand[31], cand[46]) CE(cand[33], cand[48]) CE(cand[35], cand[50]) CE(cand[29], cand[36]) CE(cand[31], cand[38]) CE(cand[33], cand[40]) \
CE(cand[35], cand[42]) CE(cand[33], cand[36]) CE(cand[35], cand[38]) CE(cand[35], cand[36]) \

#endif
// END GENERATED NETWORKS

__kernel void median_filter_network(__global const float *src,
                                    __global float *dst,
                                    const int width,
                                    const int height,
                                    const int channels)
{
    const int x = get_global_id(0);
    const int y = get_global_id(1);
    const int c = get_global_id(2);
    if (x >= width || y >= height || c >= channels)
        return;

    // Clamped offsets: 2·WINDOW clamps instead of one per element.
    size_t col[WINDOW];
    size_t row[WINDOW];
    #pragma unroll
    for (int d = 0; d < WINDOW; ++d) {
        col[d] = (size_t)clamp(x + d - RADIUS, 0, width - 1) * (size_t)channels + (size_t)c;
        row[d] = (size_t)clamp(y + d - RADIUS, 0, height - 1) * (size_t)width * (size_t)channels;
    }
    float v[WINDOW][WINDOW];          // v[i][j]: row i, column j
    #pragma unroll
    for (int i = 0; i < WINDOW; ++i) {
        #pragma unroll
        for (int j = 0; j < WINDOW; ++j)
            v[i][j] = src[row[i] + col[j]];
    }

    // 1. Columns, then rows.  The networks (generated, below) have
    //    compile-time indices only: straight-line min/max code on registers.
    #pragma unroll
    for (int j = 0; j < WINDOW; ++j) {
        SORT_COLUMN(j)
    }
    SORT_ROWS

    // 2. + 3. The candidates, and the part of a sorting network on them that
    //    decides its middle element.
    float cand[CANDIDATES];
    GATHER
    SELECT
    dst[((size_t)y * (size_t)width + (size_t)x) * (size_t)channels + c] = cand[CANDIDATES / 2];
}

#endif  // RADIUS <= MAX_NETWORK_RADIUS
