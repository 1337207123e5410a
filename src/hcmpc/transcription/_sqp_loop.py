"""C source of the SQP iteration (see :mod:`hcmpc.transcription._sqp_driver` for the method).

Kernel evaluation at an iterate, the NLP's KKT residuals, the QP of one
iteration (structured active set first, HPIPM as the fallback) and the loop
``hc_sqp_solve`` itself.
"""

LOOP = r"""
/* a real-time stop checked before each new iteration (the exported controller's time
   budget, hcmpc.export); none in the Python backend */
#ifndef HC_SQP_STOP
#define HC_SQP_STOP(s) 0
#endif

/* evaluate all kernels at (x, u); returns 0 on success */
static int hc_eval(hc_sqp *s, const double *x, const double *u) {
  int k, j, N = s->N, nx = s->nx, nu = s->nu, nxu = s->nxu;
  for (k = 0; k < N; k++) {
    s->arg[0] = x + k * nx; s->arg[1] = u + k * nu;
    s->res[0] = s->F + k * nx; s->res[1] = s->AB + k * nx * nxu; s->res[2] = s->GL + k * nxu;
    s->res[3] = s->HL + k * nxu * nxu; s->res[4] = s->L + k;
    if (hc_sqp_dyn(s->arg, s->res, s->iw, s->w, 0)) return 1;
  }
  for (k = 0; k <= N; k++) {
    int row = s->goff[k], r = s->ng[k], i, c, first = 0;
    double *Jk = s->J + row * nxu;
    for (j = 0; j < s->nk[k]; j++) {
      int id = s->kid[s->koff[k] + j], rk = HC_ROWS[id];
      s->arg[0] = x + k * nx; s->arg[1] = k < N ? u + k * nu : 0;
      s->res[0] = s->C + row + first; s->res[1] = s->Jtmp;
      if (HC_KERNELS[id](s->arg, s->res, s->iw, s->w, 0)) return 1;
      /* the kernel's rk x nxu block into rows first.. of the stage's r x nxu matrix */
      for (c = 0; c < nxu; c++)
        for (i = 0; i < rk; i++) Jk[c * r + first + i] = s->Jtmp[c * rk + i];
      first += rk;
    }
  }
  return 0;
}

/* KKT residuals at the iterate with multipliers: out[0] primal, [1] stationarity (scaled),
   [2] complementarity (scaled), [3] objective */
static void hc_kkt(hc_sqp *s, const double *x, const double *u, const double *pi,
                   const double *lam_g, const double *nu_x, const double *nu_u, double *out) {
  int k, i, j, N = s->N, nx = s->nx, nu = s->nu, nxu = s->nxu;
  double prim = 0.0, stat = 0.0, comp = 0.0, obj = 0.0, msum = 0.0;
  int mcount = N * nx + s->ng_total + s->nb_total;
  double *g = s->tmp;
  for (k = 0; k <= N; k++) {
    /* gradient of the Lagrangian wrt (x_k, u_k) */
    for (i = 0; i < nxu; i++) g[i] = 0.0;
    if (k < N) {
      const double *AB = s->AB + k * nx * nxu, *p = pi + k * nx;
      obj += s->L[k];
      for (i = 0; i < nxu; i++) {
        double acc = s->GL[k * nxu + i];
        for (j = 0; j < nx; j++) acc += AB[i * nx + j] * p[j];
        g[i] = acc;
      }
      for (j = 0; j < nx; j++) {
        double gap = s->F[k * nx + j] - x[(k + 1) * nx + j];
        prim = HC_MAX(prim, fabs(gap));
        msum += fabs(p[j]);
      }
    }
    if (k > 0)
      for (j = 0; j < nx; j++) g[j] -= pi[(k - 1) * nx + j];
    int r = s->ng[k], go = s->goff[k];
    const double *Jk = s->J + go * nxu;
    for (i = 0; i < r; i++) {
      double mu = lam_g[go + i], cv = s->C[go + i];
      prim = HC_MAX(prim, cv);
      comp = HC_MAX(comp, fabs(mu * cv));
      if (mu < 0) comp = HC_MAX(comp, -mu);
      msum += fabs(mu);
      for (j = 0; j < nxu; j++) g[j] += Jk[j * r + i] * mu;
    }
    for (i = 0; i < s->nbx[k]; i++) {
      int b = s->bxoff[k] + i, idx = s->idxbx[b];
      double v = x[k * nx + idx], m = nu_x[k * nx + idx];
      g[idx] += m;
      msum += fabs(m);
      if (s->mlbx[b] > 0) { prim = HC_MAX(prim, s->lbx[b] - v);
        if (m < 0) comp = HC_MAX(comp, fabs(m * (v - s->lbx[b]))); }
      if (s->mubx[b] > 0) { prim = HC_MAX(prim, v - s->ubx[b]);
        if (m > 0) comp = HC_MAX(comp, fabs(m * (s->ubx[b] - v))); }
      if ((m < 0 && s->mlbx[b] == 0) || (m > 0 && s->mubx[b] == 0)) comp = HC_MAX(comp, fabs(m));
    }
    for (i = 0; i < s->nbu[k]; i++) {
      int b = s->buoff[k] + i, idx = s->idxbu[b];
      double v = u[k * nu + idx], m = nu_u[k * nu + idx];
      g[nx + idx] += m;
      msum += fabs(m);
      if (s->mlbu[b] > 0) { prim = HC_MAX(prim, s->lbu[b] - v);
        if (m < 0) comp = HC_MAX(comp, fabs(m * (v - s->lbu[b]))); }
      if (s->mubu[b] > 0) { prim = HC_MAX(prim, v - s->ubu[b]);
        if (m > 0) comp = HC_MAX(comp, fabs(m * (s->ubu[b] - v))); }
      if ((m < 0 && s->mlbu[b] == 0) || (m > 0 && s->mubu[b] == 0)) comp = HC_MAX(comp, fabs(m));
    }
    int lo = k == 0 ? nx : 0, hi = k == N ? nx : nxu;
    for (i = lo; i < hi; i++) stat = HC_MAX(stat, fabs(g[i]));
  }
  double sd = HC_MAX(100.0, msum / (mcount > 0 ? mcount : 1)) / 100.0;
  out[0] = prim; out[1] = stat / sd; out[2] = comp / sd; out[3] = obj;
}

static void hc_set_qp(hc_sqp *s, const double *x, const double *u) {
  int k, i, j, N = s->N, nx = s->nx, nu = s->nu, nxu = s->nxu;
  double *Q = s->tmp, *S = s->tmp + nx * nx, *R = s->tmp + nx * nx + nu * nx;
  for (k = 0; k <= N; k++) {
    if (k < N) {
      const double *AB = s->AB + k * nx * nxu, *H = s->HL + k * nxu * nxu;
      double *b = s->tmp2;
      for (j = 0; j < nx; j++) b[j] = s->F[k * nx + j] - x[(k + 1) * nx + j];
      if (k > 0) d_ocp_qp_set_A(k, (double *)AB, &s->qp);
      d_ocp_qp_set_B(k, (double *)(AB + nx * nx), &s->qp);
      d_ocp_qp_set_b(k, b, &s->qp);
      for (j = 0; j < nu; j++)
        for (i = 0; i < nu; i++) R[j * nu + i] = H[(nx + j) * nxu + nx + i];
      d_ocp_qp_set_R(k, R, &s->qp);
      d_ocp_qp_set_r(k, (double *)(s->GL + k * nxu + nx), &s->qp);
      if (k > 0) {
        for (j = 0; j < nx; j++)
          for (i = 0; i < nx; i++) Q[j * nx + i] = H[j * nxu + i];
        for (j = 0; j < nx; j++)
          for (i = 0; i < nu; i++) S[j * nu + i] = H[j * nxu + nx + i];
        d_ocp_qp_set_Q(k, Q, &s->qp);
        d_ocp_qp_set_S(k, S, &s->qp);
        d_ocp_qp_set_q(k, (double *)(s->GL + k * nxu), &s->qp);
      }
    } else {
      for (i = 0; i < nx * nx; i++) Q[i] = 0.0;
      for (i = 0; i < nx; i++) s->tmp2[i] = 0.0;
      d_ocp_qp_set_Q(k, Q, &s->qp);
      d_ocp_qp_set_q(k, s->tmp2, &s->qp);
    }
    /* bounds as steps */
    int nb = s->nbx[k], o = s->bxoff[k];
    if (nb) {
      for (i = 0; i < nb; i++) {
        double v = x[k * nx + s->idxbx[o + i]];
        s->tmpb[i] = s->mlbx[o + i] > 0 ? s->lbx[o + i] - v : -1e8;
        s->tmpb2[i] = s->mubx[o + i] > 0 ? s->ubx[o + i] - v : 1e8;
      }
      d_ocp_qp_set_lbx(k, s->tmpb, &s->qp); d_ocp_qp_set_ubx(k, s->tmpb2, &s->qp);
      d_ocp_qp_set_lbx_mask(k, s->mlbx + o, &s->qp);
      d_ocp_qp_set_ubx_mask(k, s->mubx + o, &s->qp);
    }
    nb = s->nbu[k]; o = s->buoff[k];
    if (nb) {
      for (i = 0; i < nb; i++) {
        double v = u[k * nu + s->idxbu[o + i]];
        s->tmpb[i] = s->mlbu[o + i] > 0 ? s->lbu[o + i] - v : -1e8;
        s->tmpb2[i] = s->mubu[o + i] > 0 ? s->ubu[o + i] - v : 1e8;
      }
      d_ocp_qp_set_lbu(k, s->tmpb, &s->qp); d_ocp_qp_set_ubu(k, s->tmpb2, &s->qp);
      d_ocp_qp_set_lbu_mask(k, s->mlbu + o, &s->qp);
      d_ocp_qp_set_ubu_mask(k, s->mubu + o, &s->qp);
    }
    int r = s->ng[k], go = s->goff[k];
    if (r) {
      const double *Jk = s->J + go * nxu;
      for (i = 0; i < r; i++) { s->tmpg[i] = -s->C[go + i]; s->tmpg2[i] = -1e8; }
      if (k > 0) d_ocp_qp_set_C(k, (double *)Jk, &s->qp);
      if (k < N) d_ocp_qp_set_D(k, (double *)(Jk + r * nx), &s->qp);
      d_ocp_qp_set_ug(k, s->tmpg, &s->qp);
      d_ocp_qp_set_lg(k, s->tmpg2, &s->qp);
      for (i = 0; i < r; i++) s->tmpg2[i] = 0.0;
      d_ocp_qp_set_lg_mask(k, s->tmpg2, &s->qp);
    }
  }
}

/* the QP by the structured active set (warm-started from the multipliers' support); on
   success the iterate takes the full step and the QP's multipliers; 0: solved */
static int hc_as_step(hc_sqp *s, double *x, double *u, double *pi, double *lam_g,
                      double *nu_x, double *nu_u, double tol, int max_iter) {
  hc_as *a = &s->as;
  int N = s->N, nx = s->nx, nu = s->nu, nxu = s->nxu, k, i, r, m = a->m;
  double big = 0.0;
  for (i = 0; i < s->ng_total; i++) big = HC_MAX(big, fabs(lam_g[i]));
  for (i = 0; i < (N + 1) * nx; i++) big = HC_MAX(big, fabs(nu_x[i]));
  for (i = 0; i < N * nu; i++) big = HC_MAX(big, fabs(nu_u[i]));
  double thr = 1e-8 * HC_MAX(1.0, big);
  a->nw = 0;
  for (r = 0; r < m; r++) {
    int k = a->row_stage[r], idx = a->row_index[r], kind = a->row_kind[r];
    double h, mult;
    if (kind == 0) {
      int row = idx - s->goff[k], ng = s->ng[k];
      const double *Jk = s->J + s->goff[k] * nxu;
      for (i = 0; i < nxu; i++) a->row_a[r * nxu + i] = Jk[i * ng + row];
      h = -s->C[idx]; mult = lam_g[idx];
    } else if (kind <= 2) {
      double v = x[k * nx + s->idxbx[idx]];
      h = kind == 1 ? s->ubx[idx] - v : v - s->lbx[idx];
      mult = (kind == 1 ? 1.0 : -1.0) * nu_x[k * nx + s->idxbx[idx]];
    } else {
      double v = u[k * nu + s->idxbu[idx]];
      h = kind == 3 ? s->ubu[idx] - v : v - s->lbu[idx];
      mult = (kind == 3 ? 1.0 : -1.0) * nu_u[k * nu + s->idxbu[idx]];
    }
    a->row_h[r] = h;
    if (mult > thr && a->nw < a->wmax) a->W[a->nw++] = r;
  }
  for (k = 0; k <= N; k++)
    for (i = 0; i < nxu; i++) a->gq[k * nxu + i] = k < N ? s->GL[k * nxu + i] : 0.0;
  for (k = 0; k < N; k++)
    for (i = 0; i < nx; i++) a->bq[k * nx + i] = s->F[k * nx + i] - x[(k + 1) * nx + i];
  int st = hc_as_solve(s, a, tol, max_iter);
  if (st) return st;
  for (i = 0; i < (N + 1) * nxu; i++) if (!isfinite(a->dz[i])) return 5;
  for (k = 0; k <= N; k++) {
    if (k > 0) for (i = 0; i < nx; i++) x[k * nx + i] += a->dz[k * nxu + i];
    if (k < N) for (i = 0; i < nu; i++) u[k * nu + i] += a->dz[k * nxu + nx + i];
  }
  memcpy(pi, a->pi, sizeof(double) * N * nx);
  for (i = 0; i < s->ng_total; i++) lam_g[i] = 0.0;
  for (i = 0; i < (N + 1) * nx; i++) nu_x[i] = 0.0;
  for (i = 0; i < N * nu; i++) nu_u[i] = 0.0;
  for (i = 0; i < a->nw; i++) {
    int rr = a->W[i], kk = a->row_stage[rr], idx = a->row_index[rr];
    double l = a->lam[i];
    switch (a->row_kind[rr]) {
      case 0: lam_g[idx] = l; break;
      case 1: nu_x[kk * nx + s->idxbx[idx]] += l; break;
      case 2: nu_x[kk * nx + s->idxbx[idx]] -= l; break;
      case 3: nu_u[kk * nu + s->idxbu[idx]] += l; break;
      default: nu_u[kk * nu + s->idxbu[idx]] -= l; break;
    }
  }
  return 0;
}

/* evaluate at (x, u) with the given multipliers: F (N*nx), C (ng), kkt[4] */
CASADI_SYMBOL_EXPORT int hc_sqp_kkt(void *p, const double *x, const double *u,
                                    const double *pi, const double *lam_g, const double *nu_x,
                                    const double *nu_u, double *F, double *C, double *kkt) {
  hc_sqp *s = (hc_sqp *)p;
  if (hc_eval(s, x, u)) return 3;
  hc_kkt(s, x, u, pi, lam_g, nu_x, nu_u, kkt);
  memcpy(F, s->F, sizeof(double) * s->N * s->nx);
  memcpy(C, s->C, sizeof(double) * (s->ng_total ? s->ng_total : 1));
  return 0;
}

/* opts: [tol, max_iter, qp_tol, qp_iter_max, mu0, active_set (0/1), as_tol, as_iter];
   stats: [status, iterations, qp iterations (HPIPM), prim, stat, comp, objective, last hpipm
   status, hpipm residuals (4), active-set QPs, HPIPM QPs, active-set iterations].
   Status 0: converged, 1: iteration limit, 2: QP failed, 3: evaluation failed or not finite,
   4: stopped by HC_SQP_STOP (a time budget). */
CASADI_SYMBOL_EXPORT int hc_sqp_solve(void *p, const double *x0, double *x, double *u,
                                      double *pi, double *lam_g, double *nu_x, double *nu_u,
                                      const double *opts, double *stats) {
  hc_sqp *s = (hc_sqp *)p;
  int k, i, it, N = s->N, nx = s->nx, nu = s->nu;
  double tol = opts[0], qp_tol = opts[2], mu0 = opts[4], kkt[4] = {0, 0, 0, 0};
  int max_iter = (int)opts[1], qp_iter_max = (int)opts[3], qp_iters = 0, hp = 0, status = 1;
  int use_as = opts[5] > 0, as_iter = (int)opts[7], n_as = 0, n_hp = 0, as_its = 0;
  double as_tol = opts[6];
  d_ocp_qp_ipm_arg_set_tol_stat(&qp_tol, &s->ipm_arg);
  d_ocp_qp_ipm_arg_set_tol_eq(&qp_tol, &s->ipm_arg);
  d_ocp_qp_ipm_arg_set_tol_ineq(&qp_tol, &s->ipm_arg);
  d_ocp_qp_ipm_arg_set_tol_comp(&qp_tol, &s->ipm_arg);
  d_ocp_qp_ipm_arg_set_iter_max(&qp_iter_max, &s->ipm_arg);
  d_ocp_qp_ipm_arg_set_mu0(&mu0, &s->ipm_arg);
  for (i = 0; i < nx; i++) x[i] = x0[i];
  for (it = 0; ; it++) {
    if (hc_eval(s, x, u)) { status = 3; break; }
    hc_kkt(s, x, u, pi, lam_g, nu_x, nu_u, kkt);
    if (!(isfinite(kkt[0]) && isfinite(kkt[1]) && isfinite(kkt[2]) && isfinite(kkt[3]))) {
      status = 3; break;
    }
    if (kkt[0] <= tol && kkt[1] <= tol && kkt[2] <= tol) { status = 0; break; }
    if (it >= max_iter) { status = 1; break; }
    if (HC_SQP_STOP(s)) { status = 4; break; }
    if (use_as && hc_as_step(s, x, u, pi, lam_g, nu_x, nu_u, as_tol, as_iter) == 0) {
      n_as++; as_its += s->as.iters;
      continue;
    }
    n_hp++;
    hc_set_qp(s, x, u);
    d_ocp_qp_ipm_solve(&s->qp, &s->sol, &s->ipm_arg, &s->ws);
    int qit = 0;
    d_ocp_qp_ipm_get_status(&s->ws, &hp);
    d_ocp_qp_ipm_get_iter(&s->ws, &qit);
    qp_iters += qit;
    d_ocp_qp_ipm_get_max_res_stat(&s->ws, stats + 8);
    d_ocp_qp_ipm_get_max_res_eq(&s->ws, stats + 9);
    d_ocp_qp_ipm_get_max_res_ineq(&s->ws, stats + 10);
    d_ocp_qp_ipm_get_max_res_comp(&s->ws, stats + 11);
    if (hp != 0 && hp != 1) { status = 2; break; }
    if (hp == 1) { status = 2; break; }
    /* full step and the QP's multipliers */
    for (k = 0; k <= N; k++) {
      if (k < N) {
        d_ocp_qp_sol_get_u(k, &s->sol, s->du);
        for (i = 0; i < nu; i++) u[k * nu + i] += s->du[i];
        d_ocp_qp_sol_get_pi(k, &s->sol, pi + k * nx);
      }
      if (k > 0) {
        d_ocp_qp_sol_get_x(k, &s->sol, s->dx);
        for (i = 0; i < nx; i++) x[k * nx + i] += s->dx[i];
      }
      int r = s->ng[k], go = s->goff[k];
      if (r) {
        d_ocp_qp_sol_get_lam_ug(k, &s->sol, lam_g + go);
      }
      int nb = s->nbx[k], o = s->bxoff[k];
      for (i = 0; i < nx; i++) nu_x[k * nx + i] = 0.0;
      if (nb) {
        d_ocp_qp_sol_get_lam_lbx(k, &s->sol, s->tmpb);
        d_ocp_qp_sol_get_lam_ubx(k, &s->sol, s->tmpb2);
        for (i = 0; i < nb; i++)
          nu_x[k * nx + s->idxbx[o + i]] = s->tmpb2[i] * s->mubx[o + i]
                                           - s->tmpb[i] * s->mlbx[o + i];
      }
      nb = s->nbu[k]; o = s->buoff[k];
      if (k < N) for (i = 0; i < nu; i++) nu_u[k * nu + i] = 0.0;
      if (nb) {
        d_ocp_qp_sol_get_lam_lbu(k, &s->sol, s->tmpb);
        d_ocp_qp_sol_get_lam_ubu(k, &s->sol, s->tmpb2);
        for (i = 0; i < nb; i++)
          nu_u[k * nu + s->idxbu[o + i]] = s->tmpb2[i] * s->mubu[o + i]
                                           - s->tmpb[i] * s->mlbu[o + i];
      }
    }
  }
  stats[0] = status; stats[1] = it; stats[2] = qp_iters; stats[3] = kkt[0]; stats[4] = kkt[1];
  stats[5] = kkt[2]; stats[6] = kkt[3]; stats[7] = hp;
  stats[12] = n_as; stats[13] = n_hp; stats[14] = as_its;
  return status;
}
"""
