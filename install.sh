#!/usr/bin/env sh
# Installs uam and its process binaries (uam-plant, uam-leader, uam-follower,
# uam-bridge-mavlink), nothing test-only, into ROOT/bin: `--root ROOT`, else
# $CARGO_INSTALL_ROOT, else $CARGO_HOME (~/.cargo), as `cargo install` does.
# They are built as one release build of the workspace's packages, so they carry the same
# features as the binaries `cargo test` and `cargo run` use (separate `cargo install --path`
# runs would resolve features per package).
set -eu
cd "$(dirname "$0")"
root="${CARGO_INSTALL_ROOT:-${CARGO_HOME:-$HOME/.cargo}}"
while [ $# -gt 0 ]; do
  case "$1" in
    --root) root="$2"; shift 2 ;;
    --root=*) root="${1#--root=}"; shift ;;
    -h|--help) echo "usage: ./install.sh [--root DIR]   (installs into DIR/bin)"; exit 0 ;;
    *) echo "install.sh: unknown argument $1 (usage: ./install.sh [--root DIR])" >&2; exit 2 ;;
  esac
done
bins="uam uam-plant uam-leader uam-follower uam-bridge-mavlink"
# The plant's binary is built by its own package (the plant library stays free of the transport).
packages="-p uam -p uam-plant-process -p uam-leader -p uam-follower -p uam-bridge-mavlink"
# shellcheck disable=SC2086
cargo build --release --locked $packages
target="${CARGO_TARGET_DIR:-target}"
mkdir -p "$root/bin"
for b in $bins; do
  install -m 755 "$target/release/$b" "$root/bin/$b"
done
echo "installed $bins into $root/bin"
case ":$PATH:" in
  *":$root/bin:"*) ;;
  *) echo "note: $root/bin is not on PATH; add it (export PATH=\"$root/bin:\$PATH\")" ;;
esac
