"""Compiled inverse-dynamics kernels with exact derivatives, for fast solves.

From a symbolic torque function ``tau(q, qd, qdd)`` (the thesis's Eqs. 8-12 evaluated on CasADi
symbols), CasADi's algorithmic differentiation generates three per-sample functions:

* ``ptau(z)`` = tau, with ``z = (q, qd, qdd)``;
* ``pjac(z)`` = ``(tau, D)`` with ``D = d tau / d z``;
* ``pcurv(z, lambda)`` = ``S = d2 (lambda . tau) / d z2`` for a weight vector ``lambda`` (the
  curvature a Newton step needs, contracted as the solver uses it, never the full third-order
  tensor).

CasADi writes them as C; the loops of ``kernels.c`` (package data) apply them to every sample,
and the system C compiler builds both into a shared library once per model
(:mod:`pipeline.util.native`: cached under ``$PIPELINE_CACHE`` or ``~/.cache/pipeline``, keyed
by a hash of the source). The library exports the three functions, so that compiled code
elsewhere (the solver's SUMT stage, :mod:`pipeline.solvers.compiled`) calls them through
:meth:`Kernels.function_address` and :attr:`Kernels.function_sizes`. Where no compiler is
available the same functions run in CasADi's virtual machine, mapped over the samples: slower,
same numbers.

Array conventions are :mod:`pipeline.model.dynamics`'s: joint-first ``(n, N)`` states and torques, ``D``
of shape ``(n, 3, n, N)`` and ``S`` of shape ``(3, n, 3, n, N)``.
"""

from __future__ import annotations

import ctypes
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import casadi as ca
import numpy as np

from pipeline.util import native

# the cache's helpers, where callers found them before they moved to pipeline.util.native
checksum_path = native.checksum_path
_compiler = native.compiler

if hasattr(ca.GlobalOptions, "setNumpyMode"):
    ca.GlobalOptions.setNumpyMode(-1)  # numpy's sin/cos on symbols give symbols, silently

TorqueFn = Callable[[list, list, list], object]  # (q, qd, qdd) as lists of scalars -> n torques

LOOPS_SOURCE = Path(__file__).with_name("kernels.c")  # the sample loops (package data)
KEY_SOURCE = Path(__file__).with_name("library_key.c")  # the cache key of a library of generated code
FUNCTION_NAMES = ("ptau", "pjac", "pcurv")
# the define prefix of each function's work sizes in kernels.c
_SIZE_DEFINES = {"ptau": "TAU", "pjac": "JAC", "pcurv": "CURV"}
# CasADi's code generator options: its own defaults spelled out, because compiled code that
# calls the functions (pipeline/solvers/compiled/stage.h) relies on them
_CODEGEN = {"with_header": False, "casadi_real": "double", "casadi_int": "long long int"}

_FALLBACK = "they run in CasADi's virtual machine, several times slower"


def generated_code(functions: list[ca.Function], name: str) -> str:
    """CasADi's C code of ``functions``, as one file ``name``."""
    with tempfile.TemporaryDirectory() as d:
        cg = ca.CodeGenerator(name, _CODEGEN)
        for f in functions:
            cg.add(f)
        cg.generate(d + os.sep)
        return Path(d, name).read_text()


def compiled_functions(functions: list[ca.Function], name: str, what: str) -> list[ca.Function]:
    """``functions`` compiled to C (one cached library, through :mod:`pipeline.util.native`) and
    loaded back as CasADi functions of the same names, for numeric calls: ten times the speed of
    CasADi's virtual machine on large SX graphs. Without a compiler (or where the build fails)
    the functions themselves, after one warning. The loaded ones have no derivatives of their own:
    symbolic work (collocation) keeps the originals."""
    if native.require_compiler(_FALLBACK) is None:
        return functions
    recipe = native.Recipe.of(
        name, sources=[KEY_SOURCE], generated={f"{name}.c": generated_code(functions, f"{name}.c")}
    )
    path = native.build(recipe, what, _FALLBACK)
    if path is None:
        return functions
    try:
        return [ca.external(f.name(), str(path)) for f in functions]
    except RuntimeError as exc:
        native.warn_once(f"loading {what} {path} failed ({exc}): {_FALLBACK}")
        return functions


class KernelError(RuntimeError):
    """A compiled kernel reported a failure (its return code was not 0)."""


def _check_code(code: int, what: str) -> None:
    if code != 0:
        raise KernelError(f"the compiled kernel {what} failed (return code {code})")


class Kernels:
    """Torques, first derivatives and contracted second derivatives over many samples."""

    def __init__(self, name: str, n: int, torque: TorqueFn, compile_c: bool = True, label: str | None = None):
        self.n = n
        self.label = label  # the model's file name, for the first compile's notice
        nz = 3 * n
        z = ca.SX.sym("z", nz)
        lam = ca.SX.sym("lam", n)
        q, qd, qdd = ([z[d * n + i] for i in range(n)] for d in range(3))
        raw = torque(q, qd, qdd)
        tau = ca.vertcat(*[raw[i] for i in range(n)])
        D = ca.densify(ca.jacobian(tau, z))
        S = ca.densify(ca.hessian(ca.dot(lam, tau), z)[0])
        self._f = [
            ca.Function("ptau", [z], [tau]),
            ca.Function("pjac", [z], [tau, D]),
            ca.Function("pcurv", [z, lam], [S]),
        ]
        self.backend = "casadi-vm"
        self._lib = None
        if compile_c:
            self._lib = self._build_library(name)
            if self._lib is not None:
                self.backend = "c"
        self._maps: dict[tuple[int, int], ca.Function] = {}

    # -- building ----------------------------------------------------------------------------
    @property
    def function_sizes(self) -> dict[str, tuple[int, int, int, int]]:
        """Each generated function's work sizes as CasADi reports them: (arg, res, iw, w)."""
        return {f.name(): (f.sz_arg(), f.sz_res(), f.sz_iw(), f.sz_w()) for f in self._f}

    def _generated_code(self) -> str:
        """CasADi's C code of the three functions (generated, not a literal: it is the model)."""
        return generated_code(self._f, "kernels.c")

    def recipe(self, name: str) -> native.Recipe:
        """What goes into the model's library: the generated functions and the sample loops,
        sizes as defines."""
        defines: dict[str, int] = {"NT": self.n, "NZ": 3 * self.n}
        for fname, (arg, res, iw, w) in self.function_sizes.items():
            p = _SIZE_DEFINES[fname]
            defines |= {f"{p}_ARG": arg, f"{p}_RES": res, f"{p}_IW": iw, f"{p}_W": w}
        return native.Recipe.of(
            name, sources=[LOOPS_SOURCE], generated={"casadi.c": self._generated_code()}, defines=defines
        )

    def _build_library(self, name: str) -> ctypes.CDLL | None:
        if native.require_compiler(_FALLBACK) is None:  # before generating code none can compile
            return None
        # a first compile logs its notice (the command line names the model and shows it)
        notice = f"the dynamics kernels of {self.label or f'a {self.n}-joint model'}"
        lib = native.load(self.recipe(name), "the compiled dynamics kernels", _FALLBACK, notice)
        if lib is None:
            return None
        p = ctypes.POINTER(ctypes.c_double)
        lib.pipeline_tau.argtypes = [ctypes.c_long, p, p]
        lib.pipeline_jac.argtypes = [ctypes.c_long, p, p, p]
        lib.pipeline_curv.argtypes = [ctypes.c_long, p, p, p]
        return lib

    @property
    def compiled(self) -> bool:
        """Whether the kernels run as compiled code (a C compiler built them)."""
        return self._lib is not None

    @property
    def has_solver(self) -> bool:
        """The old name of :attr:`compiled` (whether compiled code can call the kernels; the
        compiled solver itself: :func:`pipeline.solvers.compiled.available`)."""
        return self.compiled

    def function_address(self, name: str) -> int:
        """The address of the compiled function ``name`` (one of :data:`FUNCTION_NAMES`), for
        compiled code to call; valid while this object lives (it keeps the library loaded)."""
        if self._lib is None:
            raise KernelError("the kernels are not compiled")
        if name not in FUNCTION_NAMES:
            raise ValueError(f"unknown kernel {name!r}: expected one of {', '.join(FUNCTION_NAMES)}")
        return ctypes.cast(getattr(self._lib, name), ctypes.c_void_p).value

    def _mapped(self, which: int, N: int) -> ca.Function:
        key = (which, N)
        if key not in self._maps:
            self._maps[key] = self._f[which].map(N)
        return self._maps[key]

    # -- evaluation --------------------------------------------------------------------------
    @staticmethod
    def _stack(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """(N, 3n) C-contiguous: each sample's (q, qd, qdd)."""
        return np.ascontiguousarray(np.concatenate([q, qd, qdd], axis=0).T, dtype=float)

    @staticmethod
    def _ptr(a: np.ndarray):
        return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))

    def torque(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        Z = self._stack(q, qd, qdd)
        N = Z.shape[0]
        if self._lib is not None:
            out = np.empty((N, self.n))
            _check_code(self._lib.pipeline_tau(N, self._ptr(Z), self._ptr(out)), "tau")
            return out.T
        return np.array(self._mapped(0, N)(Z.T)).reshape(self.n, N)

    def jacobian(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = self.n
        Z = self._stack(q, qd, qdd)
        N = Z.shape[0]
        if self._lib is not None:
            tau = np.empty((N, n))
            D = np.empty((N, 3 * n, n))  # per sample: column-major n x 3n
            _check_code(self._lib.pipeline_jac(N, self._ptr(Z), self._ptr(tau), self._ptr(D)), "jac")
            return tau.T, D.reshape(N, 3, n, n).transpose(3, 1, 2, 0)
        tau, D = self._mapped(1, N)(Z.T)
        D = np.array(D).reshape(n, N, 3, n)  # map concatenates the n x 3n blocks horizontally
        return np.array(tau).reshape(n, N), D.transpose(0, 2, 3, 1)

    def curvature(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """S[d, l, e, m, k] = sum_i lam[i, k] d2 tau_i / dz_{d,l} dz_{e,m} at sample k."""
        n = self.n
        Z = self._stack(q, qd, qdd)
        N = Z.shape[0]
        L = np.ascontiguousarray(np.asarray(lam, dtype=float).T)
        if self._lib is not None:
            S = np.empty((N, 3 * n, 3 * n))
            _check_code(self._lib.pipeline_curv(N, self._ptr(Z), self._ptr(L), self._ptr(S)), "curv")
        else:
            S = np.array(self._mapped(2, N)(Z.T, L.T)).reshape(3 * n, N, 3 * n).transpose(1, 2, 0)
        # column-major per sample; S is symmetric, so the order of the two z indices is immaterial
        return S.reshape(N, 3, n, 3, n).transpose(1, 2, 3, 4, 0)
