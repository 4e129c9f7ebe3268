"""Observations and the expert's actions, written for behaviour cloning and offline learning.

    from dfswarm.envs.dataset import write_dataset, read_dataset
    path = write_dataset("expert.npz", "fig4a", num_envs=64, steps=200)
    data = read_dataset(path)          # {"position": (rows, N, 2), ..., "action": (rows, N, 2)}

Each row is one mission at one step of a :class:`VectorSwarmEnv`: every observation array of
:mod:`dfswarm.envs.observe` (float32, leading (rows, N)), ``action`` — the mission's law's
command at that state (the expert, the very command its ``step`` computes, clipped to the
action space) which the environment then applies — and ``reward``, ``terminated``,
``truncated``, ``mission`` (the copy) and ``step``. ``.npz`` files are NumPy's; ``.parquet``
needs pyarrow (``pip install 'dfswarm[sweep]'``): one column per array, each row's values
flattened, the shapes in the schema's metadata.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from .spaces import DTYPE
from .vector import VectorSwarmEnv

FORMATS = (".npz", ".parquet")


def expert_actions(env: VectorSwarmEnv) -> np.ndarray:
    """(B, N, 2) float32: each mission's law's command now, clipped to the action space."""
    s = env.missions.speed[None, :, None]
    return np.clip(env.missions.batch.u_law, -s, s).astype(DTYPE)


def collect(env: VectorSwarmEnv, steps: int, seed: int | None = 0) -> dict[str, np.ndarray]:
    """``steps`` steps of ``env`` under the expert: every row's observation and action."""
    if int(steps) < 1:
        raise ValueError(f"steps must be >= 1 (got {steps})")
    obs, _ = env.reset(seed=seed)
    rows: dict[str, list[np.ndarray]] = {k: [] for k in obs}
    extra: dict[str, list[np.ndarray]] = {k: [] for k in
                                          ("action", "reward", "terminated", "truncated",
                                           "mission", "step")}  # fmt: skip
    b = env.num_envs
    for _ in range(int(steps)):
        act = expert_actions(env)
        for k, v in obs.items():
            rows[k].append(np.asarray(v))
        step_of = env.missions.batch.step_count.copy()
        obs, rew, term, trunc, _ = env.step(act)
        got = {"action": act, "reward": rew, "terminated": term, "truncated": trunc,
               "mission": np.arange(b), "step": step_of}  # fmt: skip
        for k, v in got.items():
            extra[k].append(np.asarray(v))
    out = {k: np.concatenate(v) for k, v in rows.items()}
    out.update({k: np.concatenate(v) for k, v in extra.items()})
    return out


def write_dataset(path: str | Path, scenario: Any = "fig4a", *, num_envs: int = 64,
                  steps: int = 200, seed: int = 0, **options: Any) -> Path:  # fmt: skip
    """Run ``num_envs`` generated missions of ``scenario`` for ``steps`` steps under their law
    and write the observations and actions to ``path`` (``.npz`` or ``.parquet``); options:
    those of :class:`VectorSwarmEnv`. Returns the path."""
    path = Path(path)
    if path.suffix not in FORMATS:
        raise ValueError(f"{path}: the dataset's suffix must be one of {FORMATS}")
    env = VectorSwarmEnv(scenario, num_envs, seed=seed, **options)
    data = collect(env, steps, seed)
    if path.suffix == ".npz":
        savez: Any = np.savez_compressed  # (its stubs type the keywords as its options)
        savez(path, **data)
        return path
    pa, pq = _arrow()
    cols, shapes = {}, {}
    for k, v in data.items():
        shapes[k] = [str(v.dtype), list(v.shape[1:])]
        if v.ndim == 1:
            cols[k] = pa.array(v)
        else:
            flat = v.reshape(len(v), -1)
            cols[k] = pa.FixedSizeListArray.from_arrays(pa.array(flat.ravel()), flat.shape[1])
    table = pa.table(cols).replace_schema_metadata({"dfswarm.shapes": json.dumps(shapes)})
    pq.write_table(table, path)
    return path


def read_dataset(path: str | Path) -> dict[str, np.ndarray]:
    """A dataset written by :func:`write_dataset`, as arrays with their shapes."""
    path = Path(path)
    if path.suffix == ".npz":
        with np.load(path) as f:
            return {k: f[k] for k in f.files}
    if path.suffix != ".parquet":
        raise ValueError(f"{path}: the dataset's suffix must be one of {FORMATS}")
    _, pq = _arrow()
    table = pq.read_table(path)
    meta = (table.schema.metadata or {}).get(b"dfswarm.shapes")
    if meta is None:
        raise ValueError(f"{path}: not a dfswarm dataset (no dfswarm.shapes in its metadata)")
    out = {}
    for k, (dtype, shape) in json.loads(meta).items():
        col = table.column(k).combine_chunks()
        values = col.flatten() if shape else col
        arr = values.to_numpy(zero_copy_only=False).astype(dtype, copy=False)
        out[k] = arr.reshape(len(table), *shape)
    return out


def _arrow():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ImportError("Parquet datasets need pyarrow: pip install 'dfswarm[sweep]' (or "
                          "write a .npz)") from None  # fmt: skip
    return pa, pq
