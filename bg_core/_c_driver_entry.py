"""C source of the batch driver, part 4 of 4: the library's entry points.

``bgk_info`` (sizes and ABI), ``bgk_eval`` (one function at one point) and
``bgk_solve`` (a job of packs: allocation, method dispatch, the models without states).
"""

from __future__ import annotations

__all__ = ["ENTRY"]

#: The C text of this part.
ENTRY = r"""/* no states: outputs only */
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
  dp_work dw = {0};  /* only the chosen method's buffers are taken below */
  ro_work rw = {0};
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
