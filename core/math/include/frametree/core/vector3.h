// A plain 3-vector of doubles (metres for positions and translations, unitless for directions).
#ifndef FRAMETREE_CORE_VECTOR3_H_
#define FRAMETREE_CORE_VECTOR3_H_

#include <cmath>

namespace frametree {

// A 3-vector with value semantics. Exact component-wise equality only: use a tolerance-based
// comparison where round-off matters.
struct Vector3 {
  double x = 0;
  double y = 0;
  double z = 0;

  constexpr Vector3() = default;
  constexpr Vector3(double x_in, double y_in, double z_in) : x(x_in), y(y_in), z(z_in) {}

  static constexpr Vector3 Zero() { return Vector3(); }
  static constexpr Vector3 UnitX() { return Vector3(1, 0, 0); }
  static constexpr Vector3 UnitY() { return Vector3(0, 1, 0); }
  static constexpr Vector3 UnitZ() { return Vector3(0, 0, 1); }

  constexpr Vector3 operator+(const Vector3& o) const { return {x + o.x, y + o.y, z + o.z}; }
  constexpr Vector3 operator-(const Vector3& o) const { return {x - o.x, y - o.y, z - o.z}; }
  constexpr Vector3 operator-() const { return {-x, -y, -z}; }
  constexpr Vector3 operator*(double s) const { return {x * s, y * s, z * s}; }
  constexpr Vector3 operator/(double s) const { return {x / s, y / s, z / s}; }
  constexpr Vector3& operator+=(const Vector3& o) {
    x += o.x;
    y += o.y;
    z += o.z;
    return *this;
  }
  constexpr Vector3& operator-=(const Vector3& o) {
    x -= o.x;
    y -= o.y;
    z -= o.z;
    return *this;
  }
  constexpr Vector3& operator*=(double s) {
    x *= s;
    y *= s;
    z *= s;
    return *this;
  }
  constexpr bool operator==(const Vector3& o) const = default;

  constexpr double Dot(const Vector3& o) const { return x * o.x + y * o.y + z * o.z; }
  constexpr Vector3 Cross(const Vector3& o) const {
    return {y * o.z - z * o.y, z * o.x - x * o.z, x * o.y - y * o.x};
  }
  constexpr double SquaredNorm() const { return x * x + y * y + z * z; }
  double Norm() const { return std::sqrt(SquaredNorm()); }
  // Unit vector in the same direction; the zero vector if the norm is zero.
  Vector3 Normalized() const {
    const double n = Norm();
    return n > 0 ? *this / n : Vector3();
  }
  bool IsFinite() const { return std::isfinite(x) && std::isfinite(y) && std::isfinite(z); }
};

constexpr Vector3 operator*(double s, const Vector3& v) { return v * s; }
constexpr double Dot(const Vector3& a, const Vector3& b) { return a.Dot(b); }
constexpr Vector3 Cross(const Vector3& a, const Vector3& b) { return a.Cross(b); }

}  // namespace frametree

#endif  // FRAMETREE_CORE_VECTOR3_H_
