"""Counter-based random streams (hfa_marl/rng.py): the scalar and the vectorized
draw agree bit for bit, keys are seeded, and the draws are uniform."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy import stats

from hfa_marl.rng import agent_keys, uniform, uniforms

U64 = 2**64 - 1
#: keys and counters, with the edges drawn often: 0, 1, 2**63, 2**64 - 1, and
#: counters far beyond any run's tick count (the hash wraps modulo 2**64)
u64 = st.one_of(
    st.sampled_from([0, 1, 2, 2**32 - 1, 2**32, 2**63 - 1, 2**63, U64 - 1, U64]),
    st.integers(0, U64),
)


def bits(x) -> np.ndarray:
    return np.asarray(x, dtype=np.float64).view(np.uint64)


@given(st.lists(st.tuples(u64, u64), min_size=1, max_size=50))
def test_uniforms_equals_uniform_bit_for_bit(pairs):
    keys = np.array([k for k, _ in pairs], dtype=np.uint64)
    counters = np.array([c for _, c in pairs], dtype=np.uint64)
    scalar = [uniform(k, c) for k, c in pairs]
    assert (bits(uniforms(keys, counters)) == bits(scalar)).all()


@given(st.lists(u64, min_size=1, max_size=50), u64)
def test_a_scalar_counter_is_broadcast_over_keys(keys, counter):
    got = uniforms(np.array(keys, dtype=np.uint64), counter)
    assert got.shape == (len(keys),)
    assert (bits(got) == bits([uniform(k, counter) for k in keys])).all()


@given(u64, u64)
def test_draws_lie_in_the_half_open_unit_interval(key, counter):
    u = uniform(key, counter)
    assert 0.0 <= u < 1.0
    assert u * 2**53 == int(u * 2**53)  # 53 random bits, exactly representable


def test_it_is_splitmix64():
    """The n-th draw of stream ``key`` is output n + 1 of SplitMix64 seeded with
    ``key`` (reference outputs for seed 0), top 53 bits."""
    reference = [0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4, 0x06C45D188009454F]
    expected = [(z >> 11) * 2.0**-53 for z in reference]
    assert [uniform(0, n) for n in range(3)] == expected


def test_counters_wrap_modulo_two_to_the_64():
    keys = np.array([0, 12345, U64], dtype=np.uint64)
    for k in keys.tolist():
        assert uniform(k, U64) == uniform(k, -1)  # (counter + 1) wraps to 0
        assert uniform(k, U64 + 5) == uniform(k, 4)
    assert (bits(uniforms(keys, U64)) == bits([uniform(k, U64) for k in keys])).all()


def test_uniforms_leaves_its_inputs_alone():
    keys = np.array([1, 2, 3], dtype=np.uint64)
    counters = np.array([7, 8, 9], dtype=np.uint64)
    uniforms(keys, counters)
    assert keys.tolist() == [1, 2, 3] and counters.tolist() == [7, 8, 9]


def test_agent_keys_are_seeded_and_reproducible():
    a = agent_keys(42, 1000)
    assert a.dtype == np.uint64 and a.shape == (1000,)
    assert (a == agent_keys(42, 1000)).all()
    assert not (a == agent_keys(43, 1000)).all()
    assert len(np.unique(a)) == 1000  # 64-bit keys: no collisions in a thousand
    assert agent_keys(42, 0).shape == (0,)
    # keys span the full 64 bits (a numpy Generator draws uint64 up to 2**64 - 1)
    assert a.max() > np.uint64(2**63)


def test_agent_keys_accept_a_generator_and_advance_it():
    g = np.random.default_rng(7)
    first = agent_keys(g, 5)
    second = agent_keys(g, 5)
    assert (first == agent_keys(7, 5)).all()  # a generator and its seed agree
    assert not (first == second).all()  # the generator moved on
    again = np.random.default_rng(7)
    assert (np.concatenate([agent_keys(again, 5), agent_keys(again, 5)])
            == np.concatenate([first, second])).all()


def test_agent_keys_without_a_seed_are_fresh():
    assert agent_keys(None, 4).shape == (4,)
    assert not (agent_keys(None, 4) == agent_keys(None, 4)).all()


N = 100_000
#: the checks below are on fixed keys, so they are deterministic: they cannot flake.
#: The bounds are loose anyway (a p-value of 1e-6): they catch a broken hash (a
#: constant, a stuck bit, a stream that repeats), not fine statistical defects.
P_MIN = 1e-6


@pytest.mark.parametrize(
    "draws",
    [
        pytest.param(lambda: uniforms(np.full(N, 0x5EED, np.uint64), np.arange(N)),
                     id="one-stream-over-counters"),
        pytest.param(lambda: uniforms(agent_keys(2024, N), 17),
                     id="many-streams-at-one-counter"),
        pytest.param(lambda: uniforms(np.arange(N, dtype=np.uint64), 0),
                     id="consecutive-keys"),
    ],
)
def test_draws_look_uniform(draws):
    u = draws()
    assert len(np.unique(u)) > 0.99 * N
    counts = np.histogram(u, bins=100, range=(0.0, 1.0))[0]
    chi2 = stats.chisquare(counts)
    assert chi2.pvalue > P_MIN, chi2
    ks = stats.kstest(u, "uniform")
    assert ks.pvalue > P_MIN, ks
    assert abs(u.mean() - 0.5) < 0.005  # sd of the mean: 0.0009
    # neighbours are not correlated (sd of the correlation: 0.003)
    assert abs(np.corrcoef(u[:-1], u[1:])[0, 1]) < 0.02
    # the low bits are random too
    low = (u * 2**53).astype(np.uint64) & np.uint64(0xFF)
    counts = np.bincount(low.astype(np.intp), minlength=256)
    assert stats.chisquare(counts).pvalue > P_MIN
