/* hcmpc_nohpipm.h: the exported SQP without HPIPM (part of hcmpc, MIT licence).

   hcmpc's compiled SQP (hcmpc_sqp_solver.c, the C of hcmpc.transcription._sqp_*) solves each
   iteration's QP by its structured active-set method and hands a QP that method cannot
   solve to HPIPM's interior-point solver. The exported controller depends on nothing but
   the C standard library and libm, so it has no HPIPM: these declarations stand in for
   HPIPM's, every call does nothing, and the interior-point "solve" reports a failure.
   A QP the active set cannot solve therefore ends the step with the SQP's "QP failed"
   outcome (HCMPC_NUMERICAL_ERROR): a status, never an input. The Python controller the
   export is verified against reports how many HPIPM QPs each step needed (its raw status);
   where it needed none, both run the same arithmetic. */
#ifndef HCMPC_NOHPIPM_H
#define HCMPC_NOHPIPM_H

#include <stddef.h>

typedef size_t hpipm_size_t;
enum hpipm_mode { SPEED_ABS, SPEED, BALANCE, ROBUST };

struct d_ocp_qp_dim { int unused; };
struct d_ocp_qp { int unused; };
struct d_ocp_qp_sol { int unused; };
struct d_ocp_qp_ipm_arg { int unused; };
struct d_ocp_qp_ipm_ws { int unused; };

/* the interior-point solver's outcome: HPIPM's "numerical failure" */
#define HCMPC_NOHPIPM_STATUS 3

#define HCNH_USE1(a) ((void)(a))
#define HCNH_USE2(a, b) ((void)(a), (void)(b))
#define HCNH_USE3(a, b, c) ((void)(a), (void)(b), (void)(c))
#define HCNH_USE4(a, b, c, d) ((void)(a), (void)(b), (void)(c), (void)(d))

#define d_ocp_qp_dim_memsize(N) ((void)(N), (hpipm_size_t)0)
#define d_ocp_qp_memsize(dim) ((void)(dim), (hpipm_size_t)0)
#define d_ocp_qp_sol_memsize(dim) ((void)(dim), (hpipm_size_t)0)
#define d_ocp_qp_ipm_arg_memsize(dim) ((void)(dim), (hpipm_size_t)0)
#define d_ocp_qp_ipm_ws_memsize(dim, arg) ((void)(dim), (void)(arg), (hpipm_size_t)0)
#define d_ocp_qp_dim_create(N, dim, mem) HCNH_USE3(N, dim, mem)
#define d_ocp_qp_create(dim, qp, mem) HCNH_USE3(dim, qp, mem)
#define d_ocp_qp_sol_create(dim, sol, mem) HCNH_USE3(dim, sol, mem)
#define d_ocp_qp_ipm_arg_create(dim, arg, mem) HCNH_USE3(dim, arg, mem)
#define d_ocp_qp_ipm_ws_create(dim, arg, ws, mem) HCNH_USE4(dim, arg, ws, mem)
#define d_ocp_qp_ipm_arg_set_default(mode, arg) HCNH_USE2(mode, arg)

#define d_ocp_qp_dim_set_nx(k, n, dim) HCNH_USE3(k, n, dim)
#define d_ocp_qp_dim_set_nu(k, n, dim) HCNH_USE3(k, n, dim)
#define d_ocp_qp_dim_set_nbx(k, n, dim) HCNH_USE3(k, n, dim)
#define d_ocp_qp_dim_set_nbu(k, n, dim) HCNH_USE3(k, n, dim)
#define d_ocp_qp_dim_set_ng(k, n, dim) HCNH_USE3(k, n, dim)
#define d_ocp_qp_dim_set_ns(k, n, dim) HCNH_USE3(k, n, dim)

#define d_ocp_qp_set_A(k, v, qp) HCNH_USE3(k, v, qp)
#define d_ocp_qp_set_B(k, v, qp) HCNH_USE3(k, v, qp)
#define d_ocp_qp_set_b(k, v, qp) HCNH_USE3(k, v, qp)
#define d_ocp_qp_set_Q(k, v, qp) HCNH_USE3(k, v, qp)
#define d_ocp_qp_set_S(k, v, qp) HCNH_USE3(k, v, qp)
#define d_ocp_qp_set_R(k, v, qp) HCNH_USE3(k, v, qp)
#define d_ocp_qp_set_q(k, v, qp) HCNH_USE3(k, v, qp)
#define d_ocp_qp_set_r(k, v, qp) HCNH_USE3(k, v, qp)
#define d_ocp_qp_set_C(k, v, qp) HCNH_USE3(k, v, qp)
#define d_ocp_qp_set_D(k, v, qp) HCNH_USE3(k, v, qp)
#define d_ocp_qp_set_lg(k, v, qp) HCNH_USE3(k, v, qp)
#define d_ocp_qp_set_ug(k, v, qp) HCNH_USE3(k, v, qp)
#define d_ocp_qp_set_lg_mask(k, v, qp) HCNH_USE3(k, v, qp)
#define d_ocp_qp_set_idxbx(k, v, qp) HCNH_USE3(k, v, qp)
#define d_ocp_qp_set_idxbu(k, v, qp) HCNH_USE3(k, v, qp)
#define d_ocp_qp_set_lbx(k, v, qp) HCNH_USE3(k, v, qp)
#define d_ocp_qp_set_ubx(k, v, qp) HCNH_USE3(k, v, qp)
#define d_ocp_qp_set_lbu(k, v, qp) HCNH_USE3(k, v, qp)
#define d_ocp_qp_set_ubu(k, v, qp) HCNH_USE3(k, v, qp)
#define d_ocp_qp_set_lbx_mask(k, v, qp) HCNH_USE3(k, v, qp)
#define d_ocp_qp_set_ubx_mask(k, v, qp) HCNH_USE3(k, v, qp)
#define d_ocp_qp_set_lbu_mask(k, v, qp) HCNH_USE3(k, v, qp)
#define d_ocp_qp_set_ubu_mask(k, v, qp) HCNH_USE3(k, v, qp)

#define d_ocp_qp_ipm_arg_set_tol_stat(v, arg) HCNH_USE2(v, arg)
#define d_ocp_qp_ipm_arg_set_tol_eq(v, arg) HCNH_USE2(v, arg)
#define d_ocp_qp_ipm_arg_set_tol_ineq(v, arg) HCNH_USE2(v, arg)
#define d_ocp_qp_ipm_arg_set_tol_comp(v, arg) HCNH_USE2(v, arg)
#define d_ocp_qp_ipm_arg_set_iter_max(v, arg) HCNH_USE2(v, arg)
#define d_ocp_qp_ipm_arg_set_mu0(v, arg) HCNH_USE2(v, arg)

#define d_ocp_qp_ipm_solve(qp, sol, arg, ws) HCNH_USE4(qp, sol, arg, ws)
#define d_ocp_qp_ipm_get_status(ws, out) ((void)(ws), *(out) = HCMPC_NOHPIPM_STATUS)
#define d_ocp_qp_ipm_get_iter(ws, out) ((void)(ws), *(out) = 0)
#define d_ocp_qp_ipm_get_max_res_stat(ws, out) ((void)(ws), *(out) = 0.0)
#define d_ocp_qp_ipm_get_max_res_eq(ws, out) ((void)(ws), *(out) = 0.0)
#define d_ocp_qp_ipm_get_max_res_ineq(ws, out) ((void)(ws), *(out) = 0.0)
#define d_ocp_qp_ipm_get_max_res_comp(ws, out) ((void)(ws), *(out) = 0.0)

#define d_ocp_qp_sol_get_u(k, sol, v) HCNH_USE3(k, sol, v)
#define d_ocp_qp_sol_get_x(k, sol, v) HCNH_USE3(k, sol, v)
#define d_ocp_qp_sol_get_pi(k, sol, v) HCNH_USE3(k, sol, v)
#define d_ocp_qp_sol_get_lam_ug(k, sol, v) HCNH_USE3(k, sol, v)
#define d_ocp_qp_sol_get_lam_lbx(k, sol, v) HCNH_USE3(k, sol, v)
#define d_ocp_qp_sol_get_lam_ubx(k, sol, v) HCNH_USE3(k, sol, v)
#define d_ocp_qp_sol_get_lam_lbu(k, sol, v) HCNH_USE3(k, sol, v)
#define d_ocp_qp_sol_get_lam_ubu(k, sol, v) HCNH_USE3(k, sol, v)

#endif
