"""The C half of the batch engine (private): integrator source, compiler, disk cache.

The kernel is one C translation unit: the model code of :mod:`bg_core._codegen`
followed by :data:`DRIVER`, which holds the two integrators.  Both advance a *pack* of
``W`` scenarios (lanes) at once, every lane with its own time, step size and error
control, so that a lane's trajectory is bit-for-bit independent of which other
scenarios share its pack (results do not depend on batch size or order):

* ``dopri5``: Dormand-Prince 5(4) with the PI step-size controller and the fourth-order
  dense output of Hairer's DOPRI5 [1]_;
* ``rodas4``: the L-stable, stiffly accurate Rosenbrock method RODAS (order 4(3)) of
  Hairer and Wanner [2]_ with its third-order dense output, using the symbolic Jacobian
  and ``df/dt``; the linear systems are factorised lane-wise without pivoting (a tiny
  pivot rejects the step and halves it: as ``h -> 0`` the matrix tends to ``I/(h*gamma)``).

A lane stops exactly at its parameter-change times and at the time breakpoints of the
model (``t > 0.5`` ...), restarts there, and samples its outputs at the requested times
by dense output.  A lane whose state becomes non-finite, whose step size collapses or
that exceeds its step budget is marked failed and frozen; the others go on.

References
----------
.. [1] E. Hairer, S. P. Norsett, G. Wanner, *Solving Ordinary Differential Equations I*,
   2nd ed., Springer 1993, sec. II.4-II.6 (DOPRI5, dense output, PI control).
.. [2] E. Hairer, G. Wanner, *Solving Ordinary Differential Equations II*, 2nd ed.,
   Springer 1996, sec. IV.7 (Rosenbrock methods, RODAS).
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
from pathlib import Path

from bg_core.exceptions import SimulationError

__all__ = ["DRIVER", "ABI_VERSION", "cache_dir", "compiler_identity", "build_library",
           "driver_object", "load_library", "Job", "C_FLAGS"]

ABI_VERSION = 9

#: Compiler flags.  ``-march=native`` tunes for the machine the kernel runs on; the cache
#: key includes the CPU's identity, so a cache shared by different machines never
#: loads a library built for another instruction set.  No ``-ffast-math``: the
#: non-finite checks must keep working; libmvec is reached with ``declare simd``.
C_FLAGS = ("-O3", "-march=native", "-mprefer-vector-width=256", "-fno-math-errno",
           "-fno-trapping-math", "-fopenmp-simd", "-fPIC", "-shared", "-std=gnu11", "-w")

DRIVER = r"""
/* bg-prognosis batch driver: Dormand-Prince 5(4) and RODAS 4(3), lane-wise.
   Compiled once per machine (sizes are read at run time from the model's bgk_dims;
   the number of lanes W is a compile-time constant), linked with each model's code. */
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#if defined(__SSE__)
#include <xmmintrin.h>
#endif

#ifdef BGK_LIBMVEC
#pragma omp declare simd notinbranch
extern double pow(double, double);
#endif

extern const int bgk_dims[8];
void bgk_rhs(const double *restrict tt, const double *restrict x, const double *restrict p,
             double *restrict dx);
void bgk_jac(const double *restrict tt, const double *restrict x, const double *restrict p,
             double *restrict f, double *restrict J, double *restrict ft);
void bgk_out1(double t, const double *restrict x, const double *restrict p,
              double *restrict y);
void bgk_brk1(const double *restrict p, double *restrict b);
void bgk_out(const double *restrict tt, const double *restrict x, const double *restrict p,
             double *restrict y);
void bgk_derive(const double *restrict p, double *restrict q);
void bgk_lu(const double *restrict J, const double *restrict hinv, double *restrict E,
            double *restrict dinv, double *restrict ok);
void bgk_sol(const double *restrict E, const double *restrict dinv, double *restrict b);

#define NX (bgk_dims[0])
#define NP (bgk_dims[1])
#define NY (bgk_dims[2])
#define NBRK (bgk_dims[3])
#define HAS_SYMJAC (bgk_dims[5])
#define NQ (bgk_dims[6])
#define HAS_SPLU (bgk_dims[7])
#define NQA (NQ > 0 ? NQ : 1)
#define NXA (NX > 0 ? NX : 1)
#define NPA (NP > 0 ? NP : 1)
#define NYA (NY > 0 ? NY : 1)
#define NBA (NBRK > 0 ? NBRK : 1)

enum { ST_OK = 0, ST_RUN = 1, ST_MAXSTEPS = -1, ST_NONFINITE = -2, ST_COLLAPSE = -3,
       ST_SINGULAR = -5, ST_SKIP = 99 };

typedef struct {
  int32_t n, S, nt, method;
  const double *x0;      /* [n][NXA]       */
  const double *segt;    /* [n][S]  end time of each parameter segment */
  const double *segp;    /* [n][S][NPA]    */
  const int32_t *nseg;   /* [n]            */
  const double *te;      /* [nt]  sample times, increasing */
  double t0, tend, rtol, atol, h0, hmax;
  int64_t maxsteps;
  double *xo;            /* [n][nt][NXA], NaN where not reached */
  double *yo;            /* [n][nt][NYA] */
  int32_t *status;       /* [n] in: 1 to run, anything else: leave alone */
  double *tfail, *hlast; /* [n] */
  int64_t *nacc, *nrej, *nfev;
} bgk_job;

typedef struct {
  int sc[W], real[W], st[W], seg[W], kout[W], last[W], rej[W], nsing[W], restart[W],
      naccpt[W];
  double t[W], h[W], tstop[W], tlast[W], errold[W], hacc[W], erracc[W], err[W], hmin[W],
         dt[W], told[W], hst[W];
  int64_t nacc[W], nrej[W], nfev[W];
  double *brk;           /* [NBA * W] */
  int32_t *segk;         /* [nt * W] segment of each emitted sample */
  double *ybuf;          /* [NYA * W] */
} pack_t;

#define LANES for (int l = 0; l < W; l++)

static inline int lane_active(const pack_t *pk, int l) { return pk->st[l] == ST_RUN; }

static void lane_params(const bgk_job *jb, pack_t *pk, int l, double *p) {
  int sc = pk->sc[l], seg = pk->seg[l];
  const double *src = jb->segp + ((size_t)sc * jb->S + seg) * NPA;
  double q[NQA], b[NBA];
  bgk_derive(src, q);
  for (int j = 0; j < NQ; j++) p[j * W + l] = q[j];
  bgk_brk1(src, b);
  for (int k = 0; k < NBRK; k++) pk->brk[k * W + l] = b[k];
}

/* Set the next stop of a lane after time t (its segment end, a breakpoint of the model,
   or tend) and the time at which its last stage is evaluated: just before a breakpoint,
   so that a switch there (t > b or t >= b alike) is seen only after the stop. */
static void lane_next_stop(const bgk_job *jb, pack_t *pk, int l, double t) {
  int sc = pk->sc[l];
  double s = jb->segt[(size_t)sc * jb->S + pk->seg[l]];
  if (s > jb->tend) s = jb->tend;
  double d = pk->dt[l];
  for (int k = 0; k < NBRK; k++) {
    double b = pk->brk[k * W + l];
    if (b == b && b > t + d && b < s) s = b;
  }
  int isb = 0;
  for (int k = 0; k < NBRK; k++) if (pk->brk[k * W + l] == s) isb = 1;
  pk->tstop[l] = s;
  pk->tlast[l] = isb ? (s - d > t ? s - d : t) : s;
}

/* is t on a breakpoint of the lane?  then move just past it (by dt, a few ulps of the
   time span, so that t > b holds) */
static double lane_nudge(const pack_t *pk, int l, double t) {
  double d = pk->dt[l], tn = t;
  for (int k = 0; k < NBRK; k++) {
    double b = pk->brk[k * W + l];
    if (b == b && fabs(b - t) <= d && b + d > tn) tn = b + d;
  }
  return tn;
}

/* store a sample of the state; the outputs are evaluated for the whole pack at the end */
static void lane_emit(const bgk_job *jb, const pack_t *pk, const double *p, int l, int k,
                      double tk, const double *xl) {
  (void)p; (void)tk;
  pk->segk[(size_t)k * W + l] = pk->seg[l];
  if (!pk->real[l]) return;
  size_t base = (size_t)pk->sc[l] * jb->nt + k;
  for (int i = 0; i < NX; i++) jb->xo[base * NXA + i] = xl[i];
}

/* outputs of every emitted sample, lanes vectorised: xs, tt are scratch, p is reloaded
   with the parameters of each sample's segment */
static void pack_outputs(const bgk_job *jb, pack_t *pk, double *restrict p,
                         double *restrict xs, double *restrict tt) {
  int kmax = 0, seg[W];
  LANES {
    int k = pk->st[l] == ST_SKIP ? 0 : pk->kout[l];
    if (k > kmax) kmax = k;
    seg[l] = -1;
  }
  double *restrict y = pk->ybuf;
  for (int k = 0; k < kmax; k++) {
    LANES {
      int emitted = pk->st[l] != ST_SKIP && k < pk->kout[l];
      tt[l] = jb->te[k];
      size_t base = (size_t)pk->sc[l] * jb->nt + k;
      for (int i = 0; i < NX; i++) xs[i * W + l] = emitted ? jb->xo[base * NXA + i] : 0.0;
      int sg = emitted ? pk->segk[(size_t)k * W + l] : (seg[l] < 0 ? 0 : seg[l]);
      if (sg != seg[l]) {
        int keep = pk->seg[l];
        pk->seg[l] = sg;
        lane_params(jb, pk, l, p);
        pk->seg[l] = keep;
        seg[l] = sg;
      }
    }
    bgk_out(tt, xs, p, y);
    LANES {
      if (!pk->real[l] || pk->st[l] == ST_SKIP || k >= pk->kout[l]) continue;
      size_t base = (size_t)pk->sc[l] * jb->nt + k;
      for (int i = 0; i < NY; i++) jb->yo[base * NYA + i] = y[i * W + l];
    }
  }
}

static void lane_emit_start(const bgk_job *jb, pack_t *pk, const double *x, const double *p,
                            int l) {
  double xl[NXA];
  for (int i = 0; i < NX; i++) xl[i] = x[i * W + l];
  while (pk->kout[l] < jb->nt && jb->te[pk->kout[l]] <= pk->t[l]) {
    lane_emit(jb, pk, p, l, pk->kout[l], jb->te[pk->kout[l]], xl);
    pk->kout[l]++;
  }
}

/* Set up a pack: lanes s0..s0+nl-1 (padded with copies of the last). */
static void pack_init(const bgk_job *jb, pack_t *pk, int s0, int nl, double *x, double *p) {
  double *brk = pk->brk, *ybuf = pk->ybuf;
  int32_t *segk = pk->segk;
  memset(pk, 0, sizeof(*pk));
  pk->brk = brk;
  pk->ybuf = ybuf;
  pk->segk = segk;
  double span = fabs(jb->t0) > fabs(jb->tend) ? fabs(jb->t0) : fabs(jb->tend);
  if (jb->tend - jb->t0 > span) span = jb->tend - jb->t0;
  LANES {
    int r = l < nl;
    int sc = s0 + (r ? l : nl - 1);
    pk->sc[l] = sc;
    pk->real[l] = r;
    pk->st[l] = (jb->status[sc] == ST_RUN) ? ST_RUN : ST_SKIP;
    pk->t[l] = jb->t0;
    pk->errold[l] = 1e-4;
    pk->erracc[l] = 1e-2;
    pk->hmin[l] = 4.0 * DBL_EPSILON * span;
    pk->dt[l] = 4.0 * DBL_EPSILON * span;
    for (int i = 0; i < NX; i++) x[i * W + l] = jb->x0[(size_t)sc * NXA + i];
    lane_params(jb, pk, l, p);
    if (pk->st[l] == ST_RUN) lane_emit_start(jb, pk, x, p, l);
    pk->t[l] = lane_nudge(pk, l, pk->t[l]);
    lane_next_stop(jb, pk, l, pk->t[l]);
  }
}

static void pack_store(const bgk_job *jb, const pack_t *pk) {
  LANES {
    if (!pk->real[l]) continue;
    int sc = pk->sc[l];
    /* samples the lane never reached (it failed, or was not run) */
    int k0 = pk->st[l] == ST_SKIP ? 0 : pk->kout[l];
    for (int k = k0; k < jb->nt; k++) {
      size_t base = (size_t)sc * jb->nt + k;
      for (int i = 0; i < NXA; i++) jb->xo[base * NXA + i] = NAN;
      for (int i = 0; i < NYA; i++) jb->yo[base * NYA + i] = NAN;
    }
    if (pk->st[l] == ST_SKIP) continue;
    jb->status[sc] = pk->st[l] == ST_RUN ? ST_MAXSTEPS : pk->st[l];
    jb->tfail[sc] = pk->t[l];
    jb->hlast[sc] = pk->h[l];
    jb->nacc[sc] = pk->nacc[l];
    jb->nrej[sc] = pk->nrej[l];
    jb->nfev[sc] = pk->nfev[l];
  }
}

/* After an accepted step that ended on the lane's stop: switch segment, nudge past a
   breakpoint, or finish.  Returns 1 if the lane needs its derivative re-evaluated. */
static int lane_at_stop(const bgk_job *jb, pack_t *pk, int l, double *p) {
  double t = pk->t[l];
  if (t >= jb->tend) { pk->st[l] = ST_OK; return 0; }
  int sc = pk->sc[l];
  double send = jb->segt[(size_t)sc * jb->S + pk->seg[l]];
  if (t >= send && pk->seg[l] + 1 < jb->nseg[sc]) {
    pk->seg[l]++;
    lane_params(jb, pk, l, p);
  }
  pk->t[l] = lane_nudge(pk, l, t);
  lane_next_stop(jb, pk, l, pk->t[l]);
  return 1;
}

/* Hairer's starting step (HINIT), lane-wise; f0 = f(t, x); one more evaluation. */
static void pack_hinit(const bgk_job *jb, pack_t *pk, const double *restrict x,
                       const double *restrict p, const double *restrict f0,
                       double *restrict xs, double *restrict f1, double *restrict tt,
                       int order) {
  double dnf[W], dny[W], h[W], der2[W];
  LANES { dnf[l] = 0.0; dny[l] = 0.0; der2[l] = 0.0; }
  for (int i = 0; i < NX; i++) LANES {
    double sk = jb->atol + jb->rtol * fabs(x[i * W + l]);
    double a = f0[i * W + l] / sk, b = x[i * W + l] / sk;
    dnf[l] += a * a; dny[l] += b * b;
  }
  LANES {
    double hh = (dnf[l] <= 1e-10 || dny[l] <= 1e-10) ? 1e-6 : sqrt(dny[l] / dnf[l]) * 0.01;
    double span = pk->tstop[l] - pk->t[l];
    if (hh > jb->hmax) hh = jb->hmax;
    if (hh > span && span > 0) hh = span;
    if (!(hh > 0.0)) hh = 1e-6;
    h[l] = hh;
    tt[l] = pk->t[l] + hh;
  }
  for (int i = 0; i < NX; i++) LANES xs[i * W + l] = x[i * W + l] + h[l] * f0[i * W + l];
  bgk_rhs(tt, xs, p, f1);
  for (int i = 0; i < NX; i++) LANES {
    double sk = jb->atol + jb->rtol * fabs(x[i * W + l]);
    double a = (f1[i * W + l] - f0[i * W + l]) / sk;
    der2[l] += a * a;
  }
  LANES {
    if (!lane_active(pk, l)) continue;
    pk->nfev[l] += 1;
    double d2 = sqrt(der2[l]) / h[l];
    double d12 = fabs(d2) > sqrt(dnf[l]) ? fabs(d2) : sqrt(dnf[l]);
    double h1 = d12 <= 1e-15 ? (1e-6 > h[l] * 1e-3 ? 1e-6 : h[l] * 1e-3)
                             : pow(0.01 / d12, 1.0 / order);
    double hh = 100.0 * h[l];
    if (h1 < hh) hh = h1;
    if (hh > jb->hmax) hh = jb->hmax;
    if (!(hh > 0.0)) hh = 1e-6;
    if (jb->h0 > 0.0) hh = jb->h0;
    pk->h[l] = hh;
  }
}

/* ------------------------------------------------------------------------------- */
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

/* ------------------------------------------------------------------------------- */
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

/* no states: outputs only */
static void pack_static(const bgk_job *jb, pack_t *pk, int s0, int nl, double *x, double *p,
                        double *tt) {
  memset(x, 0, sizeof(double) * NXA * W);
  pack_init(jb, pk, s0, nl, x, p);
  LANES {
    if (!lane_active(pk, l)) continue;
    double xl[NXA];
    memset(xl, 0, sizeof(xl));
    while (pk->kout[l] < jb->nt) {
      double tk = jb->te[pk->kout[l]];
      while (pk->seg[l] + 1 < jb->nseg[pk->sc[l]]
             && tk > jb->segt[(size_t)pk->sc[l] * jb->S + pk->seg[l]]) {
        pk->seg[l]++;
        lane_params(jb, pk, l, p);
      }
      lane_emit(jb, pk, p, l, pk->kout[l], tk, xl);
      pk->kout[l]++;
    }
    pk->t[l] = jb->tend;
    pk->st[l] = ST_OK;
  }
  pack_outputs(jb, pk, p, x, tt);
  pack_store(jb, pk);
}

int bgk_info(int64_t *out) {
  out[0] = NX; out[1] = NP; out[2] = NY; out[3] = NBRK; out[4] = bgk_dims[4];
  out[5] = HAS_SYMJAC; out[6] = BGK_ABI; out[7] = W;
  return 8;
}

/* evaluate one point: what = 0 rhs, 1 jacobian (row-major NX*NX), 2 outputs,
   3 df/dt, 4 breakpoints */
int bgk_eval(int what, double t, const double *x, const double *p, double *out) {
  if (what == 2) {
    double q[NQA];
    bgk_derive(p, q);
    bgk_out1(t, x, q, out);
    return NY;
  }
  if (what == 4) { bgk_brk1(p, out); return NBRK; }
  if (NX == 0) return 0;
  const int nx = NX;
  double *mem = calloc((size_t)(2 * nx + 2 * nx * nx + 6 * nx + NQA + 4) * W, sizeof(double));
  if (!mem) return -1;
  double *tt = mem, *xx = tt + W, *pp = xx + nx * W, *f = pp + NQA * W, *J = f + nx * W,
         *ft = J + nx * nx * W, *xf = ft + nx * W, *ff = xf + nx * W;
  double q[NQA];
  bgk_derive(p, q);
  LANES {
    tt[l] = t;
    for (int i = 0; i < nx; i++) xx[i * W + l] = x[i];
    for (int j = 0; j < NQ; j++) pp[j * W + l] = q[j];
  }
  int n = 0;
  if (what == 0) {
    bgk_rhs(tt, xx, pp, f);
    for (int i = 0; i < nx; i++) out[i] = f[i * W];
    n = nx;
  } else {
    ro_work w;
    memset(&w, 0, sizeof(w));
    w.xf = xf; w.ff = ff;
    if (HAS_SYMJAC) bgk_jac(tt, xx, pp, f, J, ft);
    else fd_jac(&w, tt, xx, pp, f, J, ft);
    if (what == 1) { for (int i = 0; i < nx * nx; i++) out[i] = J[i * W]; n = nx * nx; }
    else { for (int i = 0; i < nx; i++) out[i] = ft[i * W]; n = nx; }
  }
  free(mem);
  return n;
}

int bgk_solve(const bgk_job *jb) {
  const size_t nx = NXA, np = NQA, nb = NBA;
  size_t nd = jb->method == 1
      ? (size_t)W * (15 * nx + 2 * nx * nx + np + 2 + 2 * nx)
      : (size_t)W * (10 * nx + np + 1);
  nd += nb * W + (size_t)NYA * W;
  double *mem = aligned_alloc(64, ((nd * sizeof(double)) + 63) / 64 * 64);
  pack_t *pk = aligned_alloc(64, (sizeof(pack_t) + 63) / 64 * 64);
  if (!mem || !pk) { free(mem); free(pk); return -1; }
  memset(mem, 0, nd * sizeof(double));
  double *q = mem;
#define TAKE(n) (q += (n), q - (n))
  pk->brk = TAKE(nb * W);
  pk->ybuf = TAKE((size_t)NYA * W);
  pk->segk = malloc(sizeof(int32_t) * (size_t)(jb->nt > 0 ? jb->nt : 1) * W);
  if (!pk->segk) { free(mem); free(pk); return -1; }
  dp_work dw;
  ro_work rw;
  if (jb->method == 1) {
    rw.x = TAKE(nx * W); rw.p = TAKE(np * W); rw.f0 = TAKE(nx * W); rw.ft = TAKE(nx * W);
    rw.J = TAKE(nx * nx * W); rw.E = TAKE(nx * nx * W); rw.dinv = TAKE(nx * W);
    rw.k1 = TAKE(nx * W); rw.k2 = TAKE(nx * W); rw.k3 = TAKE(nx * W); rw.k4 = TAKE(nx * W);
    rw.k5 = TAKE(nx * W); rw.k6 = TAKE(nx * W); rw.ys = TAKE(nx * W); rw.dy = TAKE(nx * W);
    rw.xn = TAKE(nx * W); rw.tt = TAKE(W); rw.hinv = TAKE(W); rw.rn = TAKE(nx * W);
    rw.xf = TAKE(nx * W); rw.ff = TAKE(nx * W);
  } else {
    dw.x = TAKE(nx * W); dw.p = TAKE(np * W); dw.k1 = TAKE(nx * W); dw.k2 = TAKE(nx * W);
    dw.k3 = TAKE(nx * W); dw.k4 = TAKE(nx * W); dw.k5 = TAKE(nx * W); dw.k6 = TAKE(nx * W);
    dw.k7 = TAKE(nx * W); dw.xs = TAKE(nx * W); dw.tt = TAKE(W);
  }
#undef TAKE
#if defined(__SSE__)
  unsigned int csr = _mm_getcsr();
  _mm_setcsr(csr | 0x8040);  /* flush denormals to zero: no microcode stalls */
#endif
  for (int s0 = 0; s0 < jb->n; s0 += W) {
    int nl = jb->n - s0 < W ? jb->n - s0 : W;
    if (NX == 0) pack_static(jb, pk, s0, nl, jb->method == 1 ? rw.x : dw.x,
                             jb->method == 1 ? rw.p : dw.p, jb->method == 1 ? rw.tt : dw.tt);
    else if (jb->method == 1) pack_rodas(jb, pk, &rw, s0, nl);
    else pack_dopri(jb, pk, &dw, s0, nl);
  }
#if defined(__SSE__)
  _mm_setcsr(csr);
#endif
  free(pk->segk);
  free(mem);
  free(pk);
  return 0;
}
"""


class Job(ctypes.Structure):
    """The ``bgk_job`` struct of :data:`DRIVER` (same field order and types)."""

    _fields_ = [
        ("n", ctypes.c_int32), ("S", ctypes.c_int32), ("nt", ctypes.c_int32),
        ("method", ctypes.c_int32),
        ("x0", ctypes.c_void_p), ("segt", ctypes.c_void_p), ("segp", ctypes.c_void_p),
        ("nseg", ctypes.c_void_p), ("te", ctypes.c_void_p),
        ("t0", ctypes.c_double), ("tend", ctypes.c_double), ("rtol", ctypes.c_double),
        ("atol", ctypes.c_double), ("h0", ctypes.c_double), ("hmax", ctypes.c_double),
        ("maxsteps", ctypes.c_int64),
        ("xo", ctypes.c_void_p), ("yo", ctypes.c_void_p), ("status", ctypes.c_void_p),
        ("tfail", ctypes.c_void_p), ("hlast", ctypes.c_void_p),
        ("nacc", ctypes.c_void_p), ("nrej", ctypes.c_void_p), ("nfev", ctypes.c_void_p),
    ]


def cache_dir() -> Path:
    """The kernel cache folder: ``$BG_PROGNOSIS_CACHE`` or ``~/.cache/bg-prognosis``.

    Returns
    -------
    pathlib.Path
        The folder (``kernels`` below it holds the libraries); not created here.
    """
    env = os.environ.get("BG_PROGNOSIS_CACHE")
    base = Path(env) if env else Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")
                                      ) / "bg-prognosis"
    return base / "kernels"


def _cpu_identity() -> str:
    """Model name and feature flags of the CPU (part of the cache key)."""
    info = ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            seen = set()
            for line in fh:
                key = line.split(":", 1)[0].strip()
                if key in ("model name", "flags", "vendor_id", "cpu family", "model") \
                        and key not in seen:
                    seen.add(key)
                    info += line
    except OSError:
        pass
    return platform.machine() + "|" + hashlib.sha256(info.encode()).hexdigest()[:16]


@functools.lru_cache(maxsize=8)
def compiler_identity(cc: str) -> str | None:
    """The compiler's path and version, or None when it cannot be run.

    Parameters
    ----------
    cc : str
        Compiler command (``gcc``).

    Returns
    -------
    str or None
        ``"<path>|<version>|<cpu>"``.
    """
    path = shutil.which(cc)
    if path is None:
        return None
    try:
        out = subprocess.run([path, "-dumpfullversion", "-dumpversion"], capture_output=True,
                             text=True, timeout=30, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return f"{path}|{out}|{_cpu_identity()}"


def _run(cmd: list[str], what: str) -> None:
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    except (OSError, subprocess.SubprocessError) as err:
        raise SimulationError(f"compiler {cmd[0]!r} could not be run: {err}") from err
    if proc.returncode != 0:
        msg = (proc.stderr or proc.stdout).strip().splitlines()
        head = " / ".join(msg[:3]) if msg else f"exit status {proc.returncode}"
        raise SimulationError(f"compiler {cmd[0]!r} failed on the {what}: {head}")


def driver_object(cc: str, flags: tuple[str, ...], lanes: int, libmvec: bool) -> Path:
    """The compiled integrator (:data:`DRIVER`) for ``lanes`` lanes, built once and cached.

    Parameters
    ----------
    cc : str
        Compiler command.
    flags : tuple of str
        Compiler flags.
    lanes : int
        Lanes per pack.
    libmvec : bool
        Whether to declare the libmvec SIMD variants.

    Returns
    -------
    pathlib.Path
        The object file.

    Raises
    ------
    SimulationError
        If the compiler fails.
    """
    ident = compiler_identity(cc) or cc
    key = hashlib.sha256("\0".join([DRIVER, ident, " ".join(flags), str(lanes), str(libmvec),
                                     str(ABI_VERSION)]).encode()).hexdigest()[:24]
    obj = cache_dir() / f"driver-W{lanes}-{key}.o"
    if obj.is_file():
        return obj
    obj.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="bgk-", dir=obj.parent) as tmp:
        src = Path(tmp) / "driver.c"
        src.write_text(DRIVER, encoding="utf-8")
        out = Path(tmp) / "driver.o"
        cmd = [cc, *[f for f in flags if f != "-shared"], "-c", f"-DW={lanes}",
               f"-DBGK_ABI={ABI_VERSION}", *(["-DBGK_LIBMVEC"] if libmvec else []),
               str(src), "-o", str(out)]
        _run(cmd, "batch driver")
        os.replace(out, obj)
    return obj


def build_library(source: str, target: Path, cc: str, flags: tuple[str, ...], lanes: int,
                  libmvec: bool) -> None:
    """Compile a model's code and link it with the driver into ``target`` (atomically).

    Parameters
    ----------
    source : str
        The model's C code (:func:`bg_core._codegen.generate_model_code`).
    target : pathlib.Path
        Where the library goes; written under a temporary name, then renamed.
    cc : str
        Compiler command.
    flags : tuple of str
        Compiler flags.
    lanes : int
        Lanes per pack (must match the model code).
    libmvec : bool
        Whether to declare the libmvec SIMD variants (``-DBGK_LIBMVEC``).

    Raises
    ------
    SimulationError
        If the compiler fails; the message holds the start of its diagnostics.
    """
    drv = driver_object(cc, flags, lanes, libmvec)
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="bgk-", dir=target.parent) as tmp:
        src = Path(tmp) / "model.c"
        src.write_text(source, encoding="utf-8")
        out = Path(tmp) / "kernel.so"
        cmd = [cc, *flags, *(["-DBGK_LIBMVEC"] if libmvec else []), str(src), str(drv),
               "-o", str(out), "-lm", "-Wl,-z,defs"]
        _run(cmd, "batch kernel")
        os.replace(out, target)


def load_library(path: Path) -> ctypes.CDLL:
    """Load a kernel library and declare its entry points.

    Parameters
    ----------
    path : pathlib.Path
        The library.

    Returns
    -------
    ctypes.CDLL
        The library, with ``bgk_info``, ``bgk_eval`` and ``bgk_solve`` typed.

    Raises
    ------
    OSError
        If the library cannot be loaded.
    """
    lib = ctypes.CDLL(str(path))
    lib.bgk_info.argtypes = [ctypes.POINTER(ctypes.c_int64)]
    lib.bgk_info.restype = ctypes.c_int
    lib.bgk_eval.argtypes = [ctypes.c_int, ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p,
                             ctypes.c_void_p]
    lib.bgk_eval.restype = ctypes.c_int
    lib.bgk_solve.argtypes = [ctypes.POINTER(Job)]
    lib.bgk_solve.restype = ctypes.c_int
    return lib
