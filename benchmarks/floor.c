/* The floor of a batch of PB decisions: a minimal compiled loop of the same neurons and steps.
 *
 * Each estimate has layer 1 (N Izhikevich neurons with the two visual afferents of Eq. 2),
 * layer 2 (N Izhikevich neurons with a decaying synaptic current) and the decision neuron,
 * stepped with forward Euler for the whole window, as the compiled PB network is; spikes are
 * thresholded, reset and passed on (layer 1 -> layer 2, one synapse each, and layer 2 -> the
 * decision neuron). Nothing else: no monitors, no files, no general synapse machinery, and
 * not layer 2's mutual inhibition of neighbours, which the network passes only when a neuron
 * fires (rarely: one winner) and a dense loop here would pass at every step (clearly slower),
 * so that the floor would no longer be a floor. This is what
 * the machine can do with these equations in single precision, for benchmarks/bench.py's
 * `batch_floor_decisions_per_s` (the ratio says how far the Brian2 build is from it).
 *
 * The layout is batch-major: within a block of BLOCK estimates, neuron i of every estimate is
 * contiguous (index i*BLOCK + k), so the innermost loop runs across estimates, a whole number
 * of vectors with no remainder, and a block's state stays in the cache for its whole window.
 * (An earlier floor kept each estimate's N neurons contiguous, as Brian2's groups do; its
 * innermost loop of N = 90 ended in a partial vector and scalar steps for every estimate and
 * step, and it was slower, docs/performance.md.)
 *
 * usage: floor BATCH N STEPS   -> prints the seconds of the simulation, the decision neurons'
 * spikes (a check that the loop did its work) and the estimates simulated (BATCH rounded up
 * to whole blocks)
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#ifndef BLOCK
#define BLOCK 64
#endif

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static float *floats(long count, float value)
{
    float *p = aligned_alloc(64, ((count * sizeof(float) + 63) / 64) * 64);
    if (p == NULL) {
        fprintf(stderr, "floor: out of memory\n");
        exit(1);
    }
    for (long i = 0; i < count; i++)
        p[i] = value;
    return p;
}

int main(int argc, char **argv)
{
    if (argc != 4) {
        fprintf(stderr, "usage: floor BATCH N STEPS\n");
        return 2;
    }
    const long batch = atol(argv[1]), n = atol(argv[2]), steps = atol(argv[3]);
    if (batch < 1 || n < 2 || steps < 1) {
        fprintf(stderr, "floor: BATCH >= 1, N >= 2 and STEPS >= 1, got %ld %ld %ld\n", batch, n,
                steps);
        return 2;
    }
    const long blocks = (batch + BLOCK - 1) / BLOCK, m = blocks * BLOCK * n;
    const float dt = 0.2f, a = 0.2e-3f * 1e3f, b = 0.26f, c = -65.0f, d = 0.0f;
    const float p2 = 0.04f, p1 = 5.0f, p0 = 140.0f, v_peak = 30.0f;
    const float bias1 = -0.25f, bias2 = -0.5f, decay = expf(-dt / 100.0f);
    float *v1 = floats(m, -64.0f), *u1 = floats(m, -16.64f);
    float *v2 = floats(m, -64.0f), *u2 = floats(m, -16.64f);
    float *ge = floats(m, 0.0f), *gi = floats(m, 0.6f), *isyn = floats(m, 0.0f);
    float *w = floats(m, 2.0f), *done1 = floats(m, 0.0f);
    float *vd = floats(blocks * BLOCK, -64.0f), *ud = floats(blocks * BLOCK, -16.64f);
    float *id = floats(blocks * BLOCK, 0.0f);
    for (long j = 0; j < m; j++) { /* layer 1's gains rise along the layer (Eq. 2) */
        const long i = (j / BLOCK) % n;
        ge[j] = 0.5f + 0.5f * (float)i / (float)n;
    }
    float *on_inh_of = floats(steps, 0.0f), *on_exc_of = floats(steps, 0.0f);
    long fired = 0;
    double t0 = now();
    for (long s = 0; s < steps; s++) { /* the shared afferent time courses */
        const float t = s * dt;
        on_inh_of[s] = t >= 2.0f ? 1.0f - expf(-(t - 2.0f)) : 0.0f;
        on_exc_of[s] = t >= 4.0f ? 1.0f - expf(-(t - 4.0f)) : 0.0f;
    }
    for (long blk = 0; blk < blocks; blk++) {
        const long o = blk * BLOCK * n;
        float *restrict V1 = v1 + o, *restrict U1 = u1 + o, *restrict V2 = v2 + o;
        float *restrict U2 = u2 + o, *restrict GE = ge + o, *restrict GI = gi + o;
        float *restrict IS = isyn + o, *restrict W = w + o, *restrict D1 = done1 + o;
        float *restrict VD = vd + blk * BLOCK, *restrict UD = ud + blk * BLOCK;
        float *restrict ID = id + blk * BLOCK;
        for (long s = 0; s < steps; s++) {
            const float on_inh = on_inh_of[s], on_exc = on_exc_of[s];
            float drive[BLOCK] __attribute__((aligned(64)));
            for (int k = 0; k < BLOCK; k++)
                drive[k] = 0.0f;
            for (long i = 0; i < n; i++) {
                const long r = i * BLOCK; /* neuron i of the block's estimates */
                float *restrict v1_ = V1 + r, *restrict u1_ = U1 + r, *restrict v2_ = V2 + r;
                float *restrict u2_ = U2 + r, *restrict ge_ = GE + r, *restrict gi_ = GI + r;
                float *restrict is_ = IS + r, *restrict w_ = W + r, *restrict d1_ = D1 + r;
#pragma GCC ivdep
                for (int k = 0; k < BLOCK; k++) {
                    /* layer 1: Euler step, threshold, reset; its first spike drives layer 2 */
                    const float I1 = bias1 + 100.0f * (ge_[k] * on_exc - gi_[k] * on_inh);
                    float v = v1_[k], u = u1_[k];
                    float vn = v + dt * (p2 * v * v + p1 * v + p0 - u + I1);
                    float un = u + dt * a * (b * v - u);
                    const float f1 = vn > v_peak ? 1.0f : 0.0f;
                    v1_[k] = f1 > 0.0f ? c : vn;
                    u1_[k] = un + f1 * d;
                    const float first = f1 * (1.0f - d1_[k]);
                    d1_[k] = d1_[k] > f1 ? d1_[k] : f1;
                    /* layer 2 */
                    v = v2_[k];
                    u = u2_[k];
                    vn = v + dt * (p2 * v * v + p1 * v + p0 - u + bias2 + is_[k]);
                    un = u + dt * a * (b * v - u);
                    const float f2 = vn > v_peak ? 1.0f : 0.0f;
                    v2_[k] = f2 > 0.0f ? c : vn;
                    u2_[k] = un + f2 * d;
                    is_[k] = is_[k] * decay + first * w_[k];
                    drive[k] += f2;
                }
            }
            /* the decision neuron */
            for (long k = 0; k < BLOCK; k++) {
                const float v = VD[k], u = UD[k];
                const float vn = v + dt * (p2 * v * v + p1 * v + p0 - u + bias2 + ID[k]);
                const float fd = vn > v_peak ? 1.0f : 0.0f;
                VD[k] = fd > 0.0f ? c : vn;
                UD[k] = u + dt * a * (b * v - u) + fd * d;
                ID[k] = ID[k] * decay + drive[k];
                fired += fd > 0.0f;
            }
        }
    }
    double elapsed = now() - t0;
    printf("%.6f %ld %ld\n", elapsed, fired, blocks * BLOCK);
    return 0;
}
