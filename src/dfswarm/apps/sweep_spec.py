"""Sweep files: a base scenario and the parameters to vary by dotted key, expanded into runs.

::

    base = "fig4a"                 # a bundled name or a TOML file (relative to this file)
    mode = "grid"                  # every combination ("grid") or row by row ("list")
    duration = 10.0                # optional: override every run's duration [s]

    [parameters]
    controller.beta = [1.0, 4.0, 10.0]
    "agents[0].positions" = {random = 20}     # 20 points drawn in the domain
    seed = {range = 30}            # 0..29: random starts' and random losses' seed

    [plot]                         # optional: which metric against which parameter
    metric = "final_cost"
    x = "controller.beta"

A value is a list (the values to take), ``{range = N}`` or ``{range = [start, stop]}``
(integers), ``{random = N or [N, ...], seed = S}`` (N random points in the domain; without
``seed``, the run's ``seed`` parameter), or one plain value (fixed for every run). ``seed`` is
the one key that is not the scenario's. Every combination is applied to the base file's
parsed TOML and validated by the scenario loader before anything runs; a problem is one line
naming the sweep file and the key. The number of runs is counted from the parameters before
any is expanded, and a sweep of more than ``max_runs`` (default :data:`MAX_RUNS`) is refused.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import os
import re
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..mission.load import ScenarioError, bundled_path, bundled_scenarios, scenario_from_dict

MODES = ("grid", "list")
TOP_KEYS = ("base", "mode", "duration", "parameters", "plot")
GENERATOR_KEYS = {"random", "seed", "range"}
# tables a parameter may create when the base file leaves them out
OPTIONAL_TABLES = ("controller", "simulation", "losses", "task")
# a sweep past this many runs is refused unless asked for (``max_runs``, ``--max-runs``): every
# run is validated first (about 0.6 ms each for fig4a) and gets a file and a Dask task
MAX_RUNS = 10_000
MAX_RANDOM_POINTS = 1_000_000  # {random = N}: N points per run, drawn for every run's check


class SweepError(ScenarioError):
    """A sweep file that cannot be run: one line naming the file, the key and the problem."""


@dataclass(frozen=True)
class RandomPoints:
    """``n`` points drawn uniformly in the domain, from ``seed`` (None: the run's seed)."""

    n: int
    seed: int | None = None

    def draw(self, bounds, run_seed: int) -> list[list[float]]:
        import numpy as np

        rng = np.random.default_rng(run_seed if self.seed is None else self.seed)
        (x0, x1), (y0, y1) = bounds
        pts = np.column_stack([rng.uniform(x0, x1, self.n), rng.uniform(y0, y1, self.n)])
        return pts.tolist()


@dataclass(frozen=True)
class Sweep:
    file: str
    base: Path
    base_doc: dict[str, Any]
    mode: str
    duration: float | None
    parameters: dict[str, Sequence[Any]]  # dotted key -> the values it takes (a list, a range)
    metric: str
    x: str | None
    runs: tuple[dict[str, Any], ...]  # every combination: dotted key -> value

    def run_id(self, params: dict[str, Any]) -> str:
        """A stable name for one run: its parameters, the base file's content and duration."""
        doc = {"base": self.base_doc, "duration": self.duration, "params": _plain(params)}
        return hashlib.sha1(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _plain(params: dict[str, Any]) -> dict[str, Any]:
    return {k: (f"random({v.n}, seed={v.seed})" if isinstance(v, RandomPoints) else v)
            for k, v in params.items()}  # fmt: skip


def table_value(v: Any) -> Any:
    """A parameter's value as a table cell (random points: their number)."""
    return v.n if isinstance(v, RandomPoints) else v


# --------------------------------------------------------------------------- dotted keys
_PART = re.compile(r"([A-Za-z0-9_-]+)((?:\[\d+\])*)")


def parse_key(key: str) -> list[str | int]:
    """``agents[0].positions`` -> ['agents', 0, 'positions']; ValueError if malformed."""
    out: list[str | int] = []
    for part in key.split("."):
        m = _PART.fullmatch(part)
        if not m:
            raise ValueError("not a dotted key (write e.g. controller.beta or agents[0].positions)")
        out.append(m.group(1))
        out += [int(i) for i in re.findall(r"\[(\d+)\]", m.group(2))]
    return out


def apply(doc: dict[str, Any], key: str, value: Any) -> None:
    """Set ``key`` in the parsed TOML ``doc`` (in place); KeyError(problem) if it cannot be."""
    path = parse_key(key)
    node: Any = doc
    for depth, (part, nxt) in enumerate(itertools.pairwise(path)):
        if isinstance(part, int):
            if not isinstance(node, list) or part >= len(node):
                n = len(node) if isinstance(node, list) else 0
                raise KeyError(f"no item [{part}] in the base scenario (it has {n})")
            node = node[part]
            continue
        if not isinstance(node, dict):
            raise KeyError(f"{part!r} is not inside a table in the base scenario")
        if part not in node:
            if depth == 0 and part in OPTIONAL_TABLES and not isinstance(nxt, int):
                node[part] = {}
            else:
                raise KeyError("unknown key (not in the base scenario)")
        node = node[part]
    last = path[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise KeyError(f"no item [{last}] in the base scenario")
        node[last] = value
    elif isinstance(node, dict):
        node[last] = value
    else:
        raise KeyError("not inside a table in the base scenario")


# --------------------------------------------------------------------------- reading
def _flatten(table: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested TOML tables of [parameters] -> dotted keys; generator tables are leaves."""
    out = {}
    for k, v in table.items():
        key = f"{prefix}.{k}" if prefix else k
        if isinstance(v, dict) and not (set(v) & GENERATOR_KEYS):
            out.update(_flatten(v, key))
        else:
            out[key] = v
    return out


def _values(file: str, key: str, spec: Any) -> Sequence[Any]:
    """The values one parameter takes; ``{range = ...}`` stays a lazy ``range``."""

    def bad(problem: str) -> SweepError:
        return SweepError(file, f"parameters.{key}", problem)

    if isinstance(spec, list):
        if not spec:
            raise bad("must not be empty")
        return list(spec)
    if isinstance(spec, dict):
        extra = set(spec) - GENERATOR_KEYS
        if extra:
            raise bad(f"unknown key {sorted(extra)[0]!r} (a value is a list, "
                      "{range = N} or {random = N, seed = S})")  # fmt: skip
        if "range" in spec:
            r = spec["range"]
            if set(spec) != {"range"}:
                raise bad("{range = ...} takes no other key")
            if isinstance(r, int) and not isinstance(r, bool) and r >= 1:
                return range(r)
            if (isinstance(r, list) and len(r) == 2
                    and all(isinstance(x, int) and not isinstance(x, bool) for x in r)
                    and r[0] < r[1]):  # fmt: skip
                return range(r[0], r[1])
            raise bad(f"range must be an integer >= 1 or [start, stop] (got {r!r})")
        if "random" in spec:
            n, seed = spec["random"], spec.get("seed")
            ns = n if isinstance(n, list) else [n]
            if not ns or not all(isinstance(x, int) and not isinstance(x, bool) and x >= 1
                                 for x in ns):  # fmt: skip
                raise bad(f"random must be a number of points >= 1 or a list of them (got {n!r})")
            if max(ns) > MAX_RANDOM_POINTS:
                raise bad(f"random = {max(ns)}: more than {MAX_RANDOM_POINTS:,} points per run")
            if seed is not None and not (isinstance(seed, int) and not isinstance(seed, bool)
                                         and seed >= 0):  # fmt: skip
                raise bad(f"seed must be an integer >= 0 (got {seed!r})")
            return [RandomPoints(int(x), seed) for x in ns]
        raise bad("{seed = ...} needs random = N")
    return [spec]


def _base_path(file: Path, base: Any) -> Path:
    if not isinstance(base, str) or not base:
        raise SweepError(str(file), "base", "expected a scenario name or file (a string)")
    p = Path(base)
    if not p.is_absolute():
        p = file.parent / p
    if p.is_file():
        return p
    if base in bundled_scenarios():
        return bundled_path(base)
    if p.exists():  # a FIFO, a device, a directory: reading it could block or never end
        raise SweepError(str(file), "base", f"{p}: not a file")
    raise SweepError(str(file), "base", f"no such scenario file or bundled scenario: {base!r}")


def count(values: Sequence[Any]) -> int:
    """How many values a parameter takes, by arithmetic (a range may hold 10^18 of them)."""
    if isinstance(values, range):
        return max(0, (values.stop - values.start + values.step - 1) // values.step)
    return len(values)


def _check_runs(label: str, values: dict[str, Sequence[Any]], mode: str, max_runs: int) -> int:
    """The number of runs, counted before any is made; SweepError past ``max_runs``."""
    sizes = {k: count(v) for k, v in values.items()}
    n = math.prod(sizes.values()) if mode == "grid" else max(sizes.values())
    if n > max_runs:
        widest = max(sizes, key=lambda k: sizes[k])
        many = [f"{sizes[k]:,}" for k in sizes if sizes[k] > 1]
        how = f" ({' x '.join(many)})" if mode == "grid" and len(many) > 1 else ""
        raise SweepError(label, f"parameters.{widest}",
                         f"the sweep has {n:,} runs{how}, more than the limit of "
                         f"{max_runs:,} (--max-runs raises it)")  # fmt: skip
    return n


def _readable(label: str, file: Path) -> None:
    """A sweep file must be a regular file: /dev/zero never ends, a FIFO blocks (as validate)."""
    if not file.exists():
        raise SweepError(label, "", "no such file")
    if not file.is_file():
        raise SweepError(label, "", "not a file")


def load_sweep(path: str | os.PathLike, max_runs: int = MAX_RUNS) -> Sweep:
    """Read, expand and validate a sweep file (every combination); SweepError if it is bad,
    including a sweep of more than ``max_runs`` runs (counted before any is expanded)."""
    from ..output.metrics import METRICS

    file = Path(path)
    label = str(path)
    _readable(label, file)
    try:
        doc = tomllib.loads(file.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SweepError(label, "", "no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SweepError(label, "", f"cannot read the file ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(label, "", f"invalid TOML ({exc})") from None
    for k in doc:
        if k not in TOP_KEYS:
            raise SweepError(label, k, f"unknown key (expected one of {', '.join(TOP_KEYS)})")
    if "base" not in doc:
        raise SweepError(label, "base", "missing required key")
    base = _base_path(file, doc["base"])
    try:
        base_doc = tomllib.loads(base.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise SweepError(label, "base", f"cannot read {base}: {exc}") from None
    mode = doc.get("mode", "grid")
    if mode not in MODES:
        raise SweepError(label, "mode", f"must be 'grid' or 'list' (got {mode!r})")
    duration = doc.get("duration")
    if duration is not None and (isinstance(duration, bool) or not isinstance(duration, int | float)
                                 or not duration >= 0):  # fmt: skip
        raise SweepError(label, "duration", f"must be a number >= 0 (got {duration!r})")
    params = doc.get("parameters")
    if not isinstance(params, dict) or not params:
        raise SweepError(label, "parameters", "a table of at least one parameter is needed")
    values = {}
    for key, spec in _flatten(params).items():
        if key != "seed":
            try:
                parse_key(key)
            except ValueError as exc:
                raise SweepError(label, f"parameters.{key}", str(exc)) from None
        values[key] = _values(label, key, spec)
        if key == "seed" and not _seeds_ok(values[key]):
            raise SweepError(label, "parameters.seed", "seeds must be integers >= 0")
    if mode == "list":
        lengths = {k: count(v) for k, v in values.items() if count(v) > 1}
        if len(set(lengths.values())) > 1:
            k = max(lengths, key=lambda k: lengths[k])
            raise SweepError(label, f"parameters.{k}",
                             f"mode 'list' needs lists of one length (got {lengths})")  # fmt: skip
    _check_runs(label, values, mode, max_runs)
    if mode == "grid":
        combos = [dict(zip(values, c, strict=True)) for c in itertools.product(*values.values())]
    else:
        lengths = {k: len(v) for k, v in values.items() if len(v) > 1}
        if len(set(lengths.values())) > 1:
            k = max(lengths, key=lambda key: lengths[key])
            raise SweepError(label, f"parameters.{k}",
                             f"mode 'list' needs lists of one length (got {lengths})")  # fmt: skip
        n = max([len(v) for v in values.values()])
        combos = [{k: v[i if len(v) > 1 else 0] for k, v in values.items()} for i in range(n)]
    plot = doc.get("plot", {})
    if not isinstance(plot, dict) or set(plot) - {"metric", "x"}:
        raise SweepError(label, "plot", "expected a table with metric and x")
    metric = plot.get("metric", "final_cost")
    if metric not in METRICS:
        raise SweepError(label, "plot.metric", f"must be one of {', '.join(METRICS)}")
    x = plot.get("x", next((k for k in values if k != "seed"), None))
    if x is not None and x not in values:
        raise SweepError(label, "plot.x", f"not a parameter of this sweep (got {x!r})")
    sweep = Sweep(label, base, base_doc, mode, duration, values, metric, x, tuple(combos))
    for params in combos:
        scenario_doc(sweep, params, validate=True)
    return sweep


def _seeds_ok(values: Sequence[Any]) -> bool:
    if isinstance(values, range):  # a range holds integers: only its first can be negative
        return values.start >= 0
    return all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in values)


def scenario_doc(sweep: Sweep, params: dict[str, Any], validate: bool = False) -> dict[str, Any]:
    """The base TOML with one run's parameters applied (validated with the loader if asked)."""
    doc = copy.deepcopy(sweep.base_doc)
    seed = int(params.get("seed", 0))
    if "seed" in params and isinstance(doc.get("losses"), dict):
        doc["losses"]["seed"] = seed
    for key, value in params.items():
        if key == "seed":
            continue
        if isinstance(value, RandomPoints):
            try:
                bounds = doc["domain"]["bounds"]
            except (KeyError, TypeError):
                raise SweepError(
                    sweep.file, f"parameters.{key}", "the base has no domain.bounds"
                ) from None
            value = value.draw(bounds, seed)
        try:
            apply(doc, key, value)
        except KeyError as exc:
            raise SweepError(sweep.file, f"parameters.{key}", exc.args[0]) from None
    if validate:
        try:
            scenario_from_dict(doc, source=str(sweep.base), base_dir=sweep.base.parent)
        except ScenarioError as exc:
            where = f"{exc.key}: " if exc.key else ""
            varied = exc.key in params or any(exc.key.startswith(k) for k in params)
            run = ", ".join(f"{k} = {v}" for k, v in _plain(params).items())
            raise SweepError(
                sweep.file,
                exc.key if varied else "",
                f"{exc.problem} (run {run})"
                if varied
                else f"{where}{exc.problem} (in {sweep.base})",
            ) from None
    return doc
