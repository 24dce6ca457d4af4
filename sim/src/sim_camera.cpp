#include "tele/sim/sim_camera.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "tele/core/error.hpp"

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

// The renderer, in order of a frame:
//   1. Faces (convex planar polygons, outward normal, flat colour or a procedural texture) are
//      gathered: the arm and the work cell's boxes every frame (they move), the room once.
//   2. Each face is culled when it faces away, lit (Lambert: ambient + diffuse * max(0, n·l)),
//      moved into the camera frame, clipped against the near plane and the four image borders
//      (Sutherland-Hodgman, so every vertex left projects inside the image), given a mip level
//      from its texel footprint, projected and split into a fan of triangles.
//   3. Triangles are scan-converted with exact integer edge functions (8 sub-pixel bits, top-left
//      fill rule, so faces sharing an edge leave no cracks and draw no pixel twice): per row the
//      span where all three edge functions are non-negative comes from one division per edge,
//      then 1/z (the z-buffer value), u/z and v/z step incrementally along the span. Texture
//      coordinates are perspective-correct every kSubSpan pixels and stepped in fixed point in
//      between; texels are palette bytes in Morton order (see Texture), so the lookups mostly
//      hit the cache.
//   4. Sensor noise: each row adds a window, at a random offset, of a seeded Gaussian table.
// Faces are drawn roughly front to back (arm, cell, room) so the z-test rejects most hidden
// pixels before they are shaded. Shading is flat per face (no shadows, no anti-aliasing).

namespace tele {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr int kMinSide = 16;
constexpr int kMaxWidth = 3840;
constexpr int kMaxHeight = 2160;
constexpr double kNear_m = 0.02;
constexpr double kMaxElevation_rad = 85.0 * kPi / 180.0;
constexpr int kSubBits = 8;  // sub-pixel precision of the edge functions
constexpr int64_t kSub = int64_t{1} << kSubBits;
constexpr double kGuard_px = 1.0;  // the side clip planes sit this far outside the image
constexpr int kMaxFaceVerts = 12;
constexpr int kMaxClipVerts = kMaxFaceVerts + 8;  // each of the 5 planes adds at most one
constexpr int kPrismSides = 12;
constexpr double kTableTile_m = 0.2;   // texture tiles of the table
constexpr int kSubSpan = 16;           // pixels between perspective divisions in textured spans
constexpr int kNoisePeriod = 1 << 16;  // Gaussian table length before the row window
constexpr uint8_t kClearGrey = 90;     // where nothing is drawn (never, inside the closed room)

// Room around the cell (base frame, m): floor 0.70 m under the table's underside, four walls
// and a ceiling, so every view ray hits something.
constexpr double kFloorZ_m = -0.75;
constexpr double kCeilingZ_m = 2.0;
constexpr double kRoomXMin_m = -1.3, kRoomXMax_m = 2.4;
constexpr double kRoomYMin_m = -1.6, kRoomYMax_m = 2.0;

using Rgb = std::array<uint8_t, 3>;
constexpr Rgb kArmOrange{232, 118, 28};
constexpr Rgb kJointGrey{62, 63, 68};
constexpr Rgb kSensorSilver{178, 182, 188};
constexpr Rgb kGripperDark{48, 48, 54};
constexpr Rgb kFingerGrey{105, 106, 112};
constexpr Rgb kLegGrey{70, 72, 76};
// Work-cell boxes other than the table, in turn.
constexpr std::array<Rgb, 4> kBoxColors{
    {{38, 92, 212}, {200, 40, 40}, {40, 160, 70}, {220, 200, 40}}};

enum TextureId : int8_t { kNoTexture = -1, kWood = 0, kFloor = 1, kWall = 2, kTextureCount = 3 };

// A convex planar polygon, vertices in order around it, outward normal.
struct Face {
  std::array<Vec3, kMaxFaceVerts> p_base;
  std::array<double, kMaxFaceVerts> u_m{};  // surface coordinates for the texture (m)
  std::array<double, kMaxFaceVerts> v_m{};
  int n = 0;
  Vec3 normal_base = Vec3::UnitZ();
  int8_t texture = kNoTexture;
  Rgb color{};
};

// ---------------------------------------------------------------------------------------------
// Procedural textures: tileable value noise, baked once per process with their mip chains.

uint32_t hash3(uint32_t x, uint32_t y, uint32_t seed) noexcept {
  uint32_t h = x * 0x8da6b343u ^ y * 0xd8163841u ^ seed * 0xcb1ab31fu;
  h ^= h >> 13;
  h *= 0x5bd1e995u;
  h ^= h >> 15;
  return h;
}

double hash01(int x, int y, uint32_t seed) noexcept {
  return static_cast<double>(hash3(static_cast<uint32_t>(x), static_cast<uint32_t>(y), seed) >> 8) /
         16777216.0;
}

// Value noise with periods of period_x, period_y lattice cells, in [0, 1).
double valueNoise(double x, double y, int period_x, int period_y, uint32_t seed) noexcept {
  const double fx = std::floor(x), fy = std::floor(y);
  const int ix = static_cast<int>(fx), iy = static_cast<int>(fy);
  const double tx = x - fx, ty = y - fy;
  const double sx = tx * tx * (3.0 - 2.0 * tx), sy = ty * ty * (3.0 - 2.0 * ty);
  auto at = [&](int i, int j) {
    const int wi = ((i % period_x) + period_x) % period_x;
    const int wj = ((j % period_y) + period_y) % period_y;
    return hash01(wi, wj, seed);
  };
  const double a = at(ix, iy), b = at(ix + 1, iy), c = at(ix, iy + 1), d = at(ix + 1, iy + 1);
  return (a + (b - a) * sx) + ((c + (d - c) * sx) - (a + (b - a) * sx)) * sy;
}

// Fractal sum of `octaves` value noises over a unit square (x, y in [0, 1) per tile) with
// `cells_x` x `cells_y` cells at the first octave; tileable; in about [0, 1).
double fbm(double x, double y, int cells_x, int cells_y, int octaves, uint32_t seed) noexcept {
  double sum = 0.0, amp = 0.5, norm = 0.0;
  for (int o = 0; o < octaves; ++o) {
    const int cx = cells_x << o, cy = cells_y << o;
    sum += amp * valueNoise(x * cx, y * cy, cx, cy, seed + static_cast<uint32_t>(o) * 7919u);
    norm += amp;
    amp *= 0.5;
  }
  return sum / norm;
}

uint32_t packRgb(double r, double g, double b) noexcept {
  auto c = [](double v) { return static_cast<uint32_t>(std::clamp(std::lround(v), 0L, 255L)); };
  return c(r) | (c(g) << 8) | (c(b) << 16);
}

// Bits of v spread to the even bit positions (Morton order): 0b1011 -> 0b1000101.
constexpr uint32_t spreadBits(uint32_t v) noexcept {
  uint32_t x = v & 0xFFFFu;
  x = (x | (x << 8)) & 0x00FF00FFu;
  x = (x | (x << 4)) & 0x0F0F0F0Fu;
  x = (x | (x << 2)) & 0x33333333u;
  x = (x | (x << 1)) & 0x55555555u;
  return x;
}

constexpr int kMaxTextureLog2 = 10;

struct MortonTable {
  std::array<uint32_t, 1 << kMaxTextureLog2> spread{};
  constexpr MortonTable() noexcept {
    for (uint32_t i = 0; i < spread.size(); ++i) spread[i] = spreadBits(i);
  }
};
constexpr MortonTable kMorton;

inline size_t mortonIndex(int u, int v) noexcept {
  return kMorton.spread[static_cast<size_t>(u)] | (kMorton.spread[static_cast<size_t>(v)] << 1);
}

// A procedural texture: every material here (wood, concrete, plaster) varies along one colour
// ramp, so a texel is one byte indexing a 256-colour palette, a quarter of the memory traffic of
// RGB texels. Texels are stored in Morton (Z) order, so that the diagonal walks a perspective
// span makes through a texture stay within a few cache lines and pages: spread[u] | spread[v] << 1
// is the index of texel (u, v) in any level.
struct Texture {
  int log2_size = 0;
  double texels_per_m = 0.0;
  int levels = 0;
  std::array<size_t, 16> offset{};      // first texel of each mip level
  std::vector<uint8_t> texels;          // palette indices, level 0 first, Morton order
  std::array<uint32_t, 256> palette{};  // 0x00BBGGRR

  [[nodiscard]] const uint8_t* level(int l) const noexcept {
    return texels.data() + offset[static_cast<size_t>(l)];
  }
};

// Allocates the mip chain of a size x size texture and fills level 0 with ramp(u, v) in [0, 1],
// the position on the palette's colour ramp.
template <typename RampFn>
Texture bakeTexture(int log2_size, double tile_m, const std::array<uint32_t, 256>& palette,
                    RampFn ramp) {
  Texture t;
  t.log2_size = log2_size;
  t.palette = palette;
  const int size = 1 << log2_size;
  t.texels_per_m = size / tile_m;
  size_t total = 0;
  int levels = 0;
  for (int s = size; s >= 4 && levels < 16; s >>= 1) {
    t.offset[static_cast<size_t>(levels)] = total;
    total += static_cast<size_t>(s) * static_cast<size_t>(s);
    ++levels;
  }
  t.levels = levels;
  t.texels.resize(total);
  // Row-major working copy of the current level; stored in Morton order level by level.
  std::vector<uint8_t> cur(static_cast<size_t>(size) * static_cast<size_t>(size));
  for (int v = 0; v < size; ++v) {
    for (int u = 0; u < size; ++u) {
      cur[static_cast<size_t>(v * size + u)] =
          static_cast<uint8_t>(std::clamp(std::lround(255.0 * ramp(u, v)), 0L, 255L));
    }
  }
  for (int l = 0; l < levels; ++l) {
    const int s = size >> l;
    if (l > 0) {
      // Box filter of the level above (still row-major in `cur`), in place: every write lands
      // before the texels still to be read.
      for (int v = 0; v < s; ++v) {
        for (int u = 0; u < s; ++u) {
          const size_t q = static_cast<size_t>(2 * v * 2 * s + 2 * u);
          const int sum = cur[q] + cur[q + 1] + cur[q + static_cast<size_t>(2 * s)] +
                          cur[q + static_cast<size_t>(2 * s + 1)];
          cur[static_cast<size_t>(v * s + u)] = static_cast<uint8_t>((sum + 2) / 4);
        }
      }
    }
    uint8_t* dst = t.texels.data() + t.offset[static_cast<size_t>(l)];
    for (int v = 0; v < s; ++v) {
      for (int u = 0; u < s; ++u) dst[mortonIndex(u, v)] = cur[static_cast<size_t>(v * s + u)];
    }
  }
  return t;
}

// Palette from black (index 0) to `top` (255), scaled linearly.
std::array<uint32_t, 256> rampPalette(double r, double g, double b) noexcept {
  std::array<uint32_t, 256> p{};
  for (int i = 0; i < 256; ++i) {
    const double k = i / 255.0;
    p[static_cast<size_t>(i)] = packRgb(r * k, g * k, b * k);
  }
  return p;
}

// Table top: 0.6 m tiles of four 15 cm planks, grain along u, per-plank tone, dark seams.
Texture makeWood() {
  constexpr int kLog2 = 10;
  constexpr int kSize = 1 << kLog2;
  constexpr int kPlank = kSize / 4;
  return bakeTexture(kLog2, 0.6, rampPalette(240.0, 179.0, 115.0), [](int u, int v) {
    const int plank = v / kPlank;
    const double x = static_cast<double>(u) / kSize, y = static_cast<double>(v) / kSize;
    const double tone = 0.88 + 0.22 * hash01(plank, 0, 11u);
    const double warp = fbm(x, y, 3, 12, 4, 21u + static_cast<uint32_t>(plank));
    const double phase = 2.0 * kPi * (y * 48.0 + 5.0 * warp + hash01(plank, 1, 12u));
    const double ring = std::pow(0.5 + 0.5 * std::sin(phase), 3.0);
    // Fine streaks along the grain and per-texel noise.
    const double streak = valueNoise(x * 16.0, y * 512.0, 16, 512, 31u) - 0.5;
    const double grain = hash01(u, v, 41u) - 0.5;
    double k = (0.80 - 0.25 * ring + 0.075 * streak + 0.045 * grain) * tone;
    const int in_plank = v % kPlank;
    if (in_plank < 2 || in_plank >= kPlank - 1) k *= 0.43;
    return k;
  });
}

// Floor: 1 m tiles of four 0.5 m concrete slabs with grout joints and mottling.
Texture makeFloor() {
  constexpr int kLog2 = 9;
  constexpr int kSize = 1 << kLog2;
  constexpr int kSlab = kSize / 2;
  return bakeTexture(kLog2, 1.0, rampPalette(255.0 * 1.03, 255.0, 255.0 * 0.95), [](int u, int v) {
    const double x = static_cast<double>(u) / kSize, y = static_cast<double>(v) / kSize;
    const int slab = (u / kSlab) + 2 * (v / kSlab);
    const double tone = 0.92 + 0.12 * hash01(slab, 3, 51u);
    const double mottle = fbm(x, y, 8, 8, 5, 61u) - 0.5;
    const double speck = hash01(u, v, 71u) - 0.5;
    double grey = (132.0 + 46.0 * mottle + 20.0 * speck) * tone;
    if (u % kSlab < 3 || v % kSlab < 3) grey = 72.0 + 8.0 * speck;
    return grey / 255.0;
  });
}

// Walls and ceiling: off-white plaster.
Texture makeWall() {
  constexpr int kLog2 = 9;
  constexpr int kSize = 1 << kLog2;
  constexpr double kTop = 1.25;  // the palette's brightest entry relative to the mean
  return bakeTexture(kLog2, 1.0, rampPalette(208.0 * kTop, 200.0 * kTop, 184.0 * kTop),
                     [](int u, int v) {
                       const double x = static_cast<double>(u) / kSize;
                       const double y = static_cast<double>(v) / kSize;
                       const double cloud = fbm(x, y, 4, 4, 6, 81u) - 0.5;
                       const double speck = hash01(u, v, 91u) - 0.5;
                       return (1.0 + 0.12 * cloud + 0.04 * speck) / kTop;
                     });
}

struct Textures {
  std::array<Texture, kTextureCount> t;
};

// Baked once per process (they do not depend on any parameter), then read-only.
const Textures& sharedTextures() {
  static const Textures kTex = [] {
    Textures x;
    x.t[kWood] = makeWood();
    x.t[kFloor] = makeFloor();
    x.t[kWall] = makeWall();
    return x;
  }();
  return kTex;
}

// ---------------------------------------------------------------------------------------------
// Geometry helpers.

double wrapPi(double a) noexcept {
  return std::remainder(a, 2.0 * kPi);
}

// Planar texture coordinates for an axis-aligned face: the two axes the normal is not along.
void planarUv(Face& f) noexcept {
  const Vec3 n = f.normal_base.cwiseAbs();
  for (int i = 0; i < f.n; ++i) {
    const Vec3& p = f.p_base[static_cast<size_t>(i)];
    double u = 0.0, v = 0.0;
    if (n.z() >= n.x() && n.z() >= n.y()) {
      u = p.x();
      v = p.y();
    } else if (n.x() >= n.y()) {
      u = p.y();
      v = -p.z();
    } else {
      u = p.x();
      v = -p.z();
    }
    f.u_m[static_cast<size_t>(i)] = u;
    f.v_m[static_cast<size_t>(i)] = v;
  }
}

// Appends to `faces` without ever growing it past its reserved capacity. Real-time safe.
class FaceSink {
 public:
  explicit FaceSink(std::vector<Face>& faces) noexcept : faces_(faces) {}
  Face* next() noexcept {
    if (faces_.size() >= faces_.capacity()) return nullptr;
    faces_.emplace_back();
    return &faces_.back();
  }

 private:
  std::vector<Face>& faces_;
};

// Tiles along an edge of 2 * half_m cut into pieces of at most tile_m (0: one piece).
int tilePieces(double half_m, double tile_m) noexcept {
  if (!(tile_m > 0.0)) return 1;
  return std::clamp(static_cast<int>(std::ceil(2.0 * half_m / tile_m)), 1, 64);
}

// Faces addBox() makes for half extents h and tile size tile_m.
size_t boxFaceCount(const Vec3& h, double tile_m) noexcept {
  size_t n = 0;
  for (int k = 0; k < 3; ++k) {
    n += 2 * static_cast<size_t>(tilePieces(h[(k + 1) % 3], tile_m)) *
         static_cast<size_t>(tilePieces(h[(k + 2) % 3], tile_m));
  }
  return n;
}

// A box: centre, axes (columns of R), half extents. Textured faces are cut into tiles of at most
// tile_m, so that each tile gets its own mip level. Real-time safe.
void addBox(FaceSink& sink, const Vec3& c, const Mat3& R, const Vec3& h, const Rgb& color,
            int8_t texture = kNoTexture, double tile_m = 0.0) noexcept {
  if (texture == kNoTexture) tile_m = 0.0;
  for (int k = 0; k < 3; ++k) {
    const int i = (k + 1) % 3, j = (k + 2) % 3;
    const int ni = tilePieces(h[i], tile_m), nj = tilePieces(h[j], tile_m);
    for (const double s : {1.0, -1.0}) {
      const Vec3 fc = c + s * h[k] * R.col(k);
      const Vec3 a = h[i] * R.col(i), b = h[j] * R.col(j);
      for (int tj = 0; tj < nj; ++tj) {
        for (int ti = 0; ti < ni; ++ti) {
          Face* f = sink.next();
          if (f == nullptr) return;
          // Corners at fractions of the face; shared corners come out bit-identical.
          const double fi[4] = {static_cast<double>(ti) / ni, static_cast<double>(ti + 1) / ni,
                                static_cast<double>(ti + 1) / ni, static_cast<double>(ti) / ni};
          const double fj[4] = {static_cast<double>(tj) / nj, static_cast<double>(tj) / nj,
                                static_cast<double>(tj + 1) / nj, static_cast<double>(tj + 1) / nj};
          f->n = 4;
          for (int m = 0; m < 4; ++m) {
            f->p_base[static_cast<size_t>(m)] =
                fc + (2.0 * fi[m] - 1.0) * a + (2.0 * fj[m] - 1.0) * b;
          }
          f->normal_base = s * R.col(k);
          f->color = color;
          f->texture = texture;
          if (texture != kNoTexture) planarUv(*f);
        }
      }
    }
  }
}

// A prism of kPrismSides sides around the segment p0 -> p1; e1_hint orients the facets.
// Real-time safe.
void addPrism(FaceSink& sink, const Vec3& p0, const Vec3& p1, double radius, const Vec3& e1_hint,
              const Rgb& color) noexcept {
  const Vec3 d = p1 - p0;
  const double len = d.norm();
  if (!(len > 1e-9)) return;
  const Vec3 a = d / len;
  Vec3 e1 = e1_hint - e1_hint.dot(a) * a;
  if (e1.norm() < 1e-6) e1 = a.unitOrthogonal();
  e1.normalize();
  const Vec3 e2 = a.cross(e1);
  std::array<Vec3, kPrismSides> ring;
  for (int k = 0; k < kPrismSides; ++k) {
    const double th = 2.0 * kPi * k / kPrismSides;
    ring[static_cast<size_t>(k)] = radius * (std::cos(th) * e1 + std::sin(th) * e2);
  }
  for (int k = 0; k < kPrismSides; ++k) {
    Face* f = sink.next();
    if (f == nullptr) return;
    const Vec3& r0 = ring[static_cast<size_t>(k)];
    const Vec3& r1 = ring[static_cast<size_t>((k + 1) % kPrismSides)];
    f->n = 4;
    f->p_base[0] = p0 + r0;
    f->p_base[1] = p0 + r1;
    f->p_base[2] = p1 + r1;
    f->p_base[3] = p1 + r0;
    f->normal_base = (r0 + r1).normalized();
    f->color = color;
    f->texture = kNoTexture;
  }
  for (const bool top : {true, false}) {
    Face* f = sink.next();
    if (f == nullptr) return;
    f->n = kPrismSides;
    for (int k = 0; k < kPrismSides; ++k) {
      f->p_base[static_cast<size_t>(k)] = (top ? p1 : p0) + ring[static_cast<size_t>(k)];
    }
    f->normal_base = top ? a : Vec3(-a);
    f->color = color;
    f->texture = kNoTexture;
  }
}

// A rectangle from `origin` spanned by ex, ey, cut into nx x ny tiles (small tiles keep each
// face's mip level close to right), textured with coordinates (origin's u, v) + offsets.
void addTiledRect(std::vector<Face>& faces, const Vec3& origin, const Vec3& ex, const Vec3& ey,
                  int nx, int ny, const Vec3& normal, int8_t texture, double u0, double v0,
                  double su, double sv) {
  for (int j = 0; j < ny; ++j) {
    for (int i = 0; i < nx; ++i) {
      Face f;
      f.n = 4;
      const double is[4] = {0, 1, 1, 0}, js[4] = {0, 0, 1, 1};
      for (int k = 0; k < 4; ++k) {
        const double a = (i + is[k]) / nx, b = (j + js[k]) / ny;
        f.p_base[static_cast<size_t>(k)] = origin + a * ex + b * ey;
        f.u_m[static_cast<size_t>(k)] = u0 + a * su;
        f.v_m[static_cast<size_t>(k)] = v0 + b * sv;
      }
      f.normal_base = normal;
      f.texture = texture;
      f.color = {kClearGrey, kClearGrey, kClearGrey};
      faces.push_back(f);
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Rasterisation.

struct ClipVertex {
  double x, y, z;  // camera frame (m)
  double u, v;     // texture coordinates (m, then texels)
};

struct ScreenVertex {
  int64_t X, Y;         // fixed point, kSubBits fraction bits
  double x, y;          // the same in pixels
  double iz, uoz, voz;  // 1/z, u/z, v/z
};

struct Target {
  uint8_t* rgb = nullptr;
  int stride = 0;
  float* z = nullptr;
  int width = 0;
  int height = 0;
};

struct Paint {
  const uint8_t* texels = nullptr;    // mip level (Morton order); null: flat colour
  const uint32_t* palette = nullptr;  // the texture's palette, shaded for this face
  int mask = 0;
  Rgb color{};  // flat colour, shaded
};

inline int64_t floorDiv(int64_t n, int64_t d) noexcept {  // d > 0
  const int64_t q = n / d;
  return (n % d != 0 && n < 0) ? q - 1 : q;
}

inline int64_t ceilDiv(int64_t n, int64_t d) noexcept {  // d > 0
  return -floorDiv(-n, d);
}

struct Edge {
  int64_t a, b, c;  // E(X, Y) = a X + b Y + c, positive inside
  int64_t bias;     // 0 on top and left edges (their pixels are in), -1 on the others
};

inline Edge makeEdge(const ScreenVertex& p, const ScreenVertex& q) noexcept {
  Edge e;
  e.a = -(q.Y - p.Y);
  e.b = q.X - p.X;
  e.c = -e.a * p.X - e.b * p.Y;
  e.bias = (e.a > 0 || (e.a == 0 && e.b > 0)) ? 0 : -1;
  return e;
}

// Draws one triangle (either winding). Real-time safe.
template <bool kTextured>
void rasterTriangle(ScreenVertex a, ScreenVertex b, ScreenVertex c, const Target& t,
                    const Paint& paint) noexcept {
  int64_t area = (b.X - a.X) * (c.Y - a.Y) - (b.Y - a.Y) * (c.X - a.X);
  if (area == 0) return;
  if (area < 0) std::swap(b, c);
  const Edge e[3] = {makeEdge(b, c), makeEdge(c, a), makeEdge(a, b)};

  const int64_t min_y = std::min({a.Y, b.Y, c.Y}), max_y = std::max({a.Y, b.Y, c.Y});
  const int64_t min_x = std::min({a.X, b.X, c.X}), max_x = std::max({a.X, b.X, c.X});
  // Rows and columns whose pixel centres (k + 1/2) lie within the bounding box.
  const int64_t y0 = std::max<int64_t>(0, ceilDiv(min_y - kSub / 2, kSub));
  const int64_t y1 = std::min<int64_t>(t.height - 1, floorDiv(max_y - kSub / 2, kSub));
  const int64_t bx0 = std::max<int64_t>(0, ceilDiv(min_x - kSub / 2, kSub));
  const int64_t bx1 = std::min<int64_t>(t.width - 1, floorDiv(max_x - kSub / 2, kSub));
  if (y0 > y1 || bx0 > bx1) return;

  // Screen-space planes of 1/z, u/z, v/z.
  const double det = (b.x - a.x) * (c.y - a.y) - (c.x - a.x) * (b.y - a.y);
  auto gradient = [&](double va, double vb, double vc, double& ddx, double& ddy) {
    ddx = ((vb - va) * (c.y - a.y) - (vc - va) * (b.y - a.y)) / det;
    ddy = ((vc - va) * (b.x - a.x) - (vb - va) * (c.x - a.x)) / det;
  };
  double diz_dx, diz_dy, duoz_dx = 0.0, duoz_dy = 0.0, dvoz_dx = 0.0, dvoz_dy = 0.0;
  gradient(a.iz, b.iz, c.iz, diz_dx, diz_dy);
  if constexpr (kTextured) {
    gradient(a.uoz, b.uoz, c.uoz, duoz_dx, duoz_dy);
    gradient(a.voz, b.voz, c.voz, dvoz_dx, dvoz_dy);
  }
  const float fdiz = static_cast<float>(diz_dx);
  const float fduoz = static_cast<float>(duoz_dx);
  const float fdvoz = static_cast<float>(dvoz_dx);
  const uint8_t* const tex = paint.texels;
  const uint32_t* const palette = paint.palette;
  const int mask = paint.mask;
  const uint32_t* const spread = kMorton.spread.data();
  const uint8_t cr = paint.color[0], cg = paint.color[1], cb = paint.color[2];

  for (int64_t y = y0; y <= y1; ++y) {
    const int64_t py = y * kSub + kSub / 2;
    int64_t xl = bx0, xr = bx1;
    bool empty = false;
    for (const Edge& ed : e) {
      const int64_t v0 = ed.a * (kSub / 2) + ed.b * py + ed.c + ed.bias;  // at pixel x = 0
      const int64_t step = ed.a * kSub;
      if (step > 0) {
        xl = std::max(xl, ceilDiv(-v0, step));
      } else if (step < 0) {
        xr = std::min(xr, floorDiv(v0, -step));
      } else if (v0 < 0) {
        empty = true;
        break;
      }
    }
    if (empty || xl > xr) continue;
    const double dx = static_cast<double>(xl) + 0.5 - a.x;
    const double dy = static_cast<double>(y) + 0.5 - a.y;
    float iz = static_cast<float>(a.iz + diz_dx * dx + diz_dy * dy);
    float* const zrow = t.z + static_cast<size_t>(y) * static_cast<size_t>(t.width);
    uint8_t* const crow = t.rgb + static_cast<size_t>(y) * static_cast<size_t>(t.stride);
    const int xa = static_cast<int>(xl), xb = static_cast<int>(xr);
    if constexpr (!kTextured) {
      for (int x = xa; x <= xb; ++x) {
        if (iz > zrow[x]) {
          zrow[x] = iz;
          uint8_t* p = crow + 3 * x;
          p[0] = cr;
          p[1] = cg;
          p[2] = cb;
        }
        iz += fdiz;
      }
    } else {
      // Perspective-correct texture coordinates at the ends of sub-spans of kSubSpan pixels,
      // 16.16 fixed-point steps between them: one division per sub-span instead of per pixel.
      float uoz = static_cast<float>(a.uoz + duoz_dx * dx + duoz_dy * dy);
      float voz = static_cast<float>(a.voz + dvoz_dx * dx + dvoz_dy * dy);
      float w = 1.0f / iz;
      float u0 = uoz * w, v0 = voz * w;
      for (int x = xa; x <= xb;) {
        const int left = xb - x + 1;
        // A full sub-span ends where the next begins (still inside the span); the last one on
        // its own last pixel, so the coordinates never come from outside the triangle.
        const int n = left > kSubSpan ? kSubSpan : left;
        const int steps = left > kSubSpan ? kSubSpan : left - 1;
        float u1 = u0, v1 = v0;
        if (steps > 0) {
          const float fs = static_cast<float>(steps);
          w = 1.0f / (iz + fdiz * fs);
          u1 = (uoz + fduoz * fs) * w;
          v1 = (voz + fdvoz * fs) * w;
        }
        const float inv_steps = steps > 0 ? 1.0f / static_cast<float>(steps) : 0.0f;
        int32_t uf = static_cast<int32_t>(u0 * 65536.0f);
        int32_t vf = static_cast<int32_t>(v0 * 65536.0f);
        const int32_t duf = static_cast<int32_t>((u1 - u0) * inv_steps * 65536.0f);
        const int32_t dvf = static_cast<int32_t>((v1 - v0) * inv_steps * 65536.0f);
        for (const int end = x + n; x < end; ++x) {
          if (iz > zrow[x]) {
            zrow[x] = iz;
            const uint32_t rgb =
                palette[tex[spread[(uf >> 16) & mask] | (spread[(vf >> 16) & mask] << 1)]];
            uint8_t* p = crow + 3 * x;
            p[0] = static_cast<uint8_t>(rgb);
            p[1] = static_cast<uint8_t>(rgb >> 8);
            p[2] = static_cast<uint8_t>(rgb >> 16);
          }
          iz += fdiz;
          uf += duf;
          vf += dvf;
        }
        uoz += fduoz * static_cast<float>(n);
        voz += fdvoz * static_cast<float>(n);
        u0 = u1;
        v0 = v1;
      }
    }
  }
}

// A clip plane in the camera frame: inside where a x + b y + c z + d >= 0.
struct ClipPlane {
  double a, b, c, d;
  [[nodiscard]] double distance(const ClipVertex& v) const noexcept {
    return a * v.x + b * v.y + c * v.z + d;
  }
};

// Sutherland-Hodgman against one plane. An intersection is always interpolated from the inside
// vertex, so two faces sharing an edge get bit-identical new vertices. Real-time safe.
int clipPolygon(const ClipVertex* in, int n, ClipVertex* out, const ClipPlane& pl) noexcept {
  int m = 0;
  for (int i = 0; i < n; ++i) {
    const ClipVertex& p = in[i];
    const ClipVertex& q = in[(i + 1) % n];
    const double dp = pl.distance(p), dq = pl.distance(q);
    const bool p_in = dp >= 0.0, q_in = dq >= 0.0;
    if (p_in) out[m++] = p;
    if (p_in != q_in) {
      const ClipVertex& s = p_in ? p : q;
      const ClipVertex& o = p_in ? q : p;
      const double ds = p_in ? dp : dq, dout = p_in ? dq : dp;
      const double k = ds / (ds - dout);
      out[m++] = ClipVertex{s.x + k * (o.x - s.x), s.y + k * (o.y - s.y), s.z + k * (o.z - s.z),
                            s.u + k * (o.u - s.u), s.v + k * (o.v - s.v)};
    }
  }
  return m;
}

}  // namespace

// ---------------------------------------------------------------------------------------------

struct SimCamera::Renderer {
  const Textures& textures = sharedTextures();
  std::vector<float> zbuffer;  // 1/z per pixel, 0 = nothing yet
  std::vector<int8_t> noise;   // Gaussian, kNoisePeriod + one row of bytes
  std::vector<Face> room;      // static: floor, walls, ceiling, table legs
  std::vector<Face> dynamic;   // rebuilt per frame: arm, then the cell's boxes
  std::mt19937_64 rng;
  Vec3 light_base = Vec3::UnitZ();

  // View of the frame being drawn.
  Mat3 R_cam_base = Mat3::Identity();
  Vec3 p_cam_base = Vec3::Zero();
  double fx = 1.0, cx = 0.0, cy = 0.0;
  std::array<ClipPlane, 5> planes{};
  Target target;

  // Palettes of each texture shaded by the intensity (0..256) last asked for; faces come in runs
  // of one orientation, so this recomputes a few times per frame.
  std::array<std::array<uint32_t, 256>, kTextureCount> shaded{};
  std::array<int, kTextureCount> shaded_for{-1, -1, -1};

  void drawFace(const Face& f, double ambient, double diffuse) noexcept;
  const uint32_t* shadedPalette(int8_t texture, int shade) noexcept;
  void addNoise() noexcept;
};

// Real-time safe.
const uint32_t* SimCamera::Renderer::shadedPalette(int8_t texture, int shade) noexcept {
  const size_t t = static_cast<size_t>(texture);
  if (shaded_for[t] != shade) {
    const std::array<uint32_t, 256>& src = textures.t[t].palette;
    const uint32_t k = static_cast<uint32_t>(shade);
    for (size_t i = 0; i < 256; ++i) {
      const uint32_t c = src[i];
      shaded[t][i] = (((c & 0xFFu) * k) >> 8) | (((((c >> 8) & 0xFFu) * k) >> 8) << 8) |
                     (((((c >> 16) & 0xFFu) * k) >> 8) << 16);
    }
    shaded_for[t] = shade;
  }
  return shaded[t].data();
}

// Real-time safe: fixed-size arrays on the stack, no allocation.
void SimCamera::Renderer::drawFace(const Face& f, double ambient, double diffuse) noexcept {
  // Back faces (the camera on the inner side of the face's plane) are never seen.
  if ((f.p_base[0] - p_cam_base).dot(f.normal_base) >= 0.0) return;

  ClipVertex buf_a[kMaxClipVerts], buf_b[kMaxClipVerts];
  int n = f.n;
  for (int i = 0; i < n; ++i) {
    const Vec3 pc = R_cam_base * (f.p_base[static_cast<size_t>(i)] - p_cam_base);
    buf_a[i] = ClipVertex{pc.x(), pc.y(), pc.z(), f.u_m[static_cast<size_t>(i)],
                          f.v_m[static_cast<size_t>(i)]};
  }
  ClipVertex* cur = buf_a;
  ClipVertex* nxt = buf_b;
  for (const ClipPlane& pl : planes) {
    n = clipPolygon(cur, n, nxt, pl);
    if (n < 3) return;
    std::swap(cur, nxt);
  }

  const double lambert = std::max(0.0, f.normal_base.dot(light_base));
  const double intensity = std::min(1.0, ambient + diffuse * lambert);
  Paint paint;
  if (f.texture != kNoTexture) {
    const Texture& tex = textures.t[static_cast<size_t>(f.texture)];
    // Mip level from the texel footprint at the nearest vertex: a pixel spans z / fx across the
    // view ray, stretched by 1 / cos(incidence) along the face (geometric mean of the two).
    int nearest = 0;
    for (int i = 1; i < n; ++i) {
      if (cur[i].z < cur[nearest].z) nearest = i;
    }
    const Vec3 pc(cur[nearest].x, cur[nearest].y, cur[nearest].z);
    const double dist = pc.norm();
    const double cos_inc = std::max(0.05, std::abs((R_cam_base * f.normal_base).dot(pc)) / dist);
    const double texels_per_px = dist / (fx * std::sqrt(cos_inc)) * tex.texels_per_m;
    int level = static_cast<int>(std::floor(std::log2(std::max(texels_per_px, 1e-6)) + 0.3));
    level = std::clamp(level, 0, tex.levels - 1);
    const int log2_size = tex.log2_size - level;
    const double size = static_cast<double>(1 << log2_size);
    const double scale = tex.texels_per_m / static_cast<double>(1 << level);
    double min_u = 1e300, min_v = 1e300;
    for (int i = 0; i < n; ++i) {
      cur[i].u *= scale;
      cur[i].v *= scale;
      min_u = std::min(min_u, cur[i].u);
      min_v = std::min(min_v, cur[i].v);
    }
    // Shift by whole tiles so the coordinates are small and non-negative (wrapping by mask).
    const double su = std::floor(min_u / size) * size, sv = std::floor(min_v / size) * size;
    for (int i = 0; i < n; ++i) {
      cur[i].u -= su;
      cur[i].v -= sv;
    }
    paint.texels = tex.level(level);
    paint.mask = (1 << log2_size) - 1;
    paint.palette = shadedPalette(f.texture, static_cast<int>(std::lround(intensity * 256.0)));
  } else {
    for (int k = 0; k < 3; ++k) {
      paint.color[static_cast<size_t>(k)] = static_cast<uint8_t>(
          std::lround(static_cast<double>(f.color[static_cast<size_t>(k)]) * intensity));
    }
  }

  ScreenVertex sv[kMaxClipVerts];
  const double x_lo = -kGuard_px - 1.0, x_hi = target.width + kGuard_px + 1.0;
  const double y_lo = -kGuard_px - 1.0, y_hi = target.height + kGuard_px + 1.0;
  for (int i = 0; i < n; ++i) {
    const double iz = 1.0 / cur[i].z;
    const double sx = std::clamp(fx * cur[i].x * iz + cx, x_lo, x_hi);
    const double sy = std::clamp(fx * cur[i].y * iz + cy, y_lo, y_hi);
    ScreenVertex& s = sv[i];
    s.X = std::llround(sx * static_cast<double>(kSub));
    s.Y = std::llround(sy * static_cast<double>(kSub));
    s.x = static_cast<double>(s.X) / static_cast<double>(kSub);
    s.y = static_cast<double>(s.Y) / static_cast<double>(kSub);
    s.iz = iz;
    s.uoz = cur[i].u * iz;
    s.voz = cur[i].v * iz;
  }
  for (int i = 1; i + 1 < n; ++i) {
    if (paint.texels != nullptr) {
      rasterTriangle<true>(sv[0], sv[i], sv[i + 1], target, paint);
    } else {
      rasterTriangle<false>(sv[0], sv[i], sv[i + 1], target, paint);
    }
  }
}

// Real-time safe: one RNG draw per row, a saturating add of a window of the table. With SSE2,
// 16 bytes at a time: flipping the top bit maps 0..255 onto -128..127, where a signed saturating
// add is exactly clamp(x + n, 0, 255).
void SimCamera::Renderer::addNoise() noexcept {
  const int row_bytes = target.width * 3;
  for (int y = 0; y < target.height; ++y) {
    const int8_t* n = noise.data() + (rng() % static_cast<uint64_t>(kNoisePeriod));
    uint8_t* row = target.rgb + static_cast<size_t>(y) * static_cast<size_t>(target.stride);
    int i = 0;
#if defined(__SSE2__)
    const __m128i flip = _mm_set1_epi8(static_cast<char>(0x80));
    for (; i + 16 <= row_bytes; i += 16) {
      const __m128i px =
          _mm_xor_si128(_mm_loadu_si128(reinterpret_cast<const __m128i*>(row + i)), flip);
      const __m128i nz = _mm_loadu_si128(reinterpret_cast<const __m128i*>(n + i));
      _mm_storeu_si128(reinterpret_cast<__m128i*>(row + i),
                       _mm_xor_si128(_mm_adds_epi8(px, nz), flip));
    }
#endif
    for (; i < row_bytes; ++i) {
      const int v = static_cast<int>(row[i]) + static_cast<int>(n[i]);
      row[i] = static_cast<uint8_t>(v < 0 ? 0 : (v > 255 ? 255 : v));
    }
  }
}

SimCamera::SimCamera(const RobotArm& arm, const WorkCell& cell, const SimCameraParams& params)
    : arm_(arm), cell_(cell), params_(params), kin_(params.geometry) {
  const CameraFormat& fmt = params.format;
  if (fmt.width < kMinSide || fmt.height < kMinSide || fmt.width > kMaxWidth ||
      fmt.height > kMaxHeight) {
    throw DeviceError("SimCamera: resolution " + std::to_string(fmt.width) + "x" +
                      std::to_string(fmt.height) + " outside 16x16..3840x2160");
  }
  if (!(fmt.rate_hz > 0.0)) throw DeviceError("SimCamera: rate_hz must be > 0");
  if (!(params.hfov_min_rad > 0.0 && params.hfov_min_rad <= params.hfov_max_rad &&
        params.hfov_max_rad < 3.0)) {
    throw DeviceError("SimCamera: field-of-view range must satisfy 0 < min <= max < 3 rad");
  }
  if (!(params.zoom_step > 1.0)) throw DeviceError("SimCamera: zoom_step must be > 1");
  if (!(params.noise_sigma >= 0.0)) throw DeviceError("SimCamera: noise_sigma must be >= 0");
  if (!(params.follow_rate_rad_per_s >= 0.0)) {
    throw DeviceError("SimCamera: follow_rate_rad_per_s must be >= 0");
  }
  if (!(params.light_dir_base.norm() > 0.0)) {
    throw DeviceError("SimCamera: light_dir_base must not be zero");
  }
  const Vec3 d = params.p_look_at_base - params.p_mount_base;
  if (!(d.norm() > 1e-6)) throw DeviceError("SimCamera: look-at point equals the mount");
  home_azimuth_rad_ = std::atan2(d.y(), d.x());
  home_elevation_rad_ = std::asin(std::clamp(d.z() / d.norm(), -1.0, 1.0));
  if (std::abs(home_elevation_rad_) > kMaxElevation_rad) {
    throw DeviceError("SimCamera: home direction within 5° of vertical");
  }
  state_.hfov_rad = std::clamp(params.hfov_rad, params.hfov_min_rad, params.hfov_max_rad);

  renderer_ = std::make_unique<Renderer>();
  Renderer& r = *renderer_;
  r.zbuffer.assign(static_cast<size_t>(fmt.width) * static_cast<size_t>(fmt.height), 0.0f);
  r.rng.seed(params.seed);
  r.light_base = params.light_dir_base.normalized();
  // Sensor noise table: Gaussian, rounded, within int8.
  r.noise.resize(static_cast<size_t>(kNoisePeriod) + static_cast<size_t>(fmt.width) * 3);
  {
    std::mt19937_64 g(params.seed * 0x9E3779B97F4A7C15ull + 1);
    std::normal_distribution<double> gauss(0.0, 1.0);
    for (int8_t& v : r.noise) {
      v = static_cast<int8_t>(std::clamp(std::lround(params.noise_sigma * gauss(g)), -127L, 127L));
    }
  }

  // The room, tiled (0.5 m tiles on the floor and walls, 1 m on the ceiling).
  const double w = kRoomXMax_m - kRoomXMin_m, l = kRoomYMax_m - kRoomYMin_m;
  const double h = kCeilingZ_m - kFloorZ_m;
  auto tiles = [](double len, double tile) { return std::max(1, static_cast<int>(len / tile)); };
  r.room.reserve(1024);
  // Floor (normal up), u = x, v = y.
  addTiledRect(r.room, Vec3(kRoomXMin_m, kRoomYMin_m, kFloorZ_m), Vec3(w, 0, 0), Vec3(0, l, 0),
               tiles(w, 0.5), tiles(l, 0.5), Vec3::UnitZ(), kFloor, kRoomXMin_m, kRoomYMin_m, w, l);
  // Ceiling (normal down).
  addTiledRect(r.room, Vec3(kRoomXMin_m, kRoomYMin_m, kCeilingZ_m), Vec3(w, 0, 0), Vec3(0, l, 0),
               tiles(w, 1.0), tiles(l, 1.0), -Vec3::UnitZ(), kWall, 0.0, 0.0, w, l);
  // Walls (normals inwards), u along the wall, v down from the ceiling.
  addTiledRect(r.room, Vec3(kRoomXMin_m, kRoomYMin_m, kCeilingZ_m), Vec3(0, l, 0), Vec3(0, 0, -h),
               tiles(l, 0.5), tiles(h, 0.5), Vec3::UnitX(), kWall, 0.0, 0.0, l, h);
  addTiledRect(r.room, Vec3(kRoomXMax_m, kRoomYMin_m, kCeilingZ_m), Vec3(0, l, 0), Vec3(0, 0, -h),
               tiles(l, 0.5), tiles(h, 0.5), -Vec3::UnitX(), kWall, 0.3, 0.0, l, h);
  addTiledRect(r.room, Vec3(kRoomXMin_m, kRoomYMin_m, kCeilingZ_m), Vec3(w, 0, 0), Vec3(0, 0, -h),
               tiles(w, 0.5), tiles(h, 0.5), Vec3::UnitY(), kWall, 0.6, 0.0, w, h);
  addTiledRect(r.room, Vec3(kRoomXMin_m, kRoomYMax_m, kCeilingZ_m), Vec3(w, 0, 0), Vec3(0, 0, -h),
               tiles(w, 0.5), tiles(h, 0.5), -Vec3::UnitY(), kWall, 0.1, 0.0, w, h);
  // Table legs under the box named "table", down to the floor.
  for (const Box& b : cell.boxes) {
    if (b.name != "table") continue;
    const double z_top = b.center_base.z() - b.half_extents_m.z();
    if (!(z_top > kFloorZ_m)) continue;
    const double half_leg = 0.025, inset = 0.06;
    std::vector<Face> legs;
    legs.reserve(4 * 6);
    FaceSink sink(legs);
    for (const double sx : {-1.0, 1.0}) {
      for (const double sy : {-1.0, 1.0}) {
        const Vec3 c(b.center_base.x() + sx * (b.half_extents_m.x() - inset),
                     b.center_base.y() + sy * (b.half_extents_m.y() - inset),
                     0.5 * (z_top + kFloorZ_m));
        addBox(sink, c, Mat3::Identity(), Vec3(half_leg, half_leg, 0.5 * (z_top - kFloorZ_m)),
               kLegGrey);
      }
    }
    r.room.insert(r.room.end(), legs.begin(), legs.end());
  }
  // Per frame: the arm (5 boxes and 8 prisms) and the cell's boxes (the table tiled), with room
  // for a few more boxes; a cell that outgrows it loses its last boxes, never allocates.
  const size_t arm_faces = 5 * 6 + 8 * (kPrismSides + 2);
  size_t cell_faces = 6 * 8;
  for (const Box& b : cell.boxes) {
    cell_faces += boxFaceCount(b.half_extents_m, b.name == "table" ? kTableTile_m : 0.0);
  }
  r.dynamic.reserve(arm_faces + cell_faces);
}

SimCamera::~SimCamera() = default;

Mat3 SimCamera::rotation() const noexcept {
  const double az = home_azimuth_rad_ + state_.pan_rad;
  const double el = home_elevation_rad_ + state_.tilt_rad;
  const Vec3 z_cam(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
  const Vec3 x_cam(std::sin(az), -std::cos(az), 0.0);  // right: forward x up
  const Vec3 y_cam = z_cam.cross(x_cam);               // down
  Mat3 R_base_cam;
  R_base_cam.col(0) = x_cam;
  R_base_cam.col(1) = y_cam;
  R_base_cam.col(2) = z_cam;
  return R_base_cam;
}

Pose SimCamera::pose() const noexcept {
  Pose X;
  X.p = params_.p_mount_base;
  X.q = Quat(rotation());
  return X;
}

bool SimCamera::project(const Vec3& p_base, double& u_px, double& v_px) const noexcept {
  const Vec3 pc = rotation().transpose() * (p_base - params_.p_mount_base);
  if (!(pc.z() > 1e-9)) return false;
  const double fx = 0.5 * params_.format.width / std::tan(0.5 * state_.hfov_rad);
  u_px = fx * pc.x() / pc.z() + 0.5 * params_.format.width;
  v_px = fx * pc.y() / pc.z() + 0.5 * params_.format.height;
  return true;
}

void SimCamera::aimAt(const Vec3& p_base, double& pan_rad, double& tilt_rad) const noexcept {
  const Vec3 d = p_base - params_.p_mount_base;
  const double n = d.norm();
  if (!(n > 1e-9)) {
    pan_rad = state_.pan_rad;
    tilt_rad = state_.tilt_rad;
    return;
  }
  pan_rad = wrapPi(std::atan2(d.y(), d.x()) - home_azimuth_rad_);
  tilt_rad = std::asin(std::clamp(d.z() / n, -1.0, 1.0)) - home_elevation_rad_;
}

void SimCamera::clampPanTilt(double& pan_rad, double& tilt_rad) const noexcept {
  if (!std::isfinite(pan_rad)) pan_rad = state_.pan_rad;
  if (!std::isfinite(tilt_rad)) tilt_rad = state_.tilt_rad;
  pan_rad = std::clamp(pan_rad, -params_.pan_limit_rad, params_.pan_limit_rad);
  const double lo = std::max(params_.tilt_min_rad, -kMaxElevation_rad - home_elevation_rad_);
  const double hi = std::min(params_.tilt_max_rad, kMaxElevation_rad - home_elevation_rad_);
  tilt_rad = std::clamp(tilt_rad, lo, hi);
}

void SimCamera::zoomSteps(int steps) noexcept {
  setHfov(state_.hfov_rad * std::pow(params_.zoom_step, -static_cast<double>(steps)));
}

void SimCamera::setHfov(double hfov_rad) noexcept {
  if (!std::isfinite(hfov_rad)) return;
  state_.hfov_rad = std::clamp(hfov_rad, params_.hfov_min_rad, params_.hfov_max_rad);
}

void SimCamera::panTiltSteps(int pan_steps, int tilt_steps) noexcept {
  setPanTilt(state_.pan_rad + pan_steps * params_.pan_step_rad,
             state_.tilt_rad + tilt_steps * params_.tilt_step_rad);
}

void SimCamera::setPanTilt(double pan_rad, double tilt_rad) noexcept {
  state_.follow_hand = false;
  clampPanTilt(pan_rad, tilt_rad);
  state_.pan_rad = pan_rad;
  state_.tilt_rad = tilt_rad;
}

void SimCamera::setFollowHand(bool on) noexcept {
  state_.follow_hand = on;
}

void SimCamera::update(int64_t now_ns) noexcept {
  if (!updated_) {
    updated_ = true;
    last_update_ns_ = now_ns;
    return;
  }
  const double dt_s = std::max<double>(0.0, static_cast<double>(now_ns - last_update_ns_) * 1e-9);
  last_update_ns_ = std::max(last_update_ns_, now_ns);
  if (!state_.follow_hand) return;
  double pan = 0.0, tilt = 0.0;
  aimAt(kin_.forward(arm_.state().q).p, pan, tilt);
  clampPanTilt(pan, tilt);
  const double max_step = params_.follow_rate_rad_per_s * dt_s;
  state_.pan_rad += std::clamp(pan - state_.pan_rad, -max_step, max_step);
  state_.tilt_rad += std::clamp(tilt - state_.tilt_rad, -max_step, max_step);
}

// Real-time safe: no allocation (every buffer is sized in the constructor), no lock, no I/O.
CaptureResult SimCamera::capture(int64_t now_ns, const RgbImageView& out) noexcept {
  CaptureResult result;
  const int width = params_.format.width, height = params_.format.height;
  if (out.data == nullptr || out.width != width || out.height != height ||
      out.stride_bytes < width * 3) {
    return result;
  }
  update(now_ns);
  Renderer& r = *renderer_;

  // View.
  const Mat3 R_base_cam = rotation();
  r.R_cam_base = R_base_cam.transpose();
  r.p_cam_base = params_.p_mount_base;
  r.fx = 0.5 * width / std::tan(0.5 * state_.hfov_rad);
  r.cx = 0.5 * width;
  r.cy = 0.5 * height;
  const double g = kGuard_px;
  r.planes[0] = ClipPlane{0.0, 0.0, 1.0, -kNear_m};
  r.planes[1] = ClipPlane{r.fx, 0.0, r.cx + g, 0.0};            // u >= -g
  r.planes[2] = ClipPlane{-r.fx, 0.0, width - r.cx + g, 0.0};   // u <= width + g
  r.planes[3] = ClipPlane{0.0, r.fx, r.cy + g, 0.0};            // v >= -g
  r.planes[4] = ClipPlane{0.0, -r.fx, height - r.cy + g, 0.0};  // v <= height + g
  r.target = Target{out.data, out.stride_bytes, r.zbuffer.data(), width, height};

  // Arm joint positions (joint conventions of kinematics.cpp), flange and tool from FK.
  const JointVector q = arm_.state().q;
  const ArmGeometry& geo = params_.geometry;
  const Mat3 R1 = rotZ(q[0]);
  const Mat3 R02 = R1 * rotY(q[1]);
  const Mat3 R03 = R1 * rotY(q[1] + q[2]);
  p_joints_base_ = kin_.jointPositions(q);
  const Vec3& p_shoulder = p_joints_base_[1];
  const Vec3& p_elbow = p_joints_base_[2];
  const Vec3& p_wrist = p_joints_base_[3];
  const Vec3& p_flange = p_joints_base_[4];
  const Mat3 R_flange = kin_.sensorPose(q).q.toRotationMatrix();

  r.dynamic.clear();
  FaceSink sink(r.dynamic);
  const Vec3 z_fl = R_flange.col(2), x_fl = R_flange.col(0);
  // Gripper first (nearest the work, most often in front), then up the arm.
  const double palm_top = 0.012, palm_h = 0.03;
  const double finger_top = palm_top + palm_h;
  const double finger_len = std::max(0.01, geo.tool_length_m - finger_top);
  for (const double s : {-1.0, 1.0}) {
    addBox(sink,
           p_flange + (finger_top + 0.5 * finger_len) * z_fl +
               s * (0.5 * params_.gripper_opening_m + 0.007) * x_fl,
           R_flange, Vec3(0.007, 0.013, 0.5 * finger_len), kFingerGrey);
  }
  addBox(sink, p_flange + (palm_top + 0.5 * palm_h) * z_fl, R_flange,
         Vec3(0.5 * params_.gripper_opening_m + 0.02, 0.022, 0.5 * palm_h), kGripperDark);
  addPrism(sink, p_flange - 0.012 * z_fl, p_flange + palm_top * z_fl, 0.042, x_fl, kSensorSilver);
  addPrism(sink, p_wrist, p_flange - 0.012 * z_fl, 0.03, x_fl, kArmOrange);
  const Mat3 R_wrist_roll = R03 * rotZ(q[3]);
  addPrism(sink, p_wrist - 0.04 * R_wrist_roll.col(1), p_wrist + 0.04 * R_wrist_roll.col(1), 0.036,
           R_wrist_roll.col(2), kJointGrey);
  addBox(sink, 0.5 * (p_elbow + p_wrist), R03, Vec3(0.034, 0.032, 0.5 * geo.forearm_m), kArmOrange);
  addPrism(sink, p_elbow - 0.058 * R03.col(1), p_elbow + 0.058 * R03.col(1), 0.052, R03.col(2),
           kJointGrey);
  addBox(sink, 0.5 * (p_shoulder + p_elbow), R02, Vec3(0.045, 0.04, 0.5 * geo.upper_arm_m),
         kArmOrange);
  addPrism(sink, p_shoulder - 0.08 * R1.col(1), p_shoulder + 0.08 * R1.col(1), 0.066, R02.col(2),
           kJointGrey);
  addPrism(sink, Vec3(0.0, 0.0, 0.03), Vec3(0.0, 0.0, std::max(0.05, geo.base_height_m - 0.06)),
           0.072, R1.col(0), kArmOrange);
  addPrism(sink, Vec3::Zero(), Vec3(0.0, 0.0, 0.03), 0.1, Vec3::UnitX(), kJointGrey);
  // The cell: the table in wood, other boxes in flat colours.
  size_t colour = 0;
  for (const Box& b : cell_.boxes) {
    if (b.name == "table") {
      addBox(sink, b.center_base, Mat3::Identity(), b.half_extents_m, Rgb{}, kWood, kTableTile_m);
    } else {
      addBox(sink, b.center_base, Mat3::Identity(), b.half_extents_m,
             kBoxColors[colour++ % kBoxColors.size()]);
    }
  }

  // Clear, draw front to back, add the sensor noise.
  std::fill(r.zbuffer.begin(), r.zbuffer.end(), 0.0f);
  for (int y = 0; y < height; ++y) {
    std::memset(out.data + static_cast<size_t>(y) * static_cast<size_t>(out.stride_bytes),
                kClearGrey, static_cast<size_t>(width) * 3);
  }
  for (const Face& f : r.dynamic) r.drawFace(f, params_.ambient, params_.diffuse);
  for (const Face& f : r.room) r.drawFace(f, params_.ambient, params_.diffuse);
  if (params_.noise_sigma > 0.0) r.addNoise();

  result.ok = true;
  result.capture_ns = now_ns;
  result.sequence = ++sequence_;
  return result;
}

}  // namespace tele
