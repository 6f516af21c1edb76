#!/usr/bin/env bash
# Make sure Dr.Jit's LLVM backend (Mitsuba's llvm_* variants) gets a libLLVM >= 16.
#
# libLLVM 14/15 (Debian 12's default) make every llvm_ad_rgb render abort the process
# with "LLVM ERROR: Cannot select ... fminimum". This script
#   1. looks for a libLLVM >= 16 (DRJIT_LIBLLVM_PATH, ldconfig -p, /usr/lib/<arch>-linux-gnu,
#      /usr/lib/llvm-*/lib);
#   2. if there is none and we are root with apt-get: installs Debian's libllvm19;
#      otherwise exits 1 with the fix;
#   3. verifies with the project's Python (PYTHON, default .venv/bin/python) which libLLVM
#      Dr.Jit loads on its own, and that mi_envmap (which sets DRJIT_LIBLLVM_PATH itself)
#      gets >= 16 and runs a min/max kernel.
# Exit status: 0 usable, 1 not usable (message on stderr).
set -euo pipefail

MIN_MAJOR=16
cd "$(dirname "${BASH_SOURCE[0]}")/.."
PY="${PYTHON:-.venv/bin/python}"
FIX="install Debian's libllvm19 (as root: apt-get install -y libllvm19), or set DRJIT_LIBLLVM_PATH to a libLLVM >= ${MIN_MAJOR}"

say() { echo "ensure-llvm: $*"; }
die() { echo "ensure-llvm: error: $*" >&2; exit 1; }

# Major version told by a libLLVM path, or nothing (libLLVMCore.a and the like: nothing).
llvm_major() {
    local path=$1 base
    base=$(basename "$path")
    [[ $base =~ ^libLLVM(-[0-9.]+)?\.so(\.[0-9.]+)?$ ]] || return 0
    if [[ $base =~ ^libLLVM-([0-9]+) ]]; then echo "${BASH_REMATCH[1]}"
    elif [[ $base =~ ^libLLVM\.so\.([0-9]+) ]]; then echo "${BASH_REMATCH[1]}"
    elif [[ $path =~ /llvm-([0-9]+)[^/]*/ ]]; then echo "${BASH_REMATCH[1]}"
    fi
}

# Print "major path" for each libLLVM found, newest first.
list_llvm() {
    local arch p v
    arch=$(uname -m)
    {
        if command -v ldconfig >/dev/null 2>&1 || [[ -x /sbin/ldconfig ]]; then
            { ldconfig -p 2>/dev/null || /sbin/ldconfig -p 2>/dev/null || true; } \
                | awk -F'=> ' '/libLLVM/ {print $2}'
        fi
        shopt -s nullglob
        for p in /usr/lib/"$arch"-linux-gnu/libLLVM*.so* /usr/lib/llvm-*/lib/libLLVM*.so* \
                 /usr/lib64/libLLVM*.so* /usr/local/lib/libLLVM*.so*; do
            echo "$p"
        done
    } | while read -r p; do
        [[ -f $p ]] || continue
        v=$(llvm_major "$p")
        [[ -n $v ]] && echo "$v $(readlink -f "$p")"
    done | sort -u | sort -rn -k1,1
}

newest_ok() { list_llvm | awk -v m="$MIN_MAJOR" '$1 >= m {print $2; exit}'; }

# --- 1. what is there -----------------------------------------------------------
if [[ -n ${DRJIT_LIBLLVM_PATH:-} ]]; then
    [[ -f $DRJIT_LIBLLVM_PATH ]] || die "DRJIT_LIBLLVM_PATH=$DRJIT_LIBLLVM_PATH does not exist; $FIX (or unset it)."
    v=$(llvm_major "$(readlink -f "$DRJIT_LIBLLVM_PATH")")
    [[ -z $v ]] && v=$(llvm_major "$DRJIT_LIBLLVM_PATH")
    if [[ -n $v && $v -lt $MIN_MAJOR ]]; then
        NEWEST=$(newest_ok || true)
        die "DRJIT_LIBLLVM_PATH=$DRJIT_LIBLLVM_PATH is libLLVM $v; point it at a libLLVM >= $MIN_MAJOR${NEWEST:+ such as $NEWEST} or unset it."
    fi
    say "DRJIT_LIBLLVM_PATH=$DRJIT_LIBLLVM_PATH (set by you)"
else
    lib=$(newest_ok || true)
    if [[ -z $lib ]]; then
        found=$(list_llvm | awk '{printf "%s%s", sep, $1; sep=", "}')
        say "no libLLVM >= $MIN_MAJOR found (found: ${found:-none})"
        if [[ $(id -u) -eq 0 ]] && command -v apt-get >/dev/null 2>&1; then
            export DEBIAN_FRONTEND=noninteractive
            say "installing Debian's libllvm19 (apt-get)"
            apt-get update -qq >/dev/null || die "apt-get update failed; $FIX."
            pkg=""
            for cand in libllvm19 libllvm18 libllvm17 libllvm16; do
                if apt-cache show "$cand" >/dev/null 2>&1; then pkg=$cand; break; fi
            done
            [[ -n $pkg ]] || die "apt knows no libllvm16..19 package here; $FIX."
            apt-get install -y -qq "$pkg" >/dev/null || die "apt-get install $pkg failed; $FIX."
            lib=$(newest_ok || true)
            [[ -n $lib ]] || die "installed $pkg but found no libLLVM >= $MIN_MAJOR; $FIX."
        else
            die "no libLLVM >= $MIN_MAJOR (llvm_* variants abort with older ones); $FIX."
        fi
    fi
    say "newest libLLVM >= $MIN_MAJOR: $lib"
fi

# --- 2. what Dr.Jit loads -------------------------------------------------------
if [[ ! -x $PY ]]; then
    say "no $PY yet: skipping the Dr.Jit check"
    exit 0
fi
plain=$("$PY" -c 'import drjit as dr; print(dr.detail.llvm_version()[0])' 2>/dev/null | tail -n1 || true)
[[ $plain =~ ^-?[0-9]+$ ]] || plain=-1
if [[ $plain -lt $MIN_MAJOR ]]; then
    best=${DRJIT_LIBLLVM_PATH:-${lib:-}}
    say "note: plain 'import drjit' loads libLLVM major $plain here (needs >= $MIN_MAJOR)."
    say "      mi_envmap sets DRJIT_LIBLLVM_PATH itself; for other Mitsuba/Dr.Jit scripts run:"
    say "      export DRJIT_LIBLLVM_PATH=$best"
else
    say "plain 'import drjit' loads libLLVM major $plain"
fi
if ! out=$("$PY" -m mi_envmap._runtime --check 2>&1); then
    echo "$out" >&2
    die "mi_envmap cannot run the llvm_ad_rgb variant (see above); $FIX."
fi
say "mi_envmap: $(echo "$out" | grep '^Dr.Jit loaded' || true); kernel check ok"
