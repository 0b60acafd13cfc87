// The Chebyshev interpolants' maximisation over [-1, 1]^m of
// pdtorch.derivation.chebyshev_poly.maximise, compiled (pdtorch.kernels builds it beside
// fused.cpp; chebyshev_poly calls it):
//   pdtorch_chebyshev_starts  the dense start grid: values, local maxima, the best starts;
//   pdtorch_chebyshev_refine  the projected Newton loop, one scalar loop per start.
//
// The refinement takes the same steps as the torch loop, in the same order, with the same
// acceptance rule and the same global stop (no start of the batch gains more than
// 1e-13 (1 + |p|)). What reorders: the sums of the tensor contractions (one term at a time,
// where torch's einsum and matmul call BLAS) and the m x m Cholesky solve (LAPACK in torch). A
// start whose last step did not improve it is not stepped again: its u and p are unchanged, so
// the torch loop would recompute the same candidates and reject them again.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

namespace {

constexpr int MAX_DIM = 8;     // action dimensions
constexpr int MAX_TERMS = 65;  // degree + 1 per dimension

struct Poly {
  int m;
  int terms[MAX_DIM];  // d_i + 1 (>= 2)
  int size;            // prod(terms)
};

// T_0..T_{n-1} at u, and with dt / ddt their first / second derivatives (the recurrence
// differentiated, as chebyshev_poly.basis_stack).
inline void basis(double u, int n, double* t, double* dt, double* ddt) {
  const double two_u = 2 * u;
  t[0] = 1.0;
  t[1] = u;
  if (dt != nullptr) {
    dt[0] = 0.0;
    dt[1] = 1.0;
    ddt[0] = 0.0;
    ddt[1] = 0.0;
  }
  for (int k = 1; k + 1 < n; ++k) {
    t[k + 1] = two_u * t[k] - t[k - 1];
    if (dt != nullptr) {
      dt[k + 1] = 2 * t[k] + two_u * dt[k] - dt[k - 1];
      ddt[k + 1] = 4 * dt[k] + two_u * ddt[k] - ddt[k - 1];
    }
  }
}

// The interpolants' values at LANES points at once (cand (LANES, m)): the last axis contracted
// first, one term at a time, lane by lane the same operations in the same order (so a lane's
// value does not depend on its neighbours); with the lanes innermost the compiler vectorises
// the sums.
constexpr int LANES = 8;

void values_lanes(const Poly& poly, const double* c, const double* cand, double* out,
                  double* work) {
  double t[MAX_TERMS][LANES];
  const double* src = c;
  int n = poly.size;
  bool first = true;  // the first contraction reads the shared coefficients, later ones lanes
  for (int i = poly.m - 1; i >= 0; --i) {
    const int ji = poly.terms[i];
    for (int l = 0; l < LANES; ++l) {
      const double u = cand[l * poly.m + i], two_u = 2 * u;
      t[0][l] = 1.0;
      t[1][l] = u;
      for (int k = 1; k + 1 < ji; ++k) t[k + 1][l] = two_u * t[k][l] - t[k - 1][l];
    }
    const int rows = n / ji;
    for (int r = 0; r < rows; ++r) {  // row r reads rows r ji .. of src: in place is safe
      double acc[LANES];
      for (int l = 0; l < LANES; ++l) acc[l] = 0.0;
      for (int j = 0; j < ji; ++j) {
        if (first) {
          const double cj = src[static_cast<int64_t>(r) * ji + j];
          for (int l = 0; l < LANES; ++l) acc[l] += cj * t[j][l];
        } else {
          const double* sj = src + (static_cast<int64_t>(r) * ji + j) * LANES;
          for (int l = 0; l < LANES; ++l) acc[l] += sj[l] * t[j][l];
        }
      }
      for (int l = 0; l < LANES; ++l) work[r * LANES + l] = acc[l];
    }
    src = work;
    n = rows;
    first = false;
  }
  for (int l = 0; l < LANES; ++l) out[l] = src[l];
}

// All derivatives of order <= 2 per axis at u: out[o_0 ... o_{m-1}] (base 3, o_0 most
// significant), the orders' layout of chebyshev_poly.derivatives. `a` and `b` are work buffers.
void derivatives(const Poly& poly, const double* c, const double* u, double* a, double* b,
                 double* out) {
  double tb[3][MAX_TERMS];
  const double* src = c;
  int rows = poly.size;
  int q = 1;  // orders of the axes contracted so far
  for (int i = poly.m - 1; i >= 0; --i) {
    const int ji = poly.terms[i];
    basis(u[i], ji, tb[0], tb[1], tb[2]);
    rows /= ji;
    double* dst = (i == 0) ? out : (src == a ? b : a);
    // src (rows, ji, q) -> dst (rows, 3, q)
    for (int r = 0; r < rows; ++r) {
      const double* s = src + static_cast<int64_t>(r) * ji * q;
      double* d = dst + static_cast<int64_t>(r) * 3 * q;
      for (int o = 0; o < 3; ++o) {
        for (int k = 0; k < q; ++k) {
          double acc = 0.0;
          for (int j = 0; j < ji; ++j) acc += s[j * q + k] * tb[o][j];
          d[o * q + k] = acc;
        }
      }
    }
    src = dst;
    q *= 3;
  }
}

// Cholesky factor of the m x m matrix `a` (row-major) in `l`; false unless positive definite.
bool cholesky(int m, const double* a, double* l) {
  for (int i = 0; i < m; ++i) {
    for (int j = 0; j <= i; ++j) {
      double s = a[i * m + j];
      for (int k = 0; k < j; ++k) s -= l[i * m + k] * l[j * m + k];
      if (i == j) {
        if (!(s > 0.0)) return false;  // also NaN, as LAPACK's potrf
        l[i * m + i] = std::sqrt(s);
      } else {
        l[i * m + j] = s / l[j * m + j];
      }
    }
    for (int j = i + 1; j < m; ++j) l[i * m + j] = 0.0;
  }
  return true;
}

// x solving (l l^T) x = rhs.
void cholesky_solve(int m, const double* l, const double* rhs, double* x) {
  double y[MAX_DIM];
  for (int i = 0; i < m; ++i) {
    double s = rhs[i];
    for (int k = 0; k < i; ++k) s -= l[i * m + k] * y[k];
    y[i] = s / l[i * m + i];
  }
  for (int i = m - 1; i >= 0; --i) {
    double s = y[i];
    for (int k = i + 1; k < m; ++k) s -= l[k * m + i] * x[k];
    x[i] = s / l[i * m + i];
  }
}

inline double max_nan(double a, double b) {  // torch.maximum: NaN if either is NaN
  if (std::isnan(a) || std::isnan(b)) return std::numeric_limits<double>::quiet_NaN();
  return a > b ? a : b;
}

inline double clamp_box(double v) { return std::fmin(std::fmax(v, -1.0), 1.0); }

// The best `k` entries of `values` (n,) by value, descending; ties (and -inf placeholders
// when fewer than k are finite) by ascending index.
void top_k(const double* values, int64_t n, int k, int64_t* out) {
  int count = 0;
  for (int64_t i = 0; i < n; ++i) {
    const double v = values[i];
    if (count == k && !(v > values[out[k - 1]])) continue;
    int at = count < k ? count++ : k - 1;
    while (at > 0 && v > values[out[at - 1]]) {  // insertion: strictly better moves up
      out[at] = out[at - 1];
      --at;
    }
    out[at] = i;
  }
}

}  // namespace

extern "C" {

// Refine `starts` points per interpolant in place. coeffs (batch, terms...) row-major; u
// (batch, starts, m) in [-1, 1]; p (batch, starts) receives the polynomial's value at u.
// ts_newton / ts_grad: the step lengths tried along the Newton and unit gradient directions.
// Returns the number of iterations taken, or -1 for bad arguments.
int pdtorch_chebyshev_refine(int32_t batch, int32_t starts, int32_t m, const int32_t* degrees,
                             const double* coeffs, double* u, double* p, int32_t steps,
                             int32_t n_newton, const double* ts_newton, int32_t n_grad,
                             const double* ts_grad) {
  if (m < 1 || m > MAX_DIM || batch < 0 || starts < 1 || steps < 0) return -1;
  Poly poly;
  poly.m = m;
  poly.size = 1;
  for (int i = 0; i < m; ++i) {
    if (degrees[i] < 1 || degrees[i] + 1 > MAX_TERMS) return -1;
    poly.terms[i] = degrees[i] + 1;
    poly.size *= poly.terms[i];
  }
  // work space: the largest intermediate of derivatives() (rows * 3 * q at each axis)
  int64_t largest = 1, rows = poly.size, q = 1;
  for (int i = m - 1; i >= 0; --i) {
    rows /= poly.terms[i];
    q *= 3;
    largest = std::max(largest, rows * q);
  }
  std::vector<double> work_a(largest), work_b(largest), orders(q);
  const int n_cand = n_newton + n_grad;
  if (n_cand < 1) return -1;
  const int n_pad = (n_cand + LANES - 1) / LANES * LANES;
  const int64_t points = static_cast<int64_t>(batch) * starts;
  std::vector<double> cand(static_cast<size_t>(n_pad) * m), cand_values(n_pad);
  std::vector<double> lane_work(static_cast<size_t>(poly.size) * LANES);
  std::vector<double> new_u(static_cast<size_t>(points) * m), new_p(points);
  std::vector<unsigned char> active(points, 1), better(points, 0);

  int stride[MAX_DIM];  // offset of each first-order derivative in `orders`
  for (int i = 0, s = 1; i < m; ++i) stride[m - 1 - i] = s, s *= 3;

  for (int64_t b = 0; b < batch; ++b) {  // the starts' values, a state's starts as lanes
    for (int s0 = 0; s0 < starts; s0 += LANES) {
      double lanes[LANES * MAX_DIM], values[LANES];
      for (int l = 0; l < LANES; ++l) {  // the tail repeats the last start
        const int64_t k = b * starts + std::min(s0 + l, starts - 1);
        for (int i = 0; i < m; ++i) lanes[l * m + i] = u[k * m + i];
      }
      values_lanes(poly, coeffs + b * poly.size, lanes, values, lane_work.data());
      for (int l = 0; l < LANES && s0 + l < starts; ++l) p[b * starts + s0 + l] = values[l];
    }
  }
  int iterations = 0;
  for (int it = 0; it < steps; ++it) {
    iterations = it + 1;
    bool significant = false;
    for (int64_t k = 0; k < points; ++k) {
      better[k] = 0;
      if (!active[k]) continue;
      const double* c = coeffs + (k / starts) * poly.size;
      const double* uk = u + k * m;
      derivatives(poly, c, uk, work_a.data(), work_b.data(), orders.data());
      double g[MAX_DIM], gf[MAX_DIM], a[MAX_DIM * MAX_DIM], l[MAX_DIM * MAX_DIM];
      bool free_[MAX_DIM];
      for (int i = 0; i < m; ++i) {
        g[i] = orders[stride[i]];
        free_[i] = !((uk[i] <= -1.0 && g[i] < 0) || (uk[i] >= 1.0 && g[i] > 0));
        gf[i] = free_[i] ? g[i] : 0.0;
      }
      for (int i = 0; i < m; ++i) {
        for (int j = 0; j < m; ++j) {
          a[i * m + j] = (free_[i] && free_[j]) ? -orders[stride[i] + stride[j]]
                                                : (i == j ? 1.0 : 0.0);
        }
      }
      double newton[MAX_DIM] = {0.0};
      if (cholesky(m, a, l)) cholesky_solve(m, l, gf, newton);
      double norm2 = 0.0;
      for (int i = 0; i < m; ++i) norm2 += gf[i] * gf[i];
      const double norm = std::sqrt(norm2);
      double dir[MAX_DIM];
      for (int i = 0; i < m; ++i) dir[i] = norm > 0 ? gf[i] / std::fmax(norm, 1e-300) : 0.0;
      for (int n = 0; n < n_pad; ++n) {  // the tail repeats the last candidate
        const int from = n < n_cand ? n : n_cand - 1;
        double* cu = cand.data() + n * m;
        for (int i = 0; i < m; ++i) {
          cu[i] = from < n_newton ? clamp_box(uk[i] + ts_newton[from] * newton[i])
                                  : clamp_box(uk[i] + ts_grad[from - n_newton] * dir[i]);
        }
      }
      for (int n = 0; n < n_pad; n += LANES)
        values_lanes(poly, c, cand.data() + n * m, cand_values.data() + n, lane_work.data());
      double best = -std::numeric_limits<double>::infinity();
      int arg = 0;
      bool nan = false;
      for (int n = 0; n < n_cand; ++n) {
        const double v = cand_values[n];
        if (std::isnan(v)) {
          nan = true;  // torch's max returns NaN: the start is not moved
        } else if (n == 0 || v > best) {
          best = v, arg = n;
        }
      }
      if (nan) {
        active[k] = 0;
        continue;
      }
      const double gain = best - p[k];
      if (gain > 1e-13 * (1.0 + std::fabs(p[k]))) significant = true;
      if (gain > 0) {
        better[k] = 1;
        new_p[k] = best;
        for (int i = 0; i < m; ++i) new_u[k * m + i] = cand[arg * m + i];
      } else {
        active[k] = 0;  // unchanged: the same candidates would be rejected again
      }
    }
    if (!significant) break;
    for (int64_t k = 0; k < points; ++k) {
      if (!better[k]) continue;
      p[k] = new_p[k];
      for (int i = 0; i < m; ++i) u[k * m + i] = new_u[k * m + i];
    }
  }
  return iterations;
}

// The dense start grid of chebyshev_poly.maximise in one call: the interpolants on the tensor
// grid of `axis` (points,) per dimension, its local maxima (>= all 3^m - 1 neighbours in the
// grid), and of those the `starts` best (ties by flat index, last dimension fastest; when
// there are fewer, the first other grid points fill in): their coordinates in u (batch,
// starts, m). Returns 0, or -1 for bad arguments.
int pdtorch_chebyshev_starts(int32_t batch, int32_t m, const int32_t* degrees,
                             const double* coeffs, int32_t points, const double* axis,
                             int32_t starts, double* u) {
  if (m < 1 || m > MAX_DIM || points < 1 || starts < 1) return -1;
  Poly poly;
  poly.m = m;
  poly.size = 1;
  int64_t grid = 1;
  for (int i = 0; i < m; ++i) {
    if (degrees[i] < 1 || degrees[i] + 1 > MAX_TERMS) return -1;
    poly.terms[i] = degrees[i] + 1;
    poly.size *= poly.terms[i];
    grid *= points;
  }
  if (starts > grid) return -1;
  // T_j(axis[p]) per dimension: (points, terms)
  std::vector<double> bases;
  int64_t base_at[MAX_DIM];
  for (int i = 0; i < m; ++i) {
    base_at[i] = static_cast<int64_t>(bases.size());
    bases.resize(bases.size() + static_cast<size_t>(points) * poly.terms[i]);
    for (int q = 0; q < points; ++q)
      basis(axis[q], poly.terms[i], bases.data() + base_at[i] + q * poly.terms[i], nullptr,
            nullptr);
  }
  int64_t largest = poly.size;  // the contraction's intermediates, axis 0 first
  for (int i = 0, size = poly.size; i < m; ++i) {
    size = size / poly.terms[i] * points;
    largest = std::max<int64_t>(largest, size);
  }
  std::vector<double> a(largest), b(largest), masked(grid);
  std::vector<int64_t> best(starts);
  int64_t stride[MAX_DIM];
  for (int i = m - 1, s = 1; i >= 0; --i) stride[i] = s, s *= points;
  for (int32_t k = 0; k < batch; ++k) {
    // the values on the grid: contract axis i (terms -> points), axes in order 0..m-1
    const double* src = coeffs + static_cast<int64_t>(k) * poly.size;
    int64_t outer = 1, inner = poly.size;
    for (int i = 0; i < m; ++i) {
      const int ji = poly.terms[i];
      inner /= ji;  // src (outer, ji, inner) -> dst (outer, points, inner)
      double* dst = src == a.data() ? b.data() : a.data();
      const double* t = bases.data() + base_at[i];
      for (int64_t o = 0; o < outer; ++o)
        for (int q = 0; q < points; ++q)
          for (int64_t r = 0; r < inner; ++r) {
            double acc = 0.0;
            for (int j = 0; j < ji; ++j) acc += src[(o * ji + j) * inner + r] * t[q * ji + j];
            dst[(o * points + q) * inner + r] = acc;
          }
      src = dst;
      outer *= points;
    }
    // local maxima of the grid: the 3^m window maximum, separable (a 3-point running
    // maximum along each axis in turn, NaN propagating as torch.maximum), then v >= it
    double* pooled = src == a.data() ? b.data() : a.data();
    double* other = masked.data();
    for (int64_t g = 0; g < grid; ++g) pooled[g] = src[g];
    for (int i = 0; i < m; ++i) {
      const int64_t s = stride[i], outer_i = grid / (s * points);
      for (int64_t o = 0; o < outer_i; ++o)
        for (int c = 0; c < points; ++c)
          for (int64_t r = 0; r < s; ++r) {
            const int64_t g = (o * points + c) * s + r;
            double w = pooled[g];
            if (c > 0) w = max_nan(w, pooled[g - s]);
            if (c < points - 1) w = max_nan(w, pooled[g + s]);
            other[g] = w;
          }
      std::swap(pooled, other);
    }
    for (int64_t g = 0; g < grid; ++g)  // NaN is no maximum
      masked[g] = src[g] >= pooled[g] ? src[g] : -std::numeric_limits<double>::infinity();
    top_k(masked.data(), grid, starts, best.data());
    for (int s = 0; s < starts; ++s)
      for (int i = 0; i < m; ++i)
        u[(static_cast<int64_t>(k) * starts + s) * m + i] = axis[(best[s] / stride[i]) % points];
  }
  return 0;
}

}  // extern "C"
