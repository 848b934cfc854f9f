"""The certified sigma_min path of the batch kernels: C source included by
:mod:`ioext_pin.gamma.batch` (``BatchKernel.sigma_min``, the ``"sigma_min"`` metric and maps).

Per block of ``L`` states (the instruction set's lanes; a GCC vector ``vd`` holds one matrix entry
of every lane), after the unpivoted Householder QR ``A = Q R`` of the generic template (which skips
the function's structural zeros and factorises ``P`` = 2 blocks together), ``lambda_1 = 1 /
sigma_min^2`` is the largest eigenvalue of ``S = (R^T R)^-1 = R^-1 R^-T``, and ``mu_1 = lambda_1^2
/ c`` that of ``T = S^2 / c``, ``c = tr(S^2)`` (one squaring, ``tr T = 1``; S is scaled first, to
``S / tr S``, only in a block with a lane whose ``tr S`` lies outside ``[S_MIN, S_MAX] = [1e-140,
1e140]``, where ``S^2`` could leave the range of doubles, and only in such lanes; T is squared
again, ``T <- T^2 / tr T^2``, for lanes still open after two steps, which sharpens both bounds
below). A subspace iteration of T on a plane converges to T's top two eigenvectors as ``(mu_3 /
mu_2)^j`` and needs no gap between ``mu_1`` and ``mu_2`` (Quad-IO: ``sigma_min / sigma_2`` ~ 0.8,
up to 0.99999; ``mu_3 / mu_2`` ~ 1e-4): ``W = T V``, V = T's column with the largest diagonal and
``T d^2`` (``d`` = T's diagonal; on Quad-IO as good a start as T's two columns with the largest
diagonals, for one selection instead of two), then steps ``Q <-`` an orthonormal basis of W, ``W =
T Q``. After each step the top Ritz value ``theta_1`` of the plane (``H = Q'TQ``, 2 x 2, Ritz
values ``theta_1 >= theta_2``, unit eigenvector z) is certified lane by lane by either bound on
``|mu_1 - theta_1|``, both from the residual ``R = W - Q H`` (its 2 x 2 Gram matrix ``R'R``):

- the plane's quadratic residual bound (Mathias 1998; Li and Li 2005): ``|R|^2 / (theta_2 -
  beta_3)`` if ``theta_2 > beta_3 >= mu_3``; ``beta_3 = tr T - tr H`` is the trace of T
  compressed to the plane's complement (positive semidefinite: its trace bounds its largest
  eigenvalue). It settles equal or clustered ``mu_1``, ``mu_2``.
- Kato-Temple for the Ritz vector ``y = Q z`` (residual ``T y - theta_1 y = R z``): ``|R z|^2 /
  (theta_1 - beta_2)`` if ``theta_1 > beta_2 >= mu_2``; ``beta_2 = tr T - theta_1``. It settles
  the lanes whose plane has no second direction left after rounding (``mu_2 << mu_1``).

A lane is accepted when a bound is ``<= CERT_TOL theta_1`` (``mu_1`` to 2e-12, so sigma_min to
5e-13 relative, beyond the rounding of S: ~eps cond) and its singular verdict is decided by the
Frobenius norm (``sigma_F / sqrt(NK) <= sigma_max <= sigma_F``, the rule of
:mod:`ioext_pin.engine.conditioning`; ``sigma_F = |R|_F``, which is also non-finite, and sends the
lane to the Jacobi SVD, where an entry is inf or NaN). Any lane still open after ``NIT_MAX`` steps
(three or more equal smallest singular values, near or exactly singular, undefined) takes the
one-sided Jacobi SVD of the template's ``block_svals``: the result is always the accurate one, the
fast path only skips work. Quad-IO, 10^5 envelope states: 95% of the lanes (81% of the blocks of 4)
are settled by the first step, the rest by the second; ``tests/test_sigma_min_plane.py`` holds a
slow numpy reference of the algorithm and checks its bounds on adversarial spectra.

Cost (Quad-IO's Γ, 10^6 states, one core, ``analysis/bench/bench_gamma.py``, best CPU on a
shared machine): 0.080 s in all, of which Γ's evaluation 0.033 s. The steps from the former path
(QR, two or more squarings, a Rayleigh-Ritz step and Kato-Temple for its vector; 0.123 s): this
plane iteration 0.116 s; every loop unrolled completely (``UNROLL``) and the QR inlined 0.097 s;
the lane results blended as vectors, the finiteness test in the Frobenius-norm pass 0.091 s; the
start plane without its own orthonormalisation 0.087 s; two blocks through the QR together
(``EACH``) 0.080 s. Then on AVX2 (4 lanes, ``IOEXT_ISA=avx2`` on an AMD EPYC Zen 5, where the path
is bound by its instruction count, ~2.7 per cycle, and by the divider's latency; best CPU per
state; AVX-512 in brackets): 82 ns (49); two running sums on the dependency chains of the QR, R^-1
and the orthonormalisation (``SUM2``) 80; the finiteness test from ``sigma_F^2`` instead of every
entry 77; S unscaled 76; the start's ``T d^2`` instead of a second selection 75; ``sigma_F`` from R
(21 squares, not 36) 73; ``any_lane`` as one vector test 72.5 (43); in the QR one square root and
one division per column for ``2 / v'v`` and ``1 / R(k, k)`` (was a reciprocal square root and a
division) 71 (42). Measured and left out: 1/sqrt by Newton steps from a bit-level estimate (no
divider; +5 ns, its dependency chain is longer), one block at a time (``P = 1``, +10 ns) or three
(no gain), the start without T's product (more second steps, +10 ns), the start's steps interleaved
over the blocks like the QR (no gain), ``tan = sin / cos`` in Γ (+1.5 ns), the library calls first
in Γ (5% fewer instructions, no faster), Γ of both blocks in one loop (+6 ns),
``-fschedule-insns``/``-fsched-pressure``, ``-fno-trapping-math``/``-fno-signed-zeros`` and the IRA
options (no gain; reassociation moves the singular verdict, see the flags in batch.py).

Uses the template's ``vd``, ``vl``, ``L``, ``NK``, ``NM``, ``P``, ``UNROLL``, ``EACH``,
``SUM2``, ``vrsqrt``, ``vsqrt``, ``vblend``, ``any_lane``, ``householder_qr``,
``PERM_ROW``/``PERM_COL`` and ``block_svals``; ``@RTOL@`` is replaced by the generator.
"""

__all__ = ["SIGMA_MIN_SOURCE"]

#: C source of ``block_sigma_min`` and its helpers (see the module docstring).
SIGMA_MIN_SOURCE = r"""/* The certified sigma_min path (ioext_pin/gamma/sigma_min_kernel.py). */
#define NIT_MAX 12   /* plane steps; T is squared again before steps 3, 5, 7, ... */
#define RTOL @RTOL@   /* SINGULAR_RTOL of ioext_pin.engine.conditioning */
#define CERT_TOL 2e-12
#define RND 1e-14     /* rounding allowance of the bounds beta_2, beta_3 (tr T = 1) */
#define R_GUARD 1e-7
#define S_MIN 1e-140  /* the range of tr S = |R^-1|_F^2 where S is squared unscaled (S^2 */
#define S_MAX 1e140   /* neither over- nor underflows); a lane outside it takes S / tr S */

static inline void sym_square(vd t[NK][NK], vd* tr) {   /* t <- t^2 / tr(t^2); *tr = tr(t^2) */
  vd p[NK][NK];
  UNROLL for (int i = 0; i < NK; ++i)
    UNROLL for (int j = i; j < NK; ++j) {
      vd acc = t[i][0] * t[0][j];                   /* (21 independent sums: one chain each) */
      UNROLL for (int k = 1; k < NK; ++k) acc += t[i][k] * t[k][j];
      p[i][j] = acc;
    }
  vd s;
  SUM2(s, i, 0, NK, p[i][i]);
  vd inv = 1.0 / s;
  UNROLL for (int i = 0; i < NK; ++i)
    UNROLL for (int j = i; j < NK; ++j) t[i][j] = t[j][i] = p[i][j] * inv;
  *tr = s;
}


static inline vd trace(const vd t[NK][NK]) {
  vd s;
  SUM2(s, i, 0, NK, t[i][i]);
  return s;
}

static inline vd dot(const vd a[NK], const vd b[NK]) {   /* one running sum: dots computed */
  vd s = a[0] * b[0];                                    /* side by side */
  UNROLL for (int i = 1; i < NK; ++i) s += a[i] * b[i];
  return s;
}

static inline vd dot2(const vd a[NK], const vd b[NK]) {  /* two (SUM2): a dot on the chain */
  vd s;
  SUM2(s, i, 0, NK, a[i] * b[i]);
  return s;
}

/* q[0], q[1] <- an orthonormal basis of span(w[0], w[1]) (Gram-Schmidt, twice against q[0]; the
   first projection from w[0] . w[1]); where w[1] is parallel to w[0] to rounding, q[1] is any
   unit vector orthogonal to q[0], or 0. */
static inline void orthonormal_pair(const vd w[2][NK], vd q[2][NK]) {
  vd inv = vrsqrt(dot2(w[0], w[0]) + 1e-300), c = dot2(w[0], w[1]) * inv;
  UNROLL for (int i = 0; i < NK; ++i) { q[0][i] = w[0][i] * inv; q[1][i] = w[1][i] - c * q[0][i]; }
  c = dot2(q[0], q[1]);
  UNROLL for (int i = 0; i < NK; ++i) q[1][i] -= c * q[0][i];
  inv = vrsqrt(dot2(q[1], q[1]) + 1e-300);
  UNROLL for (int i = 0; i < NK; ++i) q[1][i] *= inv;
}

static inline void times_plane(const vd t[NK][NK], const vd q[2][NK], vd w[2][NK]) {   /* w = T q */
  UNROLL for (int i = 0; i < NK; ++i) {        /* (12 independent sums: one chain each) */
    w[0][i] = t[i][0] * q[0][0];
    w[1][i] = t[i][0] * q[1][0];
    UNROLL for (int k = 1; k < NK; ++k) {
      w[0][i] += t[i][k] * q[0][k];
      w[1][i] += t[i][k] * q[1][k];
    }
  }
}

/* Lanes whose mu_1 the plane q (w = T q) certifies (the two bounds); *mu = their estimate. */
static inline vl certify(const vd q[2][NK], const vd w[2][NK], vd tr_t, vd* mu) {
  vd h11 = dot(q[0], w[0]), h12 = dot(q[0], w[1]), h22 = dot(q[1], w[1]), r[2][NK];
  UNROLL for (int i = 0; i < NK; ++i) {                                      /* R = W - Q H */
    r[0][i] = w[0][i] - h11 * q[0][i] - h12 * q[1][i];
    r[1][i] = w[1][i] - h12 * q[0][i] - h22 * q[1][i];
  }
  vd g11 = dot(r[0], r[0]), g12 = dot(r[0], r[1]), g22 = dot(r[1], r[1]);     /* R'R */
  vd half = 0.5 * (h11 - h22), mid = 0.5 * (h11 + h22), disc = vsqrt(half * half + h12 * h12);
  vd theta1 = mid + disc, theta2 = mid - disc;
  vd za = h12, zb = theta1 - h11, zc = theta1 - h22;   /* eigenvector (za, zb) or (zc, za) */
  vl other = zc * zc > zb * zb;
  vd z1 = vblend(other, zc, za), z2 = vblend(other, za, zb), zz = z1 * z1 + z2 * z2;
  vd rz = z1 * z1 * g11 + 2.0 * z1 * z2 * g12 + z2 * z2 * g22;     /* |r|^2 |z|^2, r = R z / |z| */
  vd beta2 = tr_t - theta1 + RND, beta3 = tr_t - h11 - h22 + RND;
  vl plane = (theta2 > beta3) & (g11 + g22 <= CERT_TOL * theta1 * (theta2 - beta3));
  vl vector = (zz > 0.0) & (theta1 > beta2) & (rz <= CERT_TOL * theta1 * (theta1 - beta2) * zz);
  *mu = theta1;
  return plane | vector;
}

/* The plane iteration of one block. */
struct plane {
  vd T[NK][NK], q[2][NK], w[2][NK];
  vd tr[NIT_MAX + 1];           /* tr[k] = tr of the k-th square before scaling (k >= 1) */
  vd tr_t, lam, scale;          /* tr T; lambda_1 / scale where certified; 1 or tr S */
  vl usable, done;              /* defined lanes with R not near rank loss; certified lanes */
  int squares;
};

/* S, T and the start plane of one block from its R (a) and 1 / R(i, i) (d); bad = NaN in the
   lanes with an inf/NaN entry. */
static inline __attribute__((always_inline)) void plane_start(vd a[NK][NM], vd d[NK], vd bad,
                                                              struct plane* s) {
  vd x[NK][NK];
  vd dmin = a[0][0] * a[0][0], dmax = dmin;
  UNROLL for (int i = 0; i < NK; ++i) {
    vd q = a[i][i] * a[i][i];
    dmin = vblend(q < dmin, q, dmin);
    dmax = vblend(q > dmax, q, dmax);
  }
  UNROLL for (int j = 0; j < NK; ++j) {                     /* x = R^-1 (upper triangular) */
    UNROLL for (int i = j + 1; i < NK; ++i) x[i][j] = (vd){0};
    x[j][j] = d[j];
    UNROLL for (int i = j - 1; i >= 0; --i) {
      vd acc;
      SUM2(acc, k, i + 1, j + 1, a[i][k] * x[k][j]);
      x[i][j] = -acc * d[i];
    }
  }
  UNROLL for (int i = 0; i < NK; ++i)                       /* T = S = x x^T */
    UNROLL for (int j = i; j < NK; ++j) {
      vd acc = x[i][j] * x[j][j];
      UNROLL for (int k = j + 1; k < NK; ++k) acc += x[i][k] * x[j][k];
      s->T[i][j] = s->T[j][i] = acc;
    }
  vd tr_s = trace(s->T);
  vl outside = (tr_s < S_MIN) | (tr_s > S_MAX);   /* S / tr S there, else S itself */
  s->scale = (vd){0} + 1.0;
  if (any_lane(outside)) {
    s->scale = vblend(outside, tr_s, s->scale);
    vd inv = 1.0 / s->scale;
    UNROLL for (int i = 0; i < NK; ++i)
      UNROLL for (int j = i; j < NK; ++j) s->T[i][j] = s->T[j][i] = s->T[i][j] * inv;
  }
  s->squares = 1;
  sym_square(s->T, &s->tr[1]);
  s->tr_t = trace(s->T);
  /* the start: T's column with the largest diagonal (the first of equal ones) and T d^2,
     d = T's diagonal (as good a start as T's two columns with the largest diagonals on
     Quad-IO, without the second selection's blends) */
  vd b1 = s->T[0][0], d2[NK];
  UNROLL for (int i = 0; i < NK; ++i) s->q[0][i] = s->T[i][0];
  UNROLL for (int j = 1; j < NK; ++j) {
    vl first = s->T[j][j] > b1;
    b1 = vblend(first, s->T[j][j], b1);
    UNROLL for (int i = 0; i < NK; ++i) s->q[0][i] = vblend(first, s->T[i][j], s->q[0][i]);
  }
  UNROLL for (int j = 0; j < NK; ++j) d2[j] = s->T[j][j] * s->T[j][j];
  UNROLL for (int i = 0; i < NK; ++i) s->q[1][i] = dot(s->T[i], d2);
  times_plane(s->T, s->q, s->w);        /* (the span of w is T's image of the start's span) */
  s->usable = (dmin > R_GUARD * R_GUARD * dmax) & (bad == 0.0);
  s->done = (vl){0};
  s->lam = (vd){0};
}

/* Step `it` of the plane iteration and its certificate; whether usable lanes are still open. */
static inline __attribute__((always_inline)) int plane_step(struct plane* s, int it) {
  if (it > 2 && it % 2) {                            /* a spread-out spectrum: sharpen T */
    sym_square(s->T, &s->tr[++s->squares]);
    s->tr_t = trace(s->T);
  }
  orthonormal_pair(s->w, s->q);
  times_plane(s->T, s->q, s->w);
  vd m;
  vl ok = certify(s->q, s->w, s->tr_t, &m) & s->usable & ~s->done;
  for (int k = s->squares; k >= 1; --k) m = vsqrt(m * s->tr[k]);   /* -> lambda_1 / scale */
  s->lam = vblend(ok, m, s->lam);
  s->done |= ok;
  return any_lane(s->usable & ~s->done);
}

/* sigma_min and the singular flag of one block from its plane iteration; the Jacobi SVD of
   block_svals for the whole block when a lane is left open (fro = sigma_F^2). */
static inline __attribute__((always_inline)) void plane_result(struct plane* s, vd fro,
    double u[NK][NM][L], double* smin, double* sing) {
  vd sig = vrsqrt(s->scale * s->lam);                /* 1 / sqrt(lambda_1) */
  vl is_sing = sig * sig <= RTOL * RTOL * fro / NK;  /* sigma_F / sqrt(NK) <= sigma_max */
  vl done = s->done & (is_sing | (sig * sig > RTOL * RTOL * fro));
  vd one = (vd){0} + 1.0, flag = vblend(is_sing, one, (vd){0});
  if (any_lane(~done)) {
    vd js, jm;                                       /* NaN where undefined */
    block_svals(u, (double*)&js, (double*)&jm);
    sig = vblend(done, sig, js);
    flag = vblend(done, flag, vblend(js <= RTOL * jm, one, (vd){0}) + js * 0.0);
  }
  memcpy(smin, &sig, sizeof sig);
  memcpy(sing, &flag, sizeof flag);
}

/* sigma_min and the singular flag of P blocks (P L states), every phase for all P blocks */
static void block_sigma_min(double u[P][NK][NM][L], double* smin, double* sing) {
  vd a[P][NK][NM], d[P][NK], fro[P], bad[P];
  struct plane s[P];
  EACH(p, P)
    UNROLL for (int k = 0; k < NK; ++k)              /* the order of householder_qr's EXTENT */
      UNROLL for (int m = 0; m < NM; ++m)
        memcpy(&a[p][k][m], u[p][PERM_COL[k]][PERM_ROW[m]], sizeof a[p][k][m]);
  householder_qr(P, a, 0, d);
  EACH(p, P) {                  /* sigma_F^2 = |R|_F^2 (a[i][m] = R(i, m), i <= m < NK) */
    fro[p] = a[p][0][0] * a[p][0][0];
    UNROLL for (int i = 0; i < NK; ++i)
      UNROLL for (int m = i; m < NK; ++m) if (i + m) fro[p] += a[p][i][m] * a[p][i][m];
    bad[p] = fro[p] * 0.0;    /* NaN where an entry is inf/NaN (R has one then) or sigma_F^2
                                 overflows: such a lane takes block_svals */
  }
  EACH(p, P) plane_start(a[p], d[p], bad[p], &s[p]);
  int open[P];
  EACH(p, P) open[p] = 1;
  for (int it = 1; it <= NIT_MAX; ++it) {
    int any = 0;
    EACH(p, P) if (open[p]) any |= open[p] = plane_step(&s[p], it);
    if (!any) break;
  }
  EACH(p, P) plane_result(&s[p], fro[p], u[p], smin + p * L, sing + p * L);
}
"""
