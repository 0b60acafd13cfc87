// Fused objective G(x, u) = r(x, u) + gamma V(f(x, u)) and its gradient in u, one scalar loop
// per batch (pdtorch.kernels builds it with torch's extension loader, pdtorch.fused calls it).
//
// The models are the ones of pdtorch/systems/*.py, written once as templates over the scalar
// type T and evaluated in the same order of operations as the torch code:
//   T = double          the value only;
//   T = Dual<M>         the value and its M tangents: forward-mode derivatives in u, exact
//                       through every RK4 sub-step (the Jacobian that autograd's backward
//                       would give, with the same masks at clamps and wraps);
//   T = Counted         counts the flops of one evaluation (pdtorch bench derive).
// No torch header is included: the library builds in a few seconds.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>

#include <math.h>  // sincos (a GNU extension)

namespace {

constexpr double PI = 3.14159265358979311600;  // math.pi
constexpr double TWO_PI = 2 * PI;

// ------------------------------------------------------------------ scalar types
template <int M>
struct Dual {
  double v;
  double d[M];
};

template <int M>
inline Dual<M> constant(double c) {
  Dual<M> r;
  r.v = c;
  for (int j = 0; j < M; ++j) r.d[j] = 0.0;
  return r;
}

template <int M>
inline Dual<M> operator+(const Dual<M>& a, const Dual<M>& b) {
  Dual<M> r;
  r.v = a.v + b.v;
  for (int j = 0; j < M; ++j) r.d[j] = a.d[j] + b.d[j];
  return r;
}
template <int M>
inline Dual<M> operator-(const Dual<M>& a, const Dual<M>& b) {
  Dual<M> r;
  r.v = a.v - b.v;
  for (int j = 0; j < M; ++j) r.d[j] = a.d[j] - b.d[j];
  return r;
}
template <int M>
inline Dual<M> operator*(const Dual<M>& a, const Dual<M>& b) {
  Dual<M> r;
  r.v = a.v * b.v;
  for (int j = 0; j < M; ++j) r.d[j] = a.d[j] * b.v + a.v * b.d[j];
  return r;
}
template <int M>
inline Dual<M> operator/(const Dual<M>& a, const Dual<M>& b) {
  Dual<M> r;
  r.v = a.v / b.v;
  for (int j = 0; j < M; ++j) r.d[j] = (a.d[j] - r.v * b.d[j]) / b.v;
  return r;
}
template <int M>
inline Dual<M> operator+(const Dual<M>& a, double c) {
  Dual<M> r = a;
  r.v = a.v + c;
  return r;
}
template <int M>
inline Dual<M> operator+(double c, const Dual<M>& a) {
  Dual<M> r = a;
  r.v = c + a.v;
  return r;
}
template <int M>
inline Dual<M> operator-(const Dual<M>& a, double c) {
  Dual<M> r = a;
  r.v = a.v - c;
  return r;
}
template <int M>
inline Dual<M> operator-(double c, const Dual<M>& a) {
  Dual<M> r;
  r.v = c - a.v;
  for (int j = 0; j < M; ++j) r.d[j] = -a.d[j];
  return r;
}
template <int M>
inline Dual<M> operator-(const Dual<M>& a) {
  return 0.0 - a;
}
template <int M>
inline Dual<M> operator*(double c, const Dual<M>& a) {
  Dual<M> r;
  r.v = c * a.v;
  for (int j = 0; j < M; ++j) r.d[j] = c * a.d[j];
  return r;
}
template <int M>
inline Dual<M> operator*(const Dual<M>& a, double c) {
  return c * a;
}
template <int M>
inline Dual<M> operator/(const Dual<M>& a, double c) {
  Dual<M> r;
  r.v = a.v / c;
  for (int j = 0; j < M; ++j) r.d[j] = a.d[j] / c;
  return r;
}
// sin and cos of one argument in one call (glibc's sincos: the same values as sin and cos)
inline void sin_cos(double a, double* s, double* c) { ::sincos(a, s, c); }

template <int M>
inline Dual<M> sin(const Dual<M>& a) {
  Dual<M> r;
  double c;
  sin_cos(a.v, &r.v, &c);
  for (int j = 0; j < M; ++j) r.d[j] = a.d[j] * c;
  return r;
}
template <int M>
inline Dual<M> cos(const Dual<M>& a) {
  Dual<M> r;
  double s;
  sin_cos(a.v, &s, &r.v);
  s = -s;
  for (int j = 0; j < M; ++j) r.d[j] = a.d[j] * s;
  return r;
}
template <int M>
inline Dual<M> sqrt(const Dual<M>& a) {
  Dual<M> r;
  r.v = std::sqrt(a.v);
  for (int j = 0; j < M; ++j) r.d[j] = a.d[j] / (2.0 * r.v);
  return r;
}
template <int M>
inline Dual<M> abs(const Dual<M>& a) {  // torch: sign(a) * grad, 0 at 0
  Dual<M> r;
  r.v = std::fabs(a.v);
  const double s = a.v > 0 ? 1.0 : (a.v < 0 ? -1.0 : 0.0);
  for (int j = 0; j < M; ++j) r.d[j] = a.d[j] * s;
  return r;
}
template <int M>
inline Dual<M> zero_tangent(Dual<M> a) {
  for (int j = 0; j < M; ++j) a.d[j] = 0.0;
  return a;
}

// Counts one flop per +, -, *, / and per call of sin, cos, sqrt (separately).
struct Counted {
  double v;
};
struct FlopCount {
  int64_t arith = 0, transcendental = 0;
};
thread_local FlopCount flops;
inline Counted operator+(Counted a, Counted b) { return ++flops.arith, Counted{a.v + b.v}; }
inline Counted operator-(Counted a, Counted b) { return ++flops.arith, Counted{a.v - b.v}; }
inline Counted operator*(Counted a, Counted b) { return ++flops.arith, Counted{a.v * b.v}; }
inline Counted operator/(Counted a, Counted b) { return ++flops.arith, Counted{a.v / b.v}; }
inline Counted operator+(Counted a, double c) { return ++flops.arith, Counted{a.v + c}; }
inline Counted operator+(double c, Counted a) { return ++flops.arith, Counted{c + a.v}; }
inline Counted operator-(Counted a, double c) { return ++flops.arith, Counted{a.v - c}; }
inline Counted operator-(double c, Counted a) { return ++flops.arith, Counted{c - a.v}; }
inline Counted operator-(Counted a) { return ++flops.arith, Counted{-a.v}; }
inline Counted operator*(double c, Counted a) { return ++flops.arith, Counted{c * a.v}; }
inline Counted operator*(Counted a, double c) { return ++flops.arith, Counted{a.v * c}; }
inline Counted operator/(Counted a, double c) { return ++flops.arith, Counted{a.v / c}; }
inline Counted sin(Counted a) { return ++flops.transcendental, Counted{std::sin(a.v)}; }
inline Counted cos(Counted a) { return ++flops.transcendental, Counted{std::cos(a.v)}; }
inline Counted sqrt(Counted a) { return ++flops.transcendental, Counted{std::sqrt(a.v)}; }
inline Counted abs(Counted a) { return ++flops.arith, Counted{std::fabs(a.v)}; }
inline Counted zero_tangent(Counted a) { return a; }

// sin and cos of the same argument, for every scalar type
inline void sin_cos(double a, double& s, double& c) { sin_cos(a, &s, &c); }
template <int M>
inline void sin_cos(const Dual<M>& a, Dual<M>& s, Dual<M>& c) {
  sin_cos(a.v, &s.v, &c.v);
  for (int j = 0; j < M; ++j) s.d[j] = a.d[j] * c.v, c.d[j] = a.d[j] * -s.v;
}
inline void sin_cos(Counted a, Counted& s, Counted& c) {
  flops.transcendental += 2;
  sin_cos(a.v, &s.v, &c.v);
}

inline double sin(double a) { return std::sin(a); }
inline double cos(double a) { return std::cos(a); }
inline double sqrt(double a) { return std::sqrt(a); }
inline double abs(double a) { return std::fabs(a); }
inline double zero_tangent(double a) { return a; }

template <class T>
inline T make(double c);
template <>
inline double make<double>(double c) {
  return c;
}
template <>
inline Counted make<Counted>(double c) {
  return Counted{c};
}
template <>
inline Dual<1> make<Dual<1>>(double c) {
  return constant<1>(c);
}
template <>
inline Dual<2> make<Dual<2>>(double c) {
  return constant<2>(c);
}
template <>
inline Dual<3> make<Dual<3>>(double c) {
  return constant<3>(c);
}
template <>
inline Dual<4> make<Dual<4>>(double c) {
  return constant<4>(c);
}

// L independent evaluations in lock step (the value-only path of the RK4 models): one
// evaluation is a chain of dependent operations (sin, divide) whose latency, not the
// arithmetic, sets its time; L chains side by side fill the pipeline. Lane by lane the same
// operations as the scalar code, so the same bits.
template <int L>
struct Vec {
  double v[L];
};
constexpr int LANES = 4;
using V4 = Vec<LANES>;

#define PDTORCH_VEC_BINARY(OP)                                      \
  template <int L>                                                  \
  inline Vec<L> operator OP(const Vec<L>& a, const Vec<L>& b) {    \
    Vec<L> r;                                                       \
    for (int i = 0; i < L; ++i) r.v[i] = a.v[i] OP b.v[i];          \
    return r;                                                       \
  }                                                                 \
  template <int L>                                                  \
  inline Vec<L> operator OP(const Vec<L>& a, double c) {           \
    Vec<L> r;                                                       \
    for (int i = 0; i < L; ++i) r.v[i] = a.v[i] OP c;               \
    return r;                                                       \
  }                                                                 \
  template <int L>                                                  \
  inline Vec<L> operator OP(double c, const Vec<L>& a) {           \
    Vec<L> r;                                                       \
    for (int i = 0; i < L; ++i) r.v[i] = c OP a.v[i];               \
    return r;                                                       \
  }
PDTORCH_VEC_BINARY(+)
PDTORCH_VEC_BINARY(-)
PDTORCH_VEC_BINARY(*)
PDTORCH_VEC_BINARY(/)
#undef PDTORCH_VEC_BINARY

template <int L>
inline Vec<L> operator-(const Vec<L>& a) {
  return 0.0 - a;
}
template <int L>
inline Vec<L> sin(const Vec<L>& a) {
  Vec<L> r;
  for (int i = 0; i < L; ++i) r.v[i] = std::sin(a.v[i]);
  return r;
}
template <int L>
inline Vec<L> cos(const Vec<L>& a) {
  Vec<L> r;
  for (int i = 0; i < L; ++i) r.v[i] = std::cos(a.v[i]);
  return r;
}
template <int L>
inline void sin_cos(const Vec<L>& a, Vec<L>& s, Vec<L>& c) {
  for (int i = 0; i < L; ++i) sin_cos(a.v[i], &s.v[i], &c.v[i]);
}
template <>
inline V4 make<V4>(double c) {
  V4 r;
  for (int i = 0; i < LANES; ++i) r.v[i] = c;
  return r;
}

inline double value(double a) { return a; }
inline double value(Counted a) { return a.v; }
template <int M>
inline double value(const Dual<M>& a) {
  return a.v;
}

// torch.clamp(a, lo, hi): the value clamped; its gradient passes where lo <= a <= hi.
template <class T>
inline T clamp(const T& a, double lo, double hi) {
  const double v = value(a);
  if (v < lo) return make<T>(lo);
  if (v > hi) return make<T>(hi);
  return a;
}

// torch.remainder of floats (fmod, then the divisor's sign): exact.
inline double remainder(double a, double b) {
  double mod = std::fmod(a, b);
  if (mod != 0 && ((b < 0) != (mod < 0))) mod += b;
  return mod;
}

// pdtorch.systems.base.wrap_angle: remainder(a + pi, 2 pi) - pi, then [-pi, pi); slope 1
// (remainder's gradient in a is 1, as is torch.where's in either branch).
inline double wrap_angle(double a) {
  const double w = remainder(a + PI, TWO_PI) - PI;
  return w >= PI ? w - TWO_PI : w;
}
template <int M>
inline Dual<M> wrap_angle(const Dual<M>& a) {
  Dual<M> r = a;
  r.v = wrap_angle(a.v);
  return r;
}
inline Counted wrap_angle(Counted a) {
  flops.arith += 3;  // + pi, remainder, - pi
  return Counted{wrap_angle(a.v)};
}

template <int L>
inline Vec<L> clamp(const Vec<L>& a, double lo, double hi) {
  Vec<L> r;
  for (int i = 0; i < L; ++i) r.v[i] = a.v[i] < lo ? lo : (a.v[i] > hi ? hi : a.v[i]);
  return r;
}
template <int L>
inline Vec<L> wrap_angle(const Vec<L>& a) {
  Vec<L> r;
  for (int i = 0; i < L; ++i) r.v[i] = wrap_angle(a.v[i]);
  return r;
}

// ------------------------------------------------------------------ systems
// Every model: the clipped action is u (already clamped by the caller, as System._as_batch
// does), x the state; writes the next state and returns the reward. p: packed parameters in
// the order of pdtorch.fused.pack_params.

enum SystemId : int32_t {
  PENDULUM = 0,
  DOUBLE_PENDULUM = 1,
  MOUNTAIN_CAR_3D = 2,
  GYM_PENDULUM = 3,
  GYM_MOUNTAIN_CAR = 4,
  MAGMAN = 5,
};

// pendulum: p = [h/2, h, h/6, substeps, m g l, b + K^2/R, K/R, J, max_speed]
template <class T>
inline void pendulum_deriv(const double* p, const T& th, const T& w, const T& u, T& dth, T& dw) {
  dth = w;
  dw = ((p[4] * sin(th) - p[5] * w) + p[6] * u) / p[7];
}

template <class T>
inline void pendulum_step(const double* p, const T* x, const T* u, T* out) {
  const double half_h = p[0], h = p[1], sixth_h = p[2];
  const int substeps = static_cast<int>(p[3]);
  T th = x[0], w = x[1];
  for (int s = 0; s < substeps; ++s) {
    T k1a, k1b, k2a, k2b, k3a, k3b, k4a, k4b;
    pendulum_deriv(p, th, w, u[0], k1a, k1b);
    pendulum_deriv(p, th + half_h * k1a, w + half_h * k1b, u[0], k2a, k2b);
    pendulum_deriv(p, th + half_h * k2a, w + half_h * k2b, u[0], k3a, k3b);
    pendulum_deriv(p, th + h * k3a, w + h * k3b, u[0], k4a, k4b);
    th = th + sixth_h * (((k1a + 2.0 * k2a) + 2.0 * k3a) + k4a);
    w = w + sixth_h * (((k1b + 2.0 * k2b) + 2.0 * k3b) + k4b);
  }
  out[0] = wrap_angle(th);
  out[1] = clamp(w, -p[8], p[8]);
}

template <class T>
inline T pendulum_reward(const double* p, const T* x, const T* u) {
  const T th = wrap_angle(x[0]);
  return -((5.0 * (th * th) + 0.1 * (x[1] * x[1])) + u[0] * u[0]);
}

// double_pendulum: p = [h/2, h, h/6, substeps, p1 + p2, 2 p3, p2, p3, b1, b2, -g1, g2, -g2,
//                       max_speed, action_cost]
template <class T>
inline void double_pendulum_deriv(const double* p, const T* x, const T* u, T* dx) {
  const T &w1 = x[1], &th2 = x[2], &w2 = x[3];
  const double p2 = p[6], p3 = p[7];
  T c, s;
  sin_cos(th2, s, c);
  const T m11 = p[4] + p[5] * c;
  const T m12 = p2 + p3 * c;
  const T m22 = make<T>(p2);
  const T h1 = (p[8] - (p3 * w2) * s) * w1 - ((p3 * (w1 + w2)) * s) * w2;
  const T h2 = ((p3 * w1) * s) * w1 + p[9] * w2;
  const T s12 = sin(x[0] + th2);
  const T gg1 = p[10] * sin(x[0]) - p[11] * s12;
  const T gg2 = p[12] * s12;
  const T r1 = (u[0] - h1) - gg1;
  const T r2 = (u[1] - h2) - gg2;
  const T det = m11 * m22 - m12 * m12;
  dx[0] = w1;
  dx[1] = (m22 * r1 - m12 * r2) / det;
  dx[2] = w2;
  dx[3] = (m11 * r2 - m12 * r1) / det;
}

template <class T>
inline void double_pendulum_step(const double* p, const T* x0, const T* u, T* out) {
  const double half_h = p[0], h = p[1], sixth_h = p[2];
  const int substeps = static_cast<int>(p[3]);
  T x[4] = {x0[0], x0[1], x0[2], x0[3]};
  for (int s = 0; s < substeps; ++s) {
    T k1[4], k2[4], k3[4], k4[4], y[4];
    double_pendulum_deriv(p, x, u, k1);
    for (int i = 0; i < 4; ++i) y[i] = x[i] + half_h * k1[i];
    double_pendulum_deriv(p, y, u, k2);
    for (int i = 0; i < 4; ++i) y[i] = x[i] + half_h * k2[i];
    double_pendulum_deriv(p, y, u, k3);
    for (int i = 0; i < 4; ++i) y[i] = x[i] + h * k3[i];
    double_pendulum_deriv(p, y, u, k4);
    for (int i = 0; i < 4; ++i) x[i] = x[i] + sixth_h * (((k1[i] + 2.0 * k2[i]) + 2.0 * k3[i]) + k4[i]);
  }
  const double sp = p[13];
  out[0] = wrap_angle(x[0]);
  out[1] = clamp(x[1], -sp, sp);
  out[2] = wrap_angle(x[2]);
  out[3] = clamp(x[3], -sp, sp);
}

template <class T>
inline T double_pendulum_reward(const double* p, const T* x, const T* u) {
  const T th1 = wrap_angle(x[0]), th2 = wrap_angle(x[2]);
  T cost = ((th1 * th1 + 0.05 * (x[1] * x[1])) + th2 * th2) + 0.05 * (x[3] * x[3]);
  if (p[14] != 0.0) cost = cost + p[14] * (u[0] * u[0] + u[1] * u[1]);
  return -cost;
}

// mountain_car_3d: p = [power, gravity, min_position, max_position, max_speed, goal_position,
//                       distance (0 l1, 1 quadratic, 2 huber), huber_width, huber_width^2]
template <class T>
inline void mountain_car_3d_step(const double* p, const T* x, const T* u, T* out) {
  for (int i = 0; i < 2; ++i) {
    T vel = clamp((x[2 + i] + p[0] * u[i]) - p[1] * cos(3.0 * x[i]), -p[4], p[4]);
    T pos = x[i] + vel;
    const double pv = value(pos), vv = value(vel);
    const bool hit = (pv <= p[2] && vv < 0) || (pv >= p[3] && vv > 0);
    out[i] = clamp(pos, p[2], p[3]);
    out[2 + i] = hit ? make<T>(0.0) : vel;
  }
}

template <class T>
inline T mountain_car_3d_reward(const double* p, const T* x, const T*) {
  const T dx = zero_tangent(x[0] - p[5]), dy = zero_tangent(x[1] - p[5]);
  const int distance = static_cast<int>(p[6]);
  if (distance == 1) return -(dx * dx + dy * dy);
  if (distance == 2) {
    const double w = p[7];
    return -((sqrt(dx * dx + p[8]) + sqrt(dy * dy + p[8])) - 2 * w);
  }
  return -(abs(dx) + abs(dy));
}

// gym_pendulum: p = [3 g / (2 l), 3 / (m l^2), dt, max_speed]
template <class T>
inline void gym_pendulum_step(const double* p, const T* x, const T* u, T* out) {
  const T acc = p[0] * sin(x[0]) + p[1] * u[0];
  const T omega = clamp(x[1] + acc * p[2], -p[3], p[3]);
  const T theta = x[0] + omega * p[2];
  out[0] = wrap_angle(theta);
  out[1] = omega;
}

template <class T>
inline T gym_pendulum_reward(const double*, const T* x, const T* u) {
  const T th = wrap_angle(x[0]);
  return -((th * th + 0.1 * (x[1] * x[1])) + 0.001 * (u[0] * u[0]));
}

// gym_mountain_car: p = [power, gravity, min_position, max_position, max_speed,
//                        goal_position, goal_velocity, goal_reward, action_cost]
template <class T>
inline void gym_mountain_car_step(const double* p, const T* x, const T* u, T* out) {
  T vel = clamp((x[1] + p[0] * u[0]) - p[1] * cos(3.0 * x[0]), -p[4], p[4]);
  const T pos = clamp(x[0] + vel, p[2], p[3]);
  if (value(pos) == p[2] && value(vel) < 0) vel = make<T>(0.0);
  out[0] = pos;
  out[1] = vel;
}

inline bool gym_mountain_car_terminal(const double* p, double pos, double vel) {
  return pos >= p[5] && vel >= p[6];
}

// magman: p = [h/2, h, h/6, substeps, n_coils, -alpha, beta, b, mass, x_min, x_max, max_speed,
//              goal_position, distance (0 quadratic, 1 absolute), action_cost, x_1, .., x_n]
template <class T>
inline void magman_deriv(const double* p, const T* x, const T* u, T* dx) {
  const int coils = static_cast<int>(p[4]);
  T force = make<T>(0.0);
  for (int i = 0; i < coils; ++i) {
    const T d = x[0] - p[15 + i];
    const T q = d * d + p[6];
    const T g = (p[5] * d) / ((q * q) * q);  // torch's pow(q, 3) is q * q * q
    force = i == 0 ? u[0] * g : force + u[i] * g;
  }
  dx[0] = x[1];
  dx[1] = (force - p[7] * x[1]) / p[8];
}

template <class T>
inline void magman_step(const double* p, const T* x0, const T* u, T* out) {
  const double half_h = p[0], h = p[1], sixth_h = p[2];
  const int substeps = static_cast<int>(p[3]);
  T x[2] = {x0[0], x0[1]};
  for (int s = 0; s < substeps; ++s) {
    T k1[2], k2[2], k3[2], k4[2], y[2];
    magman_deriv(p, x, u, k1);
    for (int i = 0; i < 2; ++i) y[i] = x[i] + half_h * k1[i];
    magman_deriv(p, y, u, k2);
    for (int i = 0; i < 2; ++i) y[i] = x[i] + half_h * k2[i];
    magman_deriv(p, y, u, k3);
    for (int i = 0; i < 2; ++i) y[i] = x[i] + h * k3[i];
    magman_deriv(p, y, u, k4);
    for (int i = 0; i < 2; ++i) x[i] = x[i] + sixth_h * (((k1[i] + 2.0 * k2[i]) + 2.0 * k3[i]) + k4[i]);
  }
  const double pos = value(x[0]);
  const bool at_bound = pos <= p[9] || pos >= p[10];
  out[1] = at_bound ? make<T>(0.0) : clamp(x[1], -p[11], p[11]);
  out[0] = clamp(x[0], p[9], p[10]);
}

template <class T>
inline T magman_reward(const double* p, const T* x, const T* u) {
  const T d = x[0] - p[12];
  T r = p[13] == 1.0 ? -abs(d) : -(d * d);
  if (p[14] != 0.0) {  // as the torch model: the default reward keeps its bits
    const int coils = static_cast<int>(p[4]);
    T sq = u[0] * u[0];
    for (int i = 1; i < coils; ++i) sq = sq + u[i] * u[i];
    r = r - p[14] * sq;
  }
  return r;
}

// ------------------------------------------------------------------ one transition
struct Model {
  int32_t system;
  int32_t n, m;
  const double* params;
  const double* low;  // action bounds (m,)
  const double* high;
};

// Next state, reward and terminal flag of one (state, candidate) pair; the reward of the
// unclipped candidate where the eager model uses it (gym_mountain_car's action cost).
template <class T>
inline double transition(const Model& md, const T* x, const T* u_raw, T* out, T& reward) {
  T u[4];
  for (int j = 0; j < md.m; ++j) u[j] = clamp(u_raw[j], md.low[j], md.high[j]);
  const double* p = md.params;
  switch (md.system) {
    case PENDULUM:
      pendulum_step(p, x, u, out);
      reward = pendulum_reward(p, x, u);
      return 0.0;
    case DOUBLE_PENDULUM:
      double_pendulum_step(p, x, u, out);
      reward = double_pendulum_reward(p, x, u);
      return 0.0;
    case MOUNTAIN_CAR_3D:
      mountain_car_3d_step(p, x, u, out);
      reward = mountain_car_3d_reward(p, x, u);
      return 0.0;
    case GYM_PENDULUM:
      gym_pendulum_step(p, x, u, out);
      reward = gym_pendulum_reward(p, x, u);
      return 0.0;
    case MAGMAN:
      magman_step(p, x, u, out);
      reward = magman_reward(p, x, u);
      return 0.0;
    case GYM_MOUNTAIN_CAR: {
      gym_mountain_car_step(p, x, u, out);
      const bool done = gym_mountain_car_terminal(p, value(out[0]), value(out[1]));
      reward = make<T>(done ? p[7] : 0.0) - p[8] * (u_raw[0] * u_raw[0]);
      return done ? 1.0 : 0.0;
    }
  }
  return -1.0;
}

// ------------------------------------------------------------------ multilinear V
struct Grid {
  int32_t n;
  const int64_t* shape;     // cores per dimension
  const int64_t* offsets;   // start of each dimension's extended cores in ext
  const double* ext;        // cores, periodic ones followed by the first + 2 pi
  const uint8_t* periodic;
  const double* values;     // core values, C order
};

// pdtorch.fuzzy.FuzzyPartition.interpolate at y, and (grad != nullptr) its gradient in y
// as autograd gives it (zero where a clamp saturates).
inline double interpolate(const Grid& g, const double* y, double* grad) {
  int64_t lo[8], hi[8];
  double t[8], slope[8];  // n <= 8: 256 corners at most
  for (int d = 0; d < g.n; ++d) {
    const double* e = g.ext + g.offsets[d];
    const int64_t k = g.shape[d];
    const bool per = g.periodic[d];
    const int64_t len = per ? k + 1 : k;
    double xd;
    double dxd = 1.0;
    if (per) {
      xd = wrap_angle(y[d]);
      if (xd < e[0]) xd += TWO_PI;
    } else {
      xd = y[d];
      if (xd < e[0]) xd = e[0], dxd = 0.0;
      else if (xd > e[len - 1]) xd = e[len - 1], dxd = 0.0;
    }
    // searchsorted(right=True) - 1: the last core <= xd
    int64_t a = 0, b = len;
    while (a < b) {
      const int64_t mid = (a + b) / 2;
      if (e[mid] <= xd) a = mid + 1;
      else b = mid;
    }
    int64_t l = a - 1;
    const int64_t lmax = per ? k - 1 : k - 2;
    if (l < 0) l = 0;
    if (l > lmax) l = lmax;
    lo[d] = l;
    hi[d] = per ? (l + 1) % k : l + 1;
    const double width = e[l + 1] - e[l];
    double q = (xd - e[l]) / width;
    double dq = dxd / width;
    if (q < 0.0) q = 0.0, dq = 0.0;
    else if (q > 1.0) q = 1.0, dq = 0.0;
    t[d] = q;
    slope[d] = dq;
  }
  const int corners = 1 << g.n;
  double v = 0.0;
  double vals[256];
  for (int c = 0; c < corners; ++c) {
    int64_t idx = 0;
    double w = 1.0;
    for (int d = 0; d < g.n; ++d) {  // dimension 0 most significant, as FuzzyPartition
      const bool up = (c >> (g.n - 1 - d)) & 1;
      idx = idx * g.shape[d] + (up ? hi[d] : lo[d]);
      w = w * (up ? t[d] : 1.0 - t[d]);
    }
    vals[c] = g.values[idx];
    v += vals[c] * w;
  }
  if (grad) {
    // dV/dt_d: contract the corner values one dimension at a time, last first, by
    // (1 - t_e, t_e) along e != d and by (-1, 1) along d: n 2^n operations
    double buf[256];
    for (int d = 0; d < g.n; ++d) {
      for (int c = 0; c < corners; ++c) buf[c] = vals[c];
      for (int e = g.n - 1, size = corners; e >= 0; --e, size /= 2)
        for (int j = 0; j < size / 2; ++j)
          buf[j] = e == d ? buf[2 * j + 1] - buf[2 * j]
                          : (1.0 - t[e]) * buf[2 * j] + t[e] * buf[2 * j + 1];
      grad[d] = buf[0] * slope[d];
    }
  }
  return v;
}

// The value-only transition of LANES rows at once, for the systems whose models have no
// data-dependent branch but clamps and wraps; false for the others (the scalar path).
inline bool has_lanes(int32_t system) {
  return system == PENDULUM || system == DOUBLE_PENDULUM || system == GYM_PENDULUM;
}

inline void transition_lanes(const Model& md, const V4* x, const V4* u_raw, V4* out, V4& reward) {
  V4 u[4];
  for (int j = 0; j < md.m; ++j) u[j] = clamp(u_raw[j], md.low[j], md.high[j]);
  const double* p = md.params;
  switch (md.system) {
    case PENDULUM:
      pendulum_step(p, x, u, out);
      reward = pendulum_reward(p, x, u);
      return;
    case DOUBLE_PENDULUM:
      double_pendulum_step(p, x, u, out);
      reward = double_pendulum_reward(p, x, u);
      return;
    case GYM_PENDULUM:
      gym_pendulum_step(p, x, u, out);
      reward = gym_pendulum_reward(p, x, u);
      return;
  }
}

// Rows [i, i + LANES) of a batch: gather states and candidates into lanes, step, scatter to
// x_next (LANES, n) and reward (LANES,).
inline void lanes_block(const Model& md, int64_t i, int64_t k, const double* x, const double* u,
                        double* x_next, double* reward) {
  const int n = md.n, m = md.m;
  V4 xs[8], us[4], out[8], r;
  for (int l = 0; l < LANES; ++l) {
    const double* xi = x + ((i + l) / k) * n;
    for (int a = 0; a < n; ++a) xs[a].v[l] = xi[a];
    for (int j = 0; j < m; ++j) us[j].v[l] = u[(i + l) * m + j];
  }
  transition_lanes(md, xs, us, out, r);
  for (int l = 0; l < LANES; ++l) {
    for (int a = 0; a < n; ++a) x_next[l * n + a] = out[a].v[l];
    reward[l] = r.v[l];
  }
}

template <int M>
void transitions_dual(const Model& md, int64_t states, int64_t k, const double* x,
                      const double* u, double* x_next, double* reward, uint8_t* done,
                      double* jac, double* dreward) {
  const int n = md.n;
  for (int64_t i = 0; i < states * k; ++i) {
    const double* xi = x + (i / k) * n;
    Dual<M> xs[8], us[4], out[8], r;
    for (int a = 0; a < n; ++a) xs[a] = constant<M>(xi[a]);
    for (int j = 0; j < M; ++j) {
      us[j] = constant<M>(u[i * M + j]);
      us[j].d[j] = 1.0;
    }
    done[i] = transition(md, xs, us, out, r) > 0.5;
    for (int a = 0; a < n; ++a) {
      x_next[i * n + a] = out[a].v;
      for (int j = 0; j < M; ++j) jac[(i * n + a) * M + j] = out[a].d[j];
    }
    reward[i] = r.v;
    for (int j = 0; j < M; ++j) dreward[i * M + j] = r.d[j];
  }
}

template <int M>
void objective_dual(const Model& md, const Grid& g, double gamma, int64_t states, int64_t k,
                    const double* x, const double* u, double* out_g, double* out_dg) {
  const int n = md.n;
  for (int64_t i = 0; i < states * k; ++i) {
    const double* xi = x + (i / k) * n;
    Dual<M> xs[8], us[4], nx[8], r;
    for (int a = 0; a < n; ++a) xs[a] = constant<M>(xi[a]);
    for (int j = 0; j < M; ++j) {
      us[j] = constant<M>(u[i * M + j]);
      us[j].d[j] = 1.0;
    }
    const bool done = transition(md, xs, us, nx, r) > 0.5;
    double y[8], gv[8];
    for (int a = 0; a < n; ++a) y[a] = nx[a].v;
    const double v = interpolate(g, y, gv);
    out_g[i] = r.v + gamma * (done ? 0.0 : v);
    for (int j = 0; j < M; ++j) {
      double dv = 0.0;
      for (int a = 0; a < n; ++a) dv += gv[a] * nx[a].d[j];
      out_dg[i * M + j] = r.d[j] + gamma * (done ? 0.0 : dv);
    }
  }
}

// ------------------------------------------------------------------ PCHIP V_hat
// pdtorch.representations.pchip.PchipVFunction._evaluate at one point, as a template over the
// scalar type (double: the value; Dual<N>: with its gradient in the N state coordinates, as
// autograd gives it through the clamps and the where()s). The same operations in the same
// order as the torch code, so with double the same bits.
struct Pchip {
  int n;
  const int64_t* shape;
  const int64_t* core_offsets;
  const double* cores;  // per dimension, concatenated
  const int64_t* ext_offsets;
  const double* ext;  // PchipVFunction._ext, concatenated
  const uint8_t* periodic;
  const double* values;       // the core values, last dimension fastest
  const double* cell_slopes;  // (num_cores, 2): the first stage's slopes
};

inline double value_of(double a) { return a; }
template <int M>
inline double value_of(const Dual<M>& a) {
  return a.v;
}

// torch.clamp(a, lo, hi): the gradient passes where lo <= a <= hi
template <class T>
inline T clamp_passing(const T& a, double lo, double hi) {
  if (value_of(a) < lo) return make<T>(lo);
  if (value_of(a) > hi) return make<T>(hi);
  return a;
}

template <class T>
inline T fritsch_butland(const T& m_left, const T& m_right, double h_left, double h_right) {
  const double w1 = 2 * h_right + h_left;
  const double w2 = h_right + 2 * h_left;
  if (!(value_of(m_left) * value_of(m_right) > 0)) return make<T>(0.0);
  const T den = w1 * m_right + w2 * m_left;
  return (w1 + w2) * m_left * m_right / den;
}

template <class T, class Y>
inline T hermite(const Y& y0, const Y& y1, const Y& d0, const Y& d1, double h, const T& t) {
  const T t2 = t * t;
  const T t3 = t2 * t;
  return (2 * t3 - 3 * t2 + 1) * y0 + (t3 - 2 * t2 + t) * h * d0 + (-2 * t3 + 3 * t2) * y1 +
         (t3 - t2) * h * d1;
}

template <class T, int MAX_LINES>
T pchip_value(const Pchip& g, const T* x) {
  int64_t idx[8][4];
  double width[8][3];
  bool lo_end[8], hi_end[8];
  T t[8];
  for (int d = 0; d < g.n; ++d) {
    const double* c = g.cores + g.core_offsets[d];
    const double* e = g.ext + g.ext_offsets[d];
    const int64_t k = g.shape[d];
    T xd;
    int64_t lo;
    if (g.periodic[d]) {
      xd = wrap_angle(x[d]);
      if (value_of(xd) < c[0]) xd = xd + TWO_PI;
      lo = std::upper_bound(c, c + k, value_of(xd)) - c - 1;  // searchsorted(right=True) - 1
      lo = lo < 0 ? 0 : (lo > k - 1 ? k - 1 : lo);
      for (int j = 0; j < 4; ++j) idx[d][j] = ((lo + j - 1) % k + k) % k;
      lo_end[d] = hi_end[d] = false;
    } else {
      xd = clamp_passing(x[d], c[0], c[k - 1]);
      lo = std::upper_bound(c, c + k, value_of(xd)) - c - 1;
      lo = lo < 0 ? 0 : (lo > k - 2 ? k - 2 : lo);
      for (int j = 0; j < 4; ++j) {
        const int64_t i = lo + j - 1;
        idx[d][j] = i < 0 ? 0 : (i > k - 1 ? k - 1 : i);
      }
      lo_end[d] = lo == 0;
      hi_end[d] = lo == k - 2;
    }
    double pos[4];
    for (int j = 0; j < 4; ++j) pos[j] = e[lo + j];
    for (int j = 0; j < 3; ++j) width[d][j] = pos[j + 1] - pos[j];
    t[d] = clamp_passing((xd - pos[1]) / width[d][1], 0.0, 1.0);
  }
  // the first stage (last axis): each of the 4^(n-1) lines' cell, its precomputed slopes
  const int last = g.n - 1;
  const int64_t k = g.shape[last];
  const int lines = 1 << (2 * last);
  T vals[MAX_LINES];  // 4^(n-1): the caller instantiates for its n
  for (int c = 0; c < lines; ++c) {
    int64_t line = 0;
    for (int d = 0; d < last; ++d) line = line * g.shape[d] + idx[d][(c >> (2 * (last - 1 - d))) & 3];
    const int64_t at = line * k + idx[last][1];
    const double y1 = g.values[at], y2 = g.values[line * k + idx[last][2]];
    vals[c] = hermite(y1, y2, g.cell_slopes[2 * at], g.cell_slopes[2 * at + 1], width[last][1],
                      t[last]);
  }
  // then the other axes, last first: 4 values of a line -> 1
  for (int d = last - 1, size = lines / 4; d >= 0; --d, size /= 4) {
    const double h0 = width[d][0], h1 = width[d][1], h2 = width[d][2];
    for (int c = 0; c < size; ++c) {
      const T y0 = vals[4 * c], y1 = vals[4 * c + 1], y2 = vals[4 * c + 2], y3 = vals[4 * c + 3];
      const T m0 = (y1 - y0) / h0, m1 = (y2 - y1) / h1, m2 = (y3 - y2) / h2;
      const T d1 = lo_end[d] ? make<T>(0.0) : fritsch_butland(m0, m1, h0, h1);
      const T d2 = hi_end[d] ? make<T>(0.0) : fritsch_butland(m1, m2, h1, h2);
      vals[c] = hermite(y1, y2, d1, d2, h1, t[d]);
    }
  }
  return vals[0];
}

template <int N>
void pchip_dual(const Pchip& g, int64_t count, const double* x, double* out, double* grad) {
  for (int64_t i = 0; i < count; ++i) {
    Dual<N> xs[N];
    for (int a = 0; a < N; ++a) {
      xs[a] = constant<N>(x[i * N + a]);
      xs[a].d[a] = 1.0;
    }
    const Dual<N> v = pchip_value<Dual<N>, 1 << (2 * (N - 1))>(g, xs);
    out[i] = v.v;
    for (int a = 0; a < N; ++a) grad[i * N + a] = v.d[a];
  }
}

// ------------------------------------------------------------------ B-spline V_hat
// pdtorch.representations.bspline.BSplinePartition.interpolate at one point: the quadratic
// B-spline weights of the nearest core and its two neighbours per dimension (_block), their
// products over the 3^n corners grown dimension by dimension (_corners) and the weighted sum
// of the gathered core values, in the torch code's order; T as for PCHIP.
struct BSpline {
  int n;
  const int64_t* shape;
  const double* first_core;  // (n,): each dimension's first core
  const double* last_core;   // (n,)
  const int64_t* offsets;    // per dimension into mids and fold
  const double* mids;        // midpoints of the padded cores
  const int64_t* fold;       // the core a padded index carries
  const uint8_t* periodic;
  const double* values;
};

constexpr int BSPLINE_PAD = 3;  // bspline._PAD

template <class T>
inline T clamp_min_passing(const T& a, double lo) {  // torch.clamp_min: passes where a >= lo
  return value_of(a) < lo ? make<T>(lo) : a;
}

template <class T, int MAX_CORNERS>
T bspline_value(const BSpline& g, const T* x) {
  int64_t idx[MAX_CORNERS];
  T w[MAX_CORNERS];
  int count = 1;
  idx[0] = 0;
  w[0] = make<T>(1.0);
  for (int d = 0; d < g.n; ++d) {
    const double* mids = g.mids + g.offsets[d];
    const int64_t* fold = g.fold + g.offsets[d];
    const int64_t k = g.shape[d];
    const bool per = g.periodic[d];
    T xd;
    if (per) {
      xd = wrap_angle(x[d]);
      if (value_of(xd) < g.first_core[d]) xd = xd + TWO_PI;
    } else {
      xd = clamp_passing(x[d], g.first_core[d], g.last_core[d]);
    }
    const int64_t n_mids = k + 2 * BSPLINE_PAD - 1;
    int64_t e = std::upper_bound(mids, mids + n_mids, value_of(xd)) - mids;
    const int64_t e_max = k - 1 + BSPLINE_PAD + (per ? 1 : 0);
    e = e < BSPLINE_PAD ? BSPLINE_PAD : (e > e_max ? e_max : e);
    const double a = mids[e - 2], b = mids[e - 1], cc = mids[e], dd = mids[e + 1];
    const T n1a = (cc - xd) / (cc - b);
    const T n1b = (xd - b) / (cc - b);
    const T dw[3] = {
        clamp_min_passing((cc - xd) / (cc - a) * n1a, 0.0),
        clamp_min_passing((xd - a) / (cc - a) * n1a + (dd - xd) / (dd - b) * n1b, 0.0),
        clamp_min_passing((xd - b) / (dd - b) * n1b, 0.0),
    };
    // grow the corners: (count,) x (3,) -> (count * 3,), the new dimension fastest
    for (int c = count - 1; c >= 0; --c) {
      for (int s = 2; s >= 0; --s) {
        idx[3 * c + s] = idx[c] * k + fold[e + s - 1];
        w[3 * c + s] = w[c] * dw[s];
      }
    }
    count *= 3;
  }
  T v = g.values[idx[0]] * w[0];
  for (int c = 1; c < count; ++c) v = v + g.values[idx[c]] * w[c];
  return v;
}

template <int N>
void bspline_dual(const BSpline& g, int64_t count, const double* x, double* out, double* grad) {
  constexpr int corners = N == 1 ? 3 : (N == 2 ? 9 : (N == 3 ? 27 : 81));
  for (int64_t i = 0; i < count; ++i) {
    Dual<N> xs[N];
    for (int a = 0; a < N; ++a) {
      xs[a] = constant<N>(x[i * N + a]);
      xs[a].d[a] = 1.0;
    }
    const Dual<N> v = bspline_value<Dual<N>, corners>(g, xs);
    out[i] = v.v;
    for (int a = 0; a < N; ++a) grad[i * N + a] = v.d[a];
  }
}

}  // namespace

extern "C" {

// Next states (S K, n), rewards (S K,), terminal flags (S K,) of the S states x (S, n), each
// with its K candidates u (S K, m); with jac (S K, n, m) and dreward (S K, m) also their
// derivatives in u. Returns 0, or -1 for an unknown system or dimension.
int pdtorch_transitions(int32_t system, int32_t n, int32_t m, const double* params,
                        const double* low, const double* high, int64_t states, int64_t k,
                        const double* x, const double* u, double* x_next, double* reward,
                        uint8_t* done, double* jac, double* dreward) {
  const Model md{system, n, m, params, low, high};
  if (n > 8 || m > 4 || system < PENDULUM || system > MAGMAN) return -1;
  if (jac == nullptr) {
    int64_t i = 0;
    if (has_lanes(system)) {  // these systems have no terminal states
      for (; i + LANES <= states * k; i += LANES)
        lanes_block(md, i, k, x, u, x_next + i * n, reward + i);
      for (int64_t j = 0; j < i; ++j) done[j] = 0;
    }
    for (; i < states * k; ++i) {
      double r;
      const double flag = transition(md, x + (i / k) * n, u + i * m, x_next + i * n, r);
      if (flag < 0) return -1;
      reward[i] = r;
      done[i] = flag > 0.5;
    }
    return 0;
  }
  switch (m) {
    case 1: transitions_dual<1>(md, states, k, x, u, x_next, reward, done, jac, dreward); break;
    case 2: transitions_dual<2>(md, states, k, x, u, x_next, reward, done, jac, dreward); break;
    case 3: transitions_dual<3>(md, states, k, x, u, x_next, reward, done, jac, dreward); break;
    case 4: transitions_dual<4>(md, states, k, x, u, x_next, reward, done, jac, dreward); break;
    default: return -1;
  }
  return 0;
}

// G (S K,) = r + gamma (1 - terminal) V(f(x, u)) on the multilinear V of the grid, and with
// dg (S K, m) its gradient in u.
int pdtorch_objective(int32_t system, int32_t n, int32_t m, const double* params,
                      const double* low, const double* high, const int64_t* shape,
                      const int64_t* offsets, const double* ext, const uint8_t* periodic,
                      const double* values, double gamma, int64_t states, int64_t k,
                      const double* x, const double* u, double* g, double* dg) {
  const Model md{system, n, m, params, low, high};
  const Grid grid{n, shape, offsets, ext, periodic, values};
  if (n > 8 || m > 4 || system < PENDULUM || system > MAGMAN) return -1;
  if (dg == nullptr) {
    int64_t i = 0;
    if (has_lanes(system)) {
      double nx[8 * LANES], r[LANES];
      for (; i + LANES <= states * k; i += LANES) {
        lanes_block(md, i, k, x, u, nx, r);
        for (int l = 0; l < LANES; ++l) g[i + l] = r[l] + gamma * interpolate(grid, nx + l * n, nullptr);
      }
    }
    for (; i < states * k; ++i) {
      double nx[8], r;
      const double flag = transition(md, x + (i / k) * n, u + i * m, nx, r);
      if (flag < 0) return -1;
      const double v = interpolate(grid, nx, nullptr);
      g[i] = r + gamma * (flag > 0.5 ? 0.0 : v);
    }
    return 0;
  }
  switch (m) {
    case 1: objective_dual<1>(md, grid, gamma, states, k, x, u, g, dg); break;
    case 2: objective_dual<2>(md, grid, gamma, states, k, x, u, g, dg); break;
    case 3: objective_dual<3>(md, grid, gamma, states, k, x, u, g, dg); break;
    case 4: objective_dual<4>(md, grid, gamma, states, k, x, u, g, dg); break;
    default: return -1;
  }
  return 0;
}

// Flops of one transition of the system (arithmetic, transcendental calls), counted by
// running the model on the Counted type at the state x and action u.
int pdtorch_count_flops(int32_t system, int32_t n, int32_t m, const double* params,
                        const double* low, const double* high, const double* x,
                        const double* u, int64_t* counts) {
  const Model md{system, n, m, params, low, high};
  Counted xs[8], us[4], out[8], r;
  for (int a = 0; a < n; ++a) xs[a] = Counted{x[a]};
  for (int j = 0; j < m; ++j) us[j] = Counted{u[j]};
  flops = FlopCount{};
  const double flag = transition(md, xs, us, out, r);
  counts[0] = flops.arith;
  counts[1] = flops.transcendental;
  return flag < 0 ? -1 : 0;
}

// A measured peak: `iters` rounds of 8 independent multiply-add chains (2 flops each) in
// registers; returns the sum so that nothing is optimised away.
double pdtorch_peak_sin(int64_t iters, double a) {
  // `iters` independent sin calls (no chain between them): their throughput
  double s = 0;
  for (int64_t i = 0; i < iters; ++i) s += std::sin(a + 1e-9 * static_cast<double>(i));
  return s;
}

double pdtorch_peak_loop(int64_t iters, double a, double b) {
  double acc[8] = {1, 2, 3, 4, 5, 6, 7, 8};
  for (int64_t i = 0; i < iters; ++i)
    for (int j = 0; j < 8; ++j) acc[j] = acc[j] * a + b;
  double s = 0;
  for (int j = 0; j < 8; ++j) s += acc[j];
  return s;
}

// PCHIP V_hat at `count` points x (count, n), and with grad (count, n) its gradient in x.
// Returns 0, or -1 for a dimension without an instantiation (n > 4 with a gradient, n > 7).
int pdtorch_pchip(int32_t n, const int64_t* shape, const int64_t* core_offsets,
                  const double* cores, const int64_t* ext_offsets, const double* ext,
                  const uint8_t* periodic, const double* values, const double* cell_slopes,
                  int64_t count, const double* x, double* out, double* grad) {
  const Pchip g{n, shape, core_offsets, cores, ext_offsets, ext, periodic, values, cell_slopes};
  if (n < 1 || n > 7) return -1;
  if (grad == nullptr) {
    for (int64_t i = 0; i < count; ++i) out[i] = pchip_value<double, 4096>(g, x + i * n);
    return 0;
  }
  switch (n) {
    case 1: pchip_dual<1>(g, count, x, out, grad); break;
    case 2: pchip_dual<2>(g, count, x, out, grad); break;
    case 3: pchip_dual<3>(g, count, x, out, grad); break;
    case 4: pchip_dual<4>(g, count, x, out, grad); break;
    default: return -1;
  }
  return 0;
}

// B-spline V_hat at `count` points x (count, n), and with grad (count, n) its gradient in x.
// Returns 0, or -1 for a dimension without an instantiation (n > 4 with a gradient, n > 6).
int pdtorch_bspline(int32_t n, const int64_t* shape, const double* first_core,
                    const double* last_core, const int64_t* offsets, const double* mids,
                    const int64_t* fold, const uint8_t* periodic, const double* values,
                    int64_t count, const double* x, double* out, double* grad) {
  const BSpline g{n, shape, first_core, last_core, offsets, mids, fold, periodic, values};
  if (n < 1 || n > 6) return -1;
  if (grad == nullptr) {
    for (int64_t i = 0; i < count; ++i) out[i] = bspline_value<double, 729>(g, x + i * n);
    return 0;
  }
  switch (n) {
    case 1: bspline_dual<1>(g, count, x, out, grad); break;
    case 2: bspline_dual<2>(g, count, x, out, grad); break;
    case 3: bspline_dual<3>(g, count, x, out, grad); break;
    case 4: bspline_dual<4>(g, count, x, out, grad); break;
    default: return -1;
  }
  return 0;
}

}  // extern "C"
