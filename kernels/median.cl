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
