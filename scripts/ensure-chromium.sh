#!/usr/bin/env bash
# Make sure a headless Chromium is there for the browser test of report.html
# (tests/report/test_report.py, marked slow; it skips, saying why, when no browser is found).
#
#   1. looks for MI_ENVMAP_CHROMIUM, then chromium, chromium-browser, google-chrome on PATH;
#   2. if there is none and we are root with apt-get: installs Debian's chromium and
#      chromium-driver;
#   3. otherwise says how to install it and exits 0 (the browser test then skips),
#      unless MI_ENVMAP_REQUIRE_BROWSER=1 or CI=true (the browser test runs in CI),
#      which make a missing browser an error.
# Exit status: 0 a browser is there (or not required), 1 it is required and missing.
set -euo pipefail

say() { echo "ensure-chromium: $*"; }
FIX="install Debian's chromium and chromium-driver (as root: apt-get install -y chromium chromium-driver), or set MI_ENVMAP_CHROMIUM to a Chromium binary"

find_browser() {
    if [[ -n ${MI_ENVMAP_CHROMIUM:-} ]]; then
        [[ -x $MI_ENVMAP_CHROMIUM ]] && { echo "$MI_ENVMAP_CHROMIUM"; return 0; }
        return 1
    fi
    local name
    for name in chromium chromium-browser google-chrome google-chrome-stable; do
        command -v "$name" 2>/dev/null && return 0
    done
    return 1
}

missing() {
    if [[ ${MI_ENVMAP_REQUIRE_BROWSER:-0} == 1 || ${CI:-} == true ]]; then
        echo "ensure-chromium: error: $1; $FIX." >&2
        exit 1
    fi
    say "$1; the browser test of report.html will be skipped ($FIX)."
    exit 0
}

if browser=$(find_browser); then
    say "browser: $browser"
    exit 0
fi
if [[ -n ${MI_ENVMAP_CHROMIUM:-} ]]; then
    missing "MI_ENVMAP_CHROMIUM=$MI_ENVMAP_CHROMIUM is not an executable"
fi
if [[ $(id -u) -eq 0 ]] && command -v apt-get >/dev/null 2>&1; then
    export DEBIAN_FRONTEND=noninteractive
    say "no Chromium found: installing Debian's chromium and chromium-driver (apt-get)"
    apt-get update -qq >/dev/null || missing "apt-get update failed"
    apt-get install -y -qq chromium chromium-driver >/dev/null \
        || missing "apt-get install chromium chromium-driver failed"
    browser=$(find_browser) || missing "installed chromium but found no browser on PATH"
    say "browser: $browser"
    exit 0
fi
missing "no Chromium found and not root with apt-get"
