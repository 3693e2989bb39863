#!/usr/bin/env bash
# Clang's thread-safety analysis over every source of core, where the
# annotated locks (core/src/sync.h) live: each is compiled -fsyntax-only with clang-14,
# -Wthread-safety -Werror, with the flags of the default build's
# compile_commands.json. A GUARDED_BY member touched without its lock fails.
# First it checks that tests/thread_safety/unguarded_access.cc is rejected,
# so the analysis itself is known to be on.
#   deploy/thread_safety.sh [BUILD_DIR]     default build
set -euo pipefail
cd "$(dirname "$0")/.."
build="${1:-build}"
flags=(-std=c++17 -fsyntax-only -Wthread-safety -Werror=thread-safety)
if clang++-14 "${flags[@]}" -Icore/src tests/thread_safety/unguarded_access.cc 2>/dev/null; then
  echo "thread-safety: tests/thread_safety/unguarded_access.cc compiled: the analysis is off" >&2
  exit 1
fi
[ -f "$build/compile_commands.json" ] || {
  echo "thread-safety: $build/compile_commands.json missing; configure first" >&2; exit 2; }
# Every source of core: a guarded member may be touched in any file that
# sees its struct, not only in those that include sync.h themselves.
mapfile -t sources < <(ls core/src/*.cc | sort)
python3 - "$build/compile_commands.json" "${sources[@]}" <<'PY' > "$build/thread_safety_cmds.txt"
import json, os, shlex, sys
db = {os.path.realpath(os.path.join(e["directory"], e["file"])): e
      for e in json.load(open(sys.argv[1]))}
for src in sys.argv[2:]:
    e = db.get(os.path.realpath(src))
    if e is None:
        sys.exit(f"thread-safety: {src} is not in compile_commands.json")
    args = shlex.split(e["command"]) if "command" in e else e["arguments"]
    # Drop the launcher and the compiler (ccache /usr/bin/c++): clang runs.
    first = next(i for i, a in enumerate(args) if a.startswith("-"))
    keep, skip = [], False
    for a in args[first:]:
        if skip:
            skip = False
            continue
        if a in ("-o", "-MF", "-MT", "-MQ"):
            skip = True
            continue
        if a in ("-c", "-MD", "-MMD"):
            continue
        keep.append(a)
    print(e["directory"] + "\t" + shlex.join(keep))
PY
n=0
while IFS=$'\t' read -r dir cmd; do
  eval "args=($cmd)"
  # GCC-only warning flags are harmless to clang but noisy.
  (cd "$dir" && clang++-14 "${args[@]}" -fsyntax-only -Wthread-safety \
     -Werror=thread-safety -Wno-unknown-warning-option) || {
    echo "thread-safety: analysis failed (see above)" >&2; exit 1; }
  n=$((n + 1))
done < "$build/thread_safety_cmds.txt"
echo "thread-safety: $n sources pass clang's analysis; the unguarded probe is rejected"
