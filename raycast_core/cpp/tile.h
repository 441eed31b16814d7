// tile.h - one render tile in one call: sample positions (sampler.h), camera rays
// (camera_rays.h), tracing and Whitted shading (shade.h), reconstruction (film.h). The C++ path of
// raycast_core/renderer.py for the perspective and orthographic cameras.
//
// In:  the tracer and shader of each worker (WorkerViews, replicas.h: copies for the workers
//      beyond the first in small scenes, results the same), a CameraFrame, a TileJob (tile rectangle, image size, samples
// per pixel n, seed, filter, transparent film, effect plan), the worker count. Out: TileOutput, per
// tile pixel (row-major): RGBA float32, and the pixel-centre data passes (hit, position float64,
// face-forwarded shading normal float32, object, material); ray counts; seconds per stage.
//
// Stages, each timed on its own (TileOutput.seconds); each is one parallel_for over independent
// items (threads.h; splat: two), so the output is the same for any thread count:
//   rays:  one pass over the pixels of the extended rectangle (film.h): the pixel-centre ray at
//          (col + 1/2, row + 1/2) of those inside the tile; with n > 1 the n samples of every
//          pixel; rays in float64, rounded to the tracer precision (as the Python path's astype);
//   trace: items [0, P) the centre rays, [S0, S0 + N) the samples (S0 >= P), each in block
//          order (block_order: packets of square pixel blocks; the order changes no value).
//          n = 1: the centre rays shaded (radiance and first hit, as Tracer.shade); n > 1: the
//          centre rays intersected with mask VIS_CAMERA for the data passes (normal
//          face-forwarded against the float64 direction, as renderer._face_forward) and the
//          samples shaded (radiance kept as float32);
//   splat: n > 1: film.h; n = 1 the radiance itself. Transparent film: RGB 0 and alpha 0 where
//          the camera ray missed, alpha 1 elsewhere; otherwise alpha 1.
// The counts are those of the Python path: camera = the shaded rays plus, with n > 1, the centre
// rays; shadow, reflection, refraction from the shader.
#pragma once

#include <algorithm>
#include <array>
#include <chrono>
#include <utility>
#include <vector>

#include "camera_rays.h"
#include "camera_shading.h"
#include "film.h"
#include "replicas.h"
#include "sampler.h"
#include "threads.h"

namespace rc {

struct TileJob {
    PixelRect tile;
    int64_t width = 1, height = 1;  // the image
    int n = 1;
    uint64_t seed = 0;
    FilterSpec filter;
    bool transparent = false;
    EffectPlanC plan;
};

struct TileOutput {
    // tile pixels: rgba 4, hit 1, pos 3, normal 3, object 1, material 1 per pixel (caller-allocated)
    float *rgba = nullptr, *normal = nullptr;
    bool *hit = nullptr;
    double *pos = nullptr;
    int32_t *object = nullptr, *material = nullptr;
    double *depth = nullptr;  // 1 per pixel: depth_along(camera, position), 0 on a miss
    RayCounts counts;
    size_t packet_rays = 0;
    std::array<double, 3> seconds{};  // rays, trace, splat
};

template <typename Real>
struct RayBuffer {
    std::vector<Real> o, d, tmin, tmax;
    void resize(size_t n) { o.resize(3 * n); d.resize(3 * n); tmin.resize(n); tmax.resize(n); }
    void store(size_t i, const CameraRay &r) {
        for (int k = 0; k < 3; ++k) { o[3 * i + k] = Real(r.o[k]); d[3 * i + k] = Real(r.d[k]); }
        tmin[i] = Real(r.tmin);
        tmax[i] = Real(r.tmax);
    }
    Ray<Real> at(size_t i) const {
        Ray<Real> r;
        r.o = load3<Real>(&o[3 * i]);
        r.d = load3<Real>(&d[3 * i]);
        r.tmin = tmin[i];
        r.tmax = tmax[i];
        return r;
    }
};

// The order in which the camera rays of rect's pixels are traced: blocks of bw x bh pixels, the
// pixels of a block row by row. The whole blocks come first (block rows top to bottom, blocks
// left to right), then the blocks cut by the right and bottom edges, so that the whole blocks sit
// at multiples of bw * bh and, where that is kPacket, each packet (frustum.h) is one block.
// order[j] = the row-major index (PixelRect::index) of the j-th traced pixel. A packet then covers
// a block of pixels instead of a strip of one row: with 4 x 4 blocks of pixel-centre rays its
// frustum is 4 pixels wide and high instead of 16 x 1, so it enters fewer BVH nodes (1.2x the
// rays per second at 100k triangles, docs/benchmarks.md). Every ray's result depends on that ray
// alone, so the order changes no pixel.
inline std::vector<size_t> block_order(const PixelRect &rect, int64_t bw, int64_t bh) {
    const int64_t w = rect.width(), h = rect.height();
    const int64_t W = w / bw * bw, H = h / bh * bh;  // the whole blocks cover [0, W) x [0, H)
    std::vector<size_t> order;
    order.reserve(rect.pixels());
    auto blocks = [&](int64_t y0, int64_t y1, int64_t x0, int64_t x1) {
        for (int64_t by = y0; by < y1; by += bh)
            for (int64_t bx = x0; bx < x1; bx += bw)
                for (int64_t y = by; y < std::min(y1, by + bh); ++y)
                    for (int64_t x = bx; x < std::min(x1, bx + bw); ++x) order.push_back(size_t(y * w + x));
    };
    blocks(0, H, 0, W);  // whole blocks
    blocks(0, H, W, w);  // cut by the right edge
    blocks(H, h, 0, w);  // cut by the bottom edge (and the corner)
    return order;
}

// The pixel block for n samples per pixel (traced pixel by pixel): about kPacket / n pixels, so
// that a packet covers about one block: 4 x 4 at one sample and 4 x 2 at two (16 rays), 2 x 2 at
// three to five (12 to 20 rays), 2 x 1 at six to fifteen (12 to 30), one pixel from sixteen on.
inline std::pair<int64_t, int64_t> packet_block(int n) {
    const int pixels = (kPacket + n - 1) / n;
    if (pixels >= 16) return {4, 4};
    if (pixels >= 8) return {4, 2};
    if (pixels >= 4) return {2, 2};
    if (pixels >= 2) return {2, 1};
    return {1, 1};
}

template <typename Real>
void render_tile(const WorkerViews<Real> &views, const CameraFrame &cam, const TileJob &job,
                 int threads, bool packets, TileOutput &out) {
    using clock = std::chrono::steady_clock;
    const PixelRect &tile = job.tile;
    const size_t P = tile.pixels(), n = size_t(job.n);
    const bool multi = job.n > 1;
    const PixelRect ext = multi ? extended_rect(tile, job.filter.margin(), job.width, job.height) : tile;
    const size_t N = multi ? ext.pixels() * n : 0;
    auto since = [](clock::time_point t0) { return std::chrono::duration<double>(clock::now() - t0).count(); };

    // --- rays: one pass over the pixels of ext (centre rays for those inside the tile) --------------
    clock::time_point t0 = clock::now();
    RayBuffer<Real> centre, samples;
    centre.resize(P);
    samples.resize(N);
    std::vector<double> cdir(multi ? 3 * P : 0), px(N), py(N);
    parallel_for(ext.pixels(), threads, [&](size_t b, size_t e, int) {
        std::vector<std::pair<double, int>> order;
        for (size_t p = b; p < e; ++p) {
            const int64_t row = ext.row(p), col = ext.col(p);
            if (tile.contains(row, col)) {
                const size_t q = tile.index(row, col);
                const CameraRay r = camera_ray(cam, double(col) + 0.5, double(row) + 0.5);
                centre.store(q, r);
                if (multi)
                    for (int k = 0; k < 3; ++k) cdir[3 * q + k] = r.d[k];
            }
            if (!multi) continue;
            rect_samples(ext, job.n, job.seed, p, p + 1, px.data(), py.data(), order);
            for (size_t i = p * n; i < (p + 1) * n; ++i) samples.store(i, camera_ray(cam, px[i], py[i]));
        }
    });
    out.seconds[0] = since(t0);
    // Trace order (block_order): centre rays by tile pixel, samples by extended-rectangle pixel.
    const auto [cbw, cbh] = packet_block(1);
    const std::vector<size_t> centre_order = block_order(tile, cbw, cbh);
    const auto [sbw, sbh] = packet_block(job.n);
    const std::vector<size_t> sample_order = multi ? block_order(ext, sbw, sbh) : std::vector<size_t>();
    auto centre_at = [&](size_t j) { return centre_order[j]; };
    auto sample_at = [&](size_t j) { return sample_order[j / n] * n + j % n; };

    // --- trace and shade: items [0, P) the centre rays, [S0, S0 + N) the samples ------------------
    t0 = clock::now();
    std::vector<float> values(4 * N);  // float32 radiance, as Tracer.shade returns it, and alpha
    // Items [0, P) the centre rays, [S0, S0 + N) the samples: S0 is P rounded up to whole
    // parallel_for chunks (items [P, S0) are empty), so that the chunks of samples start where
    // the block order does, not mid-block by P's remainder. Each chunk then starts on a whole
    // block where a block's bw * bh * n rays divide kChunk (n = 1, 2, 4, 8, 16).
    const size_t S0 = multi ? (P + kChunk - 1) / kChunk * kChunk : P;
    std::vector<RayCounts> counts(static_cast<size_t>(parallel_workers(S0 + N, threads)));
    std::vector<size_t> np(counts.size(), 0);
    const EffectPlanC &plan = job.plan;
    auto pass = [&](size_t i, const FirstHit<Real> &fh, const Vec3<double> &nrm) {
        out.hit[i] = fh.hit;
        out.object[i] = fh.hit ? fh.object : -1;
        out.material[i] = fh.hit ? fh.material : -1;
        Vec3<double> p;
        for (int k = 0; k < 3; ++k) {
            p[k] = fh.hit ? double(fh.p[k]) : 0.0;
            out.pos[3 * i + k] = p[k];
            out.normal[3 * i + k] = fh.hit ? float(nrm[k]) : 0.f;
        }
        out.depth[i] = fh.hit ? depth_along(cam, p) : 0.0;
    };
    // Shades the rays at trace positions [b, e) of `rays` (item = at(position)): sink(item,
    // radiance, first hit).
    auto shade = [&](const RayBuffer<Real> &rays, auto &&at, size_t b, size_t e, int w, auto &&sink) {
        np[size_t(w)] += shade_camera_rays(views.tracer(w), views.shader(w), b, e, packets, plan, counts[size_t(w)],
                                           [&](size_t j) { return rays.at(at(j)); },
                                           [&](size_t j, const Vec3<Real> &L, const FirstHit<Real> &fh) {
                                               sink(at(j), L, fh);
                                           });
    };
    // n > 1: the centre rays [b, e) intersected (mask VIS_CAMERA, as the shaded camera rays) for
    // the data passes only.
    auto data_passes = [&](size_t b, size_t e, int w) {
        counts[size_t(w)].camera += e - b;
        const Tracer<Real> &tracer = views.tracer(w);
        np[size_t(w)] += intersect_batch(tracer, b, e, kVisCamera, packets,
                                         [&](size_t j) { return centre.at(centre_at(j)); },
                                         [&](size_t j, const Ray<Real> &ray, const HitRecord<Real> &rec) {
            const size_t i = centre_at(j);
            FirstHit<Real> fh;
            SurfaceHit<Real> h;
            if (rec.prim >= 0) {
                h = tracer.surface(ray, rec);
                fh.hit = h.finite();  // an overflowed record is a miss, as in Tracer.intersect
            }
            Vec3<double> nrm;
            if (fh.hit) {
                fh.p = h.p;
                fh.object = h.object;
                fh.material = h.material;
                // renderer._face_forward: the float64 direction against ng, ns against ng in Real
                const Vec3<double> d{cdir[3 * i], cdir[3 * i + 1], cdir[3 * i + 2]};
                const Vec3<double> ng{double(h.ng.x), double(h.ng.y), double(h.ng.z)};
                const double sigma = ((d.x * ng.x + d.y * ng.y) + d.z * ng.z) < 0 ? 1.0 : -1.0;
                const double same = ((h.ns.x * h.ng.x + h.ns.y * h.ng.y) + h.ns.z * h.ng.z) >= 0 ? 1.0 : -1.0;
                const double s = sigma * same;
                nrm = {double(h.ns.x) * s, double(h.ns.y) * s, double(h.ns.z) * s};
            }
            pass(i, fh, nrm);
        });
    };
    parallel_for(S0 + N, threads, [&](size_t b, size_t e, int w) {
        if (b < P && !multi) {
            shade(centre, centre_at, b, std::min(e, P), w,
                  [&](size_t i, const Vec3<Real> &L, const FirstHit<Real> &fh) {
                const bool clear = job.transparent && !fh.hit;
                for (int k = 0; k < 3; ++k) out.rgba[4 * i + k] = clear ? 0.f : float(L[k]);
                out.rgba[4 * i + 3] = job.transparent ? (fh.hit ? 1.f : 0.f) : 1.f;
                pass(i, fh, {double(fh.nsf.x), double(fh.nsf.y), double(fh.nsf.z)});
            });
        } else if (b < P) {
            data_passes(b, std::min(e, P), w);
        }
        if (e <= S0) return;
        // The sample values are stored as float and widened in the splat: GCC 12.2's SLP
        // vectorizer drops the rounding of double(float(x)) for two of three lanes (reproduced
        // outside this code), so the float32 rounding must not be a round trip in one expression.
        shade(samples, sample_at, std::max(b, S0) - S0, e - S0, w,
              [&](size_t i, const Vec3<Real> &L, const FirstHit<Real> &fh) {
            const bool clear = job.transparent && !fh.hit;
            for (int k = 0; k < 3; ++k) values[4 * i + k] = clear ? 0.f : float(L[k]);
            values[4 * i + 3] = job.transparent ? (fh.hit ? 1.f : 0.f) : 1.f;
        });
    });
    for (const RayCounts &c : counts) out.counts += c;
    for (size_t v : np) out.packet_rays += v;
    out.packet_rays += out.counts.shadow_in_packets + out.counts.secondary_in_packets;
    out.seconds[1] = since(t0);

    // --- splat ----------------------------------------------------------------------------------
    t0 = clock::now();
    if (multi) splat_tile(job.filter, ext, tile, job.n, px.data(), py.data(), values.data(), out.rgba, threads);
    out.seconds[2] = since(t0);
}

}  // namespace rc
