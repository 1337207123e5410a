/*
 * hcmpc_ldp: a dense dual active-set solver of the least-distance problem
 *
 *     minimise 0.5 |z|^2   subject to   M z <= d,
 *
 * the form to which hcmpc's exporter transforms the condensed HC-MPC QP
 * (z = R v + R^-T f with H = R'R). The rows of M have unit norm. Part of hcmpc
 * (MIT licence); written for the export, no dependencies beyond <math.h>.
 */
#ifndef HCMPC_LDP_H
#define HCMPC_LDP_H

typedef struct {
    int n;               /* variables */
    int m;               /* rows of M */
    const double *M;     /* m x n, row-major, unit rows */
    int max_iter;        /* iteration limit */
    double primal_tol;   /* accepted violation of a row (a distance: rows are unit) */
    double dual_tol;     /* accepted negative multiplier */
    double dep_tol;      /* a new row is dependent when its Schur complement is below this */
} hcmpc_ldp;

typedef struct {
    int *work_set;       /* n: indices of the working set */
    char *in_set;        /* m: 1 for rows in the working set */
    double *lam;         /* n: multipliers of the working set */
    double *lam_star;    /* n */
    double *chol;        /* n x n: lower Cholesky factor of the working set's Gram matrix */
    double *gram;        /* n x n: Gram matrix of the working set (lower part) */
    double *tmp;         /* n */
    double *tmp2;        /* n */
} hcmpc_ldp_work;

/* outcomes (the controller maps them onto its hcmpc_status codes) */
#define HCMPC_LDP_OPTIMAL 0
#define HCMPC_LDP_INFEASIBLE 1
#define HCMPC_LDP_MAX_ITER 2
#define HCMPC_LDP_NUMERICAL 3

/* Solve from an empty working set; z (n) receives the minimiser. Returns an outcome;
   *iterations receives the number of working-set changes. */
int hcmpc_ldp_solve(const hcmpc_ldp *p, const double *d, double *z, hcmpc_ldp_work *w,
                    int *iterations);

#endif
