#!/usr/bin/env bash
# Install Debian's Chromium for the browser tests when it is missing and we may (root).
# Playwright drives this binary; its own browser downloads are impossible here.
set -u
if ! command -v chromium >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ]; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium >/dev/null \
      || echo "could not install chromium: browser tests will be skipped" >&2
  else
    echo "chromium is not installed (apt-get install chromium as root): browser tests will be skipped" >&2
  fi
fi
exit 0
