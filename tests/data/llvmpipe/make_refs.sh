#!/usr/bin/env bash
# Regenerates the llvmpipe reference images of the SCENE_SPEC scene used by tests/all/llvmpipe.rs.
# Needs the llvmpipe peer harness built (../shared/peers/llvmpipe/build.sh) and the shared models.
#   tests/data/llvmpipe/make_refs.sh [MODELS_DIR]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../../.." && pwd)"
models="${1:-$root/../shared/models}"
run="$root/../shared/peers/llvmpipe/run.sh"
W=320 H=180
while read -r name path; do
    [[ -z "$name" || "$name" == \#* ]] && continue
    out="$(mktemp -d)/$name"
    "$run" "$models/$path" "$W" "$H" 1 2 "$out" >/dev/null 2>&1
    cp "$out.png" "$here/${name}_${W}x${H}.png"
    echo "$name: $here/${name}_${W}x${H}.png"
done < "$here/models.txt"
