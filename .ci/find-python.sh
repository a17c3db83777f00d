#!/usr/bin/env bash
# The path of a working interpreter for Python $1 (e.g. 3.12) on this machine, or nothing:
# python$1 on PATH when it runs, else the newest pyenv build of that version (pyenv's shims
# answer only for the versions it has activated). Used by `make test-pythons`.
set -u
v="$1"
if command -v "python$v" >/dev/null 2>&1 && "python$v" -c pass >/dev/null 2>&1; then
    command -v "python$v"
    exit 0
fi
for py in $(ls -d "${PYENV_ROOT:-$HOME/.pyenv}/versions/$v".*/bin/"python$v" 2>/dev/null | sort -V -r); do
    if "$py" -c pass >/dev/null 2>&1; then echo "$py"; exit 0; fi
done
exit 0
