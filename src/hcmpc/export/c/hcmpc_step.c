/* hcmpc_step.c: the exported nonlinear HC-MPC step (part of hcmpc, MIT licence).

   hcmpc_step solves the HC-MPC problem eq:VN_Ntilde at x with hcmpc's converged
   Gauss-Newton SQP (hcmpc_sqp_solver.c) and returns the first input (eq:closed-loop-control).
   It warm-starts each step from the previous optimal solution shifted one stage, exactly
   as the Python closed loop does (hcmpc.trajectory.shift, then the sqp backend's warm
   start): states x_{k+1}, inputs clipped to their bounds u_{k+1}, the last input repeated,
   the last state f(x_N, u_{N-1}), and the multipliers moved one stage. After a step that
   was not optimal, or after hcmpc_reset, the next step starts cold (every predicted state
   x, inputs and multipliers zero), as the Python controller does without a warm start. */
#include <math.h>
#include <string.h>
#include <time.h>
#include "hcmpc_controller.h"
#include "hcmpc_sqp.h"

#define NX HCMPC_NX
#define NU HCMPC_NU
#define NH HCMPC_N
#define NXU (NX + NU)

#ifndef HCMPC_CLOCK
/* seconds of processor time; define HCMPC_CLOCK() to the target's monotonic clock */
#define HCMPC_CLOCK() ((double)clock() / CLOCKS_PER_SEC)
#endif

static void *solver;
static double X[(NH + 1) * NX], U[NH * NU], PI[NH * NX], MX[(NH + 1) * NX], MU[NH * NU];
static double LG[HCMPC_NG + 1], LG_OLD[HCMPC_NG + 1];
static double opts[8], stats[16];
static int warm;  /* X .. MU hold the last optimal solution */
static int max_iter = HCMPC_MAX_ITER;
static double time_budget = HCMPC_TIME_BUDGET, started;

static const casadi_real *dyn_arg[HCMPC_SZ_ARG + 1];
static casadi_real *dyn_res[HCMPC_SZ_RES + 1];
static casadi_int dyn_iw[HCMPC_SZ_IW + 1];
static casadi_real dyn_w[HCMPC_SZ_W + 1];
static double dyn_f[NX], dyn_ab[NX * NXU], dyn_g[NXU], dyn_h[NXU * NXU], dyn_l[1];

int hcmpc_over_budget(void)
{
    return time_budget > 0.0 && HCMPC_CLOCK() - started > time_budget;
}

int hcmpc_set_limits(int iterations, double budget)
{
    if (iterations < 0 || !(budget >= 0.0) || !isfinite(budget)) return -1;
    max_iter = iterations;
    time_budget = budget;
    return 0;
}

void hcmpc_reset(void)
{
    warm = 0;
}

static int finish(int status, int iterations, double value, hcmpc_info *info)
{
    if (info) {
        info->status = status;
        info->iterations = iterations;
        info->value = value;
    }
    return status;
}

static void cold(const double *x)
{
    for (int k = 0; k <= NH; ++k) memcpy(X + k * NX, x, sizeof(double) * NX);
    memset(U, 0, sizeof U);
    memset(PI, 0, sizeof PI);
    memset(LG, 0, sizeof LG);
    memset(MX, 0, sizeof MX);
    memset(MU, 0, sizeof MU);
}

/* a block of `count` stages of `width` entries moves one stage on, the last one repeats */
static void shift_block(double *v, int count, int width)
{
    if (count > 1) memmove(v, v + width, sizeof(double) * (size_t)(count - 1) * width);
}

/* the previous solution one stage on (module comment); 0 unless f(x_N, u_{N-1}) fails */
static int shift(void)
{
    int k;
    dyn_arg[0] = X + NH * NX;
    dyn_arg[1] = U + (NH - 1) * NU;
    dyn_res[0] = dyn_f; dyn_res[1] = dyn_ab; dyn_res[2] = dyn_g; dyn_res[3] = dyn_h;
    dyn_res[4] = dyn_l;
    if (hc_sqp_dyn(dyn_arg, dyn_res, dyn_iw, dyn_w, 0)) return 1;
    shift_block(X, NH + 1, NX);
    memcpy(X + NH * NX, dyn_f, sizeof dyn_f);
    shift_block(U, NH, NU);
    shift_block(PI, NH, NX);
    shift_block(MX, NH + 1, NX);
    shift_block(MU, NH, NU);
    memcpy(LG_OLD, LG, sizeof LG);
    for (k = 0; k <= NH; ++k) {  /* stage k takes stage k + 1's rows where they fit */
        int from = k < NH ? k + 1 : NH;
        int rows = hcmpc_row_offset[k + 1] - hcmpc_row_offset[k];
        int have = hcmpc_row_offset[from + 1] - hcmpc_row_offset[from];
        for (int i = 0; i < rows; ++i)
            LG[hcmpc_row_offset[k] + i] = rows == have ? LG_OLD[hcmpc_row_offset[from] + i] : 0.0;
    }
    return 0;
}

int hcmpc_step(const double *x, double *u, hcmpc_info *info)
{
    int i, k;
    for (i = 0; i < NX; ++i)
        if (!isfinite(x[i])) return finish(HCMPC_INVALID_STATE, 0, NAN, info);
    if (!solver) {
        solver = hc_sqp_create(NH, NX, NU, hcmpc_stage_nk, hcmpc_stage_kid, hcmpc_lbx,
                               hcmpc_ubx, hcmpc_lbu, hcmpc_ubu, hcmpc_sizes, 0);
        if (!solver) return finish(HCMPC_SOLVER_ERROR, 0, NAN, info);
    }
    if (!warm || shift()) cold(x);
    warm = 0;
    memcpy(opts, hcmpc_opts, sizeof opts);
    opts[1] = max_iter;
    if (time_budget > 0.0) started = HCMPC_CLOCK();  /* read only with a budget */
    int code = hc_sqp_solve(solver, x, X, U, PI, LG, MX, MU, opts, stats);
    int status = code >= 0 && code < HCMPC_SQP_CODES ? hcmpc_sqp_status[code] : HCMPC_SOLVER_ERROR;
    int iterations = (int)stats[1];
    double value = stats[6];
    if (status != HCMPC_OPTIMAL) return finish(status, iterations, NAN, info);
    for (i = 0; i < NH * NU; ++i)
        if (!isfinite(U[i])) return finish(HCMPC_NUMERICAL_ERROR, iterations, NAN, info);
    if (!isfinite(value)) return finish(HCMPC_NUMERICAL_ERROR, iterations, NAN, info);
    for (k = 0; k < NH; ++k)  /* the inputs within their bounds, as the Python backend returns them */
        for (i = 0; i < NU; ++i) {
            double *v = U + k * NU + i;
            *v = fmin(fmax(*v, hcmpc_lbu[k * NU + i]), hcmpc_ubu[k * NU + i]);
        }
    for (i = 0; i < NU; ++i) u[i] = U[i];
    warm = 1;
    return finish(HCMPC_OPTIMAL, iterations, value, info);
}

int hcmpc_prediction(double *states, double *inputs)
{
    if (!warm) return -1;
    if (states) memcpy(states, X, sizeof X);
    if (inputs) memcpy(inputs, U, sizeof U);
    return 0;
}
