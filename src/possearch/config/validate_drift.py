"""The checks of a drift scenario (SPEC §12): the ``[drift]`` section, its box and the
truth's overrides, across fields (each failure one :class:`~possearch.errors.ConfigError`
naming the key and the value). Called by :func:`possearch.config.validate.validate`."""

from __future__ import annotations

import math
from typing import Any

from possearch.config.schema import Scenario
from possearch.errors import ConfigError
from possearch.world.build import world


def _check_box(dr: Any) -> None:
    """The drift box of SPEC §12.4: each pair complete, lo <= hi, two current components."""
    for lo_key, hi_key in (
        ("current_lo_ms", "current_hi_ms"),
        ("downwind_slope_lo", "downwind_slope_hi"),
        ("crosswind_slope_lo", "crosswind_slope_hi"),
        ("wind_lo_ms", "wind_hi_ms"),
        ("wind_to_lo_deg", "wind_to_hi_deg"),
    ):
        lo, hi = getattr(dr, lo_key), getattr(dr, hi_key)
        given_lo = lo is not None and lo != ()
        given_hi = hi is not None and hi != ()
        if given_lo != given_hi:
            key = f"drift.{hi_key}" if given_lo else f"drift.{lo_key}"
            raise ConfigError(key, "missing", None, f"both drift.{lo_key} and drift.{hi_key}")
        if not given_lo:
            continue
        if isinstance(lo, tuple):
            for key, v in ((lo_key, lo), (hi_key, hi)):
                if len(v) != 2:
                    raise ConfigError(f"drift.{key}", "not two components", list(v),
                                      "[east, north] in m/s")  # fmt: skip
            bad = [i for i in range(2) if lo[i] > hi[i]]
        else:
            bad = [0] if lo > hi else []
        if bad:
            raise ConfigError(f"drift.{lo_key}", f"above drift.{hi_key}",
                              list(lo) if isinstance(lo, tuple) else lo,
                              f"<= {list(hi) if isinstance(hi, tuple) else hi}")  # fmt: skip


def _check_drift(sc: Scenario) -> None:
    """The ``[drift]`` table (SPEC §12.1): a last known position (or an ensemble file), a
    current of two components, an object to search for; the files are read here; the box
    (SPEC §12.4) and the truth's overrides."""
    dr = sc.drift
    if sc.truth is not None and dr is None:
        raise ConfigError("truth.drift", "without a [drift] table", None,
                          "the truth's overrides of a drift (SPEC §12.4)")  # fmt: skip
    if dr is None:
        return
    _check_box(dr)
    t = None if sc.truth is None else sc.truth.drift
    if t is not None:
        if t.current_ms and len(t.current_ms) != 2:
            raise ConfigError("truth.drift.current_ms", "not two components", list(t.current_ms),
                              "[east, north] in m/s")  # fmt: skip
        given = [
            k
            for k in (
                "category",
                "current_sd_ms",
                "wind_ms",
                "wind_to_deg",
                "downwind_slope",
                "crosswind_slope",
                "leeway_sd_ms",
                "jibe_per_h",
            )
            if getattr(t, k) is not None
        ] + (["current_ms"] if t.current_ms else [])
        if given and dr.ensemble_file is not None:
            raise ConfigError(f"truth.drift.{given[0]}", "with drift.ensemble_file",
                              getattr(t, given[0]),
                              "the model's drift (a file's truth is drift.truth_file)")  # fmt: skip
    if len(dr.current_ms) != 2:
        raise ConfigError("drift.current_ms", "not two components", list(dr.current_ms),
                          "[east, north] in m/s")  # fmt: skip
    if sc.targets.count < 1:
        raise ConfigError("targets.count", "no object to search for", sc.targets.count,
                          ">= 1 with [drift]")  # fmt: skip
    for k1, k2 in (("lkp_x_m", "lkp_y_m"), ("lkp_lon", "lkp_lat")):
        if (getattr(dr, k1) is None) != (getattr(dr, k2) is None):
            key = f"drift.{k2}" if getattr(dr, k2) is None else f"drift.{k1}"
            raise ConfigError(key, "missing", None, f"both drift.{k1} and drift.{k2}")
    xy, ll = dr.lkp_x_m is not None, dr.lkp_lon is not None
    if xy and ll:
        raise ConfigError("drift.lkp_lon", "given with drift.lkp_x_m", dr.lkp_lon,
                          "one of lkp_x_m / lkp_y_m and lkp_lon / lkp_lat")  # fmt: skip
    if dr.ensemble_file is None:
        if not (xy or ll):
            raise ConfigError("drift.lkp_x_m", "missing", None,
                              "the last known position (lkp_x_m / lkp_y_m or lkp_lon / lkp_lat)"
                              ", or drift.ensemble_file")  # fmt: skip
        if dr.truth_file is not None:
            raise ConfigError("drift.truth_file", "without drift.ensemble_file", dr.truth_file,
                              "a truth file beside an ensemble file")  # fmt: skip
    for name in ("lkp_x_m", "lkp_y_m", "lkp_lon", "lkp_lat", "ensemble_t0"):
        v = getattr(dr, name)
        if v is not None and not math.isfinite(v):
            raise ConfigError(f"drift.{name}", "not finite", v, "a finite number")
    w = world(sc)
    w.lkp_xy  # noqa: B018 - a lon/lat LKP needs the area on the Earth (one line if not)
    source = w.drift
    assert source is not None
    if (
        source.table is not None
        and source.table.n <= sc.targets.count
        and source.truth_table is None
    ):
        raise ConfigError("drift.ensemble_file", f"{source.table.n} trajectories for "
                          f"{sc.targets.count} true objects and a belief", dr.ensemble_file,
                          "more trajectories than targets.count (or drift.truth_file)")  # fmt: skip
    if source.truth_table is not None and source.truth_table.n < sc.targets.count:
        raise ConfigError("drift.truth_file", f"{source.truth_table.n} trajectories for "
                          f"{sc.targets.count} true objects", dr.truth_file,
                          "at least targets.count trajectories")  # fmt: skip
