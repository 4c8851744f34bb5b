#!/usr/bin/env bash
# Run a command with the kernels compiled for AVX2 on a host that has AVX-512: a stand-in for
# a CPU without AVX-512 (docs/benchmarks.md, "An AVX2 build on the AVX-512 host").
#   bash scripts/as-avx2.sh .venv/bin/linefollow bench --sizes 4096 ...
#   bash scripts/as-avx2.sh .venv/bin/python scripts/lanes_variants_try.py
# numba compiles for znver3 with the host's features but every avx512* one off, into an empty
# cache of its own (numba's JIT: the kernels built ahead of time are the host's), and numpy
# leaves out its AVX-512 code paths, so that CartPole's numpy runs as on such a CPU too.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
py=${PYTHON:-$here/.venv/bin/python}
features=$("$py" - <<'EOF'
import llvmlite.binding as ll
off = ("avx512", "amx-avx512", "avx10", "evex512")
print(",".join(("-" if k.startswith(off) or not on else "+") + k
               for k, on in sorted(ll.get_host_cpu_features().items())))
EOF
)
cache=$(mktemp -d /tmp/linefollow-avx2-XXXXXX)
trap 'rm -rf "$cache"' EXIT
NUMBA_CPU_NAME=znver3 NUMBA_CPU_FEATURES=$features NUMBA_CACHE_DIR=$cache LINEFOLLOW_AOT=0 \
  NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL AVX512_SPR" "$@"
