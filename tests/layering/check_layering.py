#!/usr/bin/env python3
"""Checks the include layering of cutrace (docs/architecture.md, "Layers").

Reads every #include "..." of the library (include/, src/) and of the front ends (apps/,
python/src, bench/peers) and fails, listing each offence with file and line, when
  - a layer includes a header of a layer above it
    (core < geometry < accel < scene < builders < trace < render < front ends);
  - a public header (include/) includes a private one (src/): it would not compile once installed;
  - a front end includes a private header of the library (src/);
  - a quoted include names no file of the repository (a typo, or a path the check cannot place);
  - headers include each other in a cycle.
Usage: check_layering.py [repository root]   (default: two folders above this file)
       check_layering.py --self-test          (the check finds each kind of offence in a made-up tree)
"""
import os
import re
import sys
import tempfile

LAYERS = ["core", "geometry", "accel", "scene", "builders", "trace", "render", "front"]
RANK = {name: i for i, name in enumerate(LAYERS)}
SOURCE_SUFFIXES = (".h", ".hpp", ".cuh", ".cpp", ".cu", ".cc")
FRONT_ROOTS = ("apps", "python/src", "bench/peers")
INCLUDE_RE = re.compile(r'^\s*#\s*include\s*"([^"]+)"')


def layer_of(rel):
    """Layer of a repository-relative path, or None when the check does not cover it."""
    parts = rel.split("/")
    if parts[:2] == ["include", "cutrace"] and len(parts) > 3:
        return parts[2] if parts[2] in RANK else None
    if parts[0] == "src" and len(parts) > 2:
        return parts[1] if parts[1] in RANK else None
    if any(rel.startswith(root + "/") for root in FRONT_ROOTS):
        return "front"
    return None


def scanned_files(root):
    for top in ("include", "src") + FRONT_ROOTS:
        for folder, _, names in os.walk(os.path.join(root, top)):
            for name in sorted(names):
                if name.endswith(SOURCE_SUFFIXES):
                    yield os.path.relpath(os.path.join(folder, name), root).replace(os.sep, "/")


def resolve(root, rel, target):
    """The file an #include "target" in `rel` names: the including folder first, then the
    include folders the build gives (include/, src/, apps/cli for the tools sharing its helpers)."""
    for base in (os.path.dirname(rel), "include", "src", "apps/cli"):
        candidate = os.path.normpath(os.path.join(base, target)).replace(os.sep, "/")
        if os.path.isfile(os.path.join(root, candidate)):
            return candidate
    return None


def find_cycles(graph):
    """Every include cycle, each once, as a list of files (first file repeated at the end)."""
    cycles, state, stack = [], {}, []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for nxt in graph.get(node, ()):
            if state.get(nxt) == "open":
                cycles.append(stack[stack.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node)
    return cycles


def check(root):
    problems, graph = [], {}
    for rel in scanned_files(root):
        src_layer = layer_of(rel)
        with open(os.path.join(root, rel), encoding="utf-8", errors="replace") as f:
            lines = f.readlines()
        for lineno, line in enumerate(lines, 1):
            m = INCLUDE_RE.match(line)
            if not m:
                continue
            where = f"{rel}:{lineno}: #include \"{m.group(1)}\""
            target = resolve(root, rel, m.group(1))
            if target is None:
                problems.append(f"{where}: names no file of the repository")
                continue
            graph.setdefault(rel, set()).add(target)
            dst_layer = layer_of(target)
            if src_layer is None or dst_layer is None:
                continue
            if RANK[dst_layer] > RANK[src_layer]:
                problems.append(f"{where}: layer {src_layer} includes layer {dst_layer}, which is above it")
            if rel.startswith("include/") and target.startswith("src/"):
                problems.append(f"{where}: a public header includes a private one (src/)")
            if src_layer == "front" and target.startswith("src/"):
                problems.append(f"{where}: a front end includes a private header of the library (src/)")
    for cycle in find_cycles(graph):
        problems.append("include cycle: " + " -> ".join(cycle))
    return problems, len(graph)


def self_test():
    """Builds a small tree with one offence of each kind and checks that each is reported."""
    files = {
        "include/cutrace/core/low.h": '#include "cutrace/trace/high.h"\n',        # upward
        "include/cutrace/trace/high.h": '#include "trace/private.h"\n',           # public -> private
        "src/trace/private.h": "",
        "include/cutrace/accel/a.h": '#include "cutrace/accel/b.h"\n',            # cycle a -> b -> a
        "include/cutrace/accel/b.h": '#include "cutrace/accel/a.h"\n',
        "apps/tool/main.cpp": '#include "trace/private.h"\n#include "missing.h"\n',  # private, missing
        "src/render/ok.cpp": '#include "cutrace/core/low.h"\n#include <vector>\n',  # allowed
    }
    expected = ["layer core includes layer trace", "a public header includes a private one",
                "include cycle: include/cutrace/accel/a.h -> include/cutrace/accel/b.h -> include/cutrace/accel/a.h",
                "a front end includes a private header", "names no file of the repository"]
    with tempfile.TemporaryDirectory() as root:
        for rel, text in files.items():
            os.makedirs(os.path.dirname(os.path.join(root, rel)), exist_ok=True)
            with open(os.path.join(root, rel), "w") as f:
                f.write(text)
        problems, _ = check(root)
    missed = [e for e in expected if not any(e in p for p in problems)]
    if missed or len(problems) != len(expected):
        print("check_layering self-test failed: missed", missed, "reported", problems)
        return 1
    print(f"check_layering self-test: all {len(expected)} kinds of offence found")
    return 0


def main():
    if sys.argv[1:] == ["--self-test"]:
        return self_test()
    root = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
    root = os.path.abspath(root)
    if not os.path.isdir(os.path.join(root, "include", "cutrace")):
        print(f"check_layering: {root} is not a cutrace checkout (no include/cutrace)", file=sys.stderr)
        return 2
    problems, files = check(root)
    for p in problems:
        print(p)
    if problems:
        print(f"check_layering: {len(problems)} problem(s) (layers, lowest first: {' < '.join(LAYERS)})")
        return 1
    print(f"check_layering: {files} files with project includes, layering respected, no cycles")
    return 0


if __name__ == "__main__":
    sys.exit(main())
