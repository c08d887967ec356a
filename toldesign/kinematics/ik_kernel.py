"""The C of the batched inverse kinematics (`ik`): Levenberg-Marquardt per pose and start.

`td_ik(targets, seeds, lower, upper, count, starts, per_pose, middle, revolute, held, Q,
found, branches, patience, residual, damping, shrink, tight)`: for each of `count` target poses
(R row-major, then p: 12 numbers), its starts in turn (the shared `seeds`, or `starts` of
its own with `per_pose`), each iterated as `ik`'s docstring says (the residual's rotation
part the logarithm of R* R^T, accurate at every angle: from the skew part, near pi from the
symmetric part; the 6 x 6 damped normal equations by Cholesky), the revolute joints kept
within pi of the middle of their limits, the prismatic ones clamped, the `held` ones as the
seed gives them; each converged result within the limits and new (modulo 2 pi on revolute
joints, to `same`) stored, until `patience` starts in a row found nothing new. The fk and
Jacobian come from CasADi's generated `td_ik_parts`, compiled into the same library.
"""

import casadi as ca

from . import compiled

__all__ = ["source"]


def source(parts: ca.Function, N: int, tolerance: float, iterations: int,
           same: float) -> str:
    """C of td_ik for a robot of N variables whose fk and Jacobian `parts` computes: per
    pose, its starts in turn (LM from each), the new branches kept."""
    return f"""
#include <math.h>
#define TD_N {N}
static void td_log(const double* R, double* w) {{
  /* the rotation vector of R (row-major 3 x 3), accurate at every angle */
  double s0 = 0.5 * (R[7] - R[5]), s1 = 0.5 * (R[2] - R[6]), s2 = 0.5 * (R[3] - R[1]);
  double s = sqrt(s0 * s0 + s1 * s1 + s2 * s2);
  double c = 0.5 * (R[0] + R[4] + R[8] - 1.0);
  if (c > 1.0) c = 1.0;
  if (c < -1.0) c = -1.0;
  double theta = atan2(s, c);
  if (c >= -0.5) {{
    double f = s > 1e-300 ? theta / s : 1.0;
    w[0] = f * s0; w[1] = f * s1; w[2] = f * s2;
    return;
  }}
  /* near pi: the axis from the symmetric part B = (1 - c) a a^T */
  double B[9];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      B[3 * i + j] = 0.5 * (R[3 * i + j] + R[3 * j + i]) - (i == j ? c : 0.0);
  int k = 0;
  if (B[4] > B[0]) k = 1;
  if (B[8] > B[4 * k]) k = 2;
  double a0 = B[k], a1 = B[3 + k], a2 = B[6 + k];
  double n = sqrt(a0 * a0 + a1 * a1 + a2 * a2);
  a0 /= n; a1 /= n; a2 /= n;
  if (a0 * s0 + a1 * s1 + a2 * s2 < 0) {{ a0 = -a0; a1 = -a1; a2 = -a2; }}
  w[0] = a0 * theta; w[1] = a1 * theta; w[2] = a2 * theta;
}}

static double td_error(const double* out, const double* T, double* e) {{
  /* e = [p* - p; log(R* R^T)]; returns |e|^2 */
  const double* R = out;
  double E[9];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      E[3 * i + j] = T[3 * i] * R[3 * j] + T[3 * i + 1] * R[3 * j + 1]
                     + T[3 * i + 2] * R[3 * j + 2];
  for (int i = 0; i < 3; ++i) e[i] = T[9 + i] - out[9 + i];
  td_log(E, e + 3);
  double sum = 0;
  for (int i = 0; i < 6; ++i) sum += e[i] * e[i];
  return sum;
}}

static void td_wrap(double* q, const double* lo, const double* hi, const double* mid,
                    const int* rev, const int* held) {{
  const double turn = 6.283185307179586;
  for (int j = 0; j < TD_N; ++j) {{
    if (held[j]) continue;  /* the self-motion coordinate (or a contributor): as given */
    if (rev[j]) {{
      if (fabs(q[j] - mid[j]) > 0.5 * turn) {{  /* a turn away: back within pi of the middle */
        double r = fmod(q[j] - mid[j] + 0.5 * turn, turn);
        if (r < 0) r += turn;
        q[j] = mid[j] + r - 0.5 * turn;
      }}
      if (q[j] < lo[j] && q[j] + turn <= hi[j]) q[j] += turn;
      if (q[j] > hi[j] && q[j] - turn >= lo[j]) q[j] -= turn;
    }} else {{
      if (q[j] < lo[j]) q[j] = lo[j];
      if (q[j] > hi[j]) q[j] = hi[j];
    }}
  }}
}}

static int td_cholesky_solve(double* A, double* b) {{
  /* A (6 x 6, symmetric positive definite) = L L^T in place; b <- A^-1 b; 1 if not SPD */
  for (int j = 0; j < 6; ++j) {{
    double d = A[6 * j + j];
    for (int k = 0; k < j; ++k) d -= A[6 * j + k] * A[6 * j + k];
    if (!(d > 0)) return 1;
    d = sqrt(d);
    A[6 * j + j] = d;
    for (int i = j + 1; i < 6; ++i) {{
      double v = A[6 * i + j];
      for (int k = 0; k < j; ++k) v -= A[6 * i + k] * A[6 * j + k];
      A[6 * i + j] = v / d;
    }}
  }}
  for (int i = 0; i < 6; ++i) {{
    double v = b[i];
    for (int k = 0; k < i; ++k) v -= A[6 * i + k] * b[k];
    b[i] = v / A[6 * i + i];
  }}
  for (int i = 5; i >= 0; --i) {{
    double v = b[i];
    for (int k = i + 1; k < 6; ++k) v -= A[6 * k + i] * b[k];
    b[i] = v / A[6 * i + i];
  }}
  return 0;
}}

CASADI_SYMBOL_EXPORT int td_ik(const double* targets, const double* seeds,
                               const double* lo, const double* hi, long long count,
                               long long starts, long long per_pose, const double* mid,
                               const int* rev, const int* held, double* Q,
                               long long* found, long long branches, long long patience,
                               double* residual, double damping, double shrink, double tight) {{
{compiled.work_arrays(parts, "p")}  if (!p_w) return 1;
  double out[12 + 6 * TD_N], trial_out[12 + 6 * TD_N];
  double q[TD_N], trial[TD_N], e[6], e_trial[6], A[36], y[6];
  int status = 0;
  for (long long i = 0; i < count && !status; ++i) {{
    const double* T = targets + 12 * i;
    double* Qi = Q + i * branches * TD_N;
    long long n_found = 0, since = 0;
    double best = INFINITY;
    residual[2 * i] = INFINITY;
    residual[2 * i + 1] = INFINITY;
    for (long long k = 0; k < starts && since < patience && !status; ++k) {{
      const double* seed = per_pose ? seeds + (i * starts + k) * TD_N : seeds + k * TD_N;
      for (int j = 0; j < TD_N; ++j) q[j] = seed[j];
      td_wrap(q, lo, hi, mid, rev, held);
      p_arg[0] = q; p_res[0] = out;
      status = td_ik_parts(p_arg, p_res, p_iw, p_w, 0);
      double E = td_error(out, T, e);
      double lambda = damping;
      for (int it = 0; it < {iterations} && !status; ++it) {{
        double ep = sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
        double er = sqrt(e[3] * e[3] + e[4] * e[4] + e[5] * e[5]);
        if (ep <= tight && er <= tight) break;
        if (lambda > 1e10) break;  /* no step lowers the residual: a local minimum */
        const double* J = out + 12;
        for (int a = 0; a < 6; ++a)
          for (int b = 0; b <= a; ++b) {{
            double v = 0;
            for (int j = 0; j < TD_N; ++j) if (!held[j]) v += J[a * TD_N + j] * J[b * TD_N + j];
            A[6 * a + b] = A[6 * b + a] = v + (a == b ? lambda : 0.0);
          }}
        for (int a = 0; a < 6; ++a) y[a] = e[a];
        if (td_cholesky_solve(A, y)) {{ lambda *= 10; continue; }}
        for (int j = 0; j < TD_N; ++j) {{
          double v = 0;
          if (!held[j]) for (int a = 0; a < 6; ++a) v += J[a * TD_N + j] * y[a];
          trial[j] = q[j] + v;
        }}
        td_wrap(trial, lo, hi, mid, rev, held);
        p_arg[0] = trial; p_res[0] = trial_out;
        status = td_ik_parts(p_arg, p_res, p_iw, p_w, 0);
        double E_trial = td_error(trial_out, T, e_trial);
        if (E_trial < E) {{
          for (int j = 0; j < TD_N; ++j) q[j] = trial[j];
          for (int a = 0; a < 12 + 6 * TD_N; ++a) out[a] = trial_out[a];
          for (int a = 0; a < 6; ++a) e[a] = e_trial[a];
          E = E_trial;
          lambda = lambda / shrink > 1e-12 ? lambda / shrink : 1e-12;
        }} else {{
          double tp = sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
          double tr = sqrt(e[3] * e[3] + e[4] * e[4] + e[5] * e[5]);
          if (tp <= {tolerance!r} && tr <= {tolerance!r}) break;  /* at the rounding floor */
          lambda *= 10;
        }}
      }}
      double ep = sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
      double er = sqrt(e[3] * e[3] + e[4] * e[4] + e[5] * e[5]);
      if (ep + er < best) {{ best = ep + er; residual[2 * i] = ep; residual[2 * i + 1] = er; }}
      int inside = 1;
      for (int j = 0; j < TD_N; ++j) if (q[j] < lo[j] - 1e-12 || q[j] > hi[j] + 1e-12) inside = 0;
      int fresh = 0;
      if (ep <= {tolerance!r} && er <= {tolerance!r} && inside && n_found < branches) {{
        fresh = 1;
        for (long long b = 0; b < n_found && fresh; ++b) {{
          int same = 1;
          for (int j = 0; j < TD_N && same; ++j) {{
            double d = q[j] - Qi[b * TD_N + j];
            if (rev[j]) {{  /* modulo 2 pi, into [-pi, pi] */
              d = fmod(d, 6.283185307179586);
              if (d > 3.141592653589793) d -= 6.283185307179586;
              if (d < -3.141592653589793) d += 6.283185307179586;
            }}
            if (fabs(d) >= {same!r}) same = 0;
          }}
          if (same) fresh = 0;
        }}
      }}
      if (fresh) {{
        for (int j = 0; j < TD_N; ++j) Qi[n_found * TD_N + j] = q[j];
        ++n_found;
        since = 0;
      }} else {{
        ++since;
      }}
    }}
    found[i] = n_found;
  }}
  free(p_w);
  return status;
}}
"""
