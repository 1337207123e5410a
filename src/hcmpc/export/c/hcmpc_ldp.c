/*
 * Dual active-set method for  min 0.5 |z|^2  s.t.  M z <= d  (see hcmpc_ldp.h).
 *
 * The iterate is a working set W with multipliers lam >= 0 and z = -M_W' lam.
 * Each iteration solves the equality-constrained problem on W,
 * (M_W M_W') lam* = -d_W, through a Cholesky factor of the Gram matrix that is
 * extended row by row when a row joins W and recomputed from the removed
 * position on when one leaves. If lam* >= 0 the most violated row joins W;
 * otherwise the step lam -> lam* stops where a multiplier reaches zero and that
 * row leaves W. A violated row that depends linearly on W gives a direction
 * along which the dual objective grows: unbounded (no multiplier blocks) means
 * the primal problem is infeasible. This is the method of Goldfarb and Idnani
 * (1983) in the least-distance form used by DAQP (Arnstrom, Bemporad and
 * Axehill, 2022); it ends on the exact KKT point of its final working set.
 */
#include <math.h>
#include "hcmpc_ldp.h"

static double dot(const double *a, const double *b, int n)
{
    double s = 0.0;
    for (int i = 0; i < n; ++i) s += a[i] * b[i];
    return s;
}

/* rows from..k-1 of the Cholesky factor of the Gram matrix (leading dimension ld) */
static int factor_from(int k, int from, const double *gram, double *chol, int ld)
{
    for (int i = from; i < k; ++i) {
        for (int j = 0; j <= i; ++j) {
            double s = gram[i * ld + j] - dot(chol + i * ld, chol + j * ld, j);
            if (j < i) {
                chol[i * ld + j] = s / chol[j * ld + j];
            } else {
                if (!(s > 0.0)) return -1;
                chol[i * ld + i] = sqrt(s);
            }
        }
    }
    return 0;
}

static void forward(int k, const double *chol, int ld, const double *b, double *x)
{
    for (int i = 0; i < k; ++i) x[i] = (b[i] - dot(chol + i * ld, x, i)) / chol[i * ld + i];
}

static void backward(int k, const double *chol, int ld, double *x)
{
    for (int i = k - 1; i >= 0; --i) {
        double s = x[i];
        for (int j = i + 1; j < k; ++j) s -= chol[j * ld + i] * x[j];
        x[i] = s / chol[i * ld + i];
    }
}

/* remove position pos of the working set and refactor from there */
static int remove_at(int *k, int pos, const hcmpc_ldp *p, hcmpc_ldp_work *w)
{
    int ld = p->n, kk = *k;
    w->in_set[w->work_set[pos]] = 0;
    for (int i = pos; i < kk - 1; ++i) {
        w->work_set[i] = w->work_set[i + 1];
        w->lam[i] = w->lam[i + 1];
    }
    for (int i = pos; i < kk - 1; ++i) {  /* drop row and column pos of the lower Gram part */
        for (int j = 0; j < pos; ++j) w->gram[i * ld + j] = w->gram[(i + 1) * ld + j];
        for (int j = pos; j <= i; ++j) w->gram[i * ld + j] = w->gram[(i + 1) * ld + j + 1];
    }
    *k = kk - 1;
    return factor_from(*k, pos, w->gram, w->chol, ld);
}

/* Schur complement of row j against the working set; tmp receives L^-1 M_W m_j */
static double schur(int k, int j, const hcmpc_ldp *p, hcmpc_ldp_work *w)
{
    const double *mj = p->M + (long)j * p->n;
    for (int c = 0; c < k; ++c) w->tmp2[c] = dot(p->M + (long)w->work_set[c] * p->n, mj, p->n);
    forward(k, w->chol, p->n, w->tmp2, w->tmp);
    return dot(mj, mj, p->n) - dot(w->tmp, w->tmp, k);
}

static void append(int *k, int j, double lam_j, double s, const hcmpc_ldp *p, hcmpc_ldp_work *w)
{
    int ld = p->n, kk = *k;
    for (int c = 0; c < kk; ++c) {
        w->gram[kk * ld + c] = w->tmp2[c];
        w->chol[kk * ld + c] = w->tmp[c];
    }
    w->gram[kk * ld + kk] = dot(p->M + (long)j * p->n, p->M + (long)j * p->n, p->n);
    w->chol[kk * ld + kk] = sqrt(s);
    w->work_set[kk] = j;
    w->in_set[j] = 1;
    w->lam[kk] = lam_j;
    *k = kk + 1;
}

/* add the violated row j; a dependent one first moves multipliers out of the way */
static int add_row(int *k, int j, const hcmpc_ldp *p, hcmpc_ldp_work *w)
{
    double lam_j = 0.0;
    for (;;) {
        double s = schur(*k, j, p, w);
        if (s > p->dep_tol) {
            if (*k == p->n) return HCMPC_LDP_NUMERICAL;  /* n independent rows span R^n */
            append(k, j, lam_j, s, p, w);
            return HCMPC_LDP_OPTIMAL;
        }
        /* m_j = M_W' y with y = L^-T L^-1 M_W m_j: raise lam_j by t, lower lam_W by t y */
        for (int c = 0; c < *k; ++c) w->tmp2[c] = w->tmp[c];
        backward(*k, w->chol, p->n, w->tmp2);
        int block = -1;
        double t = 0.0;
        for (int c = 0; c < *k; ++c) {
            if (w->tmp2[c] > p->dual_tol) {
                double r = w->lam[c] / w->tmp2[c];
                if (block < 0 || r < t) { t = r; block = c; }
            }
        }
        if (block < 0) return HCMPC_LDP_INFEASIBLE;
        for (int c = 0; c < *k; ++c) w->lam[c] -= t * w->tmp2[c];
        lam_j += t;
        if (remove_at(k, block, p, w) != 0) return HCMPC_LDP_NUMERICAL;
    }
}

int hcmpc_ldp_solve(const hcmpc_ldp *p, const double *d, double *z, hcmpc_ldp_work *w,
                    int *iterations)
{
    int n = p->n, k = 0;
    for (int i = 0; i < p->m; ++i) w->in_set[i] = 0;
    for (int i = 0; i < n; ++i) z[i] = 0.0;
    for (int it = 0; it < p->max_iter; ++it) {
        *iterations = it;
        for (int c = 0; c < k; ++c) w->lam_star[c] = -d[w->work_set[c]];
        forward(k, w->chol, n, w->lam_star, w->tmp);
        for (int c = 0; c < k; ++c) w->lam_star[c] = w->tmp[c];
        backward(k, w->chol, n, w->lam_star);
        int block = -1;
        double step = 1.0;
        for (int c = 0; c < k; ++c) {
            if (w->lam_star[c] < -p->dual_tol) {
                double r = w->lam[c] / (w->lam[c] - w->lam_star[c]);
                if (block < 0 || r < step) { step = r; block = c; }
            }
        }
        if (block >= 0) {  /* dual step to the first multiplier that reaches zero */
            for (int c = 0; c < k; ++c) w->lam[c] += step * (w->lam_star[c] - w->lam[c]);
            if (remove_at(&k, block, p, w) != 0) return HCMPC_LDP_NUMERICAL;
            continue;
        }
        for (int c = 0; c < k; ++c) w->lam[c] = w->lam_star[c];
        for (int i = 0; i < n; ++i) z[i] = 0.0;
        for (int c = 0; c < k; ++c) {
            const double *row = p->M + (long)w->work_set[c] * n;
            for (int i = 0; i < n; ++i) z[i] -= w->lam[c] * row[i];
        }
        int worst = -1;
        double most = p->primal_tol;
        for (int i = 0; i < p->m; ++i) {
            if (w->in_set[i]) continue;
            double v = dot(p->M + (long)i * n, z, n) - d[i];
            if (v > most) { most = v; worst = i; }
        }
        if (worst < 0) return HCMPC_LDP_OPTIMAL;
        int flag = add_row(&k, worst, p, w);
        if (flag != HCMPC_LDP_OPTIMAL) return flag;
    }
    *iterations = p->max_iter;
    return HCMPC_LDP_MAX_ITER;
}
