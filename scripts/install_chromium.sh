#!/usr/bin/env bash
# Installs Debian's Chromium (/usr/bin/chromium) with apt if it is missing:
# the test that renders the HTML report needs it (test.sh runs this in CI).
set -euo pipefail
if command -v chromium >/dev/null 2>&1; then
    exit 0
fi
sudo=""
if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi
$sudo apt-get update -qq
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq chromium >/dev/null
