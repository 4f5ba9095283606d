"""C source of the batch driver, part 2 of 4: the Dormand-Prince 5(4) integrator.

Lane-wise DOPRI5 with the PI step-size controller and the fourth-order dense output of
Hairer's code.

References
----------
.. [1] E. Hairer, S. P. Norsett, G. Wanner, *Solving Ordinary Differential Equations I*,
   2nd ed., Springer 1993, sec. II.4-II.6 (DOPRI5, dense output, PI control).
"""

from __future__ import annotations

__all__ = ["DOPRI5"]

#: The C text of this part.
DOPRI5 = r"""/* ------------------------------------------------------------------------------- */
/* Dormand-Prince 5(4)                                                              */
/* ------------------------------------------------------------------------------- */

#define A21 (1.0/5.0)
#define A31 (3.0/40.0)
#define A32 (9.0/40.0)
#define A41 (44.0/45.0)
#define A42 (-56.0/15.0)
#define A43 (32.0/9.0)
#define A51 (19372.0/6561.0)
#define A52 (-25360.0/2187.0)
#define A53 (64448.0/6561.0)
#define A54 (-212.0/729.0)
#define A61 (9017.0/3168.0)
#define A62 (-355.0/33.0)
#define A63 (46732.0/5247.0)
#define A64 (49.0/176.0)
#define A65 (-5103.0/18656.0)
#define A71 (35.0/384.0)
#define A73 (500.0/1113.0)
#define A74 (125.0/192.0)
#define A75 (-2187.0/6784.0)
#define A76 (11.0/84.0)
#define C2 (1.0/5.0)
#define C3 (3.0/10.0)
#define C4 (4.0/5.0)
#define C5 (8.0/9.0)
#define E1 (71.0/57600.0)
#define E3 (-71.0/16695.0)
#define E4 (71.0/1920.0)
#define E5 (-17253.0/339200.0)
#define E6 (22.0/525.0)
#define E7 (-1.0/40.0)
#define D1 (-12715105075.0/11282082432.0)
#define D3 (87487479700.0/32700410799.0)
#define D4 (-10690763975.0/1880347072.0)
#define D5 (701980252875.0/199316789632.0)
#define D6 (-1453857185.0/822651844.0)
#define D7 (69997945.0/29380423.0)

typedef struct {
  double *x, *p, *k1, *k2, *k3, *k4, *k5, *k6, *k7, *xs, *tt;
} dp_work;

/* Dense output of the accepted steps, lanes vectorised: one round per sample, as long
   as some lane has a sample inside its step (told, t].  k2 serves as scratch. */
static void dp_dense_pack(const bgk_job *jb, pack_t *pk, dp_work *w, const int *acc) {
  const int nx = NX;
  double *restrict xd = w->k2;
  const double *restrict x = w->x, *restrict xs = w->xs, *restrict k1 = w->k1,
               *restrict k3 = w->k3, *restrict k4 = w->k4, *restrict k5 = w->k5,
               *restrict k6 = w->k6, *restrict k7 = w->k7;
  for (;;) {
    double th[W], hh[W];
    int has[W], any = 0;
    LANES {
      has[l] = acc[l] && pk->kout[l] < jb->nt && jb->te[pk->kout[l]] <= pk->t[l];
      any |= has[l];
      hh[l] = pk->hst[l];
      th[l] = has[l] ? (jb->te[pk->kout[l]] - pk->told[l]) / hh[l] : 0.0;
    }
    if (!any) return;
    for (int i = 0; i < nx; i++) LANES {
      int q = i * W + l;
      double sv = th[l], s1 = 1.0 - sv, hq = hh[l];
      double ydiff = xs[q] - x[q], bspl = hq * k1[q] - ydiff;
      double r4 = ydiff - hq * k7[q] - bspl;
      double r5 = hq * (D1 * k1[q] + D3 * k3[q] + D4 * k4[q] + D5 * k5[q] + D6 * k6[q]
                        + D7 * k7[q]);
      xd[q] = x[q] + sv * (ydiff + s1 * (bspl + sv * (r4 + s1 * r5)));
    }
    LANES {
      if (!has[l]) continue;
      double xl[NXA];
      double tk = jb->te[pk->kout[l]];
      const double *src = tk == pk->t[l] ? xs : xd;
      for (int i = 0; i < nx; i++) xl[i] = src[i * W + l];
      lane_emit(jb, pk, w->p, l, pk->kout[l], tk, xl);
      pk->kout[l]++;
    }
  }
}

static void pack_dopri(const bgk_job *jb, pack_t *pk, dp_work *w, int s0, int nl) {
  const double beta = 0.04, expo1 = 0.2 - 0.04 * 0.75, safe = 0.9;
  const double facc1 = 5.0, facc2 = 0.1;
  const int nx = NX;
  double *restrict x = w->x, *restrict xs = w->xs, *restrict tt = w->tt, *restrict p = w->p;
  double *restrict k1 = w->k1, *restrict k2 = w->k2, *restrict k3 = w->k3,
         *restrict k4 = w->k4, *restrict k5 = w->k5, *restrict k6 = w->k6,
         *restrict k7 = w->k7;
  double *restrict h = pk->h, *restrict t = pk->t;
  pack_init(jb, pk, s0, nl, x, p);
  LANES tt[l] = t[l];
  bgk_rhs(tt, x, p, k1);
  LANES if (lane_active(pk, l)) pk->nfev[l] += 1;
  pack_hinit(jb, pk, x, p, k1, xs, k2, tt, 5);
  double fac11[W], ebeta[W], err[W];
  int acc[W];
  for (;;) {
    int any = 0;
    LANES {
      if (!lane_active(pk, l)) continue;
      for (int i = 0; i < nx; i++)
        if (!isfinite(k1[i * W + l])) { pk->st[l] = ST_NONFINITE; break; }
      if (!lane_active(pk, l)) continue;
      if (pk->nacc[l] + pk->nrej[l] >= jb->maxsteps) { pk->st[l] = ST_MAXSTEPS; continue; }
      any = 1;
      double hl = h[l];
      if (hl > jb->hmax) hl = jb->hmax;
      pk->last[l] = 0;
      if (t[l] + 1.01 * hl >= pk->tstop[l]) { hl = pk->tstop[l] - t[l]; pk->last[l] = 1; }
      h[l] = hl;
    }
    if (!any) break;
    for (int i = 0; i < nx; i++) LANES { int q = i * W + l; xs[q] = x[q] + h[l] * (A21 * k1[q]); }
    LANES tt[l] = t[l] + C2 * h[l];
    bgk_rhs(tt, xs, p, k2);
    for (int i = 0; i < nx; i++) LANES { int q = i * W + l;
      xs[q] = x[q] + h[l] * (A31 * k1[q] + A32 * k2[q]); }
    LANES tt[l] = t[l] + C3 * h[l];
    bgk_rhs(tt, xs, p, k3);
    for (int i = 0; i < nx; i++) LANES { int q = i * W + l;
      xs[q] = x[q] + h[l] * (A41 * k1[q] + A42 * k2[q] + A43 * k3[q]); }
    LANES tt[l] = t[l] + C4 * h[l];
    bgk_rhs(tt, xs, p, k4);
    for (int i = 0; i < nx; i++) LANES { int q = i * W + l;
      xs[q] = x[q] + h[l] * (A51 * k1[q] + A52 * k2[q] + A53 * k3[q] + A54 * k4[q]); }
    LANES tt[l] = t[l] + C5 * h[l];
    bgk_rhs(tt, xs, p, k5);
    for (int i = 0; i < nx; i++) LANES { int q = i * W + l;
      xs[q] = x[q] + h[l] * (A61 * k1[q] + A62 * k2[q] + A63 * k3[q] + A64 * k4[q]
                             + A65 * k5[q]); }
    LANES tt[l] = pk->last[l] ? pk->tlast[l] : t[l] + h[l];
    bgk_rhs(tt, xs, p, k6);
    for (int i = 0; i < nx; i++) LANES { int q = i * W + l;
      xs[q] = x[q] + h[l] * (A71 * k1[q] + A73 * k3[q] + A74 * k4[q] + A75 * k5[q]
                             + A76 * k6[q]); }
    bgk_rhs(tt, xs, p, k7);
    LANES err[l] = 0.0;
    for (int i = 0; i < nx; i++) LANES {
      int q = i * W + l;
      double e = h[l] * (E1 * k1[q] + E3 * k3[q] + E4 * k4[q] + E5 * k5[q] + E6 * k6[q]
                         + E7 * k7[q]);
      double a0 = fabs(x[q]), a1 = fabs(xs[q]);
      double sk = jb->atol + jb->rtol * (a0 > a1 ? a0 : a1);
      double r = e / sk;
      err[l] += r * r;
    }
    LANES {
      err[l] = sqrt(err[l] * (1.0 / nx));
      double e = err[l] > 1e-300 ? err[l] : 1e-300;
      fac11[l] = pow(e, expo1);
      ebeta[l] = pow(pk->errold[l], beta);
    }
    LANES {
      acc[l] = 0;
      if (!lane_active(pk, l)) continue;
      pk->nfev[l] += 6;
      double hl = h[l];
      if (!isfinite(err[l])) {
        pk->nrej[l]++;
        pk->rej[l] = 1;
        h[l] = hl * 0.1;
        if (h[l] < pk->hmin[l]) pk->st[l] = ST_NONFINITE;
        continue;
      }
      if (err[l] <= 1.0) {
        double fac = fac11[l] / ebeta[l] / safe;
        fac = fac < facc1 ? fac : facc1;
        fac = fac > facc2 ? fac : facc2;
        double hnew = hl / fac;
        pk->errold[l] = err[l] > 1e-4 ? err[l] : 1e-4;
        pk->told[l] = t[l];
        pk->hst[l] = hl;
        t[l] = pk->last[l] ? pk->tstop[l] : t[l] + hl;
        if (hnew > jb->hmax) hnew = jb->hmax;
        if (pk->rej[l] && hnew > hl) hnew = hl;
        pk->rej[l] = 0;
        pk->nacc[l]++;
        h[l] = hnew;
        acc[l] = 1;
      } else {
        double f = fac11[l] / safe;
        f = f < facc1 ? f : facc1;
        h[l] = hl / f;
        pk->rej[l] = 1;
        pk->nrej[l]++;
        if (h[l] < pk->hmin[l]) pk->st[l] = ST_COLLAPSE;
      }
    }
    dp_dense_pack(jb, pk, w, acc);
    for (int i = 0; i < nx; i++) LANES {
      int q = i * W + l;
      x[q] = acc[l] ? xs[q] : x[q];
      k1[q] = acc[l] ? k7[q] : k1[q];
    }
    int anyre = 0;
    LANES {
      pk->restart[l] = 0;
      if (acc[l] && pk->last[l]) {
        pk->restart[l] = lane_at_stop(jb, pk, l, p);
        anyre |= pk->restart[l];
      }
    }
    if (anyre) {
      LANES tt[l] = t[l];
      bgk_rhs(tt, x, p, k2);
      for (int i = 0; i < nx; i++) LANES {
        int q = i * W + l;
        k1[q] = pk->restart[l] ? k2[q] : k1[q];
      }
      LANES if (pk->restart[l]) pk->nfev[l] += 1;
    }
  }
  pack_outputs(jb, pk, p, xs, tt);
  pack_store(jb, pk);
}

"""
