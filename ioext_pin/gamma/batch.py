"""Batch kernels: a matrix function ``M(x)`` and its conditioning on many states, in native code.

:func:`batch_kernel` returns a :class:`BatchKernel` that evaluates a matrix-valued SX function of
one vector input on many states at once, and its singular values / determinant, without any array
passing through ``casadi.DM``. Its C source is emitted here from the function's SX instructions
(common subexpressions merged, :func:`casadi.cse`) as one loop over ``lanes`` states (one SIMD
register of
doubles of the instruction set, :func:`ioext_pin.instruction_set.instruction_set`: 8 for
AVX-512, 4 for AVX2, 2 for SSE2 and NEON) that GCC vectorises (``#pragma omp simd``, glibc
``libmvec`` for sin/cos/exp/log), followed by

- for both extreme singular values (:meth:`BatchKernel.singular_values`, the ``"cond"`` metric):
  a vectorised column-pivoted Householder QR and a one-sided Jacobi SVD (Hestenes) of R^T that
  gives every singular value to high relative accuracy;
- for the smallest alone (:meth:`BatchKernel.sigma_min`, the ``"sigma_min"`` metric): QR, one
  squaring ``T`` of ``(R^T R)^-1``, a subspace iteration of ``T`` on a plane and a certificate
  per state (the plane's quadratic residual bound or Kato-Temple for its Ritz vector), with the
  Jacobi SVD for any state the certificate does not settle (its C source and the algorithm:
  :mod:`ioext_pin.gamma.sigma_min_kernel`; a slow numpy reference of it is in the tests).

Two specialisations come from the function itself at build time, so every function keeps the
dense results: a denominator value used by several divisions gets one reciprocal
(:func:`_shared_denominators`; a vector division costs ~30 multiplications), and the unpivoted QR
of the sigma_min path skips the output's structural zeros (its entries that are the constant 0)
in a row and column order that keeps them out of every reflector (:func:`_qr_profile`; Quad-IO's
Γ = [M1 A^-1, M2] has rows 3-5 of its last two columns zero). Quad-IO, 10^6 states, one core:
sigma_min 0.042 s CPU with AVX-512, 0.071 s with AVX2, of which Γ alone 0.019 / 0.026 s
(``analysis/bench/bench_gamma.py``; numpy's batched SVD ~2.2 s).

Every path follows :mod:`ioext_pin.engine.conditioning` (NaN = undefined, singular = defined and
``sigma_min <= 1e-9 sigma_max``). The library is loaded with :mod:`ctypes` and called on numpy
buffers; ``grid`` and ``pair`` entry points build the states inside the kernel.

Libraries are built and cached by :mod:`ioext_pin.codegen` (key: the function, the toolchain,
the flags with the instruction set's target, the lanes and this generator's own text: one cache
folder holds a kernel per instruction set), from two sources (:class:`KernelSources`): the
linear algebra, which depends only on the output's shape and zero pattern, is compiled once into
an object that every function of that pattern links (Quad-IO's Γ: ~1.0 s of gcc CPU, once), and
the function's own part, its evaluation and the entry points, then takes ~0.1 s; same machine
code, same results and speed as one unit. Without a compiler, or for a function that cannot
be expanded to SX, the kernel falls back to the CasADi virtual machine with a
:class:`~ioext_pin.codegen.CodegenWarning`: ``Function.map(...).buffer()`` on numpy memory and
``numpy.linalg``.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import inspect
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import casadi as ca
import numpy as np

from ioext_pin.codegen import (
    announce_compiles,
    build_library,
    cache_key,
    cached_library,
    cached_load,
    find_compiler,
    is_cached,
    record_compile_seconds,
    warn_fallback,
)
from ioext_pin.engine.conditioning import SINGULAR_RTOL, condition_number, singular_mask
from ioext_pin.errors import ConfigError
from ioext_pin.gamma.sigma_min_kernel import SIGMA_MIN_SOURCE
from ioext_pin.instruction_set import InstructionSet, instruction_set

__all__ = ["BatchKernel", "batch_kernel"]

#: -O3: the sigma_min path is ~1.5x slower at -O2 (a cold compile costs ~0.4 s more).
#: -fno-builtin-sin/cos: otherwise GCC fuses sin(a), cos(a) into a scalar sincos and the loop
#: no longer vectorises. Reassociation (-fassociative-math) was ~4% faster but moves the
#: singular verdict at the 1e-9 threshold. The target flags come first (:func:`_opt_flags`).
_OPT_FLAGS = ("-O3", "-fno-math-errno", "-fno-builtin-sin", "-fno-builtin-cos", "-fopenmp-simd",
              "-fPIC", "-shared")
_VM_CHUNK = 1 << 15
#: Expected compile time (s) of a batch kernel never built here (the compile notice's estimate).
BATCH_COMPILE_SECONDS = 5.0


def _opt_flags(isa: InstructionSet) -> tuple[str, ...]:
    """gcc flags of the batch kernels for ``isa``: its target flags, then :data:`_OPT_FLAGS`."""
    return (*isa.flags, *_OPT_FLAGS)

_BINARY = {
    ca.OP_ADD: "({a}+{b})", ca.OP_SUB: "({a}-{b})", ca.OP_MUL: "({a}*{b})",
    ca.OP_DIV: "({a}/{b})", ca.OP_POW: "pow({a},{b})", ca.OP_CONSTPOW: "pow({a},{b})",
    ca.OP_FMIN: "fmin({a},{b})", ca.OP_FMAX: "fmax({a},{b})", ca.OP_ATAN2: "atan2({a},{b})",
    ca.OP_COPYSIGN: "copysign({a},{b})", ca.OP_FMOD: "fmod({a},{b})",
    ca.OP_LT: "(double)({a}<{b})", ca.OP_LE: "(double)({a}<={b})",
    ca.OP_EQ: "(double)({a}=={b})", ca.OP_NE: "(double)({a}!={b})",
    ca.OP_AND: "(double)({a}&&{b})", ca.OP_OR: "(double)({a}||{b})",
    ca.OP_IF_ELSE_ZERO: "({a}?{b}:0.0)", ca.OP_HYPOT: "hypot({a},{b})",
}
_UNARY = {
    ca.OP_ASSIGN: "{a}", ca.OP_NEG: "(-{a})", ca.OP_SQ: "({a}*{a})", ca.OP_TWICE: "(2.0*{a})",
    ca.OP_INV: "(1.0/{a})", ca.OP_SQRT: "sqrt({a})", ca.OP_FABS: "fabs({a})",
    ca.OP_SIN: "sin({a})", ca.OP_COS: "cos({a})", ca.OP_TAN: "tan({a})",
    ca.OP_ASIN: "asin({a})", ca.OP_ACOS: "acos({a})", ca.OP_ATAN: "atan({a})",
    ca.OP_EXP: "exp({a})", ca.OP_LOG: "log({a})", ca.OP_SINH: "sinh({a})",
    ca.OP_COSH: "cosh({a})", ca.OP_TANH: "tanh({a})", ca.OP_ASINH: "asinh({a})",
    ca.OP_ACOSH: "acosh({a})", ca.OP_ATANH: "atanh({a})", ca.OP_FLOOR: "floor({a})",
    ca.OP_CEIL: "ceil({a})", ca.OP_ERF: "erf({a})", ca.OP_NOT: "(double)(!{a})",
    ca.OP_SIGN: "(({a})>0?1.0:(({a})<0?-1.0:({a})))",
}
#: glibc libmvec provides SIMD variants of these; declaring them lets GCC vectorise the loop.
_SIMD_MATH = ("sin", "cos", "tan", "exp", "log", "pow", "atan", "atan2", "asin", "acos",
              "sinh", "cosh", "tanh", "erf", "hypot")

_HEADER_TEMPLATE = r"""
/* Generated by ioext_pin.gamma.batch: @PART@. Do not edit. */
#include <math.h>
#include <string.h>
#define L @LANES@
#define NR @NR@
#define NC @NC@
#define NK @NK@   /* columns of the Jacobi matrix: the smaller dimension */
#define NM @NM@   /* rows of the Jacobi matrix: the larger dimension */
#define P 2                           /* blocks of L states in one call of block_sigma_min */
"""

#: The part of a kernel that depends on the function: its evaluation and the entry points, which
#: hand the evaluated blocks to ``ioext_block_emit`` of the algebra object.
_FUNCTION_TEMPLATE = r"""
@SIMD_DECLS@
#define NIN @NIN@

/* Evaluate the function on L consecutive states X[l*NIN ...]; u[k][m][l] = M(m, k), where M is
   the output (NR >= NC) or its transpose (NR < NC). */
static void block_eval(const double* restrict X, double u[NK][NM][L]) {
  double xt[NIN][L];                       /* lane-contiguous copy: the loop below vectorises */
  for (int l = 0; l < L; ++l) for (int k = 0; k < NIN; ++k) xt[k][l] = X[(long)l * NIN + k];
  #pragma omp simd
  for (int l = 0; l < L; ++l) {
    double @WORK@;
@BODY@
  }
}

/* States of block b: a pointer into X, or the tail padded with copies of the last state. */
static const double* block_states(const double* X, long n, long b, double* pad) {
  if (b + L <= n) return X + b * NIN;
  for (int l = 0; l < L; ++l) {
    long i = b + l < n ? b + l : n - 1;
    memcpy(pad + (long)l * NIN, X + i * NIN, sizeof(double) * NIN);
  }
  return pad;
}

/* Grid states: x0 with coordinate ix = xs[i], iy = ys[j], state index q = j * nx + i. */
static const double* grid_states(const double* x0, int ix, const double* xs, long nx, int iy,
                                 const double* ys, long n, long b, double* pad) {
  for (int l = 0; l < L; ++l) {
    long q = b + l < n ? b + l : n - 1;
    double* x = pad + (long)l * NIN;
    memcpy(x, x0, sizeof(double) * NIN);
    x[ix] = xs[q % nx];
    x[iy] = ys[q / nx];
  }
  return pad;
}

/* Pair states: x = [A[i] (NA entries); B[j] (NIN - NA entries)], state index q = i * nb + j. */
static const double* pair_states(const double* A, int na, const double* B, long nb, long n,
                                 long b, double* pad) {
  for (int l = 0; l < L; ++l) {
    long q = b + l < n ? b + l : n - 1;
    memcpy(pad + (long)l * NIN, A + (q / nb) * na, sizeof(double) * na);
    memcpy(pad + (long)l * NIN + na, B + (q % nb) * (NIN - na), sizeof(double) * (NIN - na));
  }
  return pad;
}

/* The algebra object's handling of evaluated blocks (_ALGEBRA_TEMPLATE). */
void ioext_block_emit(double u[P][NK][NM][L], long b, long n, int what, double* o1, double* o2);

int @PREFIX@_states(const double* X, long n, int what, double* o1, double* o2) {
  double u[P][NK][NM][L], pad[L * NIN];
  for (long b = 0; b < n; b += P * L) {
    for (int p = 0; p < P; ++p) block_eval(block_states(X, n, b + p * L, pad), u[p]);
    ioext_block_emit(u, b, n, what, o1, o2);
  }
  return 0;
}

int @PREFIX@_pairs(const double* A, long nrows, int na, const double* B, long nb, int what,
                   double* o1, double* o2) {
  double u[P][NK][NM][L], pad[L * NIN];
  long n = nrows * nb;
  for (long b = 0; b < n; b += P * L) {
    for (int p = 0; p < P; ++p) block_eval(pair_states(A, na, B, nb, n, b + p * L, pad), u[p]);
    ioext_block_emit(u, b, n, what, o1, o2);
  }
  return 0;
}

int @PREFIX@_grid(const double* x0, int ix, const double* xs, long nx, int iy,
                  const double* ys, long ny, int what, double* o1, double* o2) {
  double u[P][NK][NM][L], pad[L * NIN];
  long n = nx * ny;
  for (long b = 0; b < n; b += P * L) {
    for (int p = 0; p < P; ++p)
      block_eval(grid_states(x0, ix, xs, nx, iy, ys, n, b + p * L, pad), u[p]);
    ioext_block_emit(u, b, n, what, o1, o2);
  }
  return 0;
}
"""

#: The part of a kernel that depends only on the output's shape and zero pattern (and this
#: generator): the linear algebra of the blocks, compiled once into an object that every function
#: of that shape and pattern links (:func:`_algebra_object`).
_ALGEBRA_TEMPLATE = r"""
#if defined(__AVX2__)
#include <immintrin.h>
#endif

/* Vectorised one-sided Jacobi (Hestenes) SVD on the L lanes at once: one GCC vector `vd` holds
   one matrix entry of all L lanes. A sweep applies the rotations of every column pair in
   round-robin order: the NK/2 rotations of a round touch disjoint columns, so they are
   independent (instruction-level parallelism), and a round's rotations are skipped when every
   lane already has those pairs orthogonal to |cos| <= sqrt(TOL) = 1e-6. A sweep that rotates
   nothing ends the iteration: the pairs were orthogonal to ~1e-12 after the previous sweep's
   rotations (quadratic convergence), i.e. singular values to ~1e-10 relative, the smallest
   included (measured against LAPACK).
   Rotation: h = sqrt(d^2 + 4 g^2), c = (h + |d|) / sqrt(2 h (h + |d|)),
   s = sign(d) 2 g / sqrt(2 h (h + |d|)); the squared norms move by sign(d) 2 g^2 / (h + |d|).
   Square roots and the division come from one reciprocal square root each (AVX-512 estimate +
   two Newton steps: ~1 ulp), so the rotation stays orthogonal to rounding and, being applied
   on the right, perturbs every singular value only relatively. */
typedef double vd __attribute__((vector_size(8 * L)));
typedef long vl __attribute__((vector_size(8 * L)));
#define TOL 1e-12
/* complete unrolling of a loop with a constant trip count: the sigma_min path runs ~15% faster
   (GCC's own limits leave the nested triangular loops of the QR, R^-1 and the products rolled) */
#define UNROLL _Pragma("GCC unroll 8")
#define EACH(p, nb) UNROLL for (int p = 0; p < (nb); ++p)
#define SIGN_BIT ((vl){0} + (long)0x8000000000000000UL)
/* res = the sum of EXPR over k = lo .. hi - 1 (hi > lo, constant bounds) in two running sums,
   the even and the odd terms: half the dependency chain of one running sum (the kernels are
   bound by such chains; the rounding is that of any summation order, ~n ulps) */
#define SUM2(res, k, lo, hi, EXPR) do { \
    vd s0_ = (vd){0}, s1_ = (vd){0}; \
    UNROLL for (int k = (lo); k < (hi); ++k) { \
      if (k == (lo)) s0_ = (EXPR); \
      else if (k == (lo) + 1) s1_ = (EXPR); \
      else if ((k - (lo)) % 2) s1_ += (EXPR); \
      else s0_ += (EXPR); \
    } \
    res = (hi) - (lo) > 1 ? s0_ + s1_ : s0_; } while (0)

static inline vd vrsqrt(vd x) {             /* 1 / sqrt(x), x > 0 */
#if defined(__AVX512F__) && L == 8
  vd y = (vd)_mm512_rsqrt14_pd((__m512d)x);
  vd hx = 0.5 * x;
  y = y * (1.5 - hx * y * y);
  y = y * (1.5 - hx * y * y);
  return y;
#else
  vd y;
  for (int l = 0; l < L; ++l) y[l] = 1.0 / sqrt(x[l]);
  return y;
#endif
}

static inline vd vsqrt(vd x) {
  vd y;
  for (int l = 0; l < L; ++l) y[l] = sqrt(x[l]);
  return y;
}

static inline int any_lane(vl m) {   /* whether a lane of the mask m is set */
#if defined(__AVX512F__) && L == 8
  return _mm512_test_epi64_mask((__m512i)m, (__m512i)m) != 0;
#elif defined(__AVX2__) && L == 4
  return !_mm256_testz_si256((__m256i)m, (__m256i)m);
#else
  long r = 0;
  for (int l = 0; l < L; ++l) r |= m[l];
  return r != 0;
#endif
}

#define GRAM(p, i, j) \
  vd g##p = a[i][0] * a[j][0]; \
  for (int k = 1; k < NM; ++k) g##p += a[i][k] * a[j][k]; \
  todo |= (g##p * g##p > TOL * nrm[i] * nrm[j]);
#define ROT(p, i, j) { \
    vd g = g##p, d = nrm[j] - nrm[i]; \
    vl sd = (vl)d & SIGN_BIT; \
    vd ad = (vd)((vl)d ^ sd); \
    vd h2 = d * d + 4.0 * g * g; \
    vd h = h2 * vrsqrt(h2 + 1e-300); \
    vd e = h + ad; \
    vd inv = vrsqrt(2.0 * h * e + 1e-300); \
    vd c = (e + 1e-150) * inv, s = (vd)((vl)(2.0 * g * inv) ^ sd); \
    vd tg = (vd)((vl)(4.0 * h * g * g * inv * inv) ^ sd); \
    for (int k = 0; k < NM; ++k) { \
      vd x = a[i][k], y = a[j][k]; \
      a[i][k] = c * x - s * y; \
      a[j][k] = s * x + c * y; \
    } \
    nrm[i] -= tg; \
    nrm[j] += tg; }

static inline vd vblend(vl m, vd y, vd x) {   /* y where m, else x */
  return (vd)(((vl)y & m) | ((vl)x & ~m));
}

/* Householder QR (with column pivoting when `pivot`) of every lane's matrix, A P = Q R,
   replacing the columns by those of R^T (same singular values): a[i][m] = R(i, m), m >= i.
   Jacobi on R^T converges in fewer sweeps (Drmac and Veselic, 2008). Pivoting swaps, lane by
   lane, the largest remaining column into place.
   Without pivoting, reflector k only spans rows k .. EXTENT[k] - 1: the matrix arrives in the
   row and column order of PERM_ROW / PERM_COL (block_sigma_min), in which every entry of
   column k at rows >= EXTENT[k] is a structural zero of the function, before and after the
   reflectors 0 .. k-1 (their rows lie below EXTENT[k - 1] <= EXTENT[k]): the rows skipped are
   exact zeros, so the factorisation is the dense one, with fewer operations.
   The nb blocks (1, or P in the sigma_min path) are factorised together, statement by statement
   (EACH): the dependency chain of one (per column a square root, a division and dot products)
   overlaps with the other's (sigma_min path ~10% faster). */
static const int EXTENT[NK] = {@EXTENT@};
static const int PERM_COL[NK] = {@PERM_COL@};
static const int PERM_ROW[NM] = {@PERM_ROW@};

static inline __attribute__((always_inline)) void householder_qr(
    int nb, vd a[][NK][NM], int pivot, vd inv_diag[][NK]) {        /* inv_diag: 1 / R(k, k) */
  vd nr[P][NK], alpha[P][NK];
  EACH(p, nb) UNROLL for (int j = 0; j < NK; ++j) {
    nr[p][j] = a[p][j][0] * a[p][j][0];
    UNROLL for (int m = 1; m < NM; ++m) nr[p][j] += a[p][j][m] * a[p][j][m];
  }
  UNROLL for (int k = 0; k < NK; ++k) {
    UNROLL for (int j = k + 1; j < NK && pivot; ++j) EACH(p, nb) {
      vl sw = nr[p][j] > nr[p][k];
      UNROLL for (int m = 0; m < NM; ++m) {
        vd x = a[p][k][m], y = a[p][j][m];
        a[p][k][m] = vblend(sw, y, x);
        a[p][j][m] = vblend(sw, x, y);
      }
      vd x = nr[p][k], y = nr[p][j];
      nr[p][k] = vblend(sw, y, x);
      nr[p][j] = vblend(sw, x, y);
    }
    const int hk = pivot ? NM : EXTENT[k];
    vd sig[P], beta[P];
    EACH(p, nb) SUM2(sig[p], m, k, hk, a[p][k][m] * a[p][k][m]);
    EACH(p, nb) {
      vl sign = ((vl)a[p][k][k] & SIGN_BIT) ^ SIGN_BIT;
      /* a square root and one division for both 2 / v'v and 1 / R(k, k) (~5% faster than a
         reciprocal square root and a division, AVX-512's estimate included) */
      vd root = vsqrt(sig[p]), e = root + (vd)((vl)a[p][k][k] & ~SIGN_BIT);   /* |a_kk| */
      alpha[p][k] = (vd)((vl)root ^ sign);                                /* -sign(a_kk) |.| */
      beta[p] = 1.0 / (root * e + 1e-300);                                      /* 2 / v'v */
      vd inv_root = beta[p] * e;                                          /* 0 when R(k, k) = 0 */
      inv_diag[p][k] = (vd)((vl)inv_root ^ sign);
      a[p][k][k] -= alpha[p][k];                                          /* v = a[k][k:] */
    }
    UNROLL for (int j = k + 1; j < NK; ++j) EACH(p, nb) {
      vd t;
      SUM2(t, m, k, hk, a[p][k][m] * a[p][j][m]);
      t *= beta[p];
      UNROLL for (int m = k; m < hk; ++m) a[p][j][m] -= t * a[p][k][m];
      nr[p][j] -= a[p][j][k] * a[p][j][k];
    }
  }
  EACH(p, nb) {
    vd r[NK][NM];
    UNROLL for (int i = 0; i < NK; ++i)
      UNROLL for (int m = 0; m < NM; ++m)
        r[i][m] = m < i || m >= NK ? (vd){0} : m == i ? alpha[p][i] : a[p][m][i];
    memcpy(a[p], r, sizeof r);
  }
}

static int sweep(vd a[NK][NM], vd nrm[NK]) {
  int rotated = 0;
@ROUNDS@
  return rotated;
}

static void column_norms(vd a[NK][NM], vd nrm[NK]) {
  for (int i = 0; i < NK; ++i) {
    vd s = a[i][0] * a[i][0];
    for (int k = 1; k < NM; ++k) s += a[i][k] * a[i][k];
    nrm[i] = s;
  }
}

/* bad = 0, or NaN in the lanes with an inf/NaN entry (whose matrix is then zeroed). */
static vd sanitize(double u[NK][NM][L]) {
  vd bad = (vd){0}, e;
  for (int i = 0; i < NK; ++i)
    for (int k = 0; k < NM; ++k) { memcpy(&e, u[i][k], sizeof e); bad += e * 0.0; }
  if (any_lane((vl)bad)) {
    vl keep = bad == 0.0;
    for (int i = 0; i < NK; ++i)
      for (int k = 0; k < NM; ++k) {
        memcpy(&e, u[i][k], sizeof e);
        e = vblend(keep, e, (vd){0});
        memcpy(u[i][k], &e, sizeof e);
      }
  }
  return bad;
}

/* Extreme singular values of each lane's matrix (the final column norms); NaN if the matrix has
   a non-finite entry. */
static void block_svals(double u[NK][NM][L], double* smin, double* smax) {
  vd qr[1][NK][NM], nrm[1][NK], (*a)[NM] = qr[0];
  vd bad = sanitize(u);
  memcpy(a, u, sizeof qr);
  householder_qr(1, qr, 1, nrm);                    /* (nrm: scratch for 1 / R(k, k)) */
  column_norms(a, nrm[0]);
  for (int sw = 0; sw < 60; ++sw) {
    if (!sweep(a, nrm[0])) break;
    if (sw % 4 == 3) column_norms(a, nrm[0]);      /* refresh the updated norms */
  }
  column_norms(a, nrm[0]);
  for (int l = 0; l < L; ++l) {
    double lo = nrm[0][0][l], hi = nrm[0][0][l];
    for (int i = 1; i < NK; ++i) {
      lo = nrm[0][i][l] < lo ? nrm[0][i][l] : lo;
      hi = nrm[0][i][l] > hi ? nrm[0][i][l] : hi;
    }
    smin[l] = sqrt(lo) + bad[l];
    smax[l] = sqrt(hi) + bad[l];
  }
}

@SIGMA_MIN_PATH@
/* Determinant by LU with partial pivoting (square outputs only); NaN for non-finite entries. */
static double lane_det(double u[NK][NM][L], int l) {
  double a[NM][NM], det = 1.0;
  for (int r = 0; r < NM; ++r) for (int c = 0; c < NM; ++c) a[r][c] = u[c][r][l];
  for (int r = 0; r < NM; ++r) for (int c = 0; c < NM; ++c)
    if (!isfinite(a[r][c])) return NAN;
  for (int k = 0; k < NM; ++k) {
    int p = k;
    for (int r = k + 1; r < NM; ++r) if (fabs(a[r][k]) > fabs(a[p][k])) p = r;
    if (a[p][k] == 0.0) return 0.0;
    if (p != k) {
      for (int c = 0; c < NM; ++c) { double t = a[k][c]; a[k][c] = a[p][c]; a[p][c] = t; }
      det = -det;
    }
    det *= a[k][k];
    for (int r = k + 1; r < NM; ++r) {
      double f = a[r][k] / a[k][k];
      for (int c = k + 1; c < NM; ++c) a[r][c] -= f * a[k][c];
    }
  }
  return det;
}

static void emit_block(double u[NK][NM][L], long b, long n, int what, double* o1, double* o2) {
  int m = n - b < L ? (int)(n - b) : L;
  if (what == 0) {                          /* dense matrices, row-major (n, NR, NC) */
    for (int l = 0; l < m; ++l)
      for (int r = 0; r < NR; ++r) for (int c = 0; c < NC; ++c)
        o1[(b + l) * NR * NC + r * NC + c] = NR >= NC ? u[c][r][l] : u[r][c][l];
  } else if (what == 1) {                   /* smallest and largest singular values */
    double smin[L], smax[L];
    block_svals(u, smin, smax);
    for (int l = 0; l < m; ++l) { o1[b + l] = smin[l]; o2[b + l] = smax[l]; }
  } else if (what == 2) {                   /* determinant */
    for (int l = 0; l < m; ++l) o1[b + l] = lane_det(u, l);
  }                                         /* what == 4: the evaluation alone, nothing kept */
}

/* Results of the P blocks from state b on (blocks past n: padding, nothing written). */
__attribute__((visibility("hidden")))
void ioext_block_emit(double u[P][NK][NM][L], long b, long n, int what, double* o1, double* o2) {
  if (what == 3) {                          /* smallest singular value, singular flag */
    double smin[P * L], sing[P * L];
    block_sigma_min(u, smin, sing);
    if (b + P * L <= n) {
      memcpy(o1 + b, smin, sizeof smin);
      memcpy(o2 + b, sing, sizeof sing);
    } else {
      for (long l = 0; b + l < n; ++l) { o1[b + l] = smin[l]; o2[b + l] = sing[l]; }
    }
  } else {
    for (int p = 0; p < P; ++p) emit_block(u[p], b + p * L, n, what, o1, o2);
  }
}
"""


class _Unsupported(Exception):
    """The function cannot be emitted by the SIMD generator (non-SX, unknown op, ...)."""


def _as_sx(fn: ca.Function) -> ca.Function:
    if fn.n_in() != 1 or fn.n_out() != 1:
        raise ConfigError(f"batch evaluation needs one input and one output; {fn.name()} has "
                          f"{fn.n_in()} and {fn.n_out()}")
    if not fn.sparsity_in(0).is_dense() or not fn.sparsity_in(0).is_column():
        raise ConfigError(f"batch evaluation needs a dense column-vector input; {fn.name()} "
                          f"takes {fn.size_in(0)}")
    try:
        sx = fn if fn.is_a("SXFunction") else fn.expand()
    except RuntimeError as exc:
        raise _Unsupported(f"cannot expand to SX ({str(exc).splitlines()[0]})") from exc
    # Common subexpressions merged (e.g. the many cos(phi) nodes of Γ become one); entries that
    # are the constant 0 leave the sparsity (the structural zeros householder_qr skips)
    x = ca.SX.sym("x", sx.nnz_in(0))
    return ca.Function(sx.name(), [x], [ca.cse(ca.sparsify(sx(x)))], sx.name_in(),
                       sx.name_out())


def _c_literal(value: float) -> str:
    if np.isnan(value):
        return "NAN"
    if np.isinf(value):
        return "INFINITY" if value > 0 else "(-INFINITY)"
    return repr(float(value))


def _round_robin(n: int) -> list[list[tuple[int, int]]]:
    """Rounds of disjoint column pairs covering every pair of ``range(n)`` once (circle method)."""
    ids = list(range(n + n % 2))            # a dummy column n when n is odd
    rounds = []
    for _ in range(len(ids) - 1):
        half = len(ids) // 2
        rounds.append([(min(a, b), max(a, b)) for a, b in zip(ids[:half], ids[::-1][:half])
                       if max(a, b) < n])
        ids = [ids[0], ids[-1], *ids[1:-1]]
    return rounds


def _sweep_rounds(n: int) -> str:
    """C statements of one Jacobi sweep over ``n`` columns (see ``sweep`` in the template)."""
    parts = []
    for pairs in _round_robin(n):
        grams = " ".join(f"GRAM({p}, {i}, {j})" for p, (i, j) in enumerate(pairs))
        rots = " ".join(f"ROT({p}, {i}, {j})" for p, (i, j) in enumerate(pairs))
        parts.append(f"  {{ vl todo = {{0}}; {grams}\n"
                     f"    if (any_lane(todo)) {{ rotated = 1; {rots} }} }}")
    return "\n".join(parts)


@functools.cache
def _generator_id() -> str:
    """The kernel generator's own text (C template, emitters, operation tables, the SIMD math
    declarations and the build's link choices): part of the cache key."""
    parts = [_HEADER_TEMPLATE, _FUNCTION_TEMPLATE, _ALGEBRA_TEMPLATE, SIGMA_MIN_SOURCE] + [
        inspect.getsource(f) for f in (_round_robin, _sweep_rounds, _emit_source, _fill,
                                       _c_literal, _shared_denominators, _qr_profile,
                                       _algebra_object, _build_kernel)]
    return "\n".join(parts + [repr(sorted(_UNARY.items())), repr(sorted(_BINARY.items())),
                              repr(_SIMD_MATH), repr(SINGULAR_RTOL), inspect.getsource(_as_sx)])


def _qr_profile(nonzero: np.ndarray) -> tuple[list[int], list[int], list[int]]:
    """Row order, column order and row extents of an unpivoted Householder QR that skips
    structural zeros (``householder_qr`` in the C template).

    ``nonzero`` (rows, cols), rows >= cols, marks the entries that can be nonzero. Columns are
    taken sparsest first, rows in the order those columns first use them; reflector ``k`` then
    spans rows ``k .. extent[k] - 1``, ``extent[k]`` the running maximum of the permuted
    columns' last structural nonzero (a dense matrix: every extent is ``rows``). Quad-IO's Γ
    (rows 3-5 of columns 4-5 zero): extents 3, 3, 6, 6, 6, 6 instead of 6 throughout.
    """
    n_rows, n_cols = nonzero.shape
    cols = sorted(range(n_cols), key=lambda c: (int(nonzero[:, c].sum()), c))
    rows: list[int] = []
    for c in cols:
        rows += [r for r in range(n_rows) if nonzero[r, c] and r not in rows]
    rows += [r for r in range(n_rows) if r not in rows]
    position = {r: i for i, r in enumerate(rows)}
    extent, reach = [], 0
    for k, c in enumerate(cols):
        last = max((position[r] + 1 for r in range(n_rows) if nonzero[r, c]), default=0)
        reach = max(reach, last, k + 1)
        extent.append(reach)
    return rows, cols, extent


def _shared_denominators(fn: ca.Function) -> dict[int, tuple[int, bool]]:
    """Divisions of ``fn`` whose denominator value divides again later: instruction index ->
    (reciprocal number, whether this division computes it). ``a / d`` becomes ``a * (1 / d)``
    with one division per such value (within 1.5 ulp; Quad-IO's Γ: 32 divisions by 5 values,
    and a vector division costs ~16 cycles where a multiplication costs ~0.5)."""
    version: dict[int, int] = {}             # work slot -> index of the instruction writing it
    uses: dict[tuple[int, int], list[int]] = {}
    for k in range(fn.n_instructions()):
        ins, outs = fn.instruction_input(k), fn.instruction_output(k)
        if fn.instruction_id(k) == ca.OP_DIV:
            uses.setdefault((ins[1], version.get(ins[1], -1)), []).append(k)
        if fn.instruction_id(k) != ca.OP_OUTPUT:
            version[outs[0]] = k
    shared: dict[int, tuple[int, bool]] = {}
    for ks in uses.values():
        if len(ks) > 1:
            number = len({r for r, _ in shared.values()})
            shared.update({k: (number, k == ks[0]) for k in ks})
    return shared


class KernelSources(NamedTuple):
    """The two C sources of a batch kernel: ``algebra`` depends on the output's shape and zero
    pattern only (compiled once to an object, shared by every such function), ``function`` on
    the function (its evaluation and the entry points; linked with the algebra object)."""

    algebra: str
    function: str


def _emit_source(fn: ca.Function, prefix: str, simd_math: bool, lanes: int) -> KernelSources:
    """C sources of the batch kernel of the SX function ``fn`` with blocks of ``lanes`` states
    (:data:`_FUNCTION_TEMPLATE`, :data:`_ALGEBRA_TEMPLATE`)."""
    nr, nc = fn.size1_out(0), fn.size2_out(0)
    transpose = nr < nc
    rows, cols = fn.sparsity_out(0).get_triplet()
    dest = [f"u[{r}][{c}][l]" if transpose else f"u[{c}][{r}][l]" for r, c in zip(rows, cols)]
    filled = set(zip(rows, cols))
    # structural nonzeros in the layout of the Jacobi matrix u[k][m] (k < NK, m < NM)
    nonzero = np.zeros((max(nr, nc), min(nr, nc)), dtype=bool)
    for r, c in filled:
        nonzero[(c, r) if transpose else (r, c)] = True
    body = [f"    {'u[%d][%d][l]' % ((r, c) if transpose else (c, r))} = 0.0;"
            for c in range(nc) for r in range(nr) if (r, c) not in filled]
    shared = _shared_denominators(fn)
    for k in range(fn.n_instructions()):
        op, ins, outs = fn.instruction_id(k), fn.instruction_input(k), fn.instruction_output(k)
        if k in shared:                          # one reciprocal per repeated denominator
            if shared[k][1]:
                body.append(f"    r{shared[k][0]} = 1.0 / w{ins[1]};")
            body.append(f"    w{outs[0]} = (w{ins[0]} * r{shared[k][0]});")
        elif op == ca.OP_INPUT:
            body.append(f"    w{outs[0]} = xt[{ins[1]}][l];")
        elif op == ca.OP_OUTPUT:
            body.append(f"    {dest[outs[1]]} = w{ins[0]};")
        elif op == ca.OP_CONST:
            body.append(f"    w{outs[0]} = {_c_literal(fn.instruction_constant(k))};")
        elif op in _UNARY:
            body.append(f"    w{outs[0]} = {_UNARY[op].format(a=f'w{ins[0]}')};")
        elif op in _BINARY:
            expr = _BINARY[op].format(a=f"w{ins[0]}", b=f"w{ins[1]}")
            body.append(f"    w{outs[0]} = {expr};")
        else:
            raise _Unsupported(f"SX operation {op} is not supported by the batch generator")
    decls = "\n".join(f'__attribute__((__simd__("notinbranch"))) double {f}(double);'
                      for f in _SIMD_MATH if f not in ("pow", "atan2", "hypot"))
    decls += "".join(f'\n__attribute__((__simd__("notinbranch"))) double {f}(double, double);'
                     for f in ("pow", "atan2", "hypot"))
    n_work = max(fn.sz_w(), 1)
    replacements = {                         # the sigma_min path first: it holds @RTOL@
        "@SIGMA_MIN_PATH@": SIGMA_MIN_SOURCE,
        "@NAME@": fn.name(), "@PREFIX@": prefix, "@LANES@": str(lanes),
        "@NIN@": str(fn.nnz_in(0)), "@NR@": str(nr), "@NC@": str(nc),
        "@NK@": str(min(nr, nc)), "@NM@": str(max(nr, nc)),
        "@WORK@": ", ".join([f"w{i}" for i in range(n_work)]
                            + [f"r{i}" for i in range(len({r for r, _ in shared.values()}))]),
        "@BODY@": "\n".join(body),
        "@SIMD_DECLS@": decls if simd_math else "",
        "@ROUNDS@": _sweep_rounds(min(nr, nc)), "@RTOL@": repr(SINGULAR_RTOL),
        **{f"@{key}@": ", ".join(map(str, values))
           for key, values in zip(("PERM_ROW", "PERM_COL", "EXTENT"), _qr_profile(nonzero))},
    }
    algebra = f"the linear algebra of a {nr}x{nc} output (any function with its zero pattern)"
    return KernelSources(_fill(_HEADER_TEMPLATE + _ALGEBRA_TEMPLATE, replacements, algebra),
                         _fill(_HEADER_TEMPLATE + _FUNCTION_TEMPLATE, replacements,
                               f"the evaluation of CasADi function '{fn.name()}'"))


def _fill(template: str, replacements: dict[str, str], part: str) -> str:
    source = template.replace("@PART@", part)
    for key, value in replacements.items():
        source = source.replace(key, value)
    return source


class BatchKernel:
    """Many-state evaluation of a matrix function ``M(x)`` and of its conditioning metrics.

    Built by :func:`batch_kernel`. ``compiled`` says whether native code is used (else the CasADi
    virtual machine through ``Function.buffer`` and ``numpy.linalg``; same results, slower).
    Kernels of two instruction sets agree to rounding (fused multiply-adds where the set has
    them), not bit for bit.

    Attributes
    ----------
    function : the (SX) CasADi Function, one dense vector input of size ``n_in``.
    shape : (rows, cols) of its output.
    compiled : True when the generated C kernel is loaded.
    library : path of the shared library, or None.
    isa : the instruction set the library was built for (None: not compiled).
    """

    def __init__(self, function: ca.Function, library: Path | None,
                 isa: InstructionSet | None = None) -> None:
        self.function = function
        self.isa = isa if library is not None else None
        self.n_in = int(function.nnz_in(0))
        self.shape = (int(function.size1_out(0)), int(function.size2_out(0)))
        self.library = library
        self._states: ctypes._NamedFuncPointer | None = None
        self._grid: ctypes._NamedFuncPointer | None = None
        if library is not None:
            lib = ctypes.CDLL(str(library))
            prefix = library.stem.split(".")[0]
            self._states = getattr(lib, f"{prefix}_states")
            self._states.argtypes = [ctypes.c_void_p, ctypes.c_long, ctypes.c_int,
                                     ctypes.c_void_p, ctypes.c_void_p]
            self._grid = getattr(lib, f"{prefix}_grid")
            self._grid.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p, ctypes.c_long,
                                   ctypes.c_int, ctypes.c_void_p, ctypes.c_long, ctypes.c_int,
                                   ctypes.c_void_p, ctypes.c_void_p]
            self._pairs = getattr(lib, f"{prefix}_pairs")
            self._pairs.argtypes = [ctypes.c_void_p, ctypes.c_long, ctypes.c_int, ctypes.c_void_p,
                                    ctypes.c_long, ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p]
            self._lib = lib

    @property
    def compiled(self) -> bool:
        return self._states is not None

    # -- input handling ---------------------------------------------------------------------
    def _states_array(self, X: np.ndarray) -> np.ndarray:
        X = np.ascontiguousarray(X, dtype=float)
        if X.ndim == 1:
            X = X[None, :]
        if X.ndim != 2 or X.shape[1] != self.n_in:
            raise ConfigError(f"{self.function.name()}: states must have shape (N, {self.n_in}), "
                              f"got {X.shape}")
        return X

    def _vm_matrices(self, X: np.ndarray) -> np.ndarray:
        """Dense (N, rows, cols) by the CasADi VM in chunks, through numpy buffers."""
        n = X.shape[0]
        rows, cols = self.shape
        out = np.empty((n, rows, cols))
        x = ca.MX.sym("x", self.n_in)
        dense = ca.Function("dense", [x], [ca.densify(self.function(x))])
        for start in range(0, n, _VM_CHUNK):
            block = np.ascontiguousarray(X[start:start + _VM_CHUNK])
            mapped = dense.map(block.shape[0])
            res = np.empty((block.shape[0], cols, rows))
            buf, run = mapped.buffer()
            buf.set_arg(0, block.data)  # type: ignore[call-arg]  # the binding takes the size
            buf.set_res(0, res.data)  # type: ignore[call-arg]  # the binding takes the size
            run()
            out[start:start + block.shape[0]] = res.transpose(0, 2, 1)
        return out

    def _run(self, X: np.ndarray, what: int) -> tuple[np.ndarray, np.ndarray]:
        n = X.shape[0]
        o1 = np.empty((n, *self.shape)) if what == 0 else np.empty(n)
        o2 = np.empty(n)
        assert self._states is not None  # the callers take the VM path when not compiled
        self._states(X.ctypes.data, n, what, o1.ctypes.data, o2.ctypes.data)
        return o1, o2

    # -- public API -------------------------------------------------------------------------
    def evaluate(self, X: np.ndarray) -> np.ndarray:
        """``M`` at each state: X (N, n_in) -> (N, rows, cols)."""
        X = self._states_array(X)
        if not self.compiled:
            return self._vm_matrices(X)
        return self._run(X, 0)[0]

    def evaluate_discard(self, X: np.ndarray) -> None:
        """Evaluate ``M`` at each state and keep nothing: the function's own cost inside the
        kernel, without writing (N, rows, cols) to memory (benchmarks)."""
        X = self._states_array(X)
        if self._states is None:
            self._vm_matrices(X)
            return
        self._states(X.ctypes.data, X.shape[0], 4, None, None)

    def singular_values(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Smallest and largest singular value of ``M`` at each state, each (N,).

        NaN where ``M`` has a non-finite entry (the function is undefined there).
        """
        X = self._states_array(X)
        if not self.compiled:
            return _svals_numpy(self._vm_matrices(X))
        return self._run(X, 1)

    def sigma_min(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Smallest singular value of ``M`` at each state and whether ``M`` is singular there
        (:mod:`ioext_pin.engine.conditioning`), each (N,); both NaN where ``M`` is undefined.

        Cheaper than :meth:`singular_values` (the kernel's certified sigma_min path, with the
        Jacobi SVD only where the certificate fails); the same values to ~1e-12 relative.
        """
        X = self._states_array(X)
        if not self.compiled:
            return _sigma_min_numpy(self._vm_matrices(X))
        return self._run(X, 3)

    def det(self, X: np.ndarray) -> np.ndarray:
        """Determinant of ``M`` (square outputs) at each state, (N,); NaN where undefined."""
        self._require_square()
        X = self._states_array(X)
        if not self.compiled:
            return _det_numpy(self._vm_matrices(X))
        return self._run(X, 2)[0]

    def metric(self, X: np.ndarray, name: str) -> np.ndarray:
        """``"sigma_min"``, ``"sigma_max"``, ``"cond"`` (sigma_max / sigma_min) or ``"det"``
        (absolute determinant) of ``M`` at each state (N,)."""
        if name == "det":
            return np.abs(self.det(X))
        if name == "sigma_min":
            return self.sigma_min(X)[0]
        return _svals_metric(*self.singular_values(X), name)

    def grid(self, x0: np.ndarray, ix: int, xs: np.ndarray, iy: int, ys: np.ndarray,
             name: str) -> np.ndarray:
        """Metric ``name`` on the grid ``x0`` with ``x[ix] = xs[i]``, ``x[iy] = ys[j]``.

        Returns an array of shape (len(ys), len(xs)) (row j = ``ys[j]``); the states are built
        inside the kernel, so no (N, n_in) array is allocated.
        """
        if name == "det":
            return np.abs(self.grid_det(x0, ix, xs, iy, ys))
        if name == "sigma_min":
            return self.grid_sigma_min(x0, ix, xs, iy, ys)[0]
        return _svals_metric(*self.grid_singular_values(x0, ix, xs, iy, ys), name)

    def grid_singular_values(self, x0: np.ndarray, ix: int, xs: np.ndarray, iy: int,
                             ys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Smallest and largest singular values on the grid of :meth:`grid`, each (ny, nx)."""
        return self._grid_run(x0, ix, xs, iy, ys, 1)

    def grid_sigma_min(self, x0: np.ndarray, ix: int, xs: np.ndarray, iy: int,
                       ys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`sigma_min` (values and singular flags) on the grid of :meth:`grid`, (ny, nx)."""
        return self._grid_run(x0, ix, xs, iy, ys, 3)

    def grid_det(self, x0: np.ndarray, ix: int, xs: np.ndarray, iy: int,
                 ys: np.ndarray) -> np.ndarray:
        """Signed determinant on the grid of :meth:`grid`, (ny, nx)."""
        self._require_square()
        return self._grid_run(x0, ix, xs, iy, ys, 2)[0]

    def _grid_run(self, x0: np.ndarray, ix: int, xs: np.ndarray, iy: int, ys: np.ndarray,
                  what: int) -> tuple[np.ndarray, np.ndarray]:
        x0 = np.ascontiguousarray(x0, dtype=float).reshape(-1)
        xs = np.ascontiguousarray(xs, dtype=float).reshape(-1)
        ys = np.ascontiguousarray(ys, dtype=float).reshape(-1)
        if x0.size != self.n_in or not (0 <= ix < self.n_in and 0 <= iy < self.n_in) or ix == iy:
            raise ConfigError(f"{self.function.name()}: bad grid (x0 size {x0.size}, "
                              f"coordinates {ix}, {iy})")
        shape = (ys.size, xs.size)
        if self._grid is None:  # not compiled
            X = np.repeat(x0[None, :], xs.size * ys.size, axis=0)
            X[:, ix] = np.tile(xs, ys.size)
            X[:, iy] = np.repeat(ys, xs.size)
            if what == 2:
                return self.det(X).reshape(shape), np.empty(0)
            if what == 3:
                smin, singular = self.sigma_min(X)
                return smin.reshape(shape), singular.reshape(shape)
            smin, smax = self.singular_values(X)
            return smin.reshape(shape), smax.reshape(shape)
        n = xs.size * ys.size
        o1, o2 = np.empty(n), np.empty(n)
        self._grid(x0.ctypes.data, ix, xs.ctypes.data, xs.size, iy, ys.ctypes.data, ys.size,
                   what, o1.ctypes.data, o2.ctypes.data)
        return o1.reshape(shape), o2.reshape(shape)

    def pair_singular_values(self, A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Smallest and largest singular values at every state ``[A[i]; B[j]]``, each
        (len(A), len(B)): e.g. A = operating states, B = parameters appended to them (the
        states are built inside the kernel, so no (len(A) len(B), n_in) array is allocated)."""
        A = np.ascontiguousarray(np.atleast_2d(A), dtype=float)
        B = np.ascontiguousarray(np.atleast_2d(B), dtype=float)
        if A.ndim != 2 or B.ndim != 2 or A.shape[1] + B.shape[1] != self.n_in or not A.shape[1]:
            raise ConfigError(f"{self.function.name()}: pairs need A (N, a) and B (M, b) with "
                              f"0 < a, a + b = {self.n_in}; got {A.shape} and {B.shape}")
        shape = (A.shape[0], B.shape[0])
        if not self.compiled:
            X = np.hstack([np.repeat(A, shape[1], axis=0), np.tile(B, (shape[0], 1))])
            smin, smax = self.singular_values(X)
            return smin.reshape(shape), smax.reshape(shape)
        o1, o2 = np.empty(shape), np.empty(shape)
        self._pairs(A.ctypes.data, shape[0], A.shape[1], B.ctypes.data, shape[1], 1,
                    o1.ctypes.data, o2.ctypes.data)
        return o1, o2

    def _require_square(self) -> None:
        if self.shape[0] != self.shape[1]:
            raise ConfigError(f"{self.function.name()}: det needs a square output, "
                              f"got {self.shape}")


def _svals_metric(smin: np.ndarray, smax: np.ndarray, name: str) -> np.ndarray:
    if name == "sigma_min":
        return smin
    if name == "sigma_max":
        return smax
    if name == "cond":
        return condition_number(smin, smax)  # NaN stays NaN (undefined)
    raise ConfigError(f"unknown metric {name!r} (sigma_min, sigma_max, cond, det)")


def _svals_numpy(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    bad = ~np.isfinite(M).all(axis=(1, 2))
    s = np.linalg.svd(np.where(bad[:, None, None], 0.0, M), compute_uv=False)
    s[bad] = np.nan
    return s[:, -1], s[:, 0]


def _sigma_min_numpy(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    smin, smax = _svals_numpy(M)
    return smin, np.where(np.isnan(smin), np.nan, singular_mask(smin, smax).astype(float))


def _det_numpy(M: np.ndarray) -> np.ndarray:
    bad = ~np.isfinite(M).all(axis=(1, 2))
    d = np.linalg.det(np.where(bad[:, None, None], 0.0, M))
    d[bad] = np.nan
    return d


def _verify(kernel: BatchKernel, seed: int = 12345) -> str | None:
    """Compare the compiled kernel with the CasADi VM on random states; None when they agree."""
    rng = np.random.default_rng(seed)
    lanes = kernel.isa.lanes if kernel.isa is not None else 1
    X = rng.uniform(-1.0, 1.0, (6 * lanes + 3, kernel.n_in))
    got = kernel.evaluate(X)
    ref = np.stack([np.array(ca.densify(kernel.function(x))) for x in X])
    finite = np.isfinite(ref)
    if not np.array_equal(finite, np.isfinite(got)):
        return "non-finite pattern differs from the CasADi VM"
    scale = np.maximum(np.abs(ref[finite]), 1.0)
    err = np.max(np.abs(got[finite] - ref[finite]) / scale, initial=0.0)
    return None if err < 1e-9 else f"differs from the CasADi VM by {err:.2e}"


_KERNELS: dict[str, BatchKernel] = {}


def _vm_kernel(fn: ca.Function, reason: str) -> BatchKernel:
    """The CasADi-VM evaluator of ``fn``, with the warning saying why."""
    warn_fallback(f"{reason}: batch evaluation runs in the CasADi virtual machine")
    return BatchKernel(fn, None)


def batch_kernel(fn: ca.Function) -> BatchKernel:
    """Compiled batch evaluator of ``fn`` (one dense vector input, one matrix output).

    The kernel is generated for the instruction set of
    :func:`~ioext_pin.instruction_set.instruction_set` (``$IOEXT_ISA`` or the CPU's), compiled and
    checked against the CasADi VM once per function and instruction set, then loaded from the
    cache (and memoised in the process). Falls back to the VM with a
    :class:`CodegenWarning` when no compiler exists or the function is not expandable to SX.
    """
    return start_batch_kernel(fn).finish()


class PendingKernel:
    """A batch kernel on its way (:func:`start_batch_kernel`): ``label`` names its compile when
    it is missing from the cache (None: nothing to compile), :meth:`finish` returns it."""

    def __init__(self, finish: Callable[[], BatchKernel], label: str | None = None,
                 worker: threading.Thread | None = None) -> None:
        self.label = label
        self._finish, self._worker = finish, worker

    def finish(self) -> BatchKernel:
        """Wait for the compiler (if it runs), then load, check and return the kernel."""
        if self._worker is not None:
            self._worker.join()
        return self._finish()


def start_batch_kernel(fn: ca.Function, announce: bool = True) -> PendingKernel:
    """:func:`batch_kernel` in two steps, so its compiler runs beside other work: the CasADi
    work (C source) here, the compiler (when the cache lacks the kernel) in a helper thread,
    the loading in :meth:`PendingKernel.finish`. ``announce``: the compile notice
    (:func:`ioext_pin.codegen.announce_compiles`) here; False when the caller announces it
    with the other kernels of its command (``label``)."""
    compiler = find_compiler()
    try:
        sx = _as_sx(fn)
    except _Unsupported as exc:
        return PendingKernel(functools.partial(_vm_kernel, fn, f"{fn.name()}: {exc}"))
    if compiler is None:
        return PendingKernel(functools.partial(
            _vm_kernel, sx, f"no C compiler found (set CC) for {fn.name()}"))
    isa = instruction_set()
    key = cache_key(sx, "batch", compiler, _opt_flags(isa), _kernel_id(isa))
    if key in _KERNELS:
        return PendingKernel(functools.partial(_KERNELS.__getitem__, key))
    prefix = f"ioext_batch_{key}"
    label = f"batch {fn.name()} {isa.name}"

    def build(path: Path, sources: KernelSources | None = None) -> None:
        began = time.perf_counter()
        _build_kernel(sx, prefix, path, compiler, isa, sources)
        record_compile_seconds(label, time.perf_counter() - began)

    def finish() -> BatchKernel:
        try:      # a verified cache entry (checksum sidecar), rebuilt when missing, damaged
            kernel = cached_load(f"{prefix}.so", build,          # or not loadable
                                 lambda path: BatchKernel(sx, path, isa))
        except _Unsupported as exc:
            return _vm_kernel(sx, f"{fn.name()}: {exc}")
        except (RuntimeError, OSError, AttributeError) as exc:
            return _vm_kernel(sx, f"compiling the batch kernel of {fn.name()} failed ({exc})")
        problem = _verify(kernel)
        if problem is not None:
            return _vm_kernel(sx, f"compiled batch kernel of {fn.name()} {problem}")
        _KERNELS[key] = kernel
        return kernel

    if is_cached(f"{prefix}.so"):
        return PendingKernel(finish)
    if announce:
        announce_compiles([(label, BATCH_COMPILE_SECONDS)])
    try:
        sources = _emit_source(sx, prefix, True, isa.lanes)       # CasADi: this thread only
    except _Unsupported:
        return PendingKernel(finish, label)                     # finish() says why

    def compile_here() -> None:       # the compiler only; a failure is finish()'s to report
        with contextlib.suppress(RuntimeError, OSError):
            cached_library(f"{prefix}.so", functools.partial(build, sources=sources))
    worker = threading.Thread(target=compile_here, name="ioext-batch-compile", daemon=True)
    worker.start()
    return PendingKernel(finish, label, worker)


def _kernel_id(isa: InstructionSet) -> str:
    """The generator's text and the block size: the ``extra`` of a kernel's cache key."""
    return f"{isa.name} lanes={isa.lanes}\n{_generator_id()}"


def _algebra_object(source: str, compiler: str, isa: InstructionSet) -> Path:
    """The cached object file of an algebra source (:class:`KernelSources`), built when missing."""
    flags = tuple(f for f in _opt_flags(isa) if f != "-shared") + ("-c",)
    key = cache_key([], "batch-algebra", compiler, flags, source)
    return cached_library(f"ioext_batch_algebra_{key}.o",
                          lambda path: build_library(source, path, compiler, flags, ()))


def _build_kernel(fn: ca.Function, prefix: str, target: Path, compiler: str,
                  isa: InstructionSet, simd_sources: KernelSources | None = None) -> None:
    """Build for ``isa`` with libmvec SIMD math when the toolchain has it, else with scalar libm
    calls; the output shape's algebra object (built once per shape, zero pattern and instruction
    set) is linked in. ``simd_sources``: the SIMD-math sources already generated (then only
    those are tried: no CasADi call, safe in a helper thread)."""
    variants = (((True, ("-lmvec", "-lm")),) if simd_sources is not None
                else ((True, ("-lmvec", "-lm")), (False, ("-lm",))))
    for simd_math, libs in variants:
        sources = simd_sources or _emit_source(fn, prefix, simd_math, isa.lanes)
        try:
            algebra = _algebra_object(sources.algebra, compiler, isa)
            build_library(sources.function, target, compiler, _opt_flags(isa),
                          (str(algebra), *libs))
            return
        except RuntimeError:
            if not simd_math or simd_sources is not None:
                raise
