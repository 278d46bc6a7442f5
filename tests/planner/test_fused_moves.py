"""The compiled optimizer moves must equal their equation functions bit for bit, on the same draws."""

import numpy as np
import pytest

from planner._jit_cache import compiled
from planner.optimizers.hho import (_explore_trials, _hawk_moves, _levy_trials, eq9_escape_energy,
                                    eq10_initial_energy, eq11_explore, eq12_mean_position, eq13_soft_besiege,
                                    eq15_jump_strength, eq16_hard_besiege, eq17_levy_jump, eq17_soft_dive,
                                    eq20_hard_dive)
from planner.optimizers.sca import sine_cosine_draws, sine_cosine_move


def _box(rng, D):
    lower = -rng.uniform(1.0, 100.0, D)
    return lower, lower + rng.uniform(1.0, 300.0, D)

def _population(rng, N, D):
    """A box and ``N`` points drawn uniformly in it, shape (N, D): ``(lower, upper, X)``."""
    lower, upper = _box(rng, D)
    return lower, upper, lower + rng.random((N, D)) * (upper - lower)


def _clip(X, lower, upper):
    return np.minimum(np.maximum(X, lower), upper)


@pytest.mark.parametrize("seed", range(5))
def test_mean_is_numpys(seed):
    rng = np.random.default_rng(seed)
    X = rng.standard_normal((31, 17)) * 10.0 ** rng.uniform(-3, 3, (31, 17))
    assert np.array_equal(eq12_mean_position(X), X.mean(axis=0))


@pytest.mark.parametrize("seed", range(5))
def test_explore_matches_eq11(seed):
    rng = np.random.default_rng(seed)
    N, D = 30, 12
    lower, upper, X = _population(rng, N, D)
    E = rng.uniform(-2.0, 2.0, N)
    x_prey, x_mean = X[0].copy(), X.mean(axis=0)
    i = np.flatnonzero(np.abs(E) >= 1.0)
    expected = _clip(eq11_explore(X[i], X, x_prey, x_mean, lower, upper, np.random.default_rng(99)), lower, upper)
    draw = np.random.default_rng(99)
    trial = np.zeros((N, D))
    _explore_trials(X, E, draw.random((5, i.size)), draw.integers(0, N, i.size), x_prey, x_mean, lower, upper, trial)
    assert np.array_equal(trial[i], expected)


@pytest.mark.parametrize("seed", range(5))
def test_the_besiege_moves_match_eq9_to_eq20(seed):
    # the equation functions are what a reader edits: the compiled moves must be them
    rng = np.random.default_rng(seed)
    N, D = 80, 12
    lower, upper, X = _population(rng, N, D)
    target = lower + rng.random(D) * (upper - lower)
    frac = float(rng.uniform(0.3, 0.5))  # |E| up to 1.0-1.4: every strategy and some exploring
    draws = rng.random(3 * N)
    trial, E, x_mean, dive = np.zeros((N, D)), np.empty(N), np.empty(D), np.empty(N, dtype=bool)
    explored = compiled(_hawk_moves)(X, draws, frac, target, lower, upper, trial, E, x_mean, dive)
    e = eq9_escape_energy(eq10_initial_energy(draws[:N]), frac)
    J = eq15_jump_strength(draws[N:2 * N])
    escapes, soft, besieged = draws[2 * N:] >= 0.5, np.abs(e) >= 0.5, np.abs(e) < 1.0
    assert np.array_equal(E, e) and explored == np.count_nonzero(~besieged)
    assert np.array_equal(x_mean, eq12_mean_position(X)) and np.array_equal(dive, besieged & ~escapes)
    e1, J1 = e[:, None], J[:, None]  # per hawk, over its dimensions
    moves = {"Eq. 13": (escapes & soft, eq13_soft_besiege(X, target, e1, J1)),
             "Eq. 16": (escapes & ~soft, eq16_hard_besiege(X, target, e1)),
             "Eq. 17": (~escapes & soft, eq17_soft_dive(X, target, e1, J1)),
             "Eq. 20": (~escapes & ~soft, eq20_hard_dive(x_mean, target, e1, J1))}
    for name, (which, moved) in moves.items():
        rows = which & besieged
        assert rows.any(), name
        assert np.array_equal(trial[rows], _clip(moved, lower, upper)[rows]), name


@pytest.mark.parametrize("seed", range(5))
def test_levy_matches_eq17(seed):
    rng = np.random.default_rng(seed)
    N, D = 30, 12
    lower, upper, trial = _population(rng, N, D)
    z_idx = np.flatnonzero(rng.random(N) < 0.4)
    expected = _clip(eq17_levy_jump(trial[z_idx], np.random.default_rng(7)), lower, upper)
    assert np.array_equal(_levy_trials(trial, z_idx, lower, upper, np.random.default_rng(7)), expected)


@pytest.mark.parametrize("low, high", [(0.0, 2.0), (-2.0, 2.0)])
def test_sine_cosine_matches_array_form(low, high):
    rng = np.random.default_rng(5)
    X = rng.standard_normal((30, 12)) * 50.0
    dest = rng.standard_normal(12) * 50.0
    draw = np.random.default_rng(11)
    r2 = draw.uniform(0.0, 2.0 * np.pi, X.shape)
    r3 = draw.uniform(low, high, X.shape)
    r4 = draw.random(X.shape)
    wave = np.where(r4 < 0.5, np.sin(r2), np.cos(r2))
    expected = X + 0.7 * wave * np.abs(r3 * dest - X)
    got = sine_cosine_move(X, dest, 0.7, r2, r3, r4)
    assert np.array_equal(got, expected)
    drawn = sine_cosine_draws(np.random.default_rng(11), X.shape, low, high)  # in the order above
    assert all(np.array_equal(a, b) for a, b in zip(drawn, (r2, r3, r4)))


@pytest.mark.parametrize("seed", range(3))
def test_schhos_compiled_sine_cosine_trials_match_eq25(seed):
    from planner.optimizers.schho import _sca_trials, eq25_sca_step, eq27_sca_amplitude

    rng = np.random.default_rng(seed)
    N, D = 30, 12
    lower, upper, X = _population(rng, N, D)
    best = X[3].copy()
    amplitude = eq27_sca_amplitude(float(rng.random()))
    draw = np.random.default_rng(21)  # the draws SCHHO.iterate takes, in its order
    r7, r8, r9 = draw.uniform(0.0, 2.0 * np.pi, X.shape), draw.uniform(-2.0, 2.0, X.shape), draw.random(X.shape)
    expected = _clip(eq25_sca_step(X, best, amplitude, r7, r8, r9), lower, upper)
    out = np.empty_like(X)
    compiled(_sca_trials)(X, best, amplitude, r7, r8, r9, lower, upper, out)
    assert np.array_equal(out, expected)
