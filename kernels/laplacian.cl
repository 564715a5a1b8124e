// 5-point Laplacian with a Neumann image border, the operator of the
// rendered system: an outside neighbour is dropped and deg counts only the
// inside neighbours, so  lap = sum(inside neighbours) - deg * u.
// Interleaved layout (numpy H×W×C, C-contiguous): channel c of pixel (y, x)
// at (y * width + x) * channels + c, so host arrays need no transposition.

__kernel void laplacian5(__global const float *u, __global float *lap,
                         const int width, const int height, const int channels)
{
    const int xc = get_global_id(0);   // x * channels + c
    const int y = get_global_id(1);
    const int row = width * channels;
    if (xc >= row || y >= height) return;
    const int i = y * row + xc;
    const float centre = u[i];
    float sum = 0.0f;
    float deg = 0.0f;
    if (xc >= channels)      { sum += u[i - channels]; deg += 1.0f; }
    if (xc < row - channels) { sum += u[i + channels]; deg += 1.0f; }
    if (y > 0)               { sum += u[i - row];      deg += 1.0f; }
    if (y < height - 1)      { sum += u[i + row];      deg += 1.0f; }
    lap[i] = sum - deg * centre;
}
