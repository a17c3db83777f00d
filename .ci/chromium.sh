#!/usr/bin/env bash
# Debian's headless Chromium for the viewer's browser test (tests/test_viewer.py), installed
# when missing. `make test` (and so .ci/run) calls this; Playwright is pointed at the binary
# and downloads no browser of its own.
set -euo pipefail
if [ -n "${POSSEARCH_CHROMIUM:-}" ] && [ -x "${POSSEARCH_CHROMIUM}" ]; then exit 0; fi
if command -v chromium >/dev/null 2>&1; then exit 0; fi
if [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null 2>&1; then
    echo "the viewer test needs headless Chromium: 'apt-get install chromium' as root," \
         "or set POSSEARCH_CHROMIUM to a Chromium binary" >&2
    exit 1
fi
echo "installing Debian's chromium for the viewer test" >&2
apt-get update -qq
DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium >/dev/null
