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


def test_the_cost_is_summed_in_fixed_chunks_whatever_the_threads(always_parallel):
    """More need cells than one chunk: J is the same with 1 and with all threads, and equals
    the plain sum to rounding."""
    rng = np.random.default_rng(3)
    n = 3 * fieldpass.CHUNK + 17
    dstar = rng.random((n // 100 + 1, 100))
    cur = 0.5 * rng.random(dstar.shape)
    need = np.flatnonzero(dstar > 0.0)
    out = []
    for th in (1, jit.MAX_THREADS):
        jit.use_threads(th)
        out.append(fieldpass.error_fields(dstar, cur, need, None, 2.0, 0.01))
    jit.use_threads(jit.MAX_THREADS)
    (_, W1, r1, J1), (_, W2, r2, J2) = out
    assert J1 == J2
    np.testing.assert_array_equal(W1, W2)
    np.testing.assert_array_equal(r1, r2)
    e = np.maximum(dstar - cur, 0.0)
    assert J1 == pytest.approx(float(np.sum(e * e)) * 0.01, rel=1e-13)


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
