"""Compiled CasADi functions: C code generation, the machine's C compiler and a build cache.

Two products, both cached on disk by a SHA-256 of the function's serialization (plus the
generator, the compiler and the CPU) under ``$IOEXT_CACHE`` or ``~/.cache/ioext-pin``:

- :func:`compile_function` -- CasADi's own C code generator + ``gcc``, loaded back with
  :func:`casadi.external`: a drop-in :class:`casadi.Function` with the same signature.
- :func:`batch_kernel` -- a :class:`BatchKernel` that evaluates a matrix-valued SX function of
  one vector input on many states at once, and its singular values / determinant, without any
  array passing through ``casadi.DM``. Its C source is emitted here from the function's SX
  instructions as one loop over ``LANES`` states that GCC vectorises (``#pragma omp simd``, glibc
  ``libmvec`` for sin/cos/exp/log), followed by a vectorised column-pivoted Householder QR and a
  one-sided Jacobi SVD (Hestenes) of R^T that gives every singular value to high relative accuracy. It is loaded with :mod:`ctypes` and
  called on numpy buffers.

Without a compiler (or for a function that cannot be expanded to SX) both fall back to the CasADi
virtual machine with a :class:`CodegenWarning`; the batch fallback goes through
``Function.map(...).buffer()`` on numpy memory and ``numpy.linalg``. Concurrent processes share
the cache safely: every artefact is built in a private temporary directory and published with
:func:`os.replace`.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import inspect
import os
import platform as _platform
import shutil
import subprocess
import tempfile
import warnings
from collections.abc import Sequence
from pathlib import Path

import casadi as ca
import numpy as np

from ioext_pin.errors import ConfigError

__all__ = [
    "CodegenWarning",
    "BatchKernel",
    "cache_directory",
    "find_compiler",
    "compile_function",
    "batch_kernel",
    "LANES",
]

#: States processed together by one SIMD block of the batch kernel (8 doubles = one AVX-512 word).
LANES = 8
#: -fno-builtin-sin/cos: otherwise GCC fuses sin(a), cos(a) into a scalar sincos and the loop
#: no longer vectorises.
#: -mprefer-vector-width=256: measured faster than 512-bit vectors on AMD Zen 4 (double-pumped).
_OPT_FLAGS = ("-O3", "-march=native", "-mprefer-vector-width=256", "-fno-math-errno",
              "-fno-builtin-sin", "-fno-builtin-cos", "-fopenmp-simd", "-fPIC", "-shared")
#: Flags of :func:`compile_function`. ``-march=native`` code only runs on this CPU model, hence
#: the CPU fingerprint in every cache key; ``-ffp-contract=off`` forbids fused multiply-adds, so
#: the results stay bit-identical to a portable ``-O2`` build (the fallback when these fail).
_FUNCTION_FLAGS = ("-O3", "-march=native", "-ffp-contract=off", "-fno-math-errno", "-fPIC",
                   "-shared")
_PORTABLE_FLAGS = ("-O2", "-fPIC", "-shared")
_VM_CHUNK = 1 << 15


class CodegenWarning(RuntimeWarning):
    """Compiled code is unavailable and the (much slower) CasADi virtual machine is used."""


def cache_directory() -> Path:
    """Directory of compiled artefacts: ``$IOEXT_CACHE`` or ``~/.cache/ioext-pin`` (created)."""
    root = os.environ.get("IOEXT_CACHE") or os.path.join(Path.home(), ".cache", "ioext-pin")
    path = Path(root).expanduser()
    path.mkdir(parents=True, exist_ok=True)
    return path


def find_compiler() -> str | None:
    """Path of the C compiler (``$CC``, else ``gcc``, else ``cc``), or None when there is none."""
    candidates = [os.environ["CC"]] if os.environ.get("CC") else ["gcc", "cc"]
    for name in candidates:
        found = shutil.which(name)
        if found:
            return found
    return None


@functools.cache
def _toolchain_id(compiler: str) -> str:
    """Compiler version and CPU model: part of every cache key (``-march=native`` code)."""
    try:
        version = subprocess.run([compiler, "--version"], capture_output=True, text=True,
                                 timeout=30).stdout.splitlines()[:1]
    except (OSError, subprocess.SubprocessError):
        version = []
    return f"{compiler}|{''.join(version)}|{_cpu_fingerprint()}|casadi {ca.__version__}"


def _cpu_fingerprint() -> str:
    """CPU model and a digest of its instruction-set flags (what ``-march=native`` targets)."""
    fields: dict[str, str] = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            fields.setdefault(key.strip(), value.strip())
    except OSError:
        pass
    model = fields.get("model name") or _platform.processor() or _platform.machine()
    flags = " ".join(sorted((fields.get("flags") or fields.get("Features", "")).split()))
    return f"{model}|{hashlib.sha256(flags.encode()).hexdigest()[:16]}"


def _cache_key(fn: ca.Function, kind: str, compiler: str, flags: Sequence[str],
               extra: str = "") -> str:
    digest = hashlib.sha256()
    for part in (fn.serialize().encode(), kind.encode(), _toolchain_id(compiler).encode(),
                 " ".join(flags).encode(), extra.encode()):
        digest.update(part)
        digest.update(b"\0")
    return digest.hexdigest()[:24]


def _build(source: str, target: Path, compiler: str, flags: Sequence[str],
           libs: Sequence[str]) -> None:
    """Compile ``source`` into the shared library ``target`` atomically (temp dir + replace)."""
    with tempfile.TemporaryDirectory(dir=target.parent, prefix=".build-") as tmp:
        c_file = Path(tmp) / (target.stem + ".c")
        c_file.write_text(source)
        so_tmp = Path(tmp) / target.name
        proc = subprocess.run([compiler, *flags, str(c_file), "-o", str(so_tmp), *libs],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(proc.stderr.strip().splitlines()[-1] if proc.stderr.strip()
                               else f"{compiler} failed with exit code {proc.returncode}")
        os.replace(so_tmp, target)


def _warn(message: str) -> None:
    warnings.warn(message, CodegenWarning, stacklevel=3)


def compile_function(fn: ca.Function) -> ca.Function:
    """Compile ``fn`` to C and load it back: the same signature, evaluated by native code.

    Parameters
    ----------
    fn : any CasADi Function that supports code generation.

    Returns
    -------
    casadi.Function
        An external Function backed by a cached shared library, or ``fn`` itself (with a
        :class:`CodegenWarning`) when no C compiler is available or compilation fails.
    """
    compiler = find_compiler()
    if compiler is None:
        _warn(f"no C compiler found (set CC): {fn.name()} runs in the CasADi virtual machine")
        return fn
    key = _cache_key(fn, "casadi-codegen", compiler, _FUNCTION_FLAGS)
    target = cache_directory() / f"{fn.name()}_{key}.so"
    if not target.exists():
        generator = ca.CodeGenerator(f"{fn.name()}_{key}.c", {"with_header": False})
        generator.add(fn)
        source = generator.dump()
        try:
            try:
                _build(source, target, compiler, _FUNCTION_FLAGS, ("-lm",))
            except RuntimeError:                 # e.g. a compiler without -march=native
                _build(source, target, compiler, _PORTABLE_FLAGS, ("-lm",))
        except RuntimeError as exc:
            _warn(f"compiling {fn.name()} failed ({exc}): using the CasADi virtual machine")
            return fn
    return ca.external(fn.name(), str(target))


# --------------------------------------------------------------------------------------------
# Batch kernel: SX instructions -> one SIMD loop over LANES states, then a vectorised SVD.
# --------------------------------------------------------------------------------------------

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

_KERNEL_TEMPLATE = r"""
/* Generated by ioext_pin.codegen from CasADi function '@NAME@'. Do not edit. */
#include <math.h>
#include <string.h>
#if defined(__AVX512F__)
#include <immintrin.h>
#endif
@SIMD_DECLS@
#define L @LANES@
#define NIN @NIN@
#define NR @NR@
#define NC @NC@
#define NK @NK@   /* columns of the Jacobi matrix: the smaller dimension */
#define NM @NM@   /* rows of the Jacobi matrix: the larger dimension */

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
#define SIGN_BIT ((vl){0} + (long)0x8000000000000000UL)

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

static inline int any_lane(vl m) {
  long r = 0;
  for (int l = 0; l < L; ++l) r |= m[l];
  return r != 0;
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

/* Householder QR with column pivoting of every lane's matrix, A P = Q R, replacing the columns
   by those of R^T (same singular values). Jacobi on R^T converges in fewer sweeps (Drmac and
   Veselic, 2008). Pivoting swaps, lane by lane, the largest remaining column into place. */
static void qr_precondition(vd a[NK][NM]) {
  vd nr[NK], alpha[NK];
  for (int j = 0; j < NK; ++j) {
    nr[j] = a[j][0] * a[j][0];
    for (int m = 1; m < NM; ++m) nr[j] += a[j][m] * a[j][m];
  }
  for (int k = 0; k < NK; ++k) {
    for (int j = k + 1; j < NK; ++j) {
      vl sw = nr[j] > nr[k];
      for (int m = 0; m < NM; ++m) {
        vd x = a[k][m], y = a[j][m];
        a[k][m] = vblend(sw, y, x);
        a[j][m] = vblend(sw, x, y);
      }
      vd x = nr[k], y = nr[j];
      nr[k] = vblend(sw, y, x);
      nr[j] = vblend(sw, x, y);
    }
    vd sig = a[k][k] * a[k][k];
    for (int m = k + 1; m < NM; ++m) sig += a[k][m] * a[k][m];
    vd root = sig * vrsqrt(sig + 1e-300);
    alpha[k] = (vd)((vl)root ^ ((vl)a[k][k] & SIGN_BIT) ^ SIGN_BIT);   /* -sign(a_kk) |.| */
    vd beta = 1.0 / (sig - a[k][k] * alpha[k] + 1e-300);                  /* 2 / v'v */
    a[k][k] -= alpha[k];                                                  /* v = a[k][k:] */
    for (int j = k + 1; j < NK; ++j) {
      vd t = a[k][k] * a[j][k];
      for (int m = k + 1; m < NM; ++m) t += a[k][m] * a[j][m];
      t *= beta;
      for (int m = k; m < NM; ++m) a[j][m] -= t * a[k][m];
      nr[j] -= a[j][k] * a[j][k];
    }
  }
  vd r[NK][NM];
  for (int i = 0; i < NK; ++i)
    for (int m = 0; m < NM; ++m)
      r[i][m] = m < i || m >= NK ? (vd){0} : m == i ? alpha[i] : a[m][i];
  memcpy(a, r, sizeof r);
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

/* Extreme singular values of each lane's matrix (the final column norms); NaN if the matrix has
   a non-finite entry. */
static void block_svals(double u[NK][NM][L], double* smin, double* smax) {
  vd a[NK][NM], nrm[NK];
  double bad[L];
  for (int l = 0; l < L; ++l) {
    double s = 0.0;
    for (int i = 0; i < NK; ++i) for (int k = 0; k < NM; ++k) s += u[i][k][l] * 0.0;
    bad[l] = s;                                    /* 0, or NaN for inf/NaN entries */
    if (s != 0.0) for (int i = 0; i < NK; ++i) for (int k = 0; k < NM; ++k) u[i][k][l] = 0.0;
  }
  memcpy(a, u, sizeof a);
  qr_precondition(a);
  column_norms(a, nrm);
  for (int sw = 0; sw < 60; ++sw) {
    if (!sweep(a, nrm)) break;
    if (sw % 4 == 3) column_norms(a, nrm);         /* refresh the updated norms */
  }
  column_norms(a, nrm);
  for (int l = 0; l < L; ++l) {
    double lo = nrm[0][l], hi = nrm[0][l];
    for (int i = 1; i < NK; ++i) {
      lo = nrm[i][l] < lo ? nrm[i][l] : lo;
      hi = nrm[i][l] > hi ? nrm[i][l] : hi;
    }
    smin[l] = sqrt(lo) + bad[l];
    smax[l] = sqrt(hi) + bad[l];
  }
}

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

static void emit(double u[NK][NM][L], long b, long n, int what, double* o1, double* o2) {
  int m = n - b < L ? (int)(n - b) : L;
  if (what == 0) {                          /* dense matrices, row-major (n, NR, NC) */
    for (int l = 0; l < m; ++l)
      for (int r = 0; r < NR; ++r) for (int c = 0; c < NC; ++c)
        o1[(b + l) * NR * NC + r * NC + c] = NR >= NC ? u[c][r][l] : u[r][c][l];
  } else if (what == 1) {                   /* smallest and largest singular values */
    double smin[L], smax[L];
    block_svals(u, smin, smax);
    for (int l = 0; l < m; ++l) { o1[b + l] = smin[l]; o2[b + l] = smax[l]; }
  } else {                                  /* determinant */
    for (int l = 0; l < m; ++l) o1[b + l] = lane_det(u, l);
  }
}

int @PREFIX@_states(const double* X, long n, int what, double* o1, double* o2) {
  double u[NK][NM][L], pad[L * NIN];
  for (long b = 0; b < n; b += L) {
    block_eval(block_states(X, n, b, pad), u);
    emit(u, b, n, what, o1, o2);
  }
  return 0;
}

int @PREFIX@_grid(const double* x0, int ix, const double* xs, long nx, int iy,
                  const double* ys, long ny, int what, double* o1, double* o2) {
  double u[NK][NM][L], pad[L * NIN];
  long n = nx * ny;
  for (long b = 0; b < n; b += L) {
    block_eval(grid_states(x0, ix, xs, nx, iy, ys, n, b, pad), u);
    emit(u, b, n, what, o1, o2);
  }
  return 0;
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
    if fn.is_a("SXFunction"):
        return fn
    try:
        return fn.expand()
    except RuntimeError as exc:
        raise _Unsupported(f"cannot expand to SX ({str(exc).splitlines()[0]})") from exc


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
    """The kernel generator's own text (C template and emitters): part of the cache key."""
    parts = [_KERNEL_TEMPLATE] + [inspect.getsource(f) for f in (_round_robin, _sweep_rounds,
                                                                 _emit_source, _c_literal)]
    return "\n".join(parts + [repr(sorted(_UNARY.items())), repr(sorted(_BINARY.items()))])


def _emit_source(fn: ca.Function, prefix: str, simd_math: bool) -> str:
    """C source of the batch kernel of the SX function ``fn`` (see :data:`_KERNEL_TEMPLATE`)."""
    nr, nc = fn.size1_out(0), fn.size2_out(0)
    transpose = nr < nc
    rows, cols = fn.sparsity_out(0).get_triplet()
    dest = [f"u[{r}][{c}][l]" if transpose else f"u[{c}][{r}][l]" for r, c in zip(rows, cols)]
    filled = set(zip(rows, cols))
    body = [f"    {'u[%d][%d][l]' % ((r, c) if transpose else (c, r))} = 0.0;"
            for c in range(nc) for r in range(nr) if (r, c) not in filled]
    for k in range(fn.n_instructions()):
        op, ins, outs = fn.instruction_id(k), fn.instruction_input(k), fn.instruction_output(k)
        if op == ca.OP_INPUT:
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
    replacements = {
        "@NAME@": fn.name(), "@PREFIX@": prefix, "@LANES@": str(LANES),
        "@NIN@": str(fn.nnz_in(0)), "@NR@": str(nr), "@NC@": str(nc),
        "@NK@": str(min(nr, nc)), "@NM@": str(max(nr, nc)),
        "@WORK@": ", ".join(f"w{i}" for i in range(n_work)), "@BODY@": "\n".join(body),
        "@SIMD_DECLS@": decls if simd_math else "",
        "@ROUNDS@": _sweep_rounds(min(nr, nc)),
    }
    source = _KERNEL_TEMPLATE
    for key, value in replacements.items():
        source = source.replace(key, value)
    return source


class BatchKernel:
    """Many-state evaluation of a matrix function ``M(x)`` and of its conditioning metrics.

    Built by :func:`batch_kernel`. ``compiled`` says whether native code is used (else the CasADi
    virtual machine through ``Function.buffer`` and ``numpy.linalg``; same results, slower).

    Attributes
    ----------
    function : the (SX) CasADi Function, one dense vector input of size ``n_in``.
    shape : (rows, cols) of its output.
    compiled : True when the generated C kernel is loaded.
    library : path of the shared library, or None.
    """

    def __init__(self, function: ca.Function, library: Path | None) -> None:
        self.function = function
        self.n_in = int(function.nnz_in(0))
        self.shape = (int(function.size1_out(0)), int(function.size2_out(0)))
        self.library = library
        self._states = self._grid = None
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
            buf.set_arg(0, memoryview(block))
            buf.set_res(0, memoryview(res))
            run()
            out[start:start + block.shape[0]] = res.transpose(0, 2, 1)
        return out

    def _run(self, X: np.ndarray, what: int) -> tuple[np.ndarray, np.ndarray]:
        n = X.shape[0]
        o1 = np.empty((n, *self.shape)) if what == 0 else np.empty(n)
        o2 = np.empty(n)
        self._states(X.ctypes.data, n, what, o1.ctypes.data, o2.ctypes.data)
        return o1, o2

    # -- public API -------------------------------------------------------------------------
    def evaluate(self, X: np.ndarray) -> np.ndarray:
        """``M`` at each state: X (N, n_in) -> (N, rows, cols)."""
        X = self._states_array(X)
        if not self.compiled:
            return self._vm_matrices(X)
        return self._run(X, 0)[0]

    def singular_values(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Smallest and largest singular value of ``M`` at each state, each (N,).

        NaN where ``M`` has a non-finite entry (the function is undefined there).
        """
        X = self._states_array(X)
        if not self.compiled:
            return _svals_numpy(self._vm_matrices(X))
        return self._run(X, 1)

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
        return _svals_metric(*self.singular_values(X), name)

    def grid(self, x0: np.ndarray, ix: int, xs: np.ndarray, iy: int, ys: np.ndarray,
             name: str) -> np.ndarray:
        """Metric ``name`` on the grid ``x0`` with ``x[ix] = xs[i]``, ``x[iy] = ys[j]``.

        Returns an array of shape (len(ys), len(xs)) (row j = ``ys[j]``); the states are built
        inside the kernel, so no (N, n_in) array is allocated.
        """
        if name == "det":
            return np.abs(self.grid_det(x0, ix, xs, iy, ys))
        return _svals_metric(*self.grid_singular_values(x0, ix, xs, iy, ys), name)

    def grid_singular_values(self, x0: np.ndarray, ix: int, xs: np.ndarray, iy: int,
                             ys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Smallest and largest singular values on the grid of :meth:`grid`, each (ny, nx)."""
        return self._grid_run(x0, ix, xs, iy, ys, 1)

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
        if not self.compiled:
            X = np.repeat(x0[None, :], xs.size * ys.size, axis=0)
            X[:, ix] = np.tile(xs, ys.size)
            X[:, iy] = np.repeat(ys, xs.size)
            if what == 2:
                return self.det(X).reshape(shape), np.empty(0)
            smin, smax = self.singular_values(X)
            return smin.reshape(shape), smax.reshape(shape)
        n = xs.size * ys.size
        o1, o2 = np.empty(n), np.empty(n)
        self._grid(x0.ctypes.data, ix, xs.ctypes.data, xs.size, iy, ys.ctypes.data, ys.size,
                   what, o1.ctypes.data, o2.ctypes.data)
        return o1.reshape(shape), o2.reshape(shape)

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
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(smin == 0.0, np.inf, smax / smin)  # NaN stays NaN (undefined)
    raise ConfigError(f"unknown metric {name!r} (sigma_min, sigma_max, cond, det)")


def _svals_numpy(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    bad = ~np.isfinite(M).all(axis=(1, 2))
    s = np.linalg.svd(np.where(bad[:, None, None], 0.0, M), compute_uv=False)
    s[bad] = np.nan
    return s[:, -1], s[:, 0]


def _det_numpy(M: np.ndarray) -> np.ndarray:
    bad = ~np.isfinite(M).all(axis=(1, 2))
    d = np.linalg.det(np.where(bad[:, None, None], 0.0, M))
    d[bad] = np.nan
    return d


def _verify(kernel: BatchKernel, seed: int = 12345) -> str | None:
    """Compare the compiled kernel with the CasADi VM on random states; None when they agree."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1.0, 1.0, (3 * LANES + 3, kernel.n_in))
    got = kernel.evaluate(X)
    ref = np.stack([np.array(ca.densify(kernel.function(x))) for x in X])
    finite = np.isfinite(ref)
    if not np.array_equal(finite, np.isfinite(got)):
        return "non-finite pattern differs from the CasADi VM"
    scale = np.maximum(np.abs(ref[finite]), 1.0)
    err = np.max(np.abs(got[finite] - ref[finite]) / scale, initial=0.0)
    return None if err < 1e-9 else f"differs from the CasADi VM by {err:.2e}"


_KERNELS: dict[str, BatchKernel] = {}


def batch_kernel(fn: ca.Function) -> BatchKernel:
    """Compiled batch evaluator of ``fn`` (one dense vector input, one matrix output).

    The kernel is generated, compiled and checked against the CasADi VM once per function and
    machine, then loaded from the cache (and memoised in the process). Falls back to the VM with a
    :class:`CodegenWarning` when no compiler exists or the function is not expandable to SX.
    """
    compiler = find_compiler()
    try:
        sx = _as_sx(fn)
    except _Unsupported as exc:
        _warn(f"{fn.name()}: {exc}: batch evaluation runs in the CasADi virtual machine")
        return BatchKernel(fn, None)
    if compiler is None:
        _warn(f"no C compiler found (set CC): batch evaluation of {fn.name()} runs in the "
              "CasADi virtual machine")
        return BatchKernel(sx, None)
    key = _cache_key(sx, "batch", compiler, _OPT_FLAGS, _generator_id())
    if key in _KERNELS:
        return _KERNELS[key]
    prefix = f"ioext_batch_{key}"
    target = cache_directory() / f"{prefix}.so"
    if not target.exists():
        try:
            _build_kernel(sx, prefix, target, compiler)
        except _Unsupported as exc:
            _warn(f"{fn.name()}: {exc}: batch evaluation runs in the CasADi virtual machine")
            return BatchKernel(sx, None)
        except RuntimeError as exc:
            _warn(f"compiling the batch kernel of {fn.name()} failed ({exc}): using the CasADi "
                  "virtual machine")
            return BatchKernel(sx, None)
    kernel = BatchKernel(sx, target)
    problem = _verify(kernel)
    if problem is not None:
        _warn(f"compiled batch kernel of {fn.name()} {problem}: using the CasADi virtual machine")
        return BatchKernel(sx, None)
    _KERNELS[key] = kernel
    return kernel


def _build_kernel(fn: ca.Function, prefix: str, target: Path, compiler: str) -> None:
    """Build with libmvec SIMD math when the toolchain has it, else with scalar libm calls."""
    try:
        _build(_emit_source(fn, prefix, simd_math=True), target, compiler, _OPT_FLAGS,
               ("-lmvec", "-lm"))
    except RuntimeError:
        _build(_emit_source(fn, prefix, simd_math=False), target, compiler, _OPT_FLAGS, ("-lm",))
