"""Files generated from the code, committed, and checked current by the tests: the Makefile's stage
rules (from the stage registry) and the configuration reference (from the config schema).

``make generated`` (``python -m irl.generated``) rewrites them.
"""

import dataclasses
import sys
import typing
from pathlib import Path

import tomli_w

from irl.config import Config
from irl.stages import makefile_text

ROOT = Path(__file__).resolve().parents[1]


def _default(field: dataclasses.Field) -> str:
    value = field.default if field.default is not dataclasses.MISSING else field.default_factory()  # type: ignore[misc,operator]
    return tomli_w.dumps({"v": value})[4:].strip().replace("\n", "").replace(",]", "]")


def configuration_markdown() -> str:
    """``docs/configuration.md``: every section and key with its default, allowed values and meaning."""
    lines = [
        "# Configuration reference",
        "",
        "Generated from the config schema (`irl/config/sections.py`) by `make generated`; `irl --help`",
        "prints the same keys. Every key is validated on load; set one in the TOML file or with",
        "`--set section.key=value`. Each stage's parameter file (`runs/<name>/params/<stage>.toml`) holds",
        "the sections it reads, so a change reruns only the stages that read it and those after them.",
    ]
    for section in dataclasses.fields(Config):
        cls = typing.get_type_hints(Config)[section.name]
        doc = (cls.__doc__ or "").strip().split("\n\n")[0].replace("\n", " ")
        lines += ["", f"## {doc}", "", "| key | default | allowed | meaning |", "|---|---|---|---|"]
        for f in dataclasses.fields(cls):
            meaning, allowed = f.metadata["doc"], f.metadata["allowed"]
            lines.append(f"| `{f.name}` | `{_default(f)}` | {allowed} | {meaning} |")
    return "\n".join(lines) + "\n"


def generated_files() -> dict[Path, str]:
    return {
        ROOT / "mk" / "stages.mk": makefile_text(),
        ROOT / "docs" / "configuration.md": configuration_markdown(),
    }


def main() -> int:
    for path, text in generated_files().items():
        path.write_text(text, encoding="utf-8")
        print(f"wrote {path.relative_to(ROOT)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
