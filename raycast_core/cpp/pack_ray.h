// pack_ray.h - per-ray constants of the single-ray 4-triangle watertight test: PackRay (the
// WatertightRay values broadcast to 4 SSE lanes, for test_pack in tracer_pack4.h) and
// LazyWatertight, which builds a ray's WatertightRay and PackRay only when a leaf needs them.
//
// In: a WatertightRay<float> and tmin, or ray k of a shared-axes Packet (frustum.h), whose sh rows
// hold WatertightRay's values. Out: 7 __m128 (ox, oy, oz, Sx, Sy, Sz, tmin) and the axis
// permutation kx, ky, kz.
#pragma once

#include "frustum.h"   // Packet
#include "triangle.h"  // WatertightRay

namespace rc {

#if RC_BVH_SSE
struct PackRay {
    __m128 ox, oy, oz, Sx, Sy, Sz, tmin;
    int kx, ky, kz;
    PackRay() = default;
    explicit PackRay(const WatertightRay<float> &w, float tmin_)
        : ox(_mm_set1_ps(w.ox)), oy(_mm_set1_ps(w.oy)), oz(_mm_set1_ps(w.oz)), Sx(_mm_set1_ps(w.Sx)),
          Sy(_mm_set1_ps(w.Sy)), Sz(_mm_set1_ps(w.Sz)), tmin(_mm_set1_ps(tmin_)), kx(w.kx), ky(w.ky), kz(w.kz) {}
    // From ray k of a shared-axes packet, whose sh rows hold WatertightRay's ox .. Sz.
    template <int K>
    PackRay(const Packet<K> &P, int k)
        : ox(_mm_set1_ps(P.sh[0][k])), oy(_mm_set1_ps(P.sh[1][k])), oz(_mm_set1_ps(P.sh[2][k])),
          Sx(_mm_set1_ps(P.sh[3][k])), Sy(_mm_set1_ps(P.sh[4][k])), Sz(_mm_set1_ps(P.sh[5][k])),
          tmin(_mm_set1_ps(P.tmin[k])), kx(P.kx), ky(P.ky), kz(P.kz) {}
};
#endif

// A ray's WatertightRay (three divisions) and, float32, its PackRay, built at the first leaf
// that needs them: a ray that reaches no leaf never pays for them. The values are the
// constructors', whenever they are built. Measured (docs/benchmarks.md, stop 20): a batch of
// rays that reach no leaf +20 %; incoherent rays, most of which reach one, unchanged.
template <typename Real>
struct LazyWatertight {
    const Ray<Real> &ray;
    WatertightRay<Real> wr;
    bool have_wr = false;
#if RC_BVH_SSE
    PackRay pr;
    bool have_pr = false;
    const PackRay &pack(float tmin) {
        if (!have_pr) {
            pr = PackRay(watertight(), tmin);
            have_pr = true;
        }
        return pr;
    }
#endif
    explicit LazyWatertight(const Ray<Real> &r) : ray(r) {}
    const WatertightRay<Real> &watertight() {
        if (!have_wr) {
            wr = WatertightRay<Real>(ray.o, ray.d);
            have_wr = true;
        }
        return wr;
    }
};

}  // namespace rc
