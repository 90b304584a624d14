#!/usr/bin/env sh
# OpenSSL's headers, which DDS-Security (`--features security`, tests/sros2.rs) links
# against: present, or installed here when run as root on Debian (libssl-dev, pkg-config);
# anyone else gets one line saying what to install, and exit 2.
set -eu
if pkg-config --exists openssl 2>/dev/null; then
  exit 0
fi
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
  echo "== installing libssl-dev and pkg-config (OpenSSL, for DDS-Security)" >&2
  pkgs="libssl-dev pkg-config"
  # shellcheck disable=SC2086
  apt-get install -y --no-install-recommends $pkgs >/dev/null 2>&1 \
    || { apt-get update >/dev/null && apt-get install -y --no-install-recommends $pkgs >/dev/null; }
else
  echo "scripts/openssl-headers.sh: DDS-Security needs OpenSSL's headers: install libssl-dev and pkg-config (Debian, Ubuntu) or openssl-devel and pkgconf (Fedora)" >&2
  exit 2
fi
