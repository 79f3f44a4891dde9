"""The layering of the folders, checked on what each file includes and each CMakeLists links:

  pipeline/core, pipeline/cache, pipeline/config  (types, file formats, the store, options)
    -> pipeline/stage                             (what a stage is written with: context, item stages)
      -> stages/*                                 (the algorithms and their cached entries)
        -> pipeline/run -> pipeline/cli            (the runner, the commands)
  pipeline/eval, pipeline/compare, pipeline/report read manifests and cached results, whose formats
  live in the lower layer, and never stage internals.

A file may include its own layer and any layer below it. Every violation is printed as file:line
and the exit code is 1 when there is one.
    check_layers.py SOURCE_DIR"""
import re
import sys
from pathlib import Path

LOWER = ("pipeline/core/", "pipeline/cache/", "pipeline/config/")
FRAMEWORK = ("pipeline/stage/",)
STAGES = ("stages/",)
READERS = ("pipeline/eval/", "pipeline/compare/", "pipeline/report/")
ABOVE_STAGES = ("pipeline/run/", "pipeline/eval/", "pipeline/compare/", "pipeline/report/", "pipeline/cli/")

# (files under these folders, must not include headers under these, why)
INCLUDE_RULES = [
    (LOWER, FRAMEWORK + STAGES + ABOVE_STAGES, "the lower layer includes nothing above it"),
    (FRAMEWORK, STAGES + ABOVE_STAGES, "the stage framework includes only the lower layer"),
    (STAGES, ABOVE_STAGES, "a stage includes the lower layer, the stage framework and other stages only"),
    (READERS, FRAMEWORK + STAGES, "readers of runs include the cached formats from pipeline/core, not stage code"),
]

# The same layers as link targets: a CMakeLists under the folders must not name these libraries
# (recon_stage is the stage framework's library).
STAGE_TARGET = re.compile(r"^stage_\w+$")
ABOVE_STAGE_TARGETS = {"recon_pipeline", "recon_eval", "recon_compare", "recon_report"}
LINK_RULES = [
    (LOWER, lambda t: STAGE_TARGET.match(t) or t in ABOVE_STAGE_TARGETS | {"recon_stage"}),
    (FRAMEWORK, lambda t: STAGE_TARGET.match(t) or t in ABOVE_STAGE_TARGETS),
    (STAGES, lambda t: t in ABOVE_STAGE_TARGETS),
    (READERS, lambda t: STAGE_TARGET.match(t) or t in {"recon_stage", "recon_pipeline"}),
]

INCLUDE = re.compile(r'^\s*#\s*include\s*"([^"]+)"')
TARGET = re.compile(r"\b(?:stage|recon)_\w+(?![\w.])")  # not file names (stage_comparators.cc)
SOURCES = {".h", ".hpp", ".cc", ".cpp"}


def include_violations(rel, text):
    for number, line in enumerate(text.splitlines(), 1):
        m = INCLUDE.match(line)
        if not m:
            continue
        header = m.group(1)
        for folders, forbidden, why in INCLUDE_RULES:
            if not rel.startswith(folders) or not header.startswith(forbidden):
                continue
            yield f'{rel}:{number}: includes "{header}": {why}'


def link_violations(rel, text):
    for number, line in enumerate(text.splitlines(), 1):
        code = line.split("#", 1)[0]
        for target in TARGET.findall(code):
            for folders, forbidden in LINK_RULES:
                if rel.startswith(folders) and forbidden(target):
                    yield f"{rel}:{number}: links {target}, a library of a higher layer"


def main():
    root = Path(sys.argv[1]).resolve()
    found, files = [], 0
    for top in ("pipeline", "stages"):
        for path in sorted((root / top).rglob("*")):
            rel = path.relative_to(root).as_posix()
            if path.suffix in SOURCES:
                check = include_violations
            elif path.name == "CMakeLists.txt":
                check = link_violations
            else:
                continue
            files += 1
            found += check(rel, path.read_text(encoding="utf-8", errors="replace"))
    for v in found:
        print(v)
    if found:
        print(f"layering: {len(found)} violation(s) in {files} files (tests/layering/check_layers.py)")
        return 1
    print(f"layering: ok ({files} files)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
