#!/usr/bin/env bash
# Print the path of a Python >= 3.12, or explain and fail.
# Order: $PYTHON, pyenv's 3.12/3.13, python3.12, python3.13, python3.
set -u
ok() { "$1" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 12) else 1)' >/dev/null 2>&1; }
candidates=()
[ -n "${PYTHON:-}" ] && candidates+=("$PYTHON")
if command -v pyenv >/dev/null 2>&1; then
  root=$(pyenv root)
  for v in $(ls -d "$root"/versions/3.1[2-9]* 2>/dev/null | sort -V); do candidates+=("$v/bin/python3"); done
fi
candidates+=(python3.12 python3.13 python3.14 python3)
for c in "${candidates[@]}"; do
  p=$(command -v "$c" 2>/dev/null) || continue
  if ok "$p"; then echo "$p"; exit 0; fi
done
echo "error: lerobot-particle needs Python >= 3.12 (LeRobot 0.6 requires it) and none was found." >&2
echo "       Install one (e.g. 'pyenv install 3.12' or your OS's python3.12 package) or set PYTHON=/path/to/python3.12." >&2
exit 1
