"""C source of the batch driver, part 1 of 4: declarations and the lane/pack machinery.

The model's functions (from :mod:`bg_core._codegen`), the ``bgk_job`` and ``pack_t``
structs, and the lane-wise helpers both integrators share: parameters of a lane's
current segment, its next stop (segment end or model breakpoint), sampling, the start
of a pack, storing results, and Hairer's starting step.  :mod:`bg_core._batch_c`
concatenates the four parts into :data:`bg_core._batch_c.DRIVER`.

References
----------
.. [1] E. Hairer, S. P. Norsett, G. Wanner, *Solving Ordinary Differential Equations I*,
   2nd ed., Springer 1993, sec. II.4 (starting step size, HINIT).
"""

from __future__ import annotations

__all__ = ["PACK"]

#: The C text of this part.
PACK = r"""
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

"""
