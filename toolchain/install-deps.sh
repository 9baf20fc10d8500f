#!/usr/bin/env bash
# Installs every Debian package (toolchain/packages-apt.txt) and npm module (ui_web/package.json)
# the build and the tests need. Idempotent; prints nothing when nothing is missing.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)

mapfile -t wanted < <(sed -e 's/#.*//' -e 's/[[:space:]]//g' "$root/toolchain/packages-apt.txt" | grep -v '^$')
missing=()
for entry in "${wanted[@]}"; do
  p=${entry%%:*}
  if [[ "$entry" == *:* ]]; then
    command -v "${entry#*:}" >/dev/null 2>&1 && continue
  fi
  status=$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null || true)
  [[ "$status" == "install ok installed" ]] || missing+=("$p")
done
if ((${#missing[@]})); then
  sudo=""
  [[ $(id -u) -eq 0 ]] || sudo="sudo"
  echo "install-deps: installing ${#missing[@]} Debian packages: ${missing[*]}"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

# npm modules of the viewer and the browser tests, pinned by ui_web/package-lock.json.
if [[ ! -f "$root/ui_web/node_modules/.fathom-installed" ||
      "$root/ui_web/package-lock.json" -nt "$root/ui_web/node_modules/.fathom-installed" ]]; then
  echo "install-deps: installing npm modules in ui_web/"
  (cd "$root/ui_web" && npm ci --no-audit --no-fund --loglevel=error >/dev/null)
  touch "$root/ui_web/node_modules/.fathom-installed"
fi
