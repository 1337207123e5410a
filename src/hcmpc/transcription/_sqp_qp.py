"""C source of the structured active-set QP of the compiled SQP (the fast path).

The QP of one SQP iteration (:mod:`hcmpc.transcription._sqp_driver`),

.. math::

    \\min_d\\ \\tfrac12 d^\\top H d + g^\\top d \\quad\\text{s.t.}\\quad
    d_{x_{k+1}} = A_k d_{x_k} + B_k d_{u_k} + b_k,\\; d_{x_0} = 0,\\; G d \\le h,

is solved as the dual problem of its inequality rows (a least-distance problem,
as DAQP does on dense QPs), with every product by the inverse KKT matrix of the
equality-constrained part computed by a Riccati recursion instead of a dense
factorisation: with ``d_0`` the solution without inequality rows and ``s_j`` the
response to a unit gradient ``a_j`` of row ``j`` (one backward/forward pass),

.. math::

    d(\\lambda) = d_0 + \\sum_j \\lambda_j s_j, \\qquad
    y(\\lambda) = G d(\\lambda) - h = w - D \\lambda, \\quad w = G d_0 - h,\\;
    D_{ij} = -a_i^\\top s_j \\succeq 0,

and the working set ``W`` (rows with ``y = 0``) is updated by the primal active-set
method on ``lambda >= 0`` (Lawson-Hanson steps, so ``lambda`` stays dual feasible)
until no row is violated. Only the columns of ``D`` for rows that enter ``W``
are computed. Started from the previous iteration's working set, the common
SQP iteration costs one Riccati factorisation and one pass per active row.
Any difficulty (a Hessian that is not positive definite, dependent active
rows, an iteration limit) returns a failure and the caller solves the QP with
HPIPM's interior-point method instead.
"""

QP_TYPES = r"""
typedef struct {
  int m, wmax, nw, iters;
  int *row_stage, *row_kind, *row_index, *row_col, *W, *inW;
  double *row_sign;
  double *row_a, *row_h, *P, *Lu, *Lq, *p, *kff, *dz, *pi, *gq, *bq, *wv, *D, *Lw,
         *lam, *lam2, *col, *gcol;
} hc_as;
"""

QP = r"""
/* Cholesky of the n x n col-major SPD matrix A in place (lower); 0 on success */
static int hc_chol(double *A, int n) {
  int i, j, k;
  for (j = 0; j < n; j++) {
    double d = A[j * n + j];
    for (k = 0; k < j; k++) d -= A[k * n + j] * A[k * n + j];
    if (!(d > 1e-300)) return 1;
    d = sqrt(d);
    A[j * n + j] = d;
    for (i = j + 1; i < n; i++) {
      double v = A[j * n + i];
      for (k = 0; k < j; k++) v -= A[k * n + i] * A[k * n + j];
      A[j * n + i] = v / d;
    }
  }
  return 0;
}

/* solve L L' x = b in place for the lower Cholesky factor L (col-major n x n) */
static void hc_cholsolve(const double *L, int n, double *b) {
  int i, k;
  for (i = 0; i < n; i++) {
    double v = b[i];
    for (k = 0; k < i; k++) v -= L[k * n + i] * b[k];
    b[i] = v / L[i * n + i];
  }
  for (i = n - 1; i >= 0; i--) {
    double v = b[i];
    for (k = i + 1; k < n; k++) v -= L[i * n + k] * b[k];
    b[i] = v / L[i * n + i];
  }
}

static inline double hc_dot(const double *a, const double *b, int n) {
  double v = 0.0;
  for (int i = 0; i < n; i++) v += a[i] * b[i];
  return v;
}

static inline void hc_axpy(double *y, const double *x, double alpha, int n) {
  for (int i = 0; i < n; i++) y[i] += alpha * x[i];
}

/* Riccati factorisation: P_k (k = 1..N), chol(Quu_k) and L^{-1} Qux_k (k = 0..N-1); all
   matrices column-major, inner loops over contiguous columns */
static int hc_riccati(hc_sqp *s, hc_as *a) {
  int N = s->N, nx = s->nx, nu = s->nu, nxu = s->nxu, k, i, j, l;
  double *PA = s->tmp, *PB = s->tmp2;
  for (i = 0; i < nx * nx; i++) a->P[N * nx * nx + i] = 0.0;  /* P_N = H_N = 0 */
  for (k = N - 1; k >= 0; k--) {
    const double *A = s->AB + k * nx * nxu, *B = A + nx * nx, *H = s->HL + k * nxu * nxu;
    const double *Pn = a->P + (k + 1) * nx * nx;
    double *Lu = a->Lu + k * nu * nu, *Lq = a->Lq + k * nu * nx;
    for (j = 0; j < nu; j++) {  /* PB = P B */
      double *c = PB + j * nx;
      for (i = 0; i < nx; i++) c[i] = 0.0;
      for (l = 0; l < nx; l++) hc_axpy(c, Pn + l * nx, B[j * nx + l], nx);
    }
    for (j = 0; j < nu; j++)  /* Quu = Huu + B' P B */
      for (i = 0; i < nu; i++)
        Lu[j * nu + i] = H[(nx + j) * nxu + nx + i] + hc_dot(B + i * nx, PB + j * nx, nx);
    if (hc_chol(Lu, nu)) return 1;
    if (k == 0) break;
    for (j = 0; j < nx; j++) {  /* PA = P A */
      double *c = PA + j * nx;
      for (i = 0; i < nx; i++) c[i] = 0.0;
      for (l = 0; l < nx; l++) hc_axpy(c, Pn + l * nx, A[j * nx + l], nx);
    }
    for (j = 0; j < nx; j++) {  /* Lq = L^{-1} (Hux + B' P A), column by column */
      double *q = Lq + j * nu;
      for (i = 0; i < nu; i++) q[i] = H[j * nxu + nx + i] + hc_dot(PB + i * nx, A + j * nx, nx);
      for (i = 0; i < nu; i++) {
        double v = q[i];
        for (l = 0; l < i; l++) v -= Lu[l * nu + i] * q[l];
        q[i] = v / Lu[i * nu + i];
      }
    }
    double *P = a->P + k * nx * nx;  /* P_k = Hxx + A' P A - Lq' Lq */
    for (j = 0; j < nx; j++)
      for (i = 0; i <= j; i++) {
        double v = H[j * nxu + i] + hc_dot(A + i * nx, PA + j * nx, nx)
                   - hc_dot(Lq + i * nu, Lq + j * nu, nu);
        P[j * nx + i] = v;
        P[i * nx + j] = v;
      }
  }
  return 0;
}

/* one LQ solve for gradient gq ((N+1) x nxu) and gaps bq (N x nx, may be NULL), the gradient
   being zero above stage `top`: writes dz ((N+1) x nxu) and, if pi is given, the costates */
static void hc_lq(hc_sqp *s, hc_as *a, const double *gq, const double *bq, int top,
                  double *dz, double *pi) {
  int N = s->N, nx = s->nx, nu = s->nu, nxu = s->nxu, k, i, l;
  double *p = a->p, *t = s->tmp, *t2 = s->tmp2;
  if (top > N) top = N;
  for (i = 0; i < nx; i++) p[top * nx + i] = top == N ? gq[N * nxu + i] : 0.0;
  if (top < N) for (i = 0; i < nx; i++) p[(top + 1) * nx + i] = 0.0;
  for (k = top + 1; k < N; k++) for (i = 0; i < nu; i++) a->kff[k * nu + i] = 0.0;
  for (k = (top == N ? N - 1 : top); k >= 0; k--) {
    const double *A = s->AB + k * nx * nxu, *B = A + nx * nx, *Pn = a->P + (k + 1) * nx * nx;
    const double *g = gq + k * nxu;
    const double *Lu = a->Lu + k * nu * nu, *Lq = a->Lq + k * nu * nx;
    double *kf = a->kff + k * nu;
    for (i = 0; i < nx; i++) t[i] = p[(k + 1) * nx + i];  /* t = P b + p */
    if (bq) for (l = 0; l < nx; l++) hc_axpy(t, Pn + l * nx, bq[k * nx + l], nx);
    for (i = 0; i < nu; i++) {  /* kff = L^{-1} (gu + B' t) */
      double v = g[nx + i] + hc_dot(B + i * nx, t, nx);
      for (l = 0; l < i; l++) v -= Lu[l * nu + i] * kf[l];
      kf[i] = v / Lu[i * nu + i];
    }
    if (k == 0) break;
    for (i = 0; i < nx; i++)  /* p_k = gx + A' t - Lq' kff */
      p[k * nx + i] = g[i] + hc_dot(A + i * nx, t, nx) - hc_dot(Lq + i * nu, kf, nu);
  }
  for (i = 0; i < nx; i++) dz[i] = 0.0;
  for (k = 0; k < N; k++) {  /* du = -L^{-T} (Lq dx + kff), dx+ = A dx + B du + b */
    const double *A = s->AB + k * nx * nxu, *B = A + nx * nx;
    const double *Lu = a->Lu + k * nu * nu, *Lq = a->Lq + k * nu * nx;
    double *dx = dz + k * nxu, *du = dx + nx, *dxn = dz + (k + 1) * nxu;
    for (i = 0; i < nu; i++) t2[i] = a->kff[k * nu + i];
    if (k > 0) for (l = 0; l < nx; l++) hc_axpy(t2, Lq + l * nu, dx[l], nu);
    for (i = nu - 1; i >= 0; i--) {
      double v = t2[i];
      for (l = i + 1; l < nu; l++) v -= Lu[i * nu + l] * t2[l];
      t2[i] = v / Lu[i * nu + i];
    }
    for (i = 0; i < nu; i++) du[i] = -t2[i];
    for (i = 0; i < nx; i++) dxn[i] = bq ? bq[k * nx + i] : 0.0;
    if (k > 0) for (l = 0; l < nx; l++) hc_axpy(dxn, A + l * nx, dx[l], nx);
    for (l = 0; l < nu; l++) hc_axpy(dxn, B + l * nx, du[l], nx);
  }
  for (i = nx; i < nxu; i++) dz[N * nxu + i] = 0.0;
  if (pi) {  /* pi_k = P_{k+1} dx_{k+1} + p_{k+1} */
    for (k = 0; k < N; k++) {
      const double *Pn = a->P + (k + 1) * nx * nx, *dxn = dz + (k + 1) * nxu;
      double *q = pi + k * nx;
      for (i = 0; i < nx; i++) q[i] = p[(k + 1) * nx + i];
      for (l = 0; l < nx; l++) hc_axpy(q, Pn + l * nx, dxn[l], nx);
    }
  }
}

static inline double hc_rowdot(hc_sqp *s, hc_as *a, int i, const double *dz) {
  const double *d = dz + a->row_stage[i] * s->nxu;
  int kind = a->row_kind[i];
  if (kind) return a->row_sign[i] * d[a->row_col[i]];
  return hc_dot(a->row_a + i * s->nxu, d, s->nxu);
}

/* lam2 = D_WW^{-1} w_W for the current W; 0 on success */
static int hc_as_eqp(hc_as *a) {
  int n = a->nw, i, j;
  for (j = 0; j < n; j++) {
    for (i = 0; i < n; i++) a->Lw[j * n + i] = a->D[j * a->m + a->W[i]];
    a->lam2[j] = a->wv[a->W[j]];
  }
  for (j = 0; j < n; j++)  /* symmetrise against round-off */
    for (i = j + 1; i < n; i++) {
      double v = 0.5 * (a->Lw[j * n + i] + a->Lw[i * n + j]);
      a->Lw[j * n + i] = a->Lw[i * n + j] = v;
    }
  double scale = 0.0;
  for (j = 0; j < n; j++) scale = HC_MAX(scale, a->Lw[j * n + j]);
  if (hc_chol(a->Lw, n)) return 1;
  for (j = 0; j < n; j++) if (a->Lw[j * n + j] * a->Lw[j * n + j] < 1e-12 * scale) return 1;
  hc_cholsolve(a->Lw, n, a->lam2);
  return 0;
}

/* column j of D: D_ij = -a_i' s_j with s_j the response to the gradient a_j */
static void hc_as_column(hc_sqp *s, hc_as *a, int j, int slot) {
  int i, nxu = s->nxu, t = a->row_stage[j];
  for (i = 0; i < nxu; i++) a->gcol[t * nxu + i] = a->row_a[j * nxu + i];
  hc_lq(s, a, a->gcol, 0, t, a->col, 0);
  for (i = 0; i < nxu; i++) a->gcol[t * nxu + i] = 0.0;
  for (i = 0; i < a->m; i++) a->D[slot * a->m + i] = -hc_rowdot(s, a, i, a->col);
}

/* the QP: on entry gq/bq hold the gradient and gaps, the rows and W (warm working set);
   on success dz, pi and lam (per W slot) hold the solution; 0: solved */
static int hc_as_solve(hc_sqp *s, hc_as *a, double tol, int max_iter) {
  int i, j, m = a->m, it;
  if (hc_riccati(s, a)) return 1;
  hc_lq(s, a, a->gq, a->bq, s->N, a->dz, 0);
  for (i = 0; i < m; i++) a->wv[i] = hc_rowdot(s, a, i, a->dz) - a->row_h[i];
  /* the warm working set: columns, then drop rows with negative multipliers */
  for (i = 0; i < m; i++) a->inW[i] = 0;
  {
    int nw = a->nw; a->nw = 0;
    for (i = 0; i < nw; i++) {
      j = a->W[i];
      if (j < 0 || j >= m || a->inW[j] || a->nw >= a->wmax) continue;
      a->W[a->nw] = j; a->inW[j] = 1;
      for (int r = 0; r < m; r++) a->D[a->nw * m + r] = 0.0;
      hc_as_column(s, a, j, a->nw);
      a->nw++;
    }
  }
  for (it = 0; it < max_iter; it++) {
    if (a->nw && hc_as_eqp(a)) {
      /* dependent rows: drop the newest and continue */
      if (a->nw == 0) return 2;
      a->inW[a->W[a->nw - 1]] = 0; a->nw--;
      continue;
    }
    int neg = -1;
    double most = 0.0;
    for (i = 0; i < a->nw; i++) if (a->lam2[i] < most) { most = a->lam2[i]; neg = i; }
    if (neg >= 0) {  /* remove the most negative multiplier (repair / Lawson-Hanson) */
      a->inW[a->W[neg]] = 0;
      for (i = neg; i < a->nw - 1; i++) {
        a->W[i] = a->W[i + 1];
        memcpy(a->D + i * m, a->D + (i + 1) * m, sizeof(double) * m);
      }
      a->nw--;
      continue;
    }
    for (i = 0; i < a->nw; i++) a->lam[i] = a->lam2[i];
    /* slacks y = w - D lam; the most violated row enters */
    int add = -1;
    double worst = 0.0;
    for (i = 0; i < m; i++) {
      if (a->inW[i]) continue;
      double v = a->wv[i];
      for (j = 0; j < a->nw; j++) v -= a->D[j * m + i] * a->lam[j];
      double lim = tol * (1.0 + fabs(a->row_h[i]));
      if (v > lim && v - lim > worst) { worst = v - lim; add = i; }
    }
    if (add < 0) {
      a->iters = it;
      /* primal: one LQ solve with the gradient g + G_W' lam */
      for (i = 0; i < a->nw; i++) {
        int r = a->W[i], t = a->row_stage[r];
        for (j = 0; j < s->nxu; j++) a->gq[t * s->nxu + j] += a->lam[i] * a->row_a[r * s->nxu + j];
      }
      hc_lq(s, a, a->gq, a->bq, s->N, a->dz, a->pi);
      return 0;
    }
    if (a->nw >= a->wmax) return 3;
    a->W[a->nw] = add; a->inW[add] = 1;
    hc_as_column(s, a, add, a->nw);
    a->nw++;
  }
  return 4;
}
"""
