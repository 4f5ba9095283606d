"""C source of the batch driver, part 3 of 4: the RODAS 4(3) Rosenbrock integrator.

Lane-wise RODAS with its third-order dense output, the symbolic (or finite-difference)
Jacobian and ``df/dt``, and a lane-wise factorisation without pivoting (a tiny pivot
rejects the step and halves it).

References
----------
.. [1] E. Hairer, G. Wanner, *Solving Ordinary Differential Equations II*, 2nd ed.,
   Springer 1996, sec. IV.7 (Rosenbrock methods, RODAS).
"""

from __future__ import annotations

__all__ = ["RODAS4"]

#: The C text of this part.
RODAS4 = r"""/* ------------------------------------------------------------------------------- */
/* RODAS 4(3)                                                                       */
/* ------------------------------------------------------------------------------- */

#define R_GAMMA 0.25
#define R_C2 0.386
#define R_C3 0.21
#define R_C4 0.63
#define R_D1 0.25
#define R_D2 (-0.1043)
#define R_D3 0.1035
#define R_D4 (-0.3620000000000023e-01)
#define R_A21 0.1544e+01
#define R_A31 0.9466785280815826
#define R_A32 0.2557011698983284
#define R_A41 0.3314825187068521e+01
#define R_A42 0.2896124015972201e+01
#define R_A43 0.9986419139977817
#define R_A51 0.1221224509226641e+01
#define R_A52 0.6019134481288629e+01
#define R_A53 0.1253708332932087e+02
#define R_A54 (-0.6878860361058950)
#define R_C21 (-0.56688e+01)
#define R_C31 (-0.2430093356833875e+01)
#define R_C32 (-0.2063599157091915)
#define R_C41 (-0.1073529058151375)
#define R_C42 (-0.9594562251023355e+01)
#define R_C43 (-0.2047028614809616e+02)
#define R_C51 0.7496443313967647e+01
#define R_C52 (-0.1024680431464352e+02)
#define R_C53 (-0.3399990352819905e+02)
#define R_C54 0.1170890893206160e+02
#define R_C61 0.8083246795921522e+01
#define R_C62 (-0.7981132988064893e+01)
#define R_C63 (-0.3152159432874371e+02)
#define R_C64 0.1631930543123136e+02
#define R_C65 (-0.6058818238834054e+01)
#define R_D21 0.1012623508344586e+02
#define R_D22 (-0.7487995877610167e+01)
#define R_D23 (-0.3480091861555747e+02)
#define R_D24 (-0.7992771707568823e+01)
#define R_D25 0.1025137723295662e+01
#define R_D31 (-0.6762803392801253)
#define R_D32 0.6087714651680015e+01
#define R_D33 0.1643084320892478e+02
#define R_D34 0.2476722511418386e+02
#define R_D35 (-0.6594389125716872e+01)

typedef struct {
  double *x, *p, *f0, *ft, *J, *E, *dinv, *k1, *k2, *k3, *k4, *k5, *k6, *ys, *dy, *xn, *tt,
         *hinv, *rn, *xf, *ff;
  double ok[W];
} ro_work;

/* finite-difference Jacobian and df/dt (Hairer's increments), when not symbolic */
static void fd_jac(ro_work *w, const double *restrict tt, const double *restrict x,
                   const double *restrict p, double *restrict f, double *restrict J,
                   double *restrict ft) {
  const int nx = NX;
  double *restrict xs = w->xf, *restrict fs = w->ff;
  double ts[W], d[W];
  bgk_rhs(tt, x, p, f);
  for (int j = 0; j < nx; j++) {
    memcpy(xs, x, sizeof(double) * nx * W);
    LANES {
      double a = fabs(x[j * W + l]);
      d[l] = sqrt(DBL_EPSILON * (a > 1e-5 ? a : 1e-5));
      xs[j * W + l] = x[j * W + l] + d[l];
    }
    bgk_rhs(tt, xs, p, fs);
    for (int i = 0; i < nx; i++)
      LANES J[(i * nx + j) * W + l] = (fs[i * W + l] - f[i * W + l]) / d[l];
  }
  LANES {
    double a = fabs(tt[l]);
    d[l] = sqrt(DBL_EPSILON * (a > 1e-5 ? a : 1e-5));
    ts[l] = tt[l] + d[l];
  }
  bgk_rhs(ts, x, p, fs);
  for (int i = 0; i < nx; i++) LANES ft[i * W + l] = (fs[i * W + l] - f[i * W + l]) / d[l];
}

/* E = I/(h gamma) - J, factorised in place lane-wise (no pivoting). */
static void ro_decomp(ro_work *w) {
  const int nx = NX;
  double *restrict E = w->E, *restrict rn = w->rn, *restrict dinv = w->dinv;
  const double *restrict J = w->J, *restrict hinv = w->hinv;
  for (int i = 0; i < nx; i++) {
    LANES rn[i * W + l] = 0.0;
    for (int j = 0; j < nx; j++) LANES {
      int q = (i * nx + j) * W + l;
      double e = -J[q] + (i == j ? hinv[l] : 0.0);
      E[q] = e;
      rn[i * W + l] += fabs(e);
    }
  }
  LANES w->ok[l] = 1.0;
  for (int k = 0; k < nx; k++) {
    double *restrict Ek = E + (size_t)(k * nx) * W;
    LANES {
      double pv = Ek[k * W + l];
      int good = fabs(pv) > 1e-13 * rn[k * W + l] && isfinite(pv);
      w->ok[l] = good ? w->ok[l] : 0.0;
      dinv[k * W + l] = good ? 1.0 / pv : 0.0;
    }
    for (int i = k + 1; i < nx; i++) {
      double *restrict Ei = E + (size_t)(i * nx) * W;
      double m[W];
      LANES { m[l] = Ei[k * W + l] * dinv[k * W + l]; Ei[k * W + l] = m[l]; }
      for (int j = k + 1; j < nx; j++) LANES Ei[j * W + l] -= m[l] * Ek[j * W + l];
    }
  }
}

static void ro_solve(const ro_work *w, double *restrict b) {
  const int nx = NX;
  const double *restrict E = w->E, *restrict dinv = w->dinv;
  for (int i = 1; i < nx; i++) {
    const double *restrict Ei = E + (size_t)(i * nx) * W;
    for (int k = 0; k < i; k++) LANES b[i * W + l] -= Ei[k * W + l] * b[k * W + l];
  }
  for (int i = nx - 1; i >= 0; i--) {
    const double *restrict Ei = E + (size_t)(i * nx) * W;
    for (int k = i + 1; k < nx; k++) LANES b[i * W + l] -= Ei[k * W + l] * b[k * W + l];
    LANES b[i * W + l] *= dinv[i * W + l];
  }
}

/* Dense output of the accepted steps (RODAS's third-order interpolant), lanes
   vectorised as for dopri5; dy serves as scratch. */
static void ro_dense_pack(const bgk_job *jb, pack_t *pk, ro_work *w, const int *acc) {
  const int nx = NX;
  double *restrict xd = w->dy;
  const double *restrict x = w->x, *restrict xn = w->xn, *restrict k1 = w->k1,
               *restrict k2 = w->k2, *restrict k3 = w->k3, *restrict k4 = w->k4,
               *restrict k5 = w->k5;
  for (;;) {
    double th[W];
    int has[W], any = 0;
    LANES {
      has[l] = acc[l] && pk->kout[l] < jb->nt && jb->te[pk->kout[l]] <= pk->t[l];
      any |= has[l];
      th[l] = has[l] ? (jb->te[pk->kout[l]] - pk->told[l]) / pk->hst[l] : 0.0;
    }
    if (!any) return;
    for (int i = 0; i < nx; i++) LANES {
      int q = i * W + l;
      double sv = th[l], s1 = 1.0 - sv;
      double c3 = R_D21 * k1[q] + R_D22 * k2[q] + R_D23 * k3[q] + R_D24 * k4[q]
                  + R_D25 * k5[q];
      double c4 = R_D31 * k1[q] + R_D32 * k2[q] + R_D33 * k3[q] + R_D34 * k4[q]
                  + R_D35 * k5[q];
      xd[q] = x[q] * s1 + sv * (xn[q] + s1 * (c3 + sv * c4));
    }
    LANES {
      if (!has[l]) continue;
      double xl[NXA];
      double tk = jb->te[pk->kout[l]];
      const double *src = tk == pk->t[l] ? xn : xd;
      for (int i = 0; i < nx; i++) xl[i] = src[i * W + l];
      lane_emit(jb, pk, w->p, l, pk->kout[l], tk, xl);
      pk->kout[l]++;
    }
  }
}

static void pack_rodas(const bgk_job *jb, pack_t *pk, ro_work *w, int s0, int nl) {
  const double safe = 0.9, fac1 = 5.0, fac2 = 1.0 / 6.0;
  const int nx = NX, jac_fevals = HAS_SYMJAC ? 1 : nx + 2;
  double *restrict x = w->x, *restrict ys = w->ys, *restrict tt = w->tt, *restrict dy = w->dy,
         *restrict p = w->p, *restrict f0 = w->f0, *restrict ft = w->ft, *restrict xn = w->xn;
  double *restrict k1 = w->k1, *restrict k2 = w->k2, *restrict k3 = w->k3,
         *restrict k4 = w->k4, *restrict k5 = w->k5, *restrict k6 = w->k6;
  double *restrict h = pk->h, *restrict t = pk->t;
  pack_init(jb, pk, s0, nl, x, p);
  memset(w->J, 0, sizeof(double) * (size_t)nx * nx * W);
  LANES tt[l] = t[l];
  bgk_rhs(tt, x, p, f0);
  LANES if (lane_active(pk, l)) pk->nfev[l] += 1;
  pack_hinit(jb, pk, x, p, f0, ys, dy, tt, 4);
  double hfac[W], err[W], fq[W], fg[W];
  int acc[W], fin[W];
  for (;;) {
    int any = 0;
    LANES {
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
    LANES {
      tt[l] = t[l];
      double hh = lane_active(pk, l) && h[l] > 0.0 ? h[l] : 1.0;
      w->hinv[l] = 1.0 / (hh * R_GAMMA);
      hfac[l] = 1.0 / hh;
    }
    if (HAS_SYMJAC) bgk_jac(tt, x, p, f0, w->J, ft);
    else fd_jac(w, tt, x, p, f0, w->J, ft);
    LANES fin[l] = 1;
    for (int i = 0; i < nx; i++) LANES fin[l] &= isfinite(f0[i * W + l]) != 0;
    if (HAS_SPLU) bgk_lu(w->J, w->hinv, w->E, w->dinv, w->ok);
    else ro_decomp(w);
#define RO_SOLVE(b) \
    do { if (HAS_SPLU) bgk_sol(w->E, w->dinv, (b)); else ro_solve(w, (b)); } while (0)
    /* stage 1 */
    for (int i = 0; i < nx; i++) LANES { int q = i * W + l; k1[q] = f0[q] + h[l] * R_D1 * ft[q]; }
    RO_SOLVE(k1);
    /* stage 2 */
    for (int i = 0; i < nx; i++) LANES { int q = i * W + l; ys[q] = x[q] + R_A21 * k1[q]; }
    LANES tt[l] = t[l] + R_C2 * h[l];
    bgk_rhs(tt, ys, p, dy);
    for (int i = 0; i < nx; i++) LANES { int q = i * W + l;
      k2[q] = dy[q] + h[l] * R_D2 * ft[q] + hfac[l] * (R_C21 * k1[q]); }
    RO_SOLVE(k2);
    /* stage 3 */
    for (int i = 0; i < nx; i++) LANES { int q = i * W + l;
      ys[q] = x[q] + R_A31 * k1[q] + R_A32 * k2[q]; }
    LANES tt[l] = t[l] + R_C3 * h[l];
    bgk_rhs(tt, ys, p, dy);
    for (int i = 0; i < nx; i++) LANES { int q = i * W + l;
      k3[q] = dy[q] + h[l] * R_D3 * ft[q] + hfac[l] * (R_C31 * k1[q] + R_C32 * k2[q]); }
    RO_SOLVE(k3);
    /* stage 4 */
    for (int i = 0; i < nx; i++) LANES { int q = i * W + l;
      ys[q] = x[q] + R_A41 * k1[q] + R_A42 * k2[q] + R_A43 * k3[q]; }
    LANES tt[l] = t[l] + R_C4 * h[l];
    bgk_rhs(tt, ys, p, dy);
    for (int i = 0; i < nx; i++) LANES { int q = i * W + l;
      k4[q] = dy[q] + h[l] * R_D4 * ft[q]
              + hfac[l] * (R_C41 * k1[q] + R_C42 * k2[q] + R_C43 * k3[q]); }
    RO_SOLVE(k4);
    /* stage 5 */
    for (int i = 0; i < nx; i++) LANES { int q = i * W + l;
      ys[q] = x[q] + R_A51 * k1[q] + R_A52 * k2[q] + R_A53 * k3[q] + R_A54 * k4[q]; }
    LANES tt[l] = pk->last[l] ? pk->tlast[l] : t[l] + h[l];
    bgk_rhs(tt, ys, p, dy);
    for (int i = 0; i < nx; i++) LANES { int q = i * W + l;
      k5[q] = dy[q] + hfac[l] * (R_C51 * k1[q] + R_C52 * k2[q] + R_C53 * k3[q]
                                 + R_C54 * k4[q]); }
    RO_SOLVE(k5);
    /* stage 6: embedded solution ys + k5, error estimate k6 */
    for (int i = 0; i < nx; i++) LANES { int q = i * W + l; ys[q] += k5[q]; }
    bgk_rhs(tt, ys, p, dy);
    for (int i = 0; i < nx; i++) LANES { int q = i * W + l;
      k6[q] = dy[q] + hfac[l] * (R_C61 * k1[q] + R_C62 * k2[q] + R_C63 * k3[q]
                                 + R_C64 * k4[q] + R_C65 * k5[q]); }
    RO_SOLVE(k6);
    LANES err[l] = 0.0;
    for (int i = 0; i < nx; i++) LANES {
      int q = i * W + l;
      double v = ys[q] + k6[q];
      xn[q] = v;
      double a0 = fabs(x[q]), a1 = fabs(v);
      double sk = jb->atol + jb->rtol * (a0 > a1 ? a0 : a1);
      double r = k6[q] / sk;
      err[l] += r * r;
    }
    LANES {
      err[l] = sqrt(err[l] * (1.0 / nx));
      double e = err[l] > 1e-300 ? err[l] : 1e-300;
      fq[l] = pow(e, 0.25);
      double ea = pk->erracc[l] > 1e-300 ? pk->erracc[l] : 1e-300;
      fg[l] = pow(e * e / ea, 0.25);
    }
    LANES {
      acc[l] = 0;
      if (!lane_active(pk, l)) continue;
      pk->nfev[l] += 5 + jac_fevals;
      double hl = h[l];
      if (!fin[l]) { pk->st[l] = ST_NONFINITE; continue; }
      if (!(w->ok[l] > 0.5)) {
        pk->nrej[l]++;
        pk->nsing[l]++;
        pk->rej[l] = 1;
        h[l] = hl * 0.5;
        if (pk->nsing[l] >= 8 || h[l] < pk->hmin[l]) pk->st[l] = ST_SINGULAR;
        continue;
      }
      pk->nsing[l] = 0;
      if (!isfinite(err[l])) {
        pk->nrej[l]++;
        pk->rej[l] = 1;
        h[l] = hl * 0.1;
        if (h[l] < pk->hmin[l]) pk->st[l] = ST_NONFINITE;
        continue;
      }
      double fac = fq[l] / safe;
      fac = fac < fac1 ? fac : fac1;
      fac = fac > fac2 ? fac : fac2;
      double hnew = hl / fac;
      if (err[l] <= 1.0) {
        if (pk->naccpt[l] > 0) {
          double fgus = (pk->hacc[l] / hl) * fg[l] / safe;
          fgus = fgus < fac1 ? fgus : fac1;
          fgus = fgus > fac2 ? fgus : fac2;
          if (fgus > fac) fac = fgus;
          hnew = hl / fac;
        }
        pk->hacc[l] = hl;
        pk->erracc[l] = err[l] > 1e-2 ? err[l] : 1e-2;
        pk->naccpt[l]++;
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
        h[l] = hnew;
        pk->rej[l] = 1;
        pk->nrej[l]++;
        if (h[l] < pk->hmin[l]) pk->st[l] = ST_COLLAPSE;
      }
    }
    ro_dense_pack(jb, pk, w, acc);
    for (int i = 0; i < nx; i++) LANES {
      int q = i * W + l;
      x[q] = acc[l] ? xn[q] : x[q];
    }
    LANES if (acc[l] && pk->last[l]) {
      if (lane_at_stop(jb, pk, l, p)) pk->naccpt[l] = 0;
    }
  }
  pack_outputs(jb, pk, p, ys, tt);
  pack_store(jb, pk);
}

"""
