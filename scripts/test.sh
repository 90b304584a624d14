#!/usr/bin/env sh
# The README's test command: every test of the workspace, in release, then the DDS-Security
# test (tests/sros2.rs), whose feature (`security`, which turns on `ros2/security`) the
# workspace build leaves off.
# DDS-Security links the system's OpenSSL 3: when its headers are missing, root on Debian
# gets libssl-dev and pkg-config installed here; anyone else gets one line saying what to
# install.
set -eu
cd "$(dirname "$0")/.."
if ! pkg-config --exists openssl 2>/dev/null; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "== installing libssl-dev and pkg-config (OpenSSL, for DDS-Security)" >&2
    pkgs="libssl-dev pkg-config"
    # shellcheck disable=SC2086
    apt-get install -y --no-install-recommends $pkgs >/dev/null 2>&1 \
      || { apt-get update >/dev/null && apt-get install -y --no-install-recommends $pkgs >/dev/null; }
  else
    echo "scripts/test.sh: DDS-Security needs OpenSSL's headers: install libssl-dev and pkg-config (Debian, Ubuntu) or openssl-devel and pkgconf (Fedora)" >&2
    exit 2
  fi
fi
cargo test --workspace --release
cargo test --release -p ispace-integration --features security --test sros2
