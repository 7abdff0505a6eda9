// Colour spaces: sRGB (IEC 61966-2-1) <-> linear sRGB <-> CIE XYZ (D65, 2 deg) <-> CIELAB.
//
// Conventions. XYZ is scaled so that the D65 white has Y = 1. CIELAB is relative to the D65
// white of the sRGB standard (chromaticity x 0.3127, y 0.3290), with no chromatic adaptation:
// sRGB white (1, 1, 1) maps to L* 100, a* 0, b* 0 exactly. Scalar forms are templates (float
// or double) so the same formula serves bulk float loops and double-precision gradient checks;
// array forms run over interleaved RGB/XYZ/Lab triples.
#pragma once
#include <array>
#include <cmath>
#include <cstddef>
#include <span>

namespace fusedep::color {

template <class T>
using Vec3 = std::array<T, 3>;
using Mat3 = std::array<std::array<double, 3>, 3>;

// Linear sRGB -> XYZ, derived from the sRGB primaries (R 0.64,0.33; G 0.30,0.60; B 0.15,0.06)
// and the D65 white (0.3127, 0.3290) of IEC 61966-2-1; tests re-derive it from those numbers.
inline constexpr Mat3 kLinearSrgbToXyz = {
    {{0.4123907992659595, 0.3575843393838780, 0.1804807884018343},
     {0.2126390058715104, 0.7151686787677559, 0.0721923153607337},
     {0.0193308187155918, 0.1191947797946259, 0.9505321522496606}}};
// Its inverse.
inline constexpr Mat3 kXyzToLinearSrgb = {
    {{3.2409699419045213, -1.5373831775700935, -0.4986107602930033},
     {-0.9692436362808798, 1.8759675015077206, 0.0415550574071756},
     {0.0556300796969936, -0.2039769588889765, 1.0569715142428786}}};
// D65 white, XYZ with Y = 1: the row sums of kLinearSrgbToXyz (x 0.3127, y 0.3290).
inline constexpr Vec3<double> kD65White = {0.9504559270516716, 1.0, 1.0890577507598784};

// CIE 1976 L*a*b* constants (CIE 15:2004): epsilon = (6/29)^3, kappa-like slope 1/(3 (6/29)^2).
inline constexpr double kLabDelta = 6.0 / 29.0;

template <class T>
inline T SrgbToLinear(T c) {
  return c <= T(0.04045) ? c / T(12.92) : std::pow((c + T(0.055)) / T(1.055), T(2.4));
}

template <class T>
inline T LinearToSrgb(T l) {
  return l <= T(0.0031308) ? l * T(12.92) : T(1.055) * std::pow(l, T(1) / T(2.4)) - T(0.055);
}

template <class T>
inline Vec3<T> MatMul(const Mat3& m, const Vec3<T>& v) {
  return {T(m[0][0]) * v[0] + T(m[0][1]) * v[1] + T(m[0][2]) * v[2],
          T(m[1][0]) * v[0] + T(m[1][1]) * v[1] + T(m[1][2]) * v[2],
          T(m[2][0]) * v[0] + T(m[2][1]) * v[1] + T(m[2][2]) * v[2]};
}

template <class T>
inline Vec3<T> LinearToXyz(const Vec3<T>& rgb) {
  return MatMul(kLinearSrgbToXyz, rgb);
}

template <class T>
inline Vec3<T> XyzToLinear(const Vec3<T>& xyz) {
  return MatMul(kXyzToLinearSrgb, xyz);
}

// The CIELAB companding function f(t) and its derivative.
template <class T>
inline T LabF(T t) {
  constexpr double d = kLabDelta;
  return t > T(d * d * d) ? std::cbrt(t) : t / T(3 * d * d) + T(4.0 / 29.0);
}

template <class T>
inline T LabFPrime(T t) {
  constexpr double d = kLabDelta;
  if (t > T(d * d * d)) {
    T c = std::cbrt(t);
    return T(1) / (T(3) * c * c);
  }
  return T(1) / T(3 * d * d);
}

template <class T>
inline T LabFInverse(T f) {
  constexpr double d = kLabDelta;
  return f > T(d) ? f * f * f : T(3 * d * d) * (f - T(4.0 / 29.0));
}

template <class T>
inline Vec3<T> XyzToLab(const Vec3<T>& xyz) {
  T fx = LabF(xyz[0] / T(kD65White[0]));
  T fy = LabF(xyz[1] / T(kD65White[1]));
  T fz = LabF(xyz[2] / T(kD65White[2]));
  return {T(116) * fy - T(16), T(500) * (fx - fy), T(200) * (fy - fz)};
}

template <class T>
inline Vec3<T> LabToXyz(const Vec3<T>& lab) {
  T fy = (lab[0] + T(16)) / T(116);
  T fx = fy + lab[1] / T(500);
  T fz = fy - lab[2] / T(200);
  return {T(kD65White[0]) * LabFInverse(fx), T(kD65White[1]) * LabFInverse(fy),
          T(kD65White[2]) * LabFInverse(fz)};
}

template <class T>
inline Vec3<T> LinearToLab(const Vec3<T>& rgb) {
  return XyzToLab(LinearToXyz(rgb));
}

template <class T>
inline Vec3<T> LabToLinear(const Vec3<T>& lab) {
  return XyzToLinear(LabToXyz(lab));
}

template <class T>
inline Vec3<T> SrgbToLab(const Vec3<T>& srgb) {
  return LinearToLab(Vec3<T>{SrgbToLinear(srgb[0]), SrgbToLinear(srgb[1]), SrgbToLinear(srgb[2])});
}

template <class T>
inline Vec3<T> LabToSrgb(const Vec3<T>& lab) {
  Vec3<T> l = LabToLinear(lab);
  return {LinearToSrgb(l[0]), LinearToSrgb(l[1]), LinearToSrgb(l[2])};
}

// d(Lab)/d(linear RGB) at a linear-sRGB colour: row i is the gradient of L*, a*, b* in turn.
template <class T>
inline std::array<Vec3<T>, 3> LinearToLabJacobian(const Vec3<T>& rgb) {
  Vec3<T> xyz = LinearToXyz(rgb);
  T dfx = LabFPrime(xyz[0] / T(kD65White[0])) / T(kD65White[0]);
  T dfy = LabFPrime(xyz[1] / T(kD65White[1])) / T(kD65White[1]);
  T dfz = LabFPrime(xyz[2] / T(kD65White[2])) / T(kD65White[2]);
  std::array<Vec3<T>, 3> j{};
  for (int c = 0; c < 3; ++c) {
    T mx = T(kLinearSrgbToXyz[0][c]) * dfx;
    T my = T(kLinearSrgbToXyz[1][c]) * dfy;
    T mz = T(kLinearSrgbToXyz[2][c]) * dfz;
    j[0][c] = T(116) * my;
    j[1][c] = T(500) * (mx - my);
    j[2][c] = T(200) * (my - mz);
  }
  return j;
}

// Array forms over `count` interleaved triples (in and out may alias).
void SrgbToLinear(std::span<const float> in, std::span<float> out);
void LinearToSrgb(std::span<const float> in, std::span<float> out);
void LinearToLab(std::span<const float> in, std::span<float> out);
void SrgbToLab(std::span<const float> in, std::span<float> out);
void LabToSrgb(std::span<const float> in, std::span<float> out);

}  // namespace fusedep::color
