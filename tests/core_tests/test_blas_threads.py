"""core.blas_threads: numpy's OpenBLAS pool is held to one thread inside limited(), and given back."""

import numpy as np
import pytest

from core import blas_threads

pool = blas_threads._numpy_openblas()
pytestmark = pytest.mark.skipif(not pool, reason="this numpy has no OpenBLAS of its own")


@pytest.fixture
def two_threads():
    before = blas_threads.numpy_threads()
    pool[0](2)
    yield
    pool[0](before)


def test_limited_holds_numpys_pool_to_one_thread_and_restores_it(two_threads):
    assert blas_threads.numpy_threads() == 2
    with blas_threads.limited():
        assert blas_threads.numpy_threads() == 1
        with blas_threads.limited():  # nested: still one, and the inner end gives nothing back
            assert blas_threads.numpy_threads() == 1
        assert blas_threads.numpy_threads() == 1
    assert blas_threads.numpy_threads() == 2


def test_limited_as_a_decorator_restores_after_an_error(two_threads):
    @blas_threads.limited()
    def failing():
        assert blas_threads.numpy_threads() == 1
        raise ValueError("clip 'x': broken")

    with pytest.raises(ValueError, match="clip 'x'"):
        failing()
    assert blas_threads.numpy_threads() == 2


def test_limited_never_raises_a_single_threaded_pool():
    before = blas_threads.numpy_threads()
    pool[0](1)
    try:
        with blas_threads.limited():
            assert blas_threads.numpy_threads() == 1
        assert blas_threads.numpy_threads() == 1
    finally:
        pool[0](before)


def test_the_core_computes_the_same_inside_and_outside():
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=(300, 200)), rng.normal(size=(200, 100))
    outside = a @ b
    with blas_threads.limited():
        inside = a @ b
    np.testing.assert_allclose(inside, outside, rtol=1e-12, atol=1e-12)
