#!/usr/bin/env bash
# Install the Debian packages the tests drive when they are missing and we may (root):
# Chromium for the browser tests (Playwright drives this binary; its own browser downloads are
# impossible here) and docker-compose, which validates docker-compose.yml without an engine.
set -u
missing=()
command -v chromium >/dev/null 2>&1 || missing+=(chromium)
command -v docker-compose >/dev/null 2>&1 || missing+=(docker-compose)
if [ "${#missing[@]}" -gt 0 ]; then
  if [ "$(id -u)" = 0 ]; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null \
      || echo "could not install ${missing[*]}: the tests that need them will be skipped" >&2
  else
    echo "${missing[*]} not installed (apt-get install ${missing[*]} as root): the tests that need them will be skipped" >&2
  fi
fi
exit 0
