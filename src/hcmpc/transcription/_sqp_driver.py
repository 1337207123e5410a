"""C source of the compiled SQP loop (see :mod:`hcmpc.transcription.sqp_kernels`).

The loop is problem-independent: it reads the stage kernels that CasADi
generates into the same translation unit (``hc_sqp_dyn`` and the table
``HC_KERNELS``) and a stage table passed at run time (kernel ids, bounds), so
one compiled library serves every horizon of a problem family.

Gauss-Newton SQP with full steps, one HPIPM QP per iteration:

.. math::

    \\min_{d}\\ \\tfrac12 d^\\top \\nabla^2 l\\, d + \\nabla l^\\top d \\quad \\text{s.t.}\\quad
    d_{x_{k+1}} = A_k d_{x_k} + B_k d_{u_k} + f_k - x_{k+1},\\;
    c_k + J_k d_k \\le 0,\\; lb - z \\le d \\le ub - z,

with ``x_0`` fixed at the initial state (HPIPM's stage 0 has no state). The
iterate moves by the full step and takes the QP's multipliers. The NLP's KKT
residuals are evaluated at every iterate with its multipliers (before any QP,
so an optimal warm start costs no QP): primal infeasibility, stationarity
and complementarity, the last two scaled like IPOPT's (``s_d``).

Multiplier signs: ``L = sum l_k + sum pi_k'(f_k - x_{k+1}) + sum mu_k' c_k +
sum nu_k' z_k`` with ``mu >= 0`` and ``nu = lam_ub - lam_lb`` (positive at an
active upper bound).
"""

from hcmpc.transcription._sqp_qp import QP, QP_TYPES

HEAD = r"""
#pragma GCC optimize ("O3")
#include <stdlib.h>
#include <string.h>
#include <math.h>
#include "hpipm_d_ocp_qp_dim.h"
#include "hpipm_d_ocp_qp.h"
#include "hpipm_d_ocp_qp_sol.h"
#include "hpipm_d_ocp_qp_ipm.h"

typedef int (*hc_kernel)(const casadi_real** arg, casadi_real** res, casadi_int* iw,
                         casadi_real* w, int mem);

typedef struct {
  int N, nx, nu, nxu, ng_total, nb_total;
  int *ng, *goff;            /* rows of path constraints per stage, offsets */
  int *nk, *koff, *kid;      /* kernels per stage */
  int *nbx, *nbu, *bxoff, *buoff, *idxbx, *idxbu;
  double *lbx, *ubx, *lbu, *ubu, *mlbx, *mubx, *mlbu, *mubu;  /* per bound, with masks */
  double *F, *AB, *GL, *HL, *L, *C, *J, *Jtmp;
  double *tmp, *tmp2, *tmpb, *tmpb2, *tmpg, *tmpg2, *dx, *du;
  const casadi_real **arg; casadi_real **res; casadi_int *iw; casadi_real *w;
  struct d_ocp_qp_dim dim; struct d_ocp_qp qp; struct d_ocp_qp_sol sol;
  struct d_ocp_qp_ipm_arg ipm_arg; struct d_ocp_qp_ipm_ws ws;
  void *mem, *mem2, *mem3, *mem4;
  hc_as as;
} hc_sqp;

#define HC_MAX(a, b) ((a) > (b) ? (a) : (b))
"""

DRIVER = r"""
CASADI_SYMBOL_EXPORT void hc_sqp_free(void *p) {
  hc_sqp *s = (hc_sqp *)p;
  if (!s) return;
  free(s->mem);
  free(s->mem2);
  free(s->mem3);
  free(s->mem4);
  free(s);
}

/* stage_nk[N+1], stage_kid[sum nk]; bounds per stage: lbx/ubx (N+1)*nx, lbu/ubu N*nu (+-inf
   allowed); sizes: max sz_arg, sz_res, sz_iw, sz_w over the kernels */
CASADI_SYMBOL_EXPORT void *hc_sqp_create(int N, int nx, int nu, const int *stage_nk,
                                         const int *stage_kid, const double *lbx,
                                         const double *ubx, const double *lbu,
                                         const double *ubu, const casadi_int *sizes,
                                         int mode) {
  hc_sqp *s = (hc_sqp *)calloc(1, sizeof(hc_sqp));
  int k, i, j, nxu = nx + nu, n_int = 0, n_dbl = 0;
  if (!s) return 0;
  s->N = N; s->nx = nx; s->nu = nu; s->nxu = nxu;
  /* integer and double work in one block */
  int nkt = 0;
  for (k = 0; k <= N; k++) nkt += stage_nk[k];
  n_int = 10 * (N + 2) + nkt + (N + 1) * nx + N * nu;
  int ngt = 0;
  {
    int off = 0;
    for (k = 0; k <= N; k++) {
      for (j = 0; j < stage_nk[k]; j++) ngt += HC_ROWS[stage_kid[off + j]];
      off += stage_nk[k];
    }
  }
  int nbt = (N + 1) * nx + N * nu;
  hpipm_size_t sz_dim = d_ocp_qp_dim_memsize(N);
  n_dbl = N * nx + N * nx * nxu + N * nxu + N * nxu * nxu + N + ngt + 2 * ngt * nxu
          + 4 * nxu * nxu + 4 * nbt + 8 * nbt + 2 * ngt + 2 * nxu + (N + 1) * nxu;
  size_t bytes = sizeof(int) * n_int + sizeof(double) * n_dbl
                 + sizeof(casadi_real *) * 2 * (sizes[0] + sizes[1] + 2)
                 + sizeof(casadi_int) * (sizes[2] + 1) + sizeof(casadi_real) * (sizes[3] + 1)
                 + sz_dim + 64 * 8;
  s->mem = calloc(1, bytes);
  if (!s->mem) { free(s); return 0; }
  char *c = (char *)s->mem;
  double *d = (double *)c;
  s->F = d; d += N * nx;
  s->AB = d; d += N * nx * nxu;
  s->GL = d; d += N * nxu;
  s->HL = d; d += N * nxu * nxu;
  s->L = d; d += N;
  s->C = d; d += ngt;
  s->J = d; d += ngt * nxu;
  s->Jtmp = d; d += ngt * nxu;
  s->tmp = d; d += 2 * nxu * nxu;
  s->tmp2 = d; d += 2 * nxu * nxu;
  s->lbx = d; d += nbt; s->ubx = d; d += nbt; s->lbu = d; d += nbt; s->ubu = d; d += nbt;
  s->mlbx = d; d += nbt; s->mubx = d; d += nbt; s->mlbu = d; d += nbt; s->mubu = d; d += nbt;
  s->tmpb = d; d += nbt; s->tmpb2 = d; d += nbt; s->tmpg = d; d += ngt + 1;
  s->tmpg2 = d; d += ngt + 1;
  s->dx = d; d += nbt; s->du = d; d += nbt;
  d += 2 * nxu;
  int *q = (int *)d;
  s->ng = q; q += N + 2; s->goff = q; q += N + 2; s->nk = q; q += N + 2; s->koff = q; q += N + 2;
  s->nbx = q; q += N + 2; s->nbu = q; q += N + 2; s->bxoff = q; q += N + 2;
  s->buoff = q; q += N + 2; s->kid = q; q += nkt + 1;
  s->idxbx = q; q += (N + 1) * nx + 1; s->idxbu = q; q += N * nu + 1;
  char *p = (char *)q;
  p += 64 - ((size_t)p % 64);
  s->arg = (const casadi_real **)p; p += sizeof(casadi_real *) * (sizes[0] + 1);
  s->res = (casadi_real **)p; p += sizeof(casadi_real *) * (sizes[1] + 1);
  s->iw = (casadi_int *)p; p += sizeof(casadi_int) * (sizes[2] + 1);
  s->w = (casadi_real *)p; p += sizeof(casadi_real) * (sizes[3] + 1);
  p += 64 - ((size_t)p % 64);
  /* stage table */
  int off = 0, goff = 0, bx = 0, bu = 0;
  for (k = 0; k <= N; k++) {
    s->nk[k] = stage_nk[k]; s->koff[k] = off; s->goff[k] = goff;
    int rows = 0;
    for (j = 0; j < stage_nk[k]; j++) {
      s->kid[off + j] = stage_kid[off + j];
      rows += HC_ROWS[stage_kid[off + j]];
    }
    off += stage_nk[k];
    s->ng[k] = rows; goff += rows;
    s->bxoff[k] = bx; s->nbx[k] = 0;
    if (k > 0) {
      for (i = 0; i < nx; i++) {
        double lo = lbx[k * nx + i], hi = ubx[k * nx + i];
        if (isfinite(lo) || isfinite(hi)) {
          s->idxbx[bx] = i;
          s->lbx[bx] = lo; s->ubx[bx] = hi;
          s->mlbx[bx] = isfinite(lo) ? 1.0 : 0.0; s->mubx[bx] = isfinite(hi) ? 1.0 : 0.0;
          bx++; s->nbx[k]++;
        }
      }
    }
    s->buoff[k] = bu; s->nbu[k] = 0;
    if (k < N) {
      for (i = 0; i < nu; i++) {
        double lo = lbu[k * nu + i], hi = ubu[k * nu + i];
        if (isfinite(lo) || isfinite(hi)) {
          s->idxbu[bu] = i;
          s->lbu[bu] = lo; s->ubu[bu] = hi;
          s->mlbu[bu] = isfinite(lo) ? 1.0 : 0.0; s->mubu[bu] = isfinite(hi) ? 1.0 : 0.0;
          bu++; s->nbu[k]++;
        }
      }
    }
  }
  s->ng_total = goff; s->nb_total = bx + bu;
  /* HPIPM */
  d_ocp_qp_dim_create(N, &s->dim, p); p += sz_dim;
  for (k = 0; k <= N; k++) {
    d_ocp_qp_dim_set_nx(k, k == 0 ? 0 : nx, &s->dim);
    d_ocp_qp_dim_set_nu(k, k == N ? 0 : nu, &s->dim);
    d_ocp_qp_dim_set_nbx(k, s->nbx[k], &s->dim);
    d_ocp_qp_dim_set_nbu(k, s->nbu[k], &s->dim);
    d_ocp_qp_dim_set_ng(k, s->ng[k], &s->dim);
    d_ocp_qp_dim_set_ns(k, 0, &s->dim);
  }
  hpipm_size_t sz_qp = d_ocp_qp_memsize(&s->dim);
  hpipm_size_t sz_sol = d_ocp_qp_sol_memsize(&s->dim);
  hpipm_size_t sz_arg = d_ocp_qp_ipm_arg_memsize(&s->dim);
  void *m2 = calloc(1, sz_qp + sz_sol + sz_arg + 4 * 64);
  s->mem2 = m2;
  if (!m2) { hc_sqp_free(s); return 0; }
  char *p2 = (char *)m2;
  p2 += 64 - ((size_t)p2 % 64);
  d_ocp_qp_create(&s->dim, &s->qp, p2); p2 += sz_qp; p2 += 64 - ((size_t)p2 % 64);
  d_ocp_qp_sol_create(&s->dim, &s->sol, p2); p2 += sz_sol; p2 += 64 - ((size_t)p2 % 64);
  d_ocp_qp_ipm_arg_create(&s->dim, &s->ipm_arg, p2);
  d_ocp_qp_ipm_arg_set_default((enum hpipm_mode)mode, &s->ipm_arg);
  hpipm_size_t sz_ws = d_ocp_qp_ipm_ws_memsize(&s->dim, &s->ipm_arg);
  void *m3 = calloc(1, sz_ws + 64);
  s->mem3 = m3;
  if (!m3) { hc_sqp_free(s); return 0; }
  char *p3 = (char *)m3;
  p3 += 64 - ((size_t)p3 % 64);
  d_ocp_qp_ipm_ws_create(&s->dim, &s->ipm_arg, &s->ws, p3);
  for (k = 0; k <= N; k++) {
    if (s->nbx[k]) d_ocp_qp_set_idxbx(k, s->idxbx + s->bxoff[k], &s->qp);
    if (s->nbu[k]) d_ocp_qp_set_idxbu(k, s->idxbu + s->buoff[k], &s->qp);
  }
  /* active-set QP: rows = general rows and both sides of every bound */
  {
    hc_as *a = &s->as;
    int m = s->ng_total + 2 * s->nb_total, wmax = N * nu < m ? N * nu : m, nz = (N + 1) * nxu;
    a->m = m; a->wmax = wmax;
    size_t nd = (size_t)m * nxu + m + (N + 1) * nx * nx + N * nu * nu + N * nu * nx
                + (N + 1) * nx + N * nu + 4 * nz + N * nx + nz + m + (size_t)m * wmax
                + (size_t)wmax * wmax + 2 * wmax + m + 8;
    size_t ni = 6 * (size_t)m + wmax + 8;
    s->mem4 = calloc(1, nd * sizeof(double) + ni * sizeof(int));
    if (!s->mem4) { hc_sqp_free(s); return 0; }
    double *e = (double *)s->mem4;
    a->row_a = e; e += (size_t)m * nxu; a->row_h = e; e += m;
    a->P = e; e += (N + 1) * nx * nx; a->Lu = e; e += N * nu * nu; a->Lq = e; e += N * nu * nx;
    a->p = e; e += (N + 1) * nx; a->kff = e; e += N * nu;
    a->dz = e; e += nz; a->col = e; e += nz; a->gq = e; e += nz; a->gcol = e; e += nz;
    a->pi = e; e += N * nx; a->bq = e; e += nz; a->wv = e; e += m;
    a->D = e; e += (size_t)m * wmax; a->Lw = e; e += (size_t)wmax * wmax;
    a->lam = e; e += wmax; a->lam2 = e; e += wmax; a->row_sign = e; e += m;
    int *ii = (int *)(e + 8);
    a->row_stage = ii; ii += m; a->row_kind = ii; ii += m; a->row_index = ii; ii += m;
    a->inW = ii; ii += m; a->row_col = ii; ii += m; a->W = ii; ii += m + wmax;
    /* rows: stage, kind (0 general, 1 x upper, 2 x lower, 3 u upper, 4 u lower), index */
    int r = 0;
    for (k = 0; k <= N; k++) {
      for (i = 0; i < s->ng[k]; i++) {
        a->row_stage[r] = k; a->row_kind[r] = 0; a->row_index[r] = s->goff[k] + i; r++;
      }
      for (i = 0; i < s->nbx[k]; i++) {
        int b = s->bxoff[k] + i;
        if (s->mubx[b] > 0) { a->row_stage[r] = k; a->row_kind[r] = 1; a->row_index[r] = b;
          a->row_a[r * nxu + s->idxbx[b]] = 1.0; a->row_col[r] = s->idxbx[b];
          a->row_sign[r] = 1.0; r++; }
        if (s->mlbx[b] > 0) { a->row_stage[r] = k; a->row_kind[r] = 2; a->row_index[r] = b;
          a->row_a[r * nxu + s->idxbx[b]] = -1.0; a->row_col[r] = s->idxbx[b];
          a->row_sign[r] = -1.0; r++; }
      }
      for (i = 0; i < s->nbu[k]; i++) {
        int b = s->buoff[k] + i;
        if (s->mubu[b] > 0) { a->row_stage[r] = k; a->row_kind[r] = 3; a->row_index[r] = b;
          a->row_a[r * nxu + nx + s->idxbu[b]] = 1.0; a->row_col[r] = nx + s->idxbu[b];
          a->row_sign[r] = 1.0; r++; }
        if (s->mlbu[b] > 0) { a->row_stage[r] = k; a->row_kind[r] = 4; a->row_index[r] = b;
          a->row_a[r * nxu + nx + s->idxbu[b]] = -1.0; a->row_col[r] = nx + s->idxbu[b];
          a->row_sign[r] = -1.0; r++; }
      }
    }
    a->m = r;
  }
  return s;
}
"""


def source() -> str:
    """The loop's C source (after the kernels and the tables ``HC_ROWS``, ``HC_KERNELS``)."""
    from hcmpc.transcription._sqp_loop import LOOP

    return HEAD.replace("typedef struct {\n  int N, nx", QP_TYPES + "\ntypedef struct {\n  int N, nx",
                        1) + QP + DRIVER + LOOP
