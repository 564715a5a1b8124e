// 5-point Laplacian with a Neumann image border, the operator of the
// rendered system: an outside neighbour is dropped and deg counts only the
// inside neighbours, so  lap = sum(inside neighbours) - deg * u.
// Planar float32 layout: channel c of pixel (y, x) at (c * height + y) * width + x.

__kernel void laplacian5(__global const float *u, __global float *lap,
                         const int width, const int height)
{
    const int x = get_global_id(0);
    const int y = get_global_id(1);
    const int c = get_global_id(2);
    if (x >= width || y >= height) return;
    const int i = (c * height + y) * width + x;
    const float centre = u[i];
    float sum = 0.0f;
    float deg = 0.0f;
    if (x > 0)          { sum += u[i - 1];     deg += 1.0f; }
    if (x < width - 1)  { sum += u[i + 1];     deg += 1.0f; }
    if (y > 0)          { sum += u[i - width]; deg += 1.0f; }
    if (y < height - 1) { sum += u[i + width]; deg += 1.0f; }
    lap[i] = sum - deg * centre;
}
