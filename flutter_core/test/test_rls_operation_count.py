"""The RLS operation counts: the implementation's is counted on the running code.

``rls_operation_count`` is the algorithm at its cheapest (compare with the paper's "roughly 30
multiplies and one scalar division"); ``rls_implementation_operation_count`` claims what
``RecursiveLeastSquares.update`` does. This test counts the multiplications and divisions the
update really performs, by running it on arrays that tally every elementwise product,
quotient and matrix product.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import pytest

from flutter_core.rls import (
    RecursiveLeastSquares,
    rls_implementation_operation_count,
    rls_operation_count,
)


class Tally(np.ndarray):
    """An ndarray that counts multiplications and divisions done with it."""

    counts: ClassVar[dict[str, int]] = {"mul": 0, "div": 0}

    def __array_ufunc__(self, ufunc: Any, method: str, *inputs: Any, **kwargs: Any) -> Any:
        arrays = [np.asarray(x) for x in inputs]
        result = getattr(ufunc, method)(*arrays, **kwargs)
        if ufunc is np.multiply:
            Tally.counts["mul"] += np.size(result)
        elif ufunc in (np.divide, np.true_divide):
            Tally.counts["div"] += np.size(result)
        elif ufunc is np.matmul:
            inner = arrays[0].shape[-1]
            Tally.counts["mul"] += np.size(result) * inner
        return np.asarray(result).view(Tally) if isinstance(result, np.ndarray) else result


@pytest.mark.parametrize("weighted", [False, True])
def test_implementation_count_is_what_update_does(weighted: bool) -> None:
    n = 4
    rls = RecursiveLeastSquares(n, forgetting_factor=0.98, p0=1.0, theta0=np.ones(n))
    rls._p = rls._p.view(Tally)
    rls._theta = rls._theta.view(Tally)
    Tally.counts.update(mul=0, div=0)
    rls.update(np.array([0.3, -0.2, 0.1, 0.05]), 0.4, 0.5 if weighted else 1.0)
    counted = (Tally.counts["mul"], Tally.counts["div"])
    assert counted == rls_implementation_operation_count(n, weighted=weighted)
    assert counted == ((64, 20) if weighted else (60, 20))


def test_algorithm_count_of_the_paper_case() -> None:
    """n = 3 (C = 1, footnote 3): 33 multiplications and 1 division, the paper's "about 30"."""
    assert rls_operation_count(3) == (33, 1)
