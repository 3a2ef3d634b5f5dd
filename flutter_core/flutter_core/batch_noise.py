"""Per-lane noise streams: numpy's ``Generator(PCG64(seed)).standard_normal``, compiled.

Every lane must draw exactly the scalar plant's stream for its seed. numpy's generator does
that at about 20 ns per normal on this machine (its raw PCG64 output costs 2.5 ns); with two
normals per sample that was a third of a batch step. This module runs the same two
algorithms in a numba kernel over all lanes:

* **PCG64** (numpy's ``PCG64``, the XSL-RR output of the 128-bit LCG): the state is taken
  from ``PCG64(seed).state`` (numpy's own seeding through ``SeedSequence``); one draw is
  ``state <- state * M + inc`` (mod 2^128), then ``rotr64(hi ^ lo, hi >> 58)``.
* **ziggurat** (numpy's ``random_standard_normal``) with numpy's tables, as numba ships
  them (``numba.np.random._constants``, numba's port of numpy's generator).

``test_batch_kernels`` checks the streams against numpy's element for element, over enough
draws to pass through the ziggurat's tail and wedge branches.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic
from numba.np.random import _constants as _zig
from numpy.random import PCG64
from numpy.typing import NDArray

from .batch_kernels import RUNNING

__all__ = ["NoiseStreams", "fill_standard_normal", "pcg64_states"]

_MULT_HI = np.uint64(0x2360ED051FC65DA4)
_MULT_LO = np.uint64(0x4385DF649FCCF645)
_S58 = np.uint64(58)
_S63 = np.uint64(63)
_S11 = np.uint64(11)
_S8 = np.uint64(8)
_S1 = np.uint64(1)
_ONE = np.uint64(1)
_IDX = np.uint64(0xFF)
_MANT = np.uint64(0x000FFFFFFFFFFFFF)
_KI = _zig.ki_double
_WI = _zig.wi_double
_FI = _zig.fi_double
_NOR_R = _zig.ziggurat_nor_r
_NOR_INV_R = _zig.ziggurat_nor_inv_r
_TO_DOUBLE = 1.0 / 9007199254740992.0


def pcg64_states(seeds: Sequence[int]) -> NDArray[np.uint64]:
    """``(state_hi, state_lo, inc_hi, inc_lo)`` of ``PCG64(seed)`` for every seed."""
    out = np.empty((len(seeds), 4), dtype=np.uint64)
    mask = (1 << 64) - 1
    for k, seed in enumerate(seeds):
        st = PCG64(int(seed)).state["state"]
        s, inc = int(st["state"]), int(st["inc"])
        out[k] = (s >> 64, s & mask, inc >> 64, inc & mask)
    return out


@intrinsic
def _mulhi(typingctx: object, a: types.Type, b: types.Type) -> tuple | None:
    """High 64 bits of the 128-bit product ``a * b`` of two uint64 (one LLVM i128 multiply)."""
    if a != types.uint64 or b != types.uint64:
        return None

    def codegen(context: object, builder: ir.IRBuilder, signature: object, args: list) -> object:
        wide = ir.IntType(128)
        prod = builder.mul(builder.zext(args[0], wide), builder.zext(args[1], wide))
        return builder.trunc(builder.lshr(prod, ir.Constant(wide, 64)), ir.IntType(64))

    return types.uint64(types.uint64, types.uint64), codegen


@njit(cache=True, inline="always")
def _next_uint64(st: np.ndarray, k: int) -> np.uint64:
    """One PCG64 draw of lane ``k`` (``st[k] = (state_hi, state_lo, inc_hi, inc_lo)``)."""
    hi, lo = st[k, 0], st[k, 1]
    new_lo = lo * _MULT_LO
    new_hi = _mulhi(lo, _MULT_LO) + hi * _MULT_LO + lo * _MULT_HI
    lo2 = new_lo + st[k, 3]
    carry = _ONE if lo2 < new_lo else np.uint64(0)
    hi2 = new_hi + st[k, 2] + carry
    st[k, 0], st[k, 1] = hi2, lo2
    rot = hi2 >> _S58
    v = hi2 ^ lo2
    return (v >> rot) | (v << ((np.uint64(64) - rot) & _S63))


@njit(cache=True, inline="always")
def _next_double(st: np.ndarray, k: int) -> float:
    return float(_next_uint64(st, k) >> _S11) * _TO_DOUBLE


@njit(cache=True)
def _standard_normal(st: np.ndarray, k: int) -> float:
    """numpy's ``random_standard_normal`` (ziggurat) on lane ``k``'s PCG64."""
    while True:
        r = _next_uint64(st, k)
        idx = np.intp(r & _IDX)
        r = r >> _S8
        sign = r & _S1
        rabs = (r >> _S1) & _MANT
        x = float(rabs) * _WI[idx]
        if sign == _ONE:
            x = -x
        if rabs < _KI[idx]:
            return x
        if idx == 0:
            while True:
                xx = -_NOR_INV_R * np.log1p(-_next_double(st, k))
                yy = -np.log1p(-_next_double(st, k))
                if yy + yy > xx * xx:
                    if (rabs >> _S8) & _S1:
                        return -(_NOR_R + xx)
                    return _NOR_R + xx
        elif (_FI[idx - 1] - _FI[idx]) * _next_double(st, k) + _FI[idx] < np.exp(-0.5 * x * x):
            return x


@njit(cache=True)
def fill_standard_normal(st: np.ndarray, out: np.ndarray, status: np.ndarray) -> None:
    """Fill ``out[k]`` (any shape) with lane ``k``'s next normals, for running lanes.

    ``status[k] != RUNNING`` skips a lane (its stream is no longer needed).
    """
    for k in range(out.shape[0]):
        if status[k] != RUNNING:
            continue
        flat = out[k].reshape(-1)
        for j in range(flat.size):
            flat[j] = _standard_normal(st, k)


class NoiseStreams:
    """One ``Generator(PCG64(seed))`` stream per lane, read in blocks of ``chunk`` draws.

    ``buffer[k, j]`` is draw ``d0 + j`` (a pair of standard normals) of lane ``k`` after the
    block starting at draw ``d0`` has been filled.

    Parameters
    ----------
    seeds : sequence of int
        Seed of each lane.
    chunk : int
        Draws per block.
    """

    def __init__(self, seeds: Sequence[int], chunk: int) -> None:
        self._state = pcg64_states(seeds)
        self.buffer: NDArray[np.float64] = np.empty((len(seeds), int(chunk), 2))
        self._all = np.full(len(seeds), RUNNING, dtype=np.int64)

    def fill(self, status: NDArray[np.int64] | None = None) -> None:
        """Draw the next block of every lane (lanes that stopped are left alone)."""
        fill_standard_normal(self._state, self.buffer, self._all if status is None else status)
