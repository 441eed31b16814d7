// camera_rays.h - camera rays of the perspective and orthographic cameras, the per-ray formulas of
// raycast_core/camera.py generate_rays (the frame vectors come from the Python camera).
//
// In:  a CameraFrame filled from camera.py (PerspectiveCamera.image_plane() and forward;
// OrthographicCamera.frame() and extents()), and image positions px, py (pixels from the left /
// top edge). Out: one ray in float64: origin, unit direction, tmin, tmax.
//
// With x = px / W, y = 1 - py / H:
//   perspective:  d = normalize(((c + x a) + y b) - e), o = e, tmin = clip_start / cos,
//                 tmax = clip_end / cos, cos = d . forward (planar clipping, as Cycles);
//   orthographic: o = (centre + ((y - 1/2) ey) up) + ((x - 1/2) ex) right, d = direction,
//                 tmin = clip_start, tmax = clip_end (centre already includes the shift).
// Invariants: the same double operations in the same order as the NumPy code, so origins and
// directions are bit-identical to it; |d| = sqrt((dx^2 + dy^2) + dz^2) as np.linalg.norm, and
// cos = (dx fx + dy fy) + dz fz as camera.py sums it.
// Panoramic cameras stay in camera.py (the renderer does not call this for them).
#pragma once

#include <cmath>

#include "vec3.h"

namespace rc {

enum CameraKind : int { kCameraPerspective = 0, kCameraOrthographic = 1 };

struct CameraFrame {
    int kind = kCameraPerspective;
    double width = 1, height = 1;          // image size in pixels (W, H)
    double clip_start = 0, clip_end = 1;
    // perspective (seed notation, world space): eye e, image-plane corner c, edges a, b
    Vec3<double> e, c, a, b, forward;
    // orthographic: shifted centre, unit right / up / view direction, extents ex, ey
    Vec3<double> centre, right, up, direction;
    double ex = 1, ey = 1;
    // Either kind: the depth pass is the distance along depth_axis (the unit view axis) from
    // depth_origin (the camera position), as camera.depth computes it (depth_along).
    Vec3<double> depth_origin, depth_axis;
};

// camera.depth's rows_dot(p - origin, axis) = ((x0 a0 + x1 a1) + x2 a2) in float64, the same
// operations in the same order (no contraction), so the same value bit for bit.
inline double depth_along(const CameraFrame &f, const Vec3<double> &p) {
    const Vec3<double> r = p - f.depth_origin;
    return (r.x * f.depth_axis.x + r.y * f.depth_axis.y) + r.z * f.depth_axis.z;
}

// Perspective frames: whether the whole image plane lies in front of the eye along forward.
// d . forward is affine in (x, y) over the image [0, 1]^2: positive at the four corners means
// positive everywhere, so tmin = clip_start / cos >= 0 for every ray.
inline bool image_plane_in_front(const CameraFrame &f) {
    for (int i = 0; i < 4; ++i) {
        const Vec3<double> d = ((f.c + double(i & 1) * f.a) + double(i >> 1) * f.b) - f.e;
        if (!(dot(d, f.forward) > 0)) return false;
    }
    return true;
}

struct CameraRay {
    Vec3<double> o, d;
    double tmin, tmax;
};

inline CameraRay camera_ray(const CameraFrame &f, double px, double py) {
    const double x = px / f.width, y = 1.0 - py / f.height;
    CameraRay r;
    if (f.kind == kCameraPerspective) {
        Vec3<double> d = ((f.c + x * f.a) + y * f.b) - f.e;
        const double len = std::sqrt((d.x * d.x + d.y * d.y) + d.z * d.z);
        d = {d.x / len, d.y / len, d.z / len};
        const double cos = (d.x * f.forward.x + d.y * f.forward.y) + d.z * f.forward.z;
        r.o = f.e;
        r.d = d;
        r.tmin = f.clip_start / cos;
        r.tmax = f.clip_end / cos;
    } else {
        r.o = (f.centre + ((y - 0.5) * f.ey) * f.up) + ((x - 0.5) * f.ex) * f.right;
        r.d = f.direction;
        r.tmin = f.clip_start;
        r.tmax = f.clip_end;
    }
    return r;
}

}  // namespace rc
