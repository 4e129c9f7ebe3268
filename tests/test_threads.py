"""Every core: results do not depend on the number of threads.

The compiled kernels run in parallel (bands of grid rows for the splat, blocks of agents for
the local integrals and the potential field, chunks of need cells for J). Each output value is
computed by one thread in the serial order, so one thread and all threads give the same bits.
The work threshold below which a call stays on one thread is set to 0 here, so that even these
small cases go through the parallel loops; they are also checked against the dense reference.
"""

from __future__ import annotations

import numpy as np
import pytest

from dfswarm.core import fieldpass, jit
from test_fast_paths import FOOTPRINTS, LAWS, _config, _engine, _slots

pytestmark = pytest.mark.skipif(jit.MAX_THREADS < 2, reason="needs at least 2 cores")


@pytest.fixture
def always_parallel(monkeypatch):
    monkeypatch.setattr(jit, "PARALLEL_WORK", 0)


def _run(fp, law, threads, backend="fast", pf_method="direct", seed=4):
    pos, heads, targets = _config(seed, n=40)
    eng = _engine(backend, fp, targets, pf_method=pf_method)
    eng.threads = jit.resolve_threads(threads)
    eng.bind(_slots(len(pos), fp, False))
    fs = eng.evaluate(pos, heads, 0.0)
    agents = np.arange(len(pos))
    loc = fs.local(agents, 1.5)
    u, turn, st = law.step(law.init(len(pos)), fs, agents)
    return {
        "D": fs.current[0].copy(),
        "cost": fs.cost,
        "descent": loc.descent,
        "descent_heading": loc.descent_heading,
        "capacity": loc.capacity,
        "contribution": loc.contribution,
        "u": u,
        "turn": turn,
        "mode": st.mode,
    }


@pytest.mark.parametrize("pf_method", ["direct", "fft"])
@pytest.mark.parametrize("fp", FOOTPRINTS)
def test_one_thread_and_all_threads_give_the_same_bits(fp, pf_method, always_parallel):
    one = _run(FOOTPRINTS[fp], LAWS["switching"], 1, pf_method=pf_method)
    many = _run(FOOTPRINTS[fp], LAWS["switching"], jit.MAX_THREADS, pf_method=pf_method)
    for key, v in one.items():
        np.testing.assert_array_equal(many[key], v, err_msg=key)


@pytest.mark.parametrize("fp", FOOTPRINTS)
def test_parallel_kernels_match_the_dense_reference(fp, always_parallel):
    fast = _run(FOOTPRINTS[fp], LAWS["switching"], jit.MAX_THREADS)
    ref = _run(FOOTPRINTS[fp], LAWS["switching"], None, backend="reference")
    np.testing.assert_allclose(fast["D"], ref["D"], rtol=0, atol=1e-12)
    assert fast["cost"] == pytest.approx(ref["cost"], rel=1e-10)
    np.testing.assert_array_equal(fast["mode"], ref["mode"])
    scale = np.max(np.abs(ref["u"]))
    np.testing.assert_allclose(fast["u"], ref["u"], rtol=0, atol=1e-9 * scale)


def test_the_cost_is_summed_tile_by_tile_whatever_the_threads(always_parallel):
    """Many tiles (and partial ones at the edges): J is the same with 1 and with all threads,
    equals the plain sum to rounding, and so do W and ρ, for power 2 (the SIMD stretch) and 3."""
    rng = np.random.default_rng(3)
    dstar = rng.random((301, 187)) * (rng.random((301, 187)) < 0.8)  # some cells without need
    cur = 0.5 * rng.random(dstar.shape)
    tiles = fieldpass.tiles_of(dstar.shape)
    for power in (2.0, 3.0):
        out = []
        for th in (1, jit.MAX_THREADS):
            jit.use_threads(th)
            out.append(fieldpass.error_fields(dstar, cur, None, power, 0.01, tiles))
        jit.use_threads(jit.MAX_THREADS)
        (b1, J1, n1), (b2, J2, n2) = out
        assert J1 == J2 and n1 == n2
        np.testing.assert_array_equal(b1.W, b2.W)
        np.testing.assert_array_equal(b1.rho, b2.rho)
        e = np.where(dstar > 0.0, np.maximum(dstar - cur, 0.0), 0.0)
        assert J1 == pytest.approx(float(np.sum(e**power)) * 0.01, rel=1e-13)
        assert n1 == int(np.count_nonzero(e))
        np.testing.assert_allclose(b1.W, power * e ** (power - 1) * 0.01, rtol=1e-14, atol=0)
        np.testing.assert_array_equal(b1.rho, e * 0.01)
        np.testing.assert_array_equal(b1.E, dstar - cur)


def test_threads_option_is_checked():
    with pytest.raises(ValueError, match="threads"):
        jit.resolve_threads(0)
    with pytest.raises(ValueError, match="threads"):
        jit.resolve_threads(1.5)
    assert jit.resolve_threads(None) == jit.MAX_THREADS


def test_compiled_code_is_cached_in_the_user_cache_dir_on_a_read_only_install(
    monkeypatch, tmp_path
):
    """Package directory not writable: NUMBA_CACHE_DIR → $XDG_CACHE_HOME/dfswarm/numba;
    writable: left unset (Numba caches beside the source); set by the user: kept."""
    import os

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setattr(jit.os, "access", lambda path, mode: False)
    jit._choose_cache_dir()
    assert os.environ["NUMBA_CACHE_DIR"] == str(tmp_path / "xdg" / "dfswarm" / "numba")
    monkeypatch.setenv("NUMBA_CACHE_DIR", "/somewhere/else")
    jit._choose_cache_dir()
    assert os.environ["NUMBA_CACHE_DIR"] == "/somewhere/else"
    monkeypatch.delenv("NUMBA_CACHE_DIR")
    monkeypatch.setattr(jit.os, "access", lambda path, mode: True)
    jit._choose_cache_dir()
    assert "NUMBA_CACHE_DIR" not in os.environ
