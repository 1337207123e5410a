#!/usr/bin/env python3
"""Independent cross-check of the a-priori example of multiple-constraint-horizons.tex
(x+ = 1.5x+u, l = x^2+16u^2, X1=[-5,5], X2=[-15,15], U=[-5,5]).
Explicit (multi-parametric) solutions of all QPs are traced exactly: for every active
set the KKT solution is affine in the parameter and its validity interval is computed in
closed form.  Composite quantities get their breakpoints as pre-images of the inner
problems' breakpoints; ratios of piecewise quadratics are extremised exactly
(interval endpoints + stationary points).
Run: python tools/crosscheck_scalar.py  (independent of hcmpc: numpy + daqp only)"""

import numpy as np
import daqp
from functools import lru_cache

A = 1.5
R = 16.0
UMAX = 5.0
X1 = 5.0
X2 = 15.0


def stage(x, u):
    return x * x + R * u * u


class PQP:
    def __init__(self, bounds, dom=None):
        self.b = np.asarray(bounds, float)  # bounds for x_1..x_N
        N = self.N = len(bounds)
        # x_n = Phi[n] x + Gam[n] u, n = 0..N
        self.Phi = np.array([A ** n for n in range(N + 1)])
        Gam = np.zeros((N + 1, N))
        for n in range(1, N + 1):
            for j in range(n):
                Gam[n, j] = A ** (n - 1 - j)
        self.Gam = Gam
        Gc, Pc = Gam[:N], self.Phi[:N]
        self.H = 2 * (Gc.T @ Gc + R * np.eye(N))
        self.f1 = 2 * Gc.T @ Pc  # f = f1 * x
        # G u <= w + S x
        rows, w, S = [], [], []
        for n in range(1, N + 1):
            rows.append(Gam[n]); w.append(self.b[n - 1]); S.append(-self.Phi[n])
            rows.append(-Gam[n]); w.append(self.b[n - 1]); S.append(self.Phi[n])
        for j in range(N):
            e = np.zeros(N); e[j] = 1
            rows.append(e); w.append(UMAX); S.append(0.0)
            rows.append(-e); w.append(UMAX); S.append(0.0)
        self.G = np.array(rows); self.w = np.array(w); self.S = np.array(S)
        # feasible domain (symmetric): backwards recursion
        r = np.inf
        for n in range(N, 0, -1):
            r = (min(r, self.b[n - 1]) + UMAX) / A
        self.rfeas = r
        self.dom = min(r, dom) if dom is not None else r
        self.regions = self._trace(-self.dom, self.dom)
        self.breaks = np.array([reg[0] for reg in self.regions[1:]])

    # --- numerical solve at a point (only used to identify the active set)
    def _active_set(self, x):
        f = self.f1 * x
        h = self.w + self.S * x
        u, fval, flag, info = daqp.solve(self.H, f, self.G, h, np.full_like(h, -1e30),
                                         primal_tol=1e-12, dual_tol=1e-12)
        assert flag == 1, (flag, x)
        lam = np.asarray(info['lam'])
        act = tuple(np.nonzero(lam > 1e-9)[0])
        return act

    def _region(self, act):
        N = self.N
        act = list(act)
        GA = self.G[act]
        m = len(act)
        K = np.zeros((N + m, N + m))
        K[:N, :N] = self.H; K[:N, N:] = GA.T; K[N:, :N] = GA
        rhs0 = np.concatenate([np.zeros(N), self.w[act]])
        rhs1 = np.concatenate([-self.f1, self.S[act]])
        s0 = np.linalg.solve(K, rhs0); s1 = np.linalg.solve(K, rhs1)
        U0, U1 = s0[:N], s1[:N]; L0, L1 = s0[N:], s1[N:]
        lo, hi = -np.inf, np.inf
        # inactive primal: G_i (U1 x + U0) <= w_i + S_i x
        ina = [i for i in range(len(self.w)) if i not in act]
        for i in ina:
            a = self.G[i] @ U1 - self.S[i]; c = self.w[i] - self.G[i] @ U0  # a x <= c
            lo, hi = self._cut(a, c, lo, hi)
        for k in range(m):  # L1 x + L0 >= 0  -> -L1 x <= L0
            lo, hi = self._cut(-L1[k], L0[k], lo, hi)
        return lo, hi, U1, U0

    @staticmethod
    def _cut(a, c, lo, hi):
        if abs(a) < 1e-13:
            if c < -1e-9:
                return np.inf, -np.inf
            return lo, hi
        if a > 0:
            return lo, min(hi, c / a)
        return max(lo, c / a), hi

    def _trace(self, xmin, xmax):
        regs = []
        x = xmin + 1e-9
        while True:
            act = self._active_set(x)
            lo, hi, U1, U0 = self._region(act)
            assert lo <= x + 1e-9 and hi >= x - 1e-9, (act, lo, hi, x)
            lo = max(lo, xmin); hi = min(hi, xmax)
            if regs:
                plo = regs[-1][1]
                if lo > plo + 1e-10:  # gap: a tiny region was skipped
                    x = 0.5 * (plo + lo); continue
                lo = plo
            regs.append((lo, hi, U1, U0, act))
            if hi >= xmax - 1e-12:
                break
            x = hi + max(1e-9, 1e-7 * (xmax - hi)) if False else hi + 1e-8
            # make sure we are past hi but do not skip tiny regions
            act2 = self._active_set(x)
            if act2 == act:
                x = hi + 1e-6
        return regs

    def find(self, x):
        for reg in self.regions:
            if reg[0] - 1e-12 <= x <= reg[1] + 1e-12:
                return reg
        raise ValueError(x)

    def u(self, x):
        reg = self.find(x)
        return reg[2] * x + reg[3]

    def traj(self, x):
        u = self.u(x)
        xs = self.Phi * x + self.Gam @ u
        return xs, u  # xs[0..N], u[0..N-1]

    def costs(self, x):
        xs, u = self.traj(x)
        return np.array([stage(xs[n], u[n]) for n in range(self.N)])

    def V(self, x):
        return float(self.costs(x).sum())


def HC(N, Nt, dom=X1):
    return PQP([X1] * (N - Nt + 1) + [X2] * (Nt - 1), dom=dom)


def UC(M, dom=None):
    return PQP([X2] * M, dom=dom)




def affine_fit(f, a, b):
    t1, t2 = a + 0.3 * (b - a), a + 0.7 * (b - a)
    y1, y2 = f(t1), f(t2)
    s = (y2 - y1) / (t2 - t1)
    return s, y1 - s * t1


def preimage(f, breaks, targets, lo, hi):
    """points x in (lo,hi) with f(x) in targets, f affine between consecutive breaks"""
    pts = [lo] + sorted(b for b in breaks if lo < b < hi) + [hi]
    out = []
    for a, b in zip(pts[:-1], pts[1:]):
        if b - a < 1e-14:
            continue
        s, c = affine_fit(f, a, b)
        if abs(s) < 1e-13:
            continue
        for t in targets:
            x = (t - c) / s
            if a + 1e-12 < x < b - 1e-12:
                out.append(x)
    return out


def merge(*lists, tol=1e-11):
    allp = sorted(p for L in lists for p in L)
    out = []
    for p in allp:
        if not out or p - out[-1] > tol:
            out.append(p)
    return out


def quadfit(f, a, b):
    ts = np.array([a + 0.2 * (b - a), a + 0.5 * (b - a), a + 0.8 * (b - a)])
    ys = np.array([f(t) for t in ts])
    return np.polyfit(ts, ys, 2)  # exact for quadratics


def ratio_extrema(num, den, breaks, lo, hi):
    """exact inf and sup of num/den over [lo,hi]\\{0}; num, den quadratic between breaks.
    returns (inf, x_inf, sup, x_sup)"""
    pts = merge([lo, hi, 0.0] if lo < 0 < hi else [lo, hi], [b for b in breaks if lo < b < hi])
    best_min, best_max = (np.inf, None), (-np.inf, None)
    for a, b in zip(pts[:-1], pts[1:]):
        if b - a < 1e-13:
            continue
        P = quadfit(num, a, b); Q = quadfit(den, a, b)
        # d/dx P/Q = 0 : P'Q - PQ' = 0 (degree <= 2)
        dP, dQ = np.polyder(P), np.polyder(Q)
        W = np.polysub(np.polymul(dP, Q), np.polymul(P, dQ))
        W = np.trim_zeros(np.where(np.abs(W) < 1e-12 * max(1, np.abs(W).max()), 0, W), 'f')
        cands = [a, b]
        if len(W) > 1:
            for r in np.roots(W):
                if abs(r.imag) < 1e-12 and a < r.real < b:
                    cands.append(r.real)
        for t in cands:
            if abs(t) < 1e-12:  # limit at the origin: homogeneous quadratics there
                v = P[0] / Q[0]
            else:
                v = np.polyval(P, t) / np.polyval(Q, t)
            if v < best_min[0]:
                best_min = (v, t)
            if v > best_max[0]:
                best_max = (v, t)
    return best_min[0], best_min[1], best_max[0], best_max[1]


LO, HI = -X1, X1


@lru_cache(None)
def uc(M):
    return UC(M)


@lru_cache(None)
def hc(N, Nt):
    return HC(N, Nt)


class Pair:
    def __init__(self, N, Nt):
        self.N, self.Nt = N, Nt
        self.P = hc(N, Nt)
        self.Ph = hc(Nt, Nt)
        P = self.P
        self.B0 = list(P.breaks)
        self.xk1 = lambda x: P.traj(x)[0][1]
        self.xs = lambda x: P.traj(x)[0][N - Nt + 1]
        self.xp = lambda x: P.traj(self.xk1(x))[0][N - Nt]
        self.lam = lambda x, n: P.costs(x)[n]
        self.lamp = lambda x, n: P.costs(self.xk1(x))[n]
        self.Bk1 = merge(self.B0, preimage(self.xk1, self.B0, P.breaks, LO, HI))
        self.Bp = self.Bk1  # x_p affine on pieces of x_{k+1}
        self.Bs = self.B0

    def br(self, base, f, prob_breaks):
        return merge(base, preimage(f, base, prob_breaks, LO, HI))

    def ext(self, num, den, breaks):
        return ratio_extrema(num, den, breaks, LO, HI)

    # ---- implicit certificates
    def alpha_implicit(self):
        Nt = self.Nt
        B = self.br(self.Bs, self.xs, list(self.Ph.breaks) + list(uc(Nt - 1).breaks))
        r = self.ext(lambda x: self.Ph.V(self.xs(x)) - uc(Nt - 1).V(self.xs(x)),
                     lambda x: self.lam(x, 0), B)
        return 1 - r[2], r[3], B

    def omega_implicit(self):
        Nt = self.Nt
        B = self.br(self.Bp, self.xp, list(self.Ph.breaks) + list(uc(Nt - 1).breaks))
        r = self.ext(lambda x: self.Ph.V(self.xp(x)) - uc(Nt - 1).V(self.xp(x)),
                     lambda x: self.lam(x, 0), B)
        return r[0], r[1], B

    def direct(self):
        B = self.Bk1
        r = self.ext(lambda x: self.P.V(x) - self.P.V(self.xk1(x)), lambda x: self.lam(x, 0), B)
        return r  # inf (=alpha_direct), x, sup (=1-omega_direct), x

    # ---- horizon-explicit constants
    def delta(self):
        Nt = self.Nt
        B = self.br(self.Bs, self.xs, list(self.Ph.breaks) + list(uc(Nt).breaks))
        r = self.ext(lambda x: self.Ph.V(self.xs(x)) - uc(Nt).V(self.xs(x)),
                     lambda x: uc(Nt).V(self.xs(x)), B)
        return r[2], r[3]

    def kappa(self):
        r = self.ext(lambda x: self.lamp(x, 0), lambda x: self.lam(x, 0), self.Bk1)
        return r[0], r[1]

    def C1_ratios(self):  # sup_x lambda_n/lambda_0, n=0..N-Nt
        out = []
        for n in range(self.N - self.Nt + 1):
            r = self.ext(lambda x, n=n: self.lam(x, n), lambda x: self.lam(x, 0), self.B0)
            out.append((r[2], r[3]))
        return out

    def C2_ratios(self, reading='a'):  # sup_x V_{Nt-n}(x_d(n|x_s))/lambda_{N-Nt}
        Nt, N = self.Nt, self.N
        base = uc(Nt - 1) if reading == 'a' else uc(Nt)
        Bsa = self.br(self.Bs, self.xs, base.breaks)
        out = []
        for n in range(Nt):
            xd = lambda x, n=n: base.traj(self.xs(x))[0][n]
            B = self.br(Bsa, xd, uc(Nt - n).breaks)
            r = self.ext(lambda x, n=n: uc(Nt - n).V(xd(x)), lambda x: self.lam(x, N - Nt), B)
            out.append((r[2], r[3]))
        return out

    def C3_ratios(self):  # inf_x lambda_n^+/lambda_0^+
        out = []
        for n in range(self.N - self.Nt + 1):
            r = self.ext(lambda x, n=n: self.lamp(x, n), lambda x: self.lamp(x, 0), self.Bk1)
            out.append((r[0], r[1]))
        return out

    def C4_ratios(self):  # inf_x l(x_d(n|x_p),u_d(n|x_p))/lambda^+_{N-Nt}
        Nt, N = self.Nt, self.N
        U = uc(Nt)
        B = self.br(self.Bp, self.xp, U.breaks)
        out = []
        for n in range(Nt):
            def num(x, n=n):
                xs_, us_ = U.traj(self.xp(x))
                return stage(xs_[n], us_[n])
            r = self.ext(num, lambda x: self.lamp(x, N - Nt), B)
            out.append((r[0], r[1]))
        return out


def S2(n, Nt, s2):
    return sum(s2 ** (j + 1) for j in range(n, Nt))


def C1_of(rat, s1):
    return max(m / s1 ** n for n, (m, _) in enumerate(rat))


def C2_of(rat, s2, Nt):
    return max(m / S2(n, Nt, s2) for n, (m, _) in enumerate(rat))


def C3_of(rat, s3):
    return min(m / s3 ** n for n, (m, _) in enumerate(rat))


def C4_of(rat, s4):
    return min(m / s4 ** (n + 1) for n, (m, _) in enumerate(rat))


def alpha_thm1(C1, C2, s1, s2, delta, N, Nt):
    return 1 - C1 * C2 * s1 ** (N - Nt) * s2 * (delta * (1 - s2 ** Nt) / (1 - s2) + s2 ** (Nt - 1))


def omega_thm2(C3, C4, kappa, s3, s4, N, Nt):
    return C3 * C4 * kappa * s3 ** (N - Nt) * s4 ** Nt

# ======================================================================
#                               REPORTING
# ======================================================================
def g(v):
    return '%.6g' % v


def where(num, den, breaks, val, lo=LO, hi=HI, tol=1e-9):
    """describe where num/den attains val: constant pieces as intervals, else points"""
    pts = merge([lo, hi, 0.0], [b for b in breaks if lo < b < hi])
    out = []
    for a, b in zip(pts[:-1], pts[1:]):
        ts = [a + f * (b - a) for f in (0.1, 0.5, 0.9)]
        rs = [num(t) / den(t) for t in ts]
        if max(abs(r - val) for r in rs) < tol * max(1, abs(val)):
            out.append('[%s,%s]' % (g(a), g(b)))
        else:
            for t in (a, b):
                if abs(t) > 1e-12 and abs(num(t) / den(t) - val) < tol * max(1, abs(val)):
                    out.append(g(t))
    # merge adjacent textual intervals is not needed; dedupe
    res = []
    for o in out:
        if o not in res:
            res.append(o)
    return ' '.join(res)


def selfcheck():
    """independent check of the explicit laws against direct DAQP solves on a grid"""
    import daqp
    err = 0.0
    for P in [hc(5, 3), hc(3, 3), uc(2), uc(3), uc(4), hc(6, 3), hc(9, 4), hc(11, 4)]:
        for x in np.linspace(-P.dom, P.dom, 401)[1:-1]:
            u, fv, fl, info = daqp.solve(P.H, P.f1 * x, P.G, P.w + P.S * x,
                                         np.full(len(P.w), -1e30), primal_tol=1e-12, dual_tol=1e-12)
            err = max(err, np.abs(np.asarray(u) - P.u(x)).max())
    return err


def section1():
    print('=== 1. implicit certificates and direct RDP ===')
    res = {}
    for (N, Nt) in [(5, 3), (11, 4)]:
        p = Pair(N, Nt)
        a, xa, Ba = p.alpha_implicit()
        o, xo, Bo = p.omega_implicit()
        d = p.direct()
        numa = lambda x: p.Ph.V(p.xs(x)) - uc(Nt - 1).V(p.xs(x))
        numo = lambda x: p.Ph.V(p.xp(x)) - uc(Nt - 1).V(p.xp(x))
        numd = lambda x: p.P.V(x) - p.P.V(p.xk1(x))
        den = lambda x: p.lam(x, 0)
        print('(%d,%d)' % (N, Nt))
        print('  HC(%d,%d) critical-region breakpoints in X1:' % (N, Nt), [g(b) for b in p.B0])
        print('  HC(%d,%d) breakpoints:' % (Nt, Nt), [g(b) for b in p.Ph.breaks],
              ' UC(%d) breakpoints:' % (Nt - 1), [g(b) for b in uc(Nt - 1).breaks])
        print('  breakpoints of alpha-ratio (x_k):', [g(b) for b in Ba],
              ' of omega-ratio:', [g(b) for b in Bo])
        print('  alpha_implicit =', g(a), ' sup of ratio attained at x_k in', where(numa, den, Ba, 1 - a))
        print('  omega_implicit =', g(o), ' attained at x_k in', where(numo, den, Bo, o))
        print('  direct (V(x)-V(x+))/lambda0: inf =', g(d[0]), 'at', where(numd, den, p.Bk1, d[0]),
              '; sup =', g(d[2]), 'at', where(numd, den, p.Bk1, d[2]))
        print('  => alpha_direct =', g(d[0]), ' omega_direct = 1-sup =', g(1 - d[2]))
        print('  lower bound factor 1/(1-omega_implicit) =', g(1 / (1 - o)),
              '(+%s %%)' % g(100 * (1 / (1 - o) - 1)),
              ' with omega_direct:', g(1 / (1 - (1 - d[2]))))
        if (N, Nt) == (5, 3):
            # where does x_s hit the HC(3,3) kink?
            for b in Ba:
                print('    x_k=%s : x_s=%s x_{k+1}=%s' % (g(b), g(p.xs(b)), g(p.xk1(b))))
        res[(N, Nt)] = (a, o, d)
    return res


def section2():
    print('=== 2. (6,3) horizon-explicit constants ===')
    N, Nt = 6, 3
    s1, s2, s3, s4 = 0.42, 0.99, 0.65, 0.99
    p = Pair(N, Nt)
    m = N - Nt
    dl, xd = p.delta(); ka, xka = p.kappa()
    r1 = p.C1_ratios(); r2a = p.C2_ratios('a'); r2b = p.C2_ratios('b'); r3 = p.C3_ratios(); r4 = p.C4_ratios()
    C1 = C1_of(r1, s1); C2a = C2_of(r2a, s2, Nt); C2b = C2_of(r2b, s2, Nt)
    C3 = C3_of(r3, s3); C4 = C4_of(r4, s4)
    print('  HC(6,3) breakpoints in X1:', [g(b) for b in p.B0], '(none: unconstrained optimum on X1)')
    print('  delta =', g(dl), 'at x_k =', g(xd), '(and -x_k)    kappa =', g(ka), 'at x_k =', g(xka), '(and -x_k)')
    print('  sup_x lambda_n/lambda_0, n=0..%d:' % m, [g(r[0]) for r in r1])
    print('  C2(a) sup_x V_{Nt-n}(x_d(n|x_s))/lambda_{N-Nt}, traj of V_{Nt-1}:', [g(r[0]) for r in r2a])
    print('  C2(b) same with traj of V_Nt:', [g(r[0]) for r in r2b])
    print('  inf_x lambda+_n/lambda+_0:', [g(r[0]) for r in r3])
    print('  inf_x l_d(n|x_p)/lambda+_{N-Nt}:', [g(r[0]) for r in r4])
    print('  C1 =', g(C1), ' C2(a) =', g(C2a), ' C2(b) =', g(C2b), ' C3 =', g(C3), ' C4 =', g(C4))
    aa = alpha_thm1(C1, C2a, s1, s2, dl, N, Nt); ab = alpha_thm1(C1, C2b, s1, s2, dl, N, Nt)
    om = omega_thm2(C3, C4, ka, s3, s4, N, Nt)
    print('  alpha_thm1 reading (a) =', g(aa), '  reading (b) =', g(ab))
    print('  alpha_thm1 from paper-rounded constants (1.2,3.7,delta .014) =', g(alpha_thm1(1.2, 3.7, s1, s2, .014, N, Nt)))
    print('  omega_thm2 =', g(om), '  (from rounded 0.32,0.92,0.55:', g(omega_thm2(.32, .92, .55, s3, s4, N, Nt)), ')',
          ' 1/(1-omega)-1 = %s %%' % g(100 * (1 / (1 - om) - 1)))
    sstar = min((r1[m][0] / r1[n][0]) ** (1 / (m - n)) for n in range(m))
    s3star = max((r3[m][0] / r3[n][0]) ** (1 / (m - n)) for n in range(m))
    print('  alpha depends on s1 only via C1*s1^m = max_n M_n s1^(m-n); minimal (=M_m=%s) for s1 <= s1* = %s'
          % (g(r1[m][0]), g(sstar)))
    print('  omega depends on s3 only via C3*s3^m; maximal (=R_m=%s) for s3 >= s3* = %s' % (g(r3[m][0]), g(s3star)))
    return dict(delta=dl, kappa=ka, C1=C1, C2a=C2a, C2b=C2b, C3=C3, C4=C4, alpha_a=aa, alpha_b=ab, omega=om)


def section3():
    print('=== 3. Proposition 4 and the (N,4) sweep ===')
    U = uc(4)
    num = lambda x: stage(x, -x / 2) + stage(x, U.traj(x)[0][2] - 1.5 * x)
    den = lambda x: x * x  # min_v l(x_s, v) = x_s^2 (v = 0)
    cmin, _, c, _ = ratio_extrema(num, den, list(U.breaks), LO, HI)
    umax = max(abs(U.traj(x)[0][2] - 1.5 * x) for x in np.linspace(-5, 5, 2001))
    print('  UC(4) breakpoints:', [g(b) for b in U.breaks], '-> unconstrained on X1, ratio constant')
    print('  c = %s (inf over X1 = %s), delta = c-1 = %s ; max|u1| = %s (in U)' % (g(c), g(cmin), g(c - 1), g(umax)))
    dq = max(c - 1, 1 + 2 * 16 * 25 / 25.0)
    print('  quadratic specialisation delta =', g(dq))
    dl = 5.53
    rows = []
    sst = {}
    for N in range(6, 12):
        p = Pair(N, 4); m = N - 4
        r1 = p.C1_ratios(); r2 = p.C2_ratios('a'); r2b = p.C2_ratios('b'); r3 = p.C3_ratios(); r4 = p.C4_ratios()
        ka = p.kappa()[0]
        sstar = min((r1[m][0] / r1[n][0]) ** (1 / (m - n)) for n in range(m))
        s3star = max((r3[m][0] / r3[n][0]) ** (1 / (m - n)) for n in range(m))
        sst[N] = sstar
        rows.append((N, p, r1, r2, r2b, r3, r4, ka, sstar, s3star))
    s1u = min(sst.values())
    print('  s1*(N) = largest s1 minimising C1*s1^(N-4):', {N: g(v) for N, v in sst.items()},
          ' uniform choice min_N s1*(N) =', g(s1u))
    print('  N | dir.delta | kappa | C1(s1*) C1(%s) C1(.41) C1(.408) | C2(a) C2(b) | alpha: s1<=s1*  s1=.41  delta33 | alpha(b) | C3(.60/.64) C4 | omega_thm2 | alpha_impl omega_impl' % g(s1u))
    out = {}
    for (N, p, r1, r2, r2b, r3, r4, ka, sstar, s3star) in rows:
        m = N - 4
        C2 = C2_of(r2, .99, 4); C2b = C2_of(r2b, .99, 4)
        C1s = C1_of(r1, sstar); C1u = C1_of(r1, s1u); C141 = C1_of(r1, .41); C1408 = C1_of(r1, .408)
        a_opt = alpha_thm1(C1s, C2, sstar, .99, dl, N, 4)
        a41 = alpha_thm1(C141, C2, .41, .99, dl, N, 4)
        a33 = alpha_thm1(C1s, C2, sstar, .99, 33, N, 4)
        ab = alpha_thm1(C1s, C2b, sstar, .99, dl, N, 4)
        s3 = .64 if N == 11 else .60
        C3 = C3_of(r3, s3); C4 = C4_of(r4, .99)
        om = omega_thm2(C3, C4, ka, s3, .99, N, 4)
        ai = p.alpha_implicit()[0]; oi = p.omega_implicit()[0]
        print('  %2d | %s | %s | %s %s %s %s | %s %s | %s %s %s | %s | %s %s | %s | %s %s' % (
            N, g(p.delta()[0]), g(ka), g(C1s), g(C1u), g(C141), g(C1408), g(C2), g(C2b),
            g(a_opt), g(a41), g(a33), g(ab), g(C3), g(C4), g(om), g(ai), g(oi)))
        out[N] = dict(C1u=C1u, C2=C2, C3=C3, C4=C4, kappa=ka, a=a_opt, a41=a41, a33=a33, om=om, s3star=s3star)
    first = [N for N in range(6, 12) if out[N]['a'] > 0][0]
    print('  first N with alpha_thm1>0 (delta=5.53, s2=.99, reading (a)):', first)
    # sigma1 reproducing C1=1.01 at (9,4)
    r1 = rows[3][2]
    print('  (9,4): s1 giving C1 = 1.005..1.015 (rounds to 1.01): [%s, %s]; C1=1.01 exactly at s1=%s'
          % (g(sst[9] / 1.015 ** 0.2), g(sst[9] / 1.005 ** 0.2), g(sst[9] / 1.01 ** 0.2)))
    print('  s3*(N) (omega flat for s3>=s3*):', {N: g(out[N]['s3star']) for N in out})
    for N, p, r1, r2, *_ in rows:
        if N in (8, 9, 11):
            m = N - 4
            vals = [g(alpha_thm1(r1[m][0], C2_of(r2, s2, 4), 1.0, s2, dl_, N, 4))
                    for dl_ in (5.53, c - 1) for s2 in (.99, 1 - 1e-7)]
            print('  (%d,4) best alpha over s1 (=1-M_m*C2*...), [delta=5.53: s2=.99, s2->1 | delta=c-1 exact: s2=.99, s2->1]:' % N, vals)
    return out


if __name__ == '__main__':
    print('self-check: max |u_explicit - u_daqp| on grids =', '%.2e' % selfcheck())
    section1(); section2(); section3()
