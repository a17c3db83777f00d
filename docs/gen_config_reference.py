"""Write docs/reference/configuration.md from the schema (every key, its default, unit, rule
and meaning) and docs/reference/presets.md from the presets, so the reference cannot drift
from the code.

    python docs/gen_config_reference.py [DIR]

``make docs`` runs it before building the site; ``tests/test_docs.py`` checks that the
committed page is what it writes.
"""

from __future__ import annotations

import dataclasses
import sys
import typing
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "src"))

from possearch.config import schema  # noqa: E402

UNITS = [("_deg_s", "deg/s"), ("_m2s", "m²/s"), ("_mps", "m/s"), ("_ms", "m/s"),
         ("_per_h", "1/h"), ("_deg", "degrees"), ("_km", "km"), ("_m", "m"), ("_s", "s"),
         ("_h", "h"), ("_j", "J"), ("_w", "W")]  # fmt: skip


def unit(name: str) -> str:
    for suffix, u in UNITS:
        if name.endswith(suffix):
            return u
    return ""


def default(f: dataclasses.Field) -> str:
    if f.default is not dataclasses.MISSING:
        v = f.default
    elif f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        v = f.default_factory()  # type: ignore[misc]
        if dataclasses.is_dataclass(v):
            return "(section)"
    else:
        return "required"
    if v is None:
        return "none"
    if isinstance(v, str):
        return f'"{v}"' if v else '""'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, tuple | list):
        return "[" + ", ".join(str(x) for x in v) + "]" if v else "[]"
    if isinstance(v, dict):
        return "{}" if not v else str(v)
    return str(v)


def allowed(meta: Any) -> str:
    if not meta:
        return ""
    parts = []
    for key, op in (("ge", ">="), ("gt", ">"), ("le", "<="), ("lt", "<")):
        if meta.get(key) is not None:
            parts.append(f"{op} {meta[key]:g}")
    if meta.get("choices"):
        parts.append("one of " + ", ".join(f"`{c}`" for c in meta["choices"]))
    if meta.get("nonempty"):
        parts.append("not empty")
    return "; ".join(parts)


def nested(tp: Any) -> type | None:
    """The dataclass a field holds (``X`` or ``X | None``), else None."""
    for t in (tp, *typing.get_args(tp)):
        if isinstance(t, type) and dataclasses.is_dataclass(t):
            return t
    return None


def rows(cls: type, prefix: str, hints_of: Any) -> list[str]:
    out = []
    hints = typing.get_type_hints(cls, vars(schema))
    for f in dataclasses.fields(cls):
        if f.name.startswith("_"):
            continue
        key = prefix + f.name
        sub = nested(hints[f.name])
        if sub is not None:
            out += rows(sub, key + ".", hints_of)
            continue
        meta = f.metadata or {}
        text = (meta.get("help") or "").replace("|", "\\|").replace("\n", " ")
        shown = default(f).replace("|", "\\|")
        cell = f"| `{key}` | {shown} | {unit(f.name)} | {allowed(meta)} | {text} |"
        out.append(cell)
    return out


def page() -> str:
    lines = [
        "# Configuration reference",
        "",
        "Every key a scenario file (TOML), a preset or `--set KEY=VALUE` may give, section by",
        "section, with its default (`required`: a file must give it or start from a preset;",
        "`possearch config --preset paper` prints a complete file), its unit, the values the",
        "checks allow (a value outside them is refused in one line naming the key and the",
        "value) and what it means. Generated from `possearch.config.schema` by",
        "`docs/gen_config_reference.py`; the rules that span several keys are in",
        "`possearch.config.validate` and the [configuration guide](../guides/configuration.md).",
        "",
    ]
    top = [f for f in dataclasses.fields(schema.Scenario)]
    hints = typing.get_type_hints(schema.Scenario, vars(schema))
    scalars = [f for f in top if nested(hints[f.name]) is None]
    lines += ["## Top level", "", "| key | default | unit | allowed | meaning |",
              "|---|---|---|---|---|"]  # fmt: skip
    for f in scalars:
        meta = f.metadata or {}
        lines.append(f"| `{f.name}` | {default(f)} |  | {allowed(meta)} | {meta.get('help', '')} |")
    for f in top:
        sub = nested(hints[f.name])
        if sub is None:
            continue
        optional = type(None) in typing.get_args(hints[f.name])
        lines += ["", f"## `[{f.name}]`" + (" (optional section)" if optional else ""), ""]
        doc = (sub.__doc__ or "").strip()
        if doc and not doc.startswith(sub.__name__ + "("):
            lines += [" ".join(doc.split()), ""]
        lines += ["| key | default | unit | allowed | meaning |", "|---|---|---|---|---|"]
        lines += rows(sub, f.name + ".", hints)
    return "\n".join(lines) + "\n"


def flat(d: dict, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def presets_page() -> str:
    """Every preset and sweep: its description, and each key where it differs from
    ``paper`` (the reference scenario, shown whole by ``possearch config --preset paper``)."""
    from possearch.config.presets import SWEEPS, preset_dict, preset_names

    base = flat(preset_dict("paper"))
    lines = [
        "# Presets",
        "",
        "The built-in scenarios (`--preset NAME` for `run`, `plan`, `experiment`, `live` and",
        "`simulate`) and sweeps (`possearch sweep --preset NAME`). `paper` is the reference:",
        "`possearch config --preset paper` prints it whole, as TOML that `--config` reads back;",
        "each other preset is listed by the keys where it differs, beside `paper`'s value.",
        "Generated from `possearch.config.presets` by `docs/gen_config_reference.py`.",
        "",
    ]
    for name in preset_names():
        d = preset_dict(name)
        lines += [f"## `{name}`", "", str(d.get("description", "")), ""]
        if name == "paper":
            continue
        diff = {k: v for k, v in flat(d).items() if base.get(k) != v and k != "description"}
        if diff:
            lines += ["| key | value | `paper` |", "|---|---|---|"]
            for k, v in sorted(diff.items()):
                lines.append(f"| `{k}` | {v} | {base.get(k, '-')} |")
            lines.append("")
    for name, sw in SWEEPS.items():
        lines += [f"## sweep `{name}`", "", str(sw.get("description", "")), ""]
    return "\n".join(lines).rstrip() + "\n"


def main() -> int:
    ref = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "reference"
    (ref / "configuration.md").write_text(page(), encoding="utf-8")
    (ref / "presets.md").write_text(presets_page(), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
