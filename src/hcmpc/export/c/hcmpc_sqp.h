/* hcmpc_sqp.h: what the exported SQP's files share (part of hcmpc, MIT licence).

   hcmpc_kernels.c holds the CasADi-generated kernels of one problem, hcmpc_sqp_solver.c
   hcmpc's compiled SQP (the same C as the Python backend "sqp", the same in every export),
   hcmpc_data.c the generated data of the problem (stage tables, bounds, options),
   hcmpc_step.c the step function with its warm start. */
#ifndef HCMPC_SQP_H
#define HCMPC_SQP_H

#include "hcmpc_controller.h"

#ifndef casadi_real
#define casadi_real double
#endif
#ifndef casadi_int
#define casadi_int long long int
#endif

#ifndef CASADI_SYMBOL_EXPORT
#define CASADI_SYMBOL_EXPORT
#endif

/* the kernels (hcmpc_kernels.c): (x, u) -> outputs, and the rows of each constraint kernel */
typedef int (*hcmpc_kernel_fn)(const casadi_real **, casadi_real **, casadi_int *,
                               casadi_real *, int);
extern const int HC_ROWS[];
extern hcmpc_kernel_fn HC_KERNELS[];

/* the SQP (hcmpc_sqp_solver.c) */
void *hc_sqp_create(int N, int nx, int nu, const int *stage_nk, const int *stage_kid,
                    const double *lbx, const double *ubx, const double *lbu, const double *ubu,
                    const casadi_int *sizes, int mode);
void hc_sqp_free(void *p);
int hc_sqp_solve(void *p, const double *x0, double *x, double *u, double *pi, double *lam_g,
                 double *nu_x, double *nu_u, const double *opts, double *stats);
/* dynamics and cost kernel: (x, u) -> (f, [A B], grad l, hess l, l) */
int hc_sqp_dyn(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w,
               int mem);

/* the time budget, checked by the SQP before each new iteration (HC_SQP_STOP) */
int hcmpc_over_budget(void);

/* the problem's data (hcmpc_data.c) */
extern const int hcmpc_stage_nk[HCMPC_N + 1];      /* constraint kernels per stage */
extern const int hcmpc_stage_kid[HCMPC_NKID];      /* their ids, stage after stage */
extern const int hcmpc_row_offset[HCMPC_N + 2];    /* first path row of each stage */
extern const double hcmpc_lbx[(HCMPC_N + 1) * HCMPC_NX], hcmpc_ubx[(HCMPC_N + 1) * HCMPC_NX];
extern const double hcmpc_lbu[HCMPC_N * HCMPC_NU], hcmpc_ubu[HCMPC_N * HCMPC_NU];
extern const casadi_int hcmpc_sizes[4];            /* kernel work: sz_arg, sz_res, sz_iw, sz_w */
extern const double hcmpc_opts[8];                 /* the SQP's options (hc_sqp_solve) */
extern const int hcmpc_sqp_status[HCMPC_SQP_CODES]; /* hc_sqp_solve's outcome -> status */

#endif
