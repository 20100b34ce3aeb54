/* The floor of a batch of PB decisions: a minimal compiled loop of the same neurons and steps.
 *
 * Each estimate has layer 1 (N Izhikevich neurons with the two visual afferents of Eq. 2),
 * layer 2 (N Izhikevich neurons with a decaying synaptic current) and the decision neuron,
 * stepped with forward Euler for the whole window, as the compiled PB network is; spikes
 * are thresholded, reset and passed on (layer 1 -> layer 2, one synapse each, and layer 2 ->
 * the decision neuron). Nothing else: no monitors, no files, no general synapse machinery.
 * The estimates are independent, so blocks of them run their whole window in turn, with their
 * state in the cache (the build runs each time step for the whole batch, as Brian2 does).
 * This is what the machine can do with these equations in single precision, for
 * benchmarks/bench.py's `batch_floor_decisions_per_s` (the ratio says how far the Brian2
 * build is from it).
 *
 * usage: floor BATCH N STEPS   -> prints the seconds of the simulation
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#ifndef BLOCK
#define BLOCK 16
#endif

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

int main(int argc, char **argv)
{
    if (argc != 4) {
        fprintf(stderr, "usage: floor BATCH N STEPS\n");
        return 2;
    }
    const long batch = atol(argv[1]), n = atol(argv[2]), steps = atol(argv[3]);
    const long m = batch * n;
    const float dt = 0.1f, a = 0.2e-3f * 1e3f, b = 0.26f, c = -65.0f, d = 0.0f;
    const float p2 = 0.04f, p1 = 5.0f, p0 = 140.0f, v_peak = 30.0f;
    const float bias1 = -0.25f, bias2 = -0.5f, decay = expf(-dt / 100.0f);
    float *v1 = malloc(m * sizeof(float)), *u1 = malloc(m * sizeof(float));
    float *v2 = malloc(m * sizeof(float)), *u2 = malloc(m * sizeof(float));
    float *ge = malloc(m * sizeof(float)), *gi = malloc(m * sizeof(float));
    float *isyn = malloc(m * sizeof(float)), *w = malloc(m * sizeof(float));
    float *vd = malloc(batch * sizeof(float)), *ud = malloc(batch * sizeof(float));
    float *id = malloc(batch * sizeof(float));
    char *done1 = calloc(m, 1);
    long fired = 0;
    for (long i = 0; i < m; i++) {
        v1[i] = v2[i] = -64.0f;
        u1[i] = u2[i] = -16.64f;
        ge[i] = 0.5f + 0.5f * (float)(i % n) / (float)n;
        gi[i] = 0.6f;
        isyn[i] = 0.0f;
        w[i] = 2.0f;
    }
    for (long k = 0; k < batch; k++) {
        vd[k] = -64.0f;
        ud[k] = -16.64f;
        id[k] = 0.0f;
    }
    float *on_inh_of = malloc(steps * sizeof(float)), *on_exc_of = malloc(steps * sizeof(float));
    double t0 = now();
    for (long s = 0; s < steps; s++) { /* the shared afferent time courses */
        const float t = s * dt;
        on_inh_of[s] = t >= 2.0f ? 1.0f - expf(-(t - 2.0f)) : 0.0f;
        on_exc_of[s] = t >= 4.0f ? 1.0f - expf(-(t - 4.0f)) : 0.0f;
    }
    /* Estimates are independent: each block of BLOCK estimates runs its whole window while
       its state stays in the cache. */
    for (long k0 = 0; k0 < batch; k0 += BLOCK)
    for (long s = 0; s < steps; s++) {
        const float on_inh = on_inh_of[s], on_exc = on_exc_of[s];
        for (long k = k0; k < k0 + BLOCK && k < batch; k++) {
            float *V1 = v1 + k * n, *U1 = u1 + k * n, *V2 = v2 + k * n, *U2 = u2 + k * n;
            float *GE = ge + k * n, *GI = gi + k * n, *IS = isyn + k * n, *W = w + k * n;
            char *D1 = done1 + k * n;
            float drive = 0.0f;
            for (long i = 0; i < n; i++) {
                /* layer 1: Euler step, threshold, reset; its first spike drives layer 2 */
                const float I1 = bias1 + 100.0f * (GE[i] * on_exc - GI[i] * on_inh);
                float v = V1[i], u = U1[i];
                float vn = v + dt * (p2 * v * v + p1 * v + p0 - u + I1);
                float un = u + dt * a * (b * v - u);
                const int s1 = vn > v_peak;
                V1[i] = s1 ? c : vn;
                U1[i] = s1 ? un + d : un;
                const int first = s1 & !D1[i];
                D1[i] |= s1;
                /* layer 2 */
                v = V2[i];
                u = U2[i];
                vn = v + dt * (p2 * v * v + p1 * v + p0 - u + bias2 + IS[i]);
                un = u + dt * a * (b * v - u);
                const int s2 = vn > v_peak;
                V2[i] = s2 ? c : vn;
                U2[i] = s2 ? un + d : un;
                IS[i] = IS[i] * decay + (first ? W[i] : 0.0f);
                drive += s2;
            }
            /* the decision neuron */
            const float v = vd[k], u = ud[k];
            const float vn = v + dt * (p2 * v * v + p1 * v + p0 - u + bias2 + id[k]);
            const int sd = vn > v_peak;
            vd[k] = sd ? c : vn;
            ud[k] = u + dt * a * (b * v - u) + (sd ? d : 0.0f);
            id[k] = id[k] * decay + drive;
            fired += sd;
        }
    }
    double elapsed = now() - t0;
    printf("%.6f %ld\n", elapsed, fired);
    return 0;
}
